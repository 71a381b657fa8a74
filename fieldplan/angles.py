"""Angle wrapping, the range in the name: every wrap of the project is one of these.

=========================  ==================  =======================================================
function                   range               used for
=========================  ==================  =======================================================
``wrap_mpi_pi(a)``         [-pi, pi)           headings of poses (fields, planner, OMPL's SE2 yaw)
``wrap_mpi_pi_upper(a)``   (-pi, pi]           the controller's heading error (upper end included)
``wrap_mpi2_pi2_upper(a)`` (-pi/2, pi/2]       wheel directions (a wheel's direction is an axis)
=========================  ==================  =======================================================

Each takes a float or an array, in radians, and is one numpy expression (the first takes Python's
own float modulo for a float, the same arithmetic): numpy broadcasts it over arrays, and the compiled closed loop compiles the same function for scalars
(fieldplan.controller.equations registers the last two with numba), so each wrap is written once.
"""

from __future__ import annotations

import math

import numpy as np

_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi


def wrap_mpi_pi(a):
    """``a`` wrapped to [-pi, pi). A Python float takes Python's float modulo, the arithmetic of
    numpy.mod (fmod, then the divisor's sign; the same numbers, tested) without numpy's
    per-call cost: a sampling planner wraps headings one at a time."""
    if type(a) is float:
        return (a + math.pi) % _TWO_PI - math.pi
    return np.mod(np.add(a, math.pi), _TWO_PI) - math.pi


def wrap_mpi_pi_upper(a):
    """``a`` wrapped to (-pi, pi]."""
    return math.pi - np.mod(np.subtract(math.pi, a), _TWO_PI)


def wrap_mpi2_pi2_upper(a):
    """``a`` folded to (-pi/2, pi/2] (modulo pi: angles pi apart are the same axis)."""
    return _HALF_PI - np.mod(np.subtract(_HALF_PI, a), math.pi)
