"""Angle wrapping, the range in the name: every wrap of the project is one of these.

=========================  ==================  =======================================================
function                   range               used for
=========================  ==================  =======================================================
``wrap_mpi_pi(a)``         [-pi, pi)           headings of poses (fields, planner, OMPL's SE2 yaw)
``wrap_mpi_pi_upper(a)``   (-pi, pi]           the controller's heading error (upper end included)
``wrap_mpi2_pi2_upper(a)`` (-pi/2, pi/2]       wheel directions (a wheel's direction is an axis)
=========================  ==================  =======================================================

Each takes a float (returns a float) or an array (returns an array), in radians. The compiled
closed loop (controller._compiled) has scalar twins of the last two written in numba.
"""

from __future__ import annotations

import math

import numpy as np

_TWO_PI = 2.0 * math.pi


def wrap_mpi_pi(a):
    """``a`` wrapped to [-pi, pi)."""
    if isinstance(a, float | int):
        return (a + math.pi) % _TWO_PI - math.pi
    return np.mod(np.asarray(a, dtype=float) + np.pi, _TWO_PI) - np.pi


def wrap_mpi_pi_upper(a):
    """``a`` wrapped to (-pi, pi]."""
    if isinstance(a, float | int):
        return math.pi - (math.pi - a) % _TWO_PI
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), _TWO_PI)


def wrap_mpi2_pi2_upper(a):
    """``a`` folded to (-pi/2, pi/2] (modulo pi: angles pi apart are the same axis)."""
    if isinstance(a, float | int):
        return 0.5 * math.pi - (0.5 * math.pi - a) % math.pi
    return np.pi / 2.0 - np.mod(np.pi / 2.0 - np.asarray(a, dtype=float), np.pi)
