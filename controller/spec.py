"""The tracking controller a plan is for, as one value: its gains, engagement speed, steering
pair and thresholds, without the robot (:class:`ControllerSpec`). The planner scores paths with
its kappa, the timed trajectory reports it, ``simulate``, ``evaluate`` and ``calibrate`` build
the controller from it, and report.json and the command line read and write it. Its defaults
are stated here once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fieldplan.checks import Range, from_table, setting, validate
from fieldplan.errors import FieldplanError

from .layouts import BEST_PAIR, STEERING_PAIRS

#: The steering pairs a plan can name by word: the paper's (wheels 1, 2) or the best-conditioned.
PAIR_CHOICES = ("paper", "best")
#: The control period, s: how often the law samples the state (the closed loop's and a
#: tracker's default) and so where along a trajectory a controller that chooses its pair
#: chooses it (fieldplan.planner.Trajectory).
CONTROL_PERIOD_S = 0.01


class ControllerError(FieldplanError):
    """Bad gains, state or reference sample for the controller."""


def _gain(name, value) -> tuple:
    """A gain per axis (x, y, theta): one positive number for all three, or three."""
    g = np.asarray(value, dtype=float) if np.ndim(value) else np.full(3, value, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ControllerError(f"{name}: expected a positive number or three positive numbers "
                              f"(x, y, theta axes), got {value!r}")
    return tuple(float(v) for v in g)


def pair_mode(steering_pair) -> int:
    """The packed pair mode of a ``steering_pair`` choice: BEST_PAIR for "best", else the pair's
    index into STEERING_PAIRS ("paper" is (1, 2), index 0).

    Parameters
    ----------
    steering_pair : {"paper", "best"} or tuple of 2 ints
        As :class:`ControllerSpec` takes it.

    Returns
    -------
    int
        BEST_PAIR (-1) or an index into STEERING_PAIRS.

    Raises
    ------
    ControllerError
        If it is none of these.

    Examples
    --------
    >>> pair_mode("paper"), pair_mode("best"), pair_mode((4, 1))
    (0, -1, 1)
    """
    if isinstance(steering_pair, str):
        if steering_pair == "best":
            return BEST_PAIR
        if steering_pair == "paper":
            return 0
    else:
        try:
            key = tuple(sorted(int(w) for w in steering_pair))
        except (TypeError, ValueError):
            key = None
        if key in STEERING_PAIRS:
            return STEERING_PAIRS.index(key)
    raise ControllerError(f"steering_pair: expected 'paper', 'best' or two wheel numbers of "
                          f"{', '.join(map(str, STEERING_PAIRS))}, got {steering_pair!r}")


_NONNEG = Range(0.0)


@dataclass(frozen=True)
class ControllerSpec:
    """The feedback-linearizing tracking law of Section 2 without its robot: what a plan is
    for and what every closed loop of fieldplan runs.

    Parameters
    ----------
    kp : float or tuple of 3 floats, optional
        Position gains per axis (x, y, theta), 1/s^2 (default 4).
    kd : float or tuple of 3 floats, optional
        Velocity gains per axis, 1/s (default 4).
    engagement_speed_m_s : float, optional
        Speed below which delta is not inverted (kappa grows like 1/speed), m/s (default 0.2).
    steer_gain : float, optional
        Gain steering the wheels to the reference's at low speed, 1/s (default 5).
    eta_gain : float, optional
        Gain driving eta to the reference's where Sigma vanishes, 1/s (default 2).
    kappa_singular : float, optional
        kappa above which delta counts as singular and is not inverted (default 1e8).
    steering_pair : {"paper", "best"} or tuple of 2 ints, optional
        The chart of the law: "paper" (wheels 1, 2, the paper's, default), a fixed pair of
        wheel numbers of STEERING_PAIRS such as (1, 4), or "best": at each state the pair whose
        delta is best conditioned, kept until another is ``pair_hysteresis`` times better
        (docs/model.md, section 9).
    pair_hysteresis : float, optional
        That ratio, >= 1 (default 2).

    Raises
    ------
    ControllerError
        If a gain is not positive, a threshold is negative or not finite, or the steering pair
        is not one of the choices.

    Examples
    --------
    >>> from fieldplan.controller import ControllerSpec, RobotParams
    >>> spec = ControllerSpec(steering_pair="best")
    >>> spec.kp, spec.engagement_speed_m_s
    ((4.0, 4.0, 4.0), 0.2)
    >>> ctl = spec.controller(RobotParams.default())
    >>> ctl.spec is spec
    True
    >>> float(spec.kappa([[0.8, 0.0, 0.0]], RobotParams.default())[0]) < 3
    True
    """

    kp: tuple | float = setting(4.0, help="position gains of the law, 1/s^2 (x, y, theta)")
    kd: tuple | float = setting(4.0, help="velocity gains of the law, 1/s (x, y, theta)")
    engagement_speed_m_s: float = setting(0.2, rng=_NONNEG, help="speed below which the law does not "
                                          "invert delta (kappa grows like 1/speed), m/s")
    steer_gain: float = setting(5.0, rng=_NONNEG, help="gain steering the wheels at low speed, 1/s")
    eta_gain: float = setting(2.0, rng=_NONNEG, help="gain on eta where Sigma vanishes, 1/s")
    kappa_singular: float = setting(1e8, rng=_NONNEG, help="kappa above which delta counts as singular")
    steering_pair: str | tuple = setting("paper", help="the chart of the law: 'paper' (wheels 1 and 2), "
                                         "'best' (the best-conditioned pair at each moment) or two "
                                         "wheel numbers", flag="--steering-pair")
    pair_hysteresis: float = setting(2.0, rng=Range(1.0), help="a better steering pair is taken when "
                                     "its kappa is this many times lower")

    def __post_init__(self):
        object.__setattr__(self, "kp", _gain("kp", self.kp))
        object.__setattr__(self, "kd", _gain("kd", self.kd))
        validate(self, error=ControllerError)
        pair_mode(self.steering_pair)
        if not isinstance(self.steering_pair, str):
            object.__setattr__(self, "steering_pair", tuple(int(w) for w in self.steering_pair))

    @property
    def pair_mode(self) -> int:
        """BEST_PAIR or the index of the fixed pair into STEERING_PAIRS (:func:`pair_mode`)."""
        return pair_mode(self.steering_pair)

    def controller(self, robot):
        """The controller for ``robot``.

        Parameters
        ----------
        robot : RobotParams
            The robot the law is written for (its nominal parameters).

        Returns
        -------
        FeedbackLinearizingController
            The law, bound to the robot.
        """
        from .control import FeedbackLinearizingController
        return FeedbackLinearizingController(robot, self)

    def replace(self, **changes) -> "ControllerSpec":
        """A copy with some settings changed, checked again.

        Parameters
        ----------
        **changes
            Setting names and their new values.

        Returns
        -------
        ControllerSpec
        """
        return dataclasses.replace(self, **changes)

    def kappa(self, twists, robot, steering=None) -> np.ndarray:
        """kappa(delta) of this controller along vehicle-frame twists driven in that order.

        The paper's pair: the closed form (:func:`fieldplan.controller.kappa`; inf where its
        chart cannot describe the motion, a crab with wheels 1 and 2 across); another pair or
        "best": :func:`fieldplan.controller.pair_kappa`, the pair chosen as the controller
        chooses it (hysteresis along the samples).

        Parameters
        ----------
        twists : array_like, shape (N, 3)
            (vx, vy, omega) in m/s, m/s, rad/s.
        robot : RobotParams
            The robot.
        steering : SteeringState, optional
            ``steering_from_twist(twists, robot)`` when it is at hand (the paper's pair reads it).

        Returns
        -------
        numpy.ndarray, shape (N,)
            kappa >= 1; inf where delta is singular (at rest among them).
        """
        from .decoupling import kappa, pair_kappa
        from .kinematics import steering_from_twist
        if self.steering_pair == "paper":
            st = steering_from_twist(twists, robot) if steering is None else steering
            k = kappa(st.beta[:, 0], st.beta[:, 1], st.eta, robot)
            return np.where(st.parametrizable, k, np.inf)
        return pair_kappa(twists, robot, self)[0]

    def as_dict(self) -> dict:
        """The settings as plain values (report.json).

        Returns
        -------
        dict
            ``{name: value}``, gains as lists of three.
        """
        out = dataclasses.asdict(self)
        for k in ("kp", "kd"):
            out[k] = list(out[k])
        if isinstance(out["steering_pair"], tuple):
            out["steering_pair"] = list(out["steering_pair"])
        return out

    @classmethod
    def from_dict(cls, data: dict, source: str = "controller settings") -> "ControllerSpec":
        """The spec of :meth:`as_dict`; settings missing take their defaults.

        Parameters
        ----------
        data : dict
            ``{name: value}``.
        source : str, optional
            What the mapping came from, for the error message.

        Returns
        -------
        ControllerSpec

        Raises
        ------
        ControllerError
            If ``data`` is not a mapping, names an unknown setting or holds a bad value.
        """
        values = dict(data) if isinstance(data, dict) else data
        if isinstance(values, dict):
            for k in ("kp", "kd", "steering_pair"):
                if isinstance(values.get(k), list):
                    values[k] = tuple(values[k])
        return from_table(cls, values, source=source, what="controller setting(s)", error=ControllerError)
