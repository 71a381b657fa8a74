"""The feedback-linearizing tracking controller of Section 2, with feed-forward.

[nu, zeta]^T = delta^{-1} (xi_ref_ddot + Kd e_dot + Kp e + alpha), e = xi_ref - xi (heading error
wrapped to (-pi, pi]). With a perfect model this gives e_ddot + Kd e_dot + Kp e = 0 per axis.
The law is a pure function of (t, state, reference sample); it keeps no state.

The law is written in the chart of a steering pair: the paper's (wheels 1, 2), a fixed other
pair, or the best-conditioned pair at each state, switching with hysteresis (docs/model.md,
section 9). The state it reads is chart-free (fieldplan.controller.layouts.State, the first 7 columns):
x, y (m), theta (rad) in the field frame, speed (m/s) and the twist direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import equations as eq
from .dynamics import pack_robot
from .kinematics import sigma_raw
from .layouts import LOW_SPEED, SINGULAR, STEERING_PAIRS, TRACKING, Cmd, ControllerPack as CP
from .params import RobotParams
from .spec import ControllerError, ControllerSpec

STATUS_NAMES = {TRACKING: "tracking", SINGULAR: "singular", LOW_SPEED: "low_speed"}


@dataclass(frozen=True)
class Command:
    """What the eight motors get, for M states at once (written by the law, fieldplan.controller.law_kernels).

    Parameters
    ----------
    nu : numpy.ndarray, shape (M,)
        The commanded eta acceleration, in the chart of the steering pair.
    zeta : numpy.ndarray, shape (M, 2)
        Steering rates of the pair's two wheels, rad/s.
    steering_rates : numpy.ndarray, shape (M, 4)
        Steering rates of all four wheels, rad/s.
    wheel_torques : numpy.ndarray, shape (M, 4)
        Drive torques of (13) with the min-max distribution, N m.
    wheel_speeds : numpy.ndarray, shape (M, 4)
        Wheel spin rates now, rad/s.
    kappa : numpy.ndarray, shape (M,)
        kappa(delta) at the state.
    status : numpy.ndarray of int, shape (M,)
        TRACKING, SINGULAR or LOW_SPEED (fieldplan.controller.layouts).
    steering_rate_clipped, torque_clipped, wheel_speed_clipped : numpy.ndarray of bool, shape (M,)
        Where the command exceeds a RobotParams limit.
    eta, h1 : numpy.ndarray, shape (M,)
        The state's eta and h1 of (11) in the pair's chart, for a plant that enforces the limits.
    phi1 : numpy.ndarray, shape (M, 2)
        Phi1 of (12) at the state.
    drive_gain : numpy.ndarray, shape (M, 4)
        Sigma^T E at the state.
    pair : numpy.ndarray of int, shape (M,)
        Index into fieldplan.controller.STEERING_PAIRS of the chart the law was written in.
    packed : numpy.ndarray, shape (M, Cmd.SIZE)
        All of it as the law wrote it (fieldplan.controller.layouts.Cmd), what the plants read.
    """

    nu: np.ndarray
    zeta: np.ndarray
    steering_rates: np.ndarray
    wheel_torques: np.ndarray
    wheel_speeds: np.ndarray
    kappa: np.ndarray
    status: np.ndarray
    steering_rate_clipped: np.ndarray
    torque_clipped: np.ndarray
    wheel_speed_clipped: np.ndarray
    # the model terms at this state, for a plant that enforces the limits
    eta: np.ndarray
    h1: np.ndarray
    phi1: np.ndarray
    drive_gain: np.ndarray
    pair: np.ndarray
    #: (M, Cmd.SIZE) all of it as the law wrote it (fieldplan.controller.layouts.Cmd), what the plants read
    packed: np.ndarray


def all_steering_rates(b1, b2, zeta, robot: RobotParams) -> np.ndarray:
    """d beta_i / dt of the four wheels from zeta = (beta1_dot, beta2_dot).

    beta_i is the direction of v_i = P_i Sigma, so beta_i_dot = (v_x dv_y - v_y dv_x) / |v_i|^2
    with dv_i = P_i N zeta. Where a wheel sits on the ICR (|v_i| = 0) the rate is inf (0 if the
    ICR is not moving relative to it).

    Parameters
    ----------
    b1, b2 : array_like, shape (M,)
        Steering angles of wheels 1, 2 in rad.
    zeta : array_like, shape (M, 2)
        Their rates in rad/s.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (M, 4)
        Steering rates in rad/s.
    """
    sig, n1, n2 = sigma_raw(b1, b2, robot)
    z = np.asarray(zeta, dtype=float)
    dsig = tuple(n1[k] * z[..., 0] + n2[k] * z[..., 1] for k in range(3))
    x, y = robot.wheel_xy[:, 0], robot.wheel_xy[:, 1]
    vx, vy = eq.wheel_velocity(*(a[..., None] for a in sig), x, y)
    dvx, dvy = eq.wheel_velocity(*(a[..., None] for a in dsig), x, y)
    rate = np.array(eq.steering_rate(vx, vy, dvx, dvy), dtype=float)
    rate[..., 0] = zeta[..., 0]
    rate[..., 1] = zeta[..., 1]
    return rate


@dataclass(frozen=True)
class FeedbackLinearizingController:
    """The law of Section 2 with feed-forward, for a robot: a :class:`ControllerSpec` (gains,
    engagement speed, steering pair, thresholds) bound to the robot's nominal parameters.

    [nu, zeta]^T = delta^{-1} (xi_ref_ddot + Kd e_dot + Kp e + alpha). Below the spec's
    engagement speed of reference and robot the inverse of delta (whose condition number grows
    like 1/speed) is not used: the wheels are steered towards the reference's wheel angles and
    nu is the law's desired acceleration projected on Sigma, so the robot still closes the
    along-track error; status LOW_SPEED (docs/model.md, section 6). Where kappa exceeds the
    spec's ``kappa_singular`` the command is zero and the status SINGULAR: the caller decides
    what to do. The law is one compiled kernel (fieldplan.controller.law_kernels.command), the
    same the closed loop runs.

    Parameters
    ----------
    robot : RobotParams
        The robot the law is written for (nominal parameters).
    spec : ControllerSpec, optional
        The law's settings (default ``ControllerSpec()``: the paper's pair, gains 4).

    Examples
    --------
    >>> from fieldplan.controller import ControllerSpec, FeedbackLinearizingController, RobotParams
    >>> from fieldplan.controller import state_from_twist
    >>> ctl = FeedbackLinearizingController(RobotParams.default(), ControllerSpec(steering_pair="best"))
    >>> x = state_from_twist([0.0, 0.0, 0.0], [0.8, 0.0, 0.0], ctl.robot)
    >>> ref = ([0.0, 0.0, 0.0], [0.8, 0.0, 0.0], [0.0, 0.0, 0.0])      # on the reference, straight
    >>> cmd = ctl.step(0.0, x, ref)
    >>> float(abs(cmd.nu)) < 1e-12 and bool((abs(cmd.steering_rates) < 1e-12).all())
    True
    """

    robot: RobotParams
    spec: ControllerSpec = ControllerSpec()

    def __post_init__(self):
        if not isinstance(self.spec, ControllerSpec):
            raise ControllerError(f"spec: expected a ControllerSpec, got {type(self.spec).__name__}")

    def step(self, t: float, state, reference, previous_pair=None) -> Command:
        """The command for M states and a reference sample.

        Parameters
        ----------
        t : float
            Time in s (the law does not depend on it; kept for a uniform controller interface).
        state : array_like, shape (M, 7) or (7,)
            The chart-free state (fieldplan.controller.layouts.State): x, y (m), theta (rad), speed (m/s),
            twist direction (fieldplan.controller.state_from_twist makes one); more columns are ignored.
        reference : tuple of array_like
            (xi, xi_dot, xi_ddot), each (3,) (shared) or (M, 3) (one per state), and optionally the
            four wheel angles (4,) or (M, 4) in rad to steer to while the reference is at rest (a
            re-steer at a stop, which its zero motion cannot tell); nan where it has none.
        previous_pair : array_like of int, shape (M,), optional
            The pairs of the last commands (``Command.pair``), for the hysteresis of
            ``steering_pair="best"``; default none (the best pair is taken).

        Returns
        -------
        Command
            The command (without the M axis for a single state).

        Raises
        ------
        ControllerError
            If the state or the reference sample has the wrong shape or is not finite, or a
            state's twist direction is zero.
        """
        st = np.asarray(state, dtype=float)
        if st.ndim not in (1, 2) or st.shape[-1] < 7 or not np.all(np.isfinite(st[..., :7])):
            raise ControllerError(f"state: expected finite values of shape (7,) or (M, 7), got {st.shape}")
        single = st.ndim == 1
        st = np.atleast_2d(st)
        if np.any(np.all(st[:, 4:7] == 0.0, axis=1)):
            raise ControllerError("state: its twist direction (columns 5-7) is zero; "
                                  "fieldplan.controller.state_from_twist makes a state")
        refs = [np.asarray(a, dtype=float) for a in reference]
        m = st.shape[0]
        if len(refs) not in (3, 4) or not all(a.shape in ((3,), (m, 3)) and np.all(np.isfinite(a))
                                              for a in refs[:3]):
            raise ControllerError("reference sample: expected three finite arrays (xi, xi_dot, xi_ddot) "
                                  "of shape (3,) or (M, 3)")
        if len(refs) == 4 and refs[3].shape not in ((4,), (m, 4)):
            raise ControllerError(f"reference sample wheel angles: expected shape (4,) or ({m}, 4), "
                                  f"got {refs[3].shape}")
        xi_r, xid_r, xidd_r = (np.broadcast_to(a, (m, 3)) for a in refs[:3])
        steer = np.broadcast_to(refs[3], (m, 4)) if len(refs) == 4 else np.full((m, 4), np.nan)
        prev = np.full(m, -1) if previous_pair is None else np.asarray(previous_pair)
        if prev.shape not in ((), (m,)) or not np.issubdtype(prev.dtype, np.integer) \
                or np.any((prev < -1) | (prev >= len(STEERING_PAIRS))):
            raise ControllerError(f"previous_pair: expected {m} indices into STEERING_PAIRS (or -1)")
        from . import law_kernels
        rows = [np.ascontiguousarray(a, dtype=float) for a in (st, xi_r, xid_r, xidd_r, steer)]
        out = np.empty((m, Cmd.SIZE))
        law_kernels.commands(*rows, np.ascontiguousarray(np.broadcast_to(prev, (m,)), dtype=np.int64),
                         pack_robot(self.robot), pack_controller(self), out)
        cmd = command_from_pack(out)
        if single:
            cmd = Command(**{k: getattr(cmd, k)[0] for k in cmd.__dataclass_fields__})
        return cmd


def pack_controller(ctl: FeedbackLinearizingController) -> np.ndarray:
    """The controller's gains and thresholds, float64 (ControllerPack.SIZE,) laid out as
    :class:`fieldplan.controller.layouts.ControllerPack`."""
    sp = ctl.spec
    out = np.empty(CP.SIZE)
    out[CP.KP:CP.KP + 3], out[CP.KD:CP.KD + 3] = sp.kp, sp.kd
    out[CP.ENGAGEMENT], out[CP.STEER_GAIN] = sp.engagement_speed_m_s, sp.steer_gain
    out[CP.ETA_GAIN], out[CP.KAPPA_SINGULAR] = sp.eta_gain, sp.kappa_singular
    out[CP.PAIR_MODE], out[CP.HYSTERESIS] = sp.pair_mode, sp.pair_hysteresis
    return out


def command_from_pack(pack: np.ndarray) -> Command:
    """The :class:`Command` of M packed commands (M, Cmd.SIZE), as the law writes them."""
    gain, eta = pack[:, Cmd.GAIN:Cmd.GAIN + 4], pack[:, Cmd.ETA]
    clipped = pack[:, Cmd.CLIPPED:Cmd.CLIPPED + 3] > 0.5
    return Command(nu=pack[:, Cmd.NU], zeta=pack[:, Cmd.ZETA:Cmd.ZETA + 2],
                   steering_rates=pack[:, Cmd.RATES:Cmd.RATES + 4],
                   wheel_torques=pack[:, Cmd.TORQUES:Cmd.TORQUES + 4],
                   wheel_speeds=gain * eta[:, None], kappa=pack[:, Cmd.KAPPA],
                   status=pack[:, Cmd.STATUS].astype(int), steering_rate_clipped=clipped[:, 0],
                   torque_clipped=clipped[:, 1], wheel_speed_clipped=clipped[:, 2], eta=eta,
                   h1=pack[:, Cmd.H1], phi1=pack[:, [Cmd.PHI1, Cmd.PHI2]], drive_gain=gain,
                   pair=pack[:, Cmd.PAIR].astype(int), packed=pack)
