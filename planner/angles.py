"""Angle wrapping for the planner, the range in the name."""

from __future__ import annotations

import math

import numpy as np


def wrap_pi(a):
    """An angle (float) or angles (array) wrapped to [-pi, pi)."""
    if isinstance(a, float | int):
        return (a + math.pi) % (2.0 * math.pi) - math.pi
    return np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
