"""Decoupling matrix delta(chi) of (16), drift alpha(chi), and the condition number kappa.

xi_ddot = delta(chi) [nu, zeta]^T - alpha(chi) (equation (15)), with chi = (theta, beta_1,
beta_2, eta). Shapes: inputs (N,) or scalars; delta (N, 3, 3), alpha (N, 3).
"""

from __future__ import annotations

import numpy as np

from . import equations as eq
from ._arrays import ModelInputError, as_rows, broadcast_samples
from .dynamics import pack_robot
from .kinematics import sigma_raw
from .params import RobotParams


def decoupling_matrix(theta, beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """delta(chi) = R_theta^T [Sigma(beta), N(beta) eta] of (16).

    xi_ddot = delta(chi) [nu, zeta]^T - alpha(chi) (15). Columns: d xi_ddot / d nu (= R^T Sigma),
    d xi_ddot / d zeta_1, d xi_ddot / d zeta_2.

    Parameters
    ----------
    theta, beta1, beta2, eta : float or array_like, shape (N,)
        Heading (rad), steering angles of wheels 1, 2 (rad) and the mobility input.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 3, 3)
        delta, field frame.

    Raises
    ------
    ModelInputError
        If an input is not finite or the shapes do not broadcast to (N,).
    """
    th, b1, b2, et = broadcast_samples(theta=theta, beta1=beta1, beta2=beta2, eta=eta)
    sig, n1, n2 = sigma_raw(b1, b2, robot)
    cols = eq.decoupling_columns(np.cos(th), np.sin(th), sig, n1, n2, et)
    return np.stack([np.stack(col, -1) for col in cols], axis=-1)


def drift(theta, beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """alpha(chi) of (15), derived from d/dt (R_theta^T Sigma eta).

    d/dt(R^T Sigma eta) = R^T (Sigma eta_dot + N zeta eta) + (dR^T/dtheta) Sigma eta theta_dot,
    theta_dot = Sigma_3 eta, so alpha = -(dR^T/dtheta) Sigma Sigma_3 eta^2 (field frame). The
    printed (17) is this in the vehicle frame with the opposite sign and a sin for a cos
    (docs/model.md, section 4.4).

    Parameters
    ----------
    theta, beta1, beta2, eta : float or array_like, shape (N,)
        Heading (rad), steering angles of wheels 1, 2 (rad) and the mobility input.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        alpha in m/s^2, m/s^2, rad/s^2 (the third is 0).

    Raises
    ------
    ModelInputError
        If an input is not finite or the shapes do not broadcast to (N,).
    """
    th, b1, b2, et = broadcast_samples(theta=theta, beta1=beta1, beta2=beta2, eta=eta)
    sig, _, _ = sigma_raw(b1, b2, robot)
    a0, a1 = eq.drift_terms(np.cos(th), np.sin(th), sig, et)
    return np.stack([a0, a1, np.zeros_like(a0)], axis=-1)


def rotation_transpose(theta: np.ndarray) -> np.ndarray:
    """R_theta^T (vehicle to field), shape (N, 3, 3)."""
    c, s = np.cos(theta), np.sin(theta)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def kappa(beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """2-norm condition number of delta(chi) of (16); inf where delta is singular.

    kappa does not depend on theta (R_theta is orthogonal). Computed in closed form, not by an
    SVD, by the compiled kernel the closed loop uses too (fieldplan.controller.kappa_kernels, the one
    implementation of the formula; its derivation is in docs/model.md, section 5): relative error
    about machine epsilon times kappa, as for an SVD. delta is singular exactly at eta = 0 and
    where wheel 1 or 2 is at 90 degrees (det delta = eta^2 L^2 cos(beta1) cos(beta2)).

    Parameters
    ----------
    beta1, beta2, eta : float or array_like, shape (N,)
        Steering angles of wheels 1, 2 (rad) and the mobility input.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N,)
        kappa >= 1, inf where delta is singular.

    Raises
    ------
    ModelInputError
        If an input is not finite or the shapes do not broadcast to (N,).
    """
    from . import kappa_kernels
    b1, b2, et = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta)
    shape = b1.shape
    b1, b2, et = (np.ascontiguousarray(np.ravel(a), dtype=float) for a in (b1, b2, et))
    out = np.empty(b1.shape)
    kappa_kernels.kappa_samples(b1, b2, et, pack_robot(robot), out)
    return out.reshape(shape)



def pair_kappa(twist, robot: RobotParams, spec=None):
    """kappa of delta along a sampled motion in the chart the controller of ``spec`` would
    write its law in.

    For ``steering_pair="best"`` the pair is chosen sample after sample as
    :class:`fieldplan.controller.FeedbackLinearizingController` chooses it (the best-conditioned
    pair, kept within the hysteresis ratio, compared at least at the engagement speed), so the
    largest value is what the law meets along the motion; a fixed pair gives kappa in its chart
    (the paper's: :func:`kappa` of the same twists) (docs/model.md, section 9).

    Parameters
    ----------
    twist : array_like, shape (N, 3)
        Body twists (vx, vy, omega) in m/s, m/s, rad/s, in the order the robot moves through
        them.
    robot : RobotParams
        The robot.
    spec : ControllerSpec, optional
        The controller (default ``ControllerSpec(steering_pair="best")``).

    Returns
    -------
    kappa : numpy.ndarray, shape (N,)
        kappa >= 1, inf where delta is singular (at rest among them).
    pair : numpy.ndarray of int, shape (N,)
        The pair used, an index into fieldplan.controller.STEERING_PAIRS.

    Raises
    ------
    ModelInputError
        If the twists have the wrong shape or are not finite.

    Examples
    --------
    >>> from fieldplan.controller import RobotParams, pair_kappa
    >>> k, pair = pair_kappa([[0.0, 0.8, 0.0]], RobotParams.default())      # a sideways crab
    >>> bool(k[0] < 3), int(pair[0]) != 0
    (True, True)
    """
    from . import kappa_kernels
    from .control import FeedbackLinearizingController, pack_controller
    from .spec import ControllerSpec
    ctl = FeedbackLinearizingController(robot, ControllerSpec(steering_pair="best") if spec is None else spec)
    u, speed = _directions(twist, robot)
    kap, pair = np.empty(len(u)), np.empty(len(u), dtype=np.int64)
    kappa_kernels.pair_kappa_samples(u, speed, pack_robot(robot), pack_controller(ctl), kap, pair)
    return kap, pair


def kappa_in_pairs(twist, robot: RobotParams, pairs):
    """kappa of delta along a sampled motion, each sample in the chart of a given steering
    pair: what the law meets with that pair in force (docs/model.md, section 9).

    Parameters
    ----------
    twist : array_like, shape (N, 3)
        Body twists (vx, vy, omega) in m/s, m/s, rad/s.
    robot : RobotParams
        The robot.
    pairs : array_like of int, shape (N,)
        Each sample's pair, an index into fieldplan.controller.STEERING_PAIRS.

    Returns
    -------
    numpy.ndarray, shape (N,)
        kappa >= 1, inf where delta is singular in that chart (at rest among them).

    Raises
    ------
    ModelInputError
        If the twists are not (N, 3) and finite, or the pairs are not N indices of pairs.

    Examples
    --------
    A sideways crab in the paper's pair (wheels 1 and 2 across the motion: singular) and in the
    pair of wheels 1 and 4:

    >>> from fieldplan.controller import RobotParams, STEERING_PAIRS, kappa_in_pairs
    >>> k = kappa_in_pairs([[0.0, 0.8, 0.0]] * 2, RobotParams.default(), [0, STEERING_PAIRS.index((1, 4))])
    >>> bool(k[0] == float("inf")), bool(k[1] < 3)
    (True, True)
    """
    from . import kappa_kernels
    from .layouts import STEERING_PAIRS
    u, speed = _directions(twist, robot)
    p = np.asarray(pairs)
    if p.shape != (len(u),) or not np.issubdtype(p.dtype, np.integer) or (
            len(p) and (p.min() < 0 or p.max() >= len(STEERING_PAIRS))):
        raise ModelInputError(f"pairs: expected {len(u)} indices into STEERING_PAIRS (0 to "
                              f"{len(STEERING_PAIRS) - 1}), got {np.shape(pairs)} values")
    out = np.empty(len(u))
    kappa_kernels.chart_kappa_samples(u, speed, np.ascontiguousarray(p, dtype=np.int64), pack_robot(robot), out)
    return out


def _directions(twist, robot):
    """Unit directions (N, 3) and speeds (N,) of body twists (a motion at rest: (1, 0, 0), 0)."""
    from .states import twist_norm
    tw = np.atleast_2d(as_rows("twist", twist, 3))
    speed = twist_norm(tw, robot)
    u = np.where(speed[:, None] > 0, tw / np.where(speed > 0, speed, 1.0)[:, None], [1.0, 0.0, 0.0])
    return np.ascontiguousarray(u), np.ascontiguousarray(speed)
