"""Scoring a smooth path: kappa(delta) at the cruise speed, ICR-to-wheel distance, clearance.

Along s at most ``score_step_m`` apart the body twist is the path tangent scaled to the cruise
speed (translation at cruise speed; a turn on the spot at cruise speed / rho in yaw), turned
into wheel set-points (fieldplan.controller.motion), and scored with the kappa of the controller
the plan is for (:meth:`fieldplan.controller.ControllerSpec.kappa`) and the ICR-to-wheel
distance (fieldplan.controller.icr_wheel_distance).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fieldplan.controller.kinematics import twist_motion
from fieldplan.controller.motion import body_twist
from .path import as_pieces, sampled_runs
from .verdicts import Reason, ReasonKind, Verdict


@dataclass(frozen=True)
class Score:
    """Scores of one path.

    Parameters
    ----------
    length_m : float
        Path length, m.
    max_kappa, max_kappa_at_m, max_kappa_xy : float, float, tuple
        Largest kappa(delta) at the cruise speed, where along the path (m) and where (x, y).
    min_icr_distance_m, min_icr_at_m, min_icr_xy : float, float, tuple
        Least ICR-to-wheel distance (m), and where.
    min_wheel_clearance_m, min_body_clearance_m : float
        Least wheel-to-band and body-to-edge clearances, m.
    verdict : Verdict
        Accepted or rejected.
    reasons : tuple of Reason, optional
        Why it was rejected.
    """

    length_m: float
    max_kappa: float
    max_kappa_at_m: float
    max_kappa_xy: tuple
    min_icr_distance_m: float
    min_icr_at_m: float
    min_icr_xy: tuple
    min_wheel_clearance_m: float
    min_body_clearance_m: float
    verdict: Verdict                  # accepted or rejected
    reasons: tuple = dataclasses.field(default=())   # Reason records

    @property
    def accepted(self) -> bool:
        return self.verdict is Verdict.ACCEPTED


def body_twists(path, s, speed: float, robot) -> np.ndarray:
    """Vehicle-frame twists (N, 3) at path positions s (N,) when the path is driven at ``speed``.

    Parameters
    ----------
    path : SmoothPath
        The path.
    s : numpy.ndarray, shape (N,)
        Positions, m.
    speed : float
        m/s of the path length (which counts rotation).
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
    """
    return twists_of(path(s, 0), path(s, 1), speed, robot)


def twists_of(q, dq, speed: float, robot) -> np.ndarray:
    """Vehicle-frame twists (N, 3) of poses q (N, 3) and their derivatives dq (N, 3) along the
    path parameter, driven at ``speed`` (m/s of the length that counts rotation).

    Parameters
    ----------
    q, dq : numpy.ndarray, shape (N, 3)
        Poses and their derivatives along the path length.
    speed : float
        m/s.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
    """
    gen = np.maximum(np.hypot(dq[:, 0], dq[:, 1]), robot.rho_m * np.abs(dq[:, 2]))
    sd = speed / np.where(gen > 1e-12, gen, 1.0)
    return body_twist(q, dq) * sd[:, None]


def kappa_and_icr(twists, robot, spec):
    """kappa (N,) of the controller ``spec`` and ICR-to-wheel distance (N,) along vehicle-frame
    twists (N, 3) driven in that order.

    Parameters
    ----------
    twists : array_like, shape (N, 3)
        (vx, vy, omega), m/s, m/s, rad/s.
    robot : RobotParams
        The robot.
    spec : ControllerSpec
        The controller.

    Returns
    -------
    kappa, icr_distance_m : numpy.ndarray, shape (N,)
    """
    tw = np.asarray(twists, dtype=float)
    m = twist_motion(tw, None, robot)
    return spec.kappa(tw, robot, steering=m["steering"]), m["icr_distance_m"]


def _run_clearance(c, h, field, robot):
    """Least wheel and body clearance (m) of a straight run: the line of coefficients c (4, 3)
    at its own positions h (M,), m."""
    wc, bc = field.clearance(robot).footprint(c[3] + h[:, None] * c[2])
    return float(wc.min()), float(bc.min())


def score_path(path, field, robot, config, runs=None) -> Score:
    """Score and judge a path: accepted when max kappa <= kappa_max and min ICR distance >= d_min.

    A PiecewisePath is scored piece by piece (each driven at the cruise speed) with s counted
    along the whole path. A straight run that starts or ends a piece (a crop gap's rail, one
    piece of the spline: fieldplan.planner.smoothing.smooth) is sampled on its own every
    score_step_m; the paths of a leg share their rails, and ``runs`` keeps what was found of
    each, so that a run is scored once for all of them.

    Parameters
    ----------
    path : SmoothPath or PiecewisePath
        The path.
    field : Field
        The field (clearances).
    robot : RobotParams
        The robot.
    config : PlanConfig
        Limits and the scoring step.
    runs : dict, optional
        The straight runs scored so far (filled in): give one dict to the paths of a leg.

    Returns
    -------
    Score
        The scores and the verdict.
    """
    runs = {} if runs is None else runs
    ss, qs, ks, ds, curved = [], [], [], [], []
    clear = []                                       # least (wheel, body) clearance of each run
    off = 0.0
    for piece in as_pieces(path):
        lines, between = sampled_runs(piece, config.score_step_m)
        # kappa along the piece in order (the best-pair controller keeps its pair by hysteresis):
        # a straight run's twist is the same all along, so two of its samples give what all do
        # (a pair changed at the first stays); its clearance is found once for the leg
        two = {j: s0 + h[:2] for _, j, s0, h in lines}
        sp = np.concatenate([two[j] for j in two if j == 0] + [between] + [two[j] for j in two if j > 0])
        q_ = piece(sp, 0)
        k_, d_ = kappa_and_icr(twists_of(q_, piece(sp, 1), config.cruise_speed_m_s, robot), robot,
                               config.controller)
        ss.append(sp + off)
        qs.append(q_)
        ks.append(k_)
        ds.append(d_)
        if len(between):
            curved.append(piece(between, 0))
        c = piece.spline.c
        for key, j, _, h in lines:
            if key not in runs:
                runs[key] = _run_clearance(c[:, j], h, field, robot)
            clear.append(runs[key])
        off += piece.length_m
    s, q, k, d = np.concatenate(ss), np.concatenate(qs), np.concatenate(ks), np.concatenate(ds)
    wc, bc = field.clearance(robot).footprint(np.concatenate(curved)) if curved else (np.empty(0), np.empty(0))
    wc = min(([float(wc.min())] if wc.size else []) + [w for w, _ in clear])
    bc = min(([float(bc.min())] if bc.size else []) + [b for _, b in clear])
    ik = int(np.argmax(k))
    idd = int(np.argmin(d))
    kmax = config.kappa_limit
    reasons = []
    if not k[ik] <= kmax:
        reasons.append(Reason(ReasonKind.KAPPA, f"kappa {k[ik]:.3g} > {kmax:.3g} at s = {s[ik]:.1f} m "
                              f"(x {q[ik, 0]:.1f}, y {q[ik, 1]:.1f})", float(s[ik]),
                              (float(q[ik, 0]), float(q[ik, 1]))))
    if not d[idd] >= config.d_min_m:
        reasons.append(Reason(ReasonKind.ICR, f"ICR {d[idd]:.2f} m from a wheel < {config.d_min_m:g} m at "
                              f"s = {s[idd]:.1f} m (x {q[idd, 0]:.1f}, y {q[idd, 1]:.1f})", float(s[idd]),
                              (float(q[idd, 0]), float(q[idd, 1]))))
    return Score(length_m=float(path.length_m), max_kappa=float(k[ik]), max_kappa_at_m=float(s[ik]),
                 max_kappa_xy=(float(q[ik, 0]), float(q[ik, 1])),
                 min_icr_distance_m=float(d[idd]), min_icr_at_m=float(s[idd]),
                 min_icr_xy=(float(q[idd, 0]), float(q[idd, 1])),
                 min_wheel_clearance_m=float(wc), min_body_clearance_m=float(bc),
                 verdict=Verdict.REJECTED if reasons else Verdict.ACCEPTED, reasons=tuple(reasons))
