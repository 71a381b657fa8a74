"""The feedback-linearizing tracking controller of Section 2, with feed-forward.

[nu, zeta]^T = delta^{-1} (xi_ref_ddot + Kd e_dot + Kp e + alpha), e = xi_ref - xi (heading error
wrapped to (-pi, pi]). With a perfect model this gives e_ddot + Kd e_dot + Kp e = 0 per axis.
The law is a pure function of (t, state, reference sample); it keeps no state.

State layout (M, 6): x, y, theta (field frame, m, rad), eta (mobility input), beta1, beta2 (rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fieldplan import FieldplanError
from fieldplan.angles import wrap_mpi2_pi2_upper, wrap_mpi_pi_upper
from .decoupling import kappa, rotation_transpose
from .dynamics import distribute, drive_terms
from .kinematics import sigma_raw, steering_from_twist
from .layouts import LOW_SPEED, SINGULAR, TRACKING
from .params import RobotParams

STATUS_NAMES = {TRACKING: "tracking", SINGULAR: "singular", LOW_SPEED: "low_speed"}

#: kappa above which delta is treated as singular and no inverse is applied.
KAPPA_SINGULAR = 1e8


class ControllerError(FieldplanError):
    """Bad gains, state or reference sample for the controller."""


@dataclass(frozen=True)
class Command:
    """What the eight motors get, for M states at once.

    nu (M,) eta acceleration; zeta (M, 2) steering rates of wheels 1, 2 (rad/s);
    steering_rates (M, 4) of all wheels; wheel_torques (M, 4) N m of (13) with the min-max
    distribution; wheel_speeds (M, 4) rad/s now; kappa (M,); status (M,) int (TRACKING,
    SINGULAR, LOW_SPEED); *_clipped (M,) bool: a RobotParams limit is exceeded by the command.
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


def _gain(name, value):
    g = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy() if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ControllerError(f"{name}: expected a positive number or three positive numbers "
                              f"(x, y, theta axes), got {value!r}")
    return g


def all_steering_rates(b1, b2, zeta, robot: RobotParams) -> np.ndarray:
    """d beta_i / dt for the four wheels, (M, 4), from zeta = (beta1_dot, beta2_dot).

    beta_i is the direction of v_i = P_i Sigma, so beta_i_dot = (v_x dv_y - v_y dv_x) / |v_i|^2
    with dv_i = P_i N zeta. Where a wheel sits on the ICR (|v_i| = 0) the rate is inf (0 if the
    ICR is not moving relative to it).
    """
    sig, n1, n2 = sigma_raw(b1, b2, robot)
    xy = robot.wheel_xy
    dsig = [n1[k] * zeta[..., 0] + n2[k] * zeta[..., 1] for k in range(3)]
    vx = sig[0][..., None] - sig[2][..., None] * xy[:, 1]
    vy = sig[1][..., None] + sig[2][..., None] * xy[:, 0]
    dvx = dsig[0][..., None] - dsig[2][..., None] * xy[:, 1]
    dvy = dsig[1][..., None] + dsig[2][..., None] * xy[:, 0]
    num = vx * dvy - vy * dvx
    den = vx * vx + vy * vy
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0),
                        np.where(num == 0.0, 0.0, np.copysign(np.inf, num)))
    rate[..., 0] = zeta[..., 0]
    rate[..., 1] = zeta[..., 1]
    return rate


@dataclass(frozen=True)
class FeedbackLinearizingController:
    """The law of Section 2 with feed-forward; gains per axis (x, y, theta).

    kp in 1/s^2, kd in 1/s. Below ``engagement_speed_m_s`` of reference and robot speed the
    inverse of delta (whose condition number grows like 1/speed) is not used: the wheels are
    steered towards the reference's wheel angles (gain ``steer_gain``, 1/s; the sample's
    wheel angles when it carries them, else from the reference acceleration when the reference
    is at rest, neither moving nor turning) and nu is the law's desired acceleration
    projected on Sigma (the mobility direction), so the robot still closes the along-track
    error; status LOW_SPEED. ``eta_gain`` (1/s) drives eta to the reference's where Sigma
    vanishes. Where kappa exceeds ``kappa_singular`` the command
    is zero and the status SINGULAR: the caller decides what to do.
    """

    robot: RobotParams
    kp: tuple | float = 4.0
    kd: tuple | float = 4.0
    engagement_speed_m_s: float = 0.2
    steer_gain: float = 5.0
    eta_gain: float = 2.0
    kappa_singular: float = KAPPA_SINGULAR

    def __post_init__(self):
        object.__setattr__(self, "kp", tuple(_gain("kp", self.kp)))
        object.__setattr__(self, "kd", tuple(_gain("kd", self.kd)))
        for name in ("engagement_speed_m_s", "steer_gain", "eta_gain", "kappa_singular"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ControllerError(f"{name}: expected a non-negative number, got {v!r}")

    def step(self, t: float, state, reference) -> Command:
        """Command for states (M, 6) (or (6,)) and a reference sample (xi, xi_dot, xi_ddot),
        each (3,) (shared) or (M, 3) (one per state). The sample may carry a fourth array, the
        wheel 1, 2 angles (2,) or (M, 2) rad to steer to while the reference is at rest (a
        re-steer at a stop, which its zero motion cannot tell); nan where it has none."""
        st = np.asarray(state, dtype=float)
        if st.ndim not in (1, 2) or st.shape[-1] < 6:
            raise ControllerError(f"state: expected shape (6,) or (M, 6), got {st.shape}")
        single = st.ndim == 1
        st = np.atleast_2d(st)
        refs = [np.asarray(a, dtype=float) for a in reference]
        m = st.shape[0]
        if len(refs) not in (3, 4) or not all(a.shape in ((3,), (m, 3)) and np.all(np.isfinite(a))
                                              for a in refs[:3]):
            raise ControllerError("reference sample: expected three finite arrays (xi, xi_dot, xi_ddot) "
                                  "of shape (3,) or (M, 3)")
        if len(refs) == 4 and refs[3].shape not in ((2,), (m, 2)):
            raise ControllerError(f"reference sample wheel angles: expected shape (2,) or ({m}, 2), "
                                  f"got {refs[3].shape}")
        xi_r, xid_r, xidd_r = (np.broadcast_to(a, (m, 3)) for a in refs[:3])
        steer = np.broadcast_to(refs[3], (m, 2)) if len(refs) == 4 else None
        return self._step(st, xi_r, xid_r, xidd_r, single, steer)

    def _step(self, st, xi_r, xid_r, xidd_r, single, steer=None):
        robot = self.robot
        kp, kd = np.array(self.kp), np.array(self.kd)
        x, y, th, eta, b1, b2 = (st[:, k] for k in range(6))
        d = drive_terms(b1, b2, robot)
        sig = d.sig
        rt = rotation_transpose(th)
        xi_dot = np.einsum("mij,mj->mi", rt, sig) * eta[:, None]
        e = xi_r - st[:, :3]
        e[:, 2] = wrap_mpi_pi_upper(e[:, 2])
        ed = xid_r - xi_dot
        c, s = np.cos(th), np.sin(th)
        k3 = sig[:, 2] * eta * eta
        alpha = np.stack([k3 * (s * sig[:, 0] + c * sig[:, 1]),
                          k3 * (s * sig[:, 1] - c * sig[:, 0]), np.zeros_like(k3)], -1)
        v = xidd_r + kd * ed + kp * e + alpha
        local = np.concatenate([sig[:, :, None], d.nmat * eta[:, None, None]], -1)
        delta = rt @ local
        kap = kappa(b1, b2, eta, robot)
        speed = np.abs(eta) * np.linalg.norm(sig[:, :2], axis=-1)
        ref_speed = np.hypot(xid_r[:, 0], xid_r[:, 1])
        low = (speed < self.engagement_speed_m_s) | (ref_speed < self.engagement_speed_m_s)
        sing = ~low & ~(kap <= self.kappa_singular)
        ok = ~low & ~sing
        u = np.zeros((st.shape[0], 3))
        if ok.any():
            u[ok] = np.linalg.solve(delta[ok], v[ok][..., None])[..., 0]
        if low.any():
            # wheels towards the reference's wheel angles (from its velocity, or from its
            # acceleration when it is at rest), eta by the law projected on Sigma
            rl = rt[low]
            at_rest = ((ref_speed[low] < 1e-6) & (np.abs(xid_r[low, 2]) < 1e-6))[:, None]
            tw_ref = np.einsum("mji,mj->mi", rl, np.where(at_rest, xidd_r[low], xid_r[low]))
            sref = steering_from_twist(tw_ref, robot)
            target = sref.beta[:, :2]
            if steer is not None:
                hint = steer[low]
                target = np.where(np.isfinite(hint), hint, target)
            v_loc = np.einsum("mji,mj->mi", rl, v[low] - alpha[low])
            sl = sig[low]
            n2 = np.einsum("mi,mi->m", sl, sl)
            u[low, 0] = np.where(n2 > 1e-12, np.einsum("mi,mi->m", sl, v_loc) / np.where(n2 > 1e-12, n2, 1.0),
                                 self.eta_gain * (sref.eta - eta[low]))
            u[low, 1] = self.steer_gain * wrap_mpi2_pi2_upper(target[:, 0] - b1[low])
            u[low, 2] = self.steer_gain * wrap_mpi2_pi2_upper(target[:, 1] - b2[low])
        status = np.where(low, LOW_SPEED, np.where(sing, SINGULAR, TRACKING))
        nu, zeta = u[:, 0], u[:, 1:]
        rates = all_steering_rates(b1, b2, zeta, robot)
        torques = distribute(d.gain, d.h1 * nu + np.einsum("mi,mi->m", d.phi1, zeta) * eta)
        spins = d.gain * eta[:, None]
        cmd = Command(
            nu=nu, zeta=zeta, steering_rates=rates, wheel_torques=torques, wheel_speeds=spins,
            kappa=kap, status=status,
            steering_rate_clipped=~(np.abs(rates).max(-1) <= robot.max_steering_rate_rad_s),
            torque_clipped=np.abs(torques).max(-1) > robot.max_drive_torque_nm,
            wheel_speed_clipped=np.abs(spins).max(-1) > robot.max_wheel_speed_rad_s,
            eta=eta, h1=d.h1, phi1=d.phi1, drive_gain=d.gain,
        )
        if single:
            cmd = Command(**{k: getattr(cmd, k)[0] for k in cmd.__dataclass_fields__})
        return cmd
