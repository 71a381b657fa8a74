"""What the controller knows of the robot: ideal (the plant's state, the default) or what a field
robot measures, an RTK-GNSS receiver's noisy and late fixes fused with wheel odometry.

The estimator (:class:`Estimator`) is the one a field robot runs without an IMU model: it dead-
reckons the pose from the wheel odometry every control step (the body twist that best explains
the four wheels' rolling velocities r phi_dot_i along their angles beta_i, least squares over the
rolling constraints, so wheel slip shows as odometry drift), and corrects it by each GNSS fix when
the fix arrives, ``delay_s`` after it was taken: the error of the fix against the estimate of
that moment (kept in a history) moves the estimate by a gain (a complementary filter; the
odometry since the fix is relative, so the correction applies now). Heading fixes (a dual-antenna
receiver) are fused the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fieldplan import FieldplanError
from fieldplan.angles import wrap_mpi_pi
from fieldplan.checks import Range, setting, validate, word_values

from .params import RobotParams
from .dynamics import pack_robot
from .layouts import State
from .physics_kernels import chart_free

#: The share of each GNSS fix's error taken into the estimate (the complementary filter's gain).
FIX_GAIN = 0.3
#: A wheel whose rolling velocity misses the odometry's twist by more than this (m/s) slips or
#: spins in the air, and the twist is solved from the other three.
SLIP_M_S = 0.05


class SensingError(FieldplanError):
    """A bad sensing spec."""


@dataclass(frozen=True)
class SensingSpec:
    """How the controller measures the robot.

    Parameters
    ----------
    gnss_m : float, optional
        Standard deviation of a GNSS fix's position, per axis, m (default 0).
    heading_deg : float, optional
        Standard deviation of a fix's heading, degrees (default 0).
    rate_hz : float, optional
        GNSS fixes per second (default 0: ideal sensing, the plant's own state every step).
    delay_s : float, optional
        Latency of a fix, s (default 0).
    control_hz : float, optional
        The controller's rate, Hz (default 100).
    seed : int, optional
        Seed of the noise (default 0; each run of a batch adds its index).

    Examples
    --------
    >>> s = SensingSpec.parse("gnss=0.02,heading=0.3,rate=20,delay=0.08,control=50")
    >>> s.ideal, s.control_hz, s.delay_s
    (False, 50.0, 0.08)
    """

    gnss_m: float = setting(0.0, rng=Range(0.0, 1.0, unit="m"), help="GNSS position noise, standard deviation")
    heading_deg: float = setting(0.0, rng=Range(0.0, 10.0, unit="deg"), help="GNSS heading noise, standard deviation")
    rate_hz: float = setting(0.0, rng=Range(0.0, 100.0, unit="Hz"), help="GNSS fixes per second (0: ideal)")
    delay_s: float = setting(0.0, rng=Range(0.0, 1.0, unit="s"), help="latency of a fix")
    control_hz: float = setting(100.0, rng=Range(1.0, 1000.0, unit="Hz"), help="control rate")
    seed: int = 0

    WORDS = {"gnss": "gnss_m", "heading": "heading_deg", "rate": "rate_hz", "delay": "delay_s",
             "control": "control_hz", "seed": "seed"}

    def __post_init__(self):
        validate(self, what="sensing ", error=SensingError, skip=("seed",))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise SensingError(f"sensing seed = {self.seed!r}: expected a whole number >= 0")
        if self.rate_hz == 0.0 and (self.gnss_m or self.heading_deg or self.delay_s):
            raise SensingError("sensing: noise or delay needs fixes (rate > 0 Hz); rate=0 is the ideal measurement")
        if self.rate_hz > self.control_hz:
            raise SensingError(f"sensing rate {self.rate_hz:g} Hz: at most the control rate ({self.control_hz:g} Hz)")

    @classmethod
    def parse(cls, text: str) -> "SensingSpec":
        """A spec from its text.

        Parameters
        ----------
        text : str
            ``word=value`` pairs separated by commas (words: gnss (m), heading (deg), rate (Hz),
            delay (s), control (Hz), seed); ``ideal`` or an empty text for the ideal measurement.

        Returns
        -------
        SensingSpec

        Raises
        ------
        SensingError
            If a word is unknown or a value is not a number in its range.
        """
        text = (text or "").strip()
        if text in ("", "ideal"):
            return cls()
        kw = word_values(text, cls.WORDS, what="sensing", error=SensingError)
        return cls(**kw)

    @property
    def ideal(self) -> bool:
        """Whether the controller sees the plant's own state."""
        return self.rate_hz == 0.0

    @property
    def dt_control_s(self) -> float:
        """The control period, s."""
        return 1.0 / self.control_hz

    def __str__(self):
        if self.ideal:
            return f"ideal sensing at {self.control_hz:g} Hz"
        return (f"GNSS {self.gnss_m:g} m / {self.heading_deg:g} deg at {self.rate_hz:g} Hz, {self.delay_s:g} s late, "
                f"control at {self.control_hz:g} Hz")


def odometry_twist(wheel_angles, spin_rad_s, robot: RobotParams) -> np.ndarray:
    """The body twist (3,) that best explains the wheels' rolling velocities: least squares of
    v + omega x p_i = r phi_dot_i (cos beta_i, sin beta_i) over the four wheels, then over the
    other three when one misses it by more than SLIP_M_S, and over the other two when one of
    those three still does (slip detection: on uneven ground a rigid frame leaves one or two
    wheels light).

    Parameters
    ----------
    wheel_angles : array_like, shape (4,)
        Steering angles, rad.
    spin_rad_s : array_like, shape (4,)
        Wheel spin rates, rad/s.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (3,)
        (vx, vy, omega), m/s, m/s, rad/s.

    Examples
    --------
    >>> robot = RobotParams.default()
    >>> tw = odometry_twist([0.0] * 4, [3.2] * 4, robot)                 # straight at 0.8 m/s
    >>> np.round(tw, 9).tolist()
    [0.8, 0.0, 0.0]
    """
    return _twist_of(wheel_angles, spin_rad_s, robot.wheel_radius_m, *_odometry_solver(robot))


def _twist_of(wheel_angles, spin_rad_s, radius_m, a, solve):
    """:func:`odometry_twist` with the rolling equations' matrix and solver made once."""
    b, w = np.asarray(wheel_angles, dtype=float), np.asarray(spin_rad_s, dtype=float)
    rhs = np.empty(8)
    rhs[0::2], rhs[1::2] = radius_m * w * np.cos(b), radius_m * w * np.sin(b)
    tw = solve @ rhs
    # a wheel that slips or spins in the air disagrees with the others: leave it out, and a
    # second one if the three still disagree (two wheels' rolling fix the twist)
    keep = np.ones(4, dtype=bool)
    for _ in range(2):
        res = np.where(keep, np.hypot(*(a @ tw - rhs).reshape(4, 2).T), -1.0)
        k = int(np.argmax(res))
        if res[k] <= SLIP_M_S:
            break
        keep[k] = False
        rows = np.repeat(keep, 2)
        tw = np.linalg.lstsq(a[rows], rhs[rows], rcond=None)[0]
    return tw


def _odometry_solver(robot: RobotParams):
    """The rolling equations v + omega x p_i = u_i: their matrix (8, 3), which depends on the
    wheel positions only, and its least-squares solver (3, 8), the pseudo-inverse."""
    xy = robot.wheel_xy
    a = np.zeros((8, 3))
    a[0::2, 0], a[0::2, 2] = 1.0, -xy[:, 1]
    a[1::2, 1], a[1::2, 2] = 1.0, xy[:, 0]
    return a, np.linalg.pinv(a)


class Estimator:
    """Wheel odometry dead-reckoning corrected by delayed GNSS fixes (see the module).

    Parameters
    ----------
    spec : SensingSpec
        Noise, rate and delay of the fixes.
    robot : RobotParams
        The robot (its wheel positions for the odometry).
    pose : array_like, shape (3,)
        The estimate to start from (the robot's pose: it starts surveyed in).
    run : int, optional
        The run's index, added to the spec's seed.
    """

    def __init__(self, spec: SensingSpec, robot: RobotParams, pose, run: int = 0):
        self.spec, self.robot = spec, robot
        self.rng = np.random.default_rng(np.random.SeedSequence([int(spec.seed), int(run)]))
        self.pose = np.array(pose, dtype=float)
        self.history = []                  # (t, estimated pose) of the recent steps
        self.pending = []                  # (t_arrival, t_taken, fix pose)
        self.next_fix_s = 0.0
        self._rp, self._state = pack_robot(robot), np.zeros(State.SIZE)
        self._odometry = (robot.wheel_radius_m, *_odometry_solver(robot))

    def update(self, t_s, true_pose, wheel_angles, spin_rad_s, steering_rates, dt_s) -> np.ndarray:
        """The measured chart-free state at t_s: the estimate advanced by the odometry over the
        last period dt_s, the fixes taken up to now recorded and those arrived applied.

        Parameters
        ----------
        t_s : float
            Now, s.
        true_pose : array_like, shape (3,)
            The robot's pose now (what a fix taken now measures, before its noise).
        wheel_angles, spin_rad_s, steering_rates : array_like, shape (4,)
            The wheels' encoders: steering angles (rad), spin rates (rad/s), steering rates
            (rad/s).
        dt_s : float
            Time since the last update, s (0 at the start).

        Returns
        -------
        numpy.ndarray, shape (State.SIZE,)
            The state fieldplan.controller.measured_state gives of the estimated pose, the
            odometry twist and the encoders (the estimator's own array, overwritten by the next
            call).
        """
        tw = _twist_of(wheel_angles, spin_rad_s, *self._odometry)
        if dt_s > 0.0:
            th = self.pose[2] + 0.5 * tw[2] * dt_s           # midpoint heading of the period
            c, s = math.cos(th), math.sin(th)
            self.pose += dt_s * np.array([c * tw[0] - s * tw[1], s * tw[0] + c * tw[1], tw[2]])
        spec = self.spec
        while t_s + 1e-9 >= self.next_fix_s:
            noise = self.rng.normal(size=3) * [spec.gnss_m, spec.gnss_m, math.radians(spec.heading_deg)]
            self.pending.append((t_s + spec.delay_s, t_s, np.asarray(true_pose, float) + noise))
            self.next_fix_s += 1.0 / spec.rate_hz
        self.history.append((t_s, self.pose.copy()))
        keep = t_s - spec.delay_s - 2.0 / spec.rate_hz          # what a late fix may still be compared with
        while self.history and self.history[0][0] < keep:
            self.history.pop(0)
        while self.pending and self.pending[0][0] <= t_s + 1e-9:
            _, taken, fix = self.pending.pop(0)
            then = next((p for t, p in reversed(self.history) if t <= taken + 1e-9), self.history[0][1])
            err = fix - then
            err[2] = wrap_mpi_pi(err[2])
            self.pose += FIX_GAIN * err
            for _, p in self.history:
                p += FIX_GAIN * err
        r = steering_rates
        chart_free(self.pose[0], self.pose[1], self.pose[2], tw[0], tw[1], tw[2], wheel_angles[0], wheel_angles[1],
                   r[0], r[1], r[2], r[3], self._rp, self._state)
        return self._state
