"""Planner configuration: one frozen, validated dataclass, its defaults and ranges stated once
(the command line's options are made from them)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from fieldplan.checks import Range, from_table, setting, validate
from fieldplan.controller import ControllerSpec, certified_kappa_limit
from fieldplan.errors import FieldplanError

from .uncertainty import UncertaintyError, UncertaintySpec

PLANNERS = ("RRTConnect", "RRTstar", "BITstar", "KPIECE1", "LBKPIECE1")


class PlanConfigError(FieldplanError):
    """A planner setting is out of range; the message names it."""


@dataclass(frozen=True)
class PlanConfig:
    """Settings of one survey plan (units in the names).

    Parameters
    ----------
    candidates_per_leg : int, optional
        Distinct candidate paths sought per leg, K (default 8).
    planners : tuple of str, optional
        OMPL geometric planners of the free-heading and position families.
    time_budget_s : float, optional
        Upper bound on a leg's candidate search (its OMPL queries: the wall clock stops them
        there; the rails and headland lanes are built without a search and are not cut), spent
        as a count of validity checks
        (fieldplan.planner.candidates.CHECKS_PER_BUDGET_S per second, about a third of what a
        2-core machine checks, so that a slower or busy machine still gives the same plan); a leg
        that finds its K candidates early stops early. Default 60 s.
    seed : int, optional
        Fixes every random choice (default 0).
    kappa_max : float, str or None, optional
        Accept a path when max kappa(delta) along it is at most this; ``"calibrated:FILE"``
        takes the smaller limit of a calibration file (fieldplan.planner.calibration,
        ``fieldplan calibrate``); None takes fieldplan.controller.certified_kappa_limit of the
        controller's gains and the SPEC's non-scalar bound.
    uncertainty : UncertaintySpec or str, optional
        The plant uncertainty the plan must withstand, or its SPEC text (default the paper's
        case eta=0.1,steer=0.02, whose non-scalar part of Delta_g - I is at most 0.06).
    d_min_m : float, optional
        Least ICR-to-wheel distance, m (default 0.3).
    cruise_speed_m_s : float, optional
        Speed at which kappa is scored and legs are driven, m/s (default 0.8).
    optimize_order : bool, optional
        Reorder waypoints by a nearest-neighbour plus 2-opt tour over rail distances (else the
        file's order).
    return_to_start : bool, optional
        Add a last leg back to the field's start (the field must have one).
    turning_radii_m : tuple of float, optional
        Radii of the car-like (Dubins) family, m.
    score_step_m : float, optional
        Arc-length step of the scoring samples, m (default 0.05).
    planner_resolution_m : float, optional
        OMPL's motion-check resolution, m (default 0.05).
    direction : {"either", "forward"}, optional
        Which way the robot may drive: "either" (default; a symmetric robot), or "forward": its
        front leads wherever it moves faster than the controller's engagement speed (the
        velocity's component along the body x axis is not negative), for a robot whose sensors
        face one way; a candidate that reverses is rejected, saying where.
    waypoint_direction : {"given", "either"}, optional
        Whether a waypoint's heading is as given (default) or may be taken either way (turned
        half a turn), the planner choosing the faster at each waypoint; a waypoint's
        ``direction`` property in the field file says the same for one waypoint.
    controller : ControllerSpec, optional
        The tracking controller the plan is for (default ``ControllerSpec()``: the paper's
        steering pair, gains 4): paths are scored with its kappa, the certified limit is for its
        gains, the timed trajectories report its kappa, and ``simulate``, ``evaluate`` and
        ``calibrate`` run it.

    Raises
    ------
    PlanConfigError
        If a setting is out of range.

    Examples
    --------
    >>> from fieldplan.planner import PlanConfig
    >>> from fieldplan.controller import ControllerSpec
    >>> cfg = PlanConfig(seed=3, controller=ControllerSpec(steering_pair="best"))
    >>> round(cfg.kappa_limit, 1), cfg.kappa_source.split(" for ")[0]
    (14.4, 'certified')
    >>> PlanConfig(cruise_speed_m_s=0.0)
    Traceback (most recent call last):
    ...
    fieldplan.planner.config.PlanConfigError: plan setting 'cruise_speed_m_s' = 0.0: expected a number in (0, 20] m/s
    """

    candidates_per_leg: int = setting(8, rng=Range(1, 200, integer=True), flag="--candidates",
                                      help="distinct candidate paths sought per leg")
    planners: tuple = ("RRTConnect", "RRTstar")
    time_budget_s: float = setting(60.0, rng=Range(0, 3600, lo_open=True, unit="s"), flag="--time-budget",
                                   help="upper bound on the candidate search of one leg in seconds, spent as a count "
                                        "of validity checks (so the plan is the same on any machine); most "
                                        "legs stop early, when they have their K candidates")
    seed: int = setting(0, rng=Range(0, 2 ** 31 - 1, integer=True), flag="--seed",
                        help="random seed: same seed, same plan")
    kappa_max: float | str | None = None
    uncertainty: UncertaintySpec | str = "eta=0.1,steer=0.02"
    d_min_m: float = setting(0.3, rng=Range(0, 100, unit="m"), flag="--d-min",
                             help="least distance of the ICR from a wheel")
    cruise_speed_m_s: float = setting(0.8, rng=Range(0, 20, lo_open=True, unit="m/s"), flag="--cruise-speed",
                                      help="speed at which legs are scored and driven")
    optimize_order: bool = False
    return_to_start: bool = False
    turning_radii_m: tuple = (1.2, 2.0, 3.0)
    score_step_m: float = setting(0.05, rng=Range(0, 0.05, lo_open=True, unit="m"))
    planner_resolution_m: float = setting(0.05, rng=Range(0, 1.0, lo_open=True, unit="m"))
    direction: str = setting("either", choices=("either", "forward"), flag="--direction",
                             help="forward: the robot's front leads wherever it drives faster than the "
                                  "engagement speed (candidates that reverse are rejected); either: it may "
                                  "drive either way")
    waypoint_direction: str = setting("given", choices=("given", "either"), flag="--waypoint-direction",
                                      help="either: every waypoint's heading may be taken either way (the "
                                           "planner chooses the faster); given: as the file says (a "
                                           "waypoint's 'direction' property may say either)")
    controller: ControllerSpec = ControllerSpec()
    _kappa_limit: float = dataclasses.field(init=False, repr=False, compare=False, default=math.nan)
    _kappa_source: str = dataclasses.field(init=False, repr=False, compare=False, default="")

    def __post_init__(self):
        validate(self, what="plan setting ", error=PlanConfigError)
        spec = self.uncertainty
        if not isinstance(spec, UncertaintySpec):
            if not isinstance(spec, str):
                raise PlanConfigError(f"plan setting 'uncertainty' = {spec!r}: expected a SPEC such as "
                                      "'eta=0.1,steer=0.02' (fieldplan.planner.uncertainty)")
            try:
                spec = UncertaintySpec.parse(spec)
            except UncertaintyError as exc:
                raise PlanConfigError(f"plan setting {exc}") from None
        object.__setattr__(self, "uncertainty", spec)
        if not isinstance(self.controller, ControllerSpec):
            raise PlanConfigError(f"plan setting 'controller' = {self.controller!r}: expected a ControllerSpec")
        if self.controller.steering_pair not in ("paper", "best"):
            raise PlanConfigError(f"plan setting 'controller': a plan is made for the steering pair 'paper' "
                                  f"or 'best', got {self.controller.steering_pair!r}")
        for name in ("optimize_order", "return_to_start"):
            if not isinstance(getattr(self, name), bool):
                raise PlanConfigError(f"plan setting {name!r} = {getattr(self, name)!r}: expected true or false")
        planners = tuple(self.planners)
        if not planners or any(p not in PLANNERS for p in planners):
            raise PlanConfigError(f"plan setting 'planners' = {self.planners!r}: expected names from "
                                  f"{', '.join(PLANNERS)}")
        object.__setattr__(self, "planners", planners)
        radii = tuple(float(r) for r in self.turning_radii_m)
        if not radii or any(not (math.isfinite(r) and 0.1 <= r <= 100) for r in radii):
            raise PlanConfigError(f"plan setting 'turning_radii_m' = {self.turning_radii_m!r}: "
                                  "expected radii in [0.1, 100] m")
        object.__setattr__(self, "turning_radii_m", radii)
        limit, source = self._limit()
        object.__setattr__(self, "_kappa_limit", limit)
        object.__setattr__(self, "_kappa_source", source)

    def _limit(self):
        """The kappa limit in force and where it comes from."""
        if isinstance(self.kappa_max, str):
            text = self.kappa_max.strip()
            if not text.startswith("calibrated:") or not text[len("calibrated:"):]:
                raise PlanConfigError(f"plan setting 'kappa_max' = {self.kappa_max!r}: expected a number "
                                      "or calibrated:FILE (a calibration.json of 'fieldplan calibrate')")
            from .calibration import CalibrationError, load_limit
            try:
                return load_limit(text[len("calibrated:"):], self.controller.steering_pair)
            except CalibrationError as exc:
                raise PlanConfigError(f"plan setting 'kappa_max': {exc}") from None
        if self.kappa_max is not None:
            from fieldplan.checks import number
            return number("kappa_max", self.kappa_max, Range(1.0, 1e12), what="plan setting ",
                          error=PlanConfigError), "given"
        if not self.uncertainty.nonscalar_bound > 0:
            raise PlanConfigError(f"plan setting 'uncertainty' = {self.uncertainty}: the certified kappa "
                                  "limit guards against actuator errors (eta, steer); with none, give "
                                  "kappa_max (--kappa-max)")
        c = self.controller
        kp, kd = (c.kp[0] if len(set(c.kp)) == 1 else c.kp), (c.kd[0] if len(set(c.kd)) == 1 else c.kd)
        return (certified_kappa_limit(c.kp, c.kd, self.uncertainty.nonscalar_bound),
                f"certified for kp {_gains(kp)}, kd {_gains(kd)} under {self.uncertainty}")

    @property
    def kappa_source(self) -> str:
        """Where the kappa limit in force comes from: certified, given, or a calibration file."""
        return self._kappa_source

    @property
    def kappa_limit(self) -> float:
        """The kappa_max in force: the given one, the calibrated or the certified limit
        (computed once, when the configuration is made)."""
        return self._kappa_limit

    def replace(self, **changes) -> "PlanConfig":
        """A copy with some settings changed, validated again.

        Parameters
        ----------
        **changes
            Setting names and their new values.

        Returns
        -------
        PlanConfig
            The new settings.

        Raises
        ------
        PlanConfigError
            If a changed setting is out of range.
        """
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """The settings as plain values (the uncertainty as its SPEC text, the controller as a
        table).

        Returns
        -------
        dict
            ``{name: value}``.
        """
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        out["uncertainty"] = str(self.uncertainty)
        out["controller"] = self.controller.as_dict()
        for k in ("planners", "turning_radii_m"):
            out[k] = list(out[k])
        return out

    @classmethod
    def from_dict(cls, data: dict, source: str = "plan settings") -> "PlanConfig":
        """The settings of :meth:`as_dict`; settings missing take their defaults.

        Parameters
        ----------
        data : dict
            ``{name: value}``.
        source : str, optional
            What the mapping came from, for the error message.

        Returns
        -------
        PlanConfig

        Raises
        ------
        PlanConfigError
            If ``data`` is not a mapping, names an unknown setting or holds a bad value.
        """
        values = dict(data) if isinstance(data, dict) else data
        if isinstance(values, dict):
            for k in ("planners", "turning_radii_m"):
                if isinstance(values.get(k), list):
                    values[k] = tuple(values[k])
            if "controller" in values:
                values["controller"] = ControllerSpec.from_dict(values["controller"], f"{source}, controller")
        return from_table(cls, values, source=source, what="plan setting(s)", error=PlanConfigError)


def _gains(g) -> str:
    return f"{g:g}" if not isinstance(g, tuple) else ",".join(f"{v:g}" for v in g)
