"""What the robot does along a path per unit of path speed s_dot (fieldplan.planner.timing's
terms): its motion (fieldplan.controller.motion.path_motion) and the drive terms of (13) at
positions of s, and where along a path they must be computed (:func:`dense_samples`: along a
straight run they are the same numbers at every position).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fieldplan.controller.dynamics import drive_terms_along
from fieldplan.controller.motion import path_motion

from .path import between_runs


@dataclass(frozen=True)
class PathKinematics:
    """Per-unit-s_dot quantities along s (N,): see fieldplan.planner.timing's docstring."""

    s: np.ndarray
    q: np.ndarray            # (N, 3)
    dq: np.ndarray           # (N, 3)
    ddq: np.ndarray          # (N, 3)
    beta: np.ndarray         # (N, 4) rad
    eta: np.ndarray          # (N,) eta per unit s_dot
    spin: np.ndarray         # (N, 4) wheel spin rate per unit s_dot (rad/m)
    dbeta: np.ndarray        # (N, 4) d beta_i / ds (rad/m)
    torque_a: np.ndarray     # (N,) A(s)
    torque_b: np.ndarray     # (N,) B(s)
    torque_cap: np.ndarray   # (N,) max drive torque * sum_j |a_j|


def path_kinematics(path, s, robot) -> PathKinematics:
    """The per-unit-s_dot quantities of fieldplan.planner.timing's docstring at positions s (N,): the
    robot's motion along the path (fieldplan.controller.motion.path_motion) and the terms of
    (13) there.

    Parameters
    ----------
    path : SmoothPath
        The path.
    s : numpy.ndarray, shape (N,)
        Positions along it, m.
    robot : RobotParams
        The robot.

    Returns
    -------
    PathKinematics
    """
    q, dq, ddq = path(s, 0), path(s, 1), path(s, 2)
    m = path_motion(q, dq, ddq, robot)
    st, dbeta = m.steering, m.beta_rate
    h1, phi1, gain = drive_terms_along(m.sigma, m.sigma_jacobian, robot)
    ok = m.regular
    a_sum = np.abs(gain).sum(-1)
    db12 = np.where(np.isfinite(dbeta[:, :2]), dbeta[:, :2], 0.0)
    ta = np.where(ok, h1 * st.eta, 0.0)
    tb = np.where(ok, h1 * m.eta_rate + np.einsum("ni,ni->n", phi1, db12) * st.eta, 0.0)
    cap = np.where(ok & (a_sum > 0), robot.max_drive_torque_nm * a_sum, np.inf)
    return PathKinematics(s=s, q=q, dq=dq, ddq=ddq, beta=st.beta, eta=st.eta,
                          spin=np.abs(st.wheel_speed), dbeta=dbeta, torque_a=ta, torque_b=tb,
                          torque_cap=cap)


def dense_samples(path, grid: np.ndarray, sub: int):
    """The positions of the re-verification grid (``sub`` per interval of the solver's
    ``grid``) whose kinematics are computed, and for every position the one whose figures it
    takes: along an interval on a straight run (fieldplan.planner.path.between_runs) the
    heading and derivatives are the same numbers throughout, so its ends and its middle are
    computed (with TOPPRA's constant path acceleration on an interval, every limit there is
    largest at an end: the middle checks the interval's acceleration whichever side of a grid
    point the rounding puts an end) and the others take its start's.

    Parameters
    ----------
    path : SmoothPath
        The path.
    grid : numpy.ndarray, shape (G,)
        The solver's grid.
    sub : int
        Samples per interval (even).

    Returns
    -------
    dense : numpy.ndarray, shape (sub (G - 1) + 1,)
        Every position, m.
    kept : numpy.ndarray of int, shape (M,)
        The positions computed (indices into ``dense``, increasing).
    source : numpy.ndarray of int, shape (sub (G - 1) + 1,)
        For each position, the index into ``kept`` of the one whose figures it takes.
    """
    dense = np.linspace(0.0, path.length_m, sub * (len(grid) - 1) + 1)
    lo, hi = between_runs(path)
    run = (dense[sub::sub] < lo) | (dense[:-1:sub] >= hi)   # on the first run, or on the last
    r = np.arange(len(dense)) % sub
    interval = np.minimum(np.arange(len(dense)) // sub, len(run) - 1)
    keep = ~run[interval] | (r == 0) | (r == sub // 2)
    keep[-1] = True
    kept = np.flatnonzero(keep)
    source = np.cumsum(keep) - 1
    skipped = ~keep
    source[skipped] = source[np.flatnonzero(skipped) - r[skipped]]   # its interval's start
    return dense, kept, source
