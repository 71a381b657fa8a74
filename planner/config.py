"""Planner configuration: one frozen, validated dataclass."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from fieldplan import controller
from fieldplan import FieldplanError

from .uncertainty import UncertaintyError, UncertaintySpec

PLANNERS = ("RRTConnect", "RRTstar", "BITstar", "KPIECE1", "LBKPIECE1")
#: The controllers a plan can be made for: the paper's steering pair, or the best-conditioned.
STEERING_PAIR_CHOICES = ("paper", "best")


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
        Upper bound on a leg's candidate search (rails, lanes and sampling; the wall clock
        stops it there), spent as a count of validity checks
        (fieldplan.planner.candidates.CHECKS_PER_BUDGET_S per second, about a third of what a 2-core
        machine checks, so that a slower or busy machine still gives the same plan); a leg that
        finds its K candidates early stops early. Default 60 s.
    seed : int, optional
        Fixes every random choice (default 0).
    kappa_max : float, str or None, optional
        Accept a path when max kappa(delta) along it is at most this; ``"calibrated:FILE"`` takes
        the smaller limit of a calibration file (fieldplan.planner.calibration, ``fieldplan calibrate``);
        None takes fieldplan.controller.certified_kappa_limit(kp, kd, the SPEC's non-scalar bound).
    uncertainty : UncertaintySpec or str, optional
        The plant uncertainty the plan must withstand, or its SPEC text (default the paper's
        case eta=0.1,steer=0.02, whose non-scalar part of Delta_g - I is at most 0.06).
    d_min_m : float, optional
        Least ICR-to-wheel distance, m (default 0.3).
    cruise_speed_m_s : float, optional
        Speed at which kappa is scored, m/s (default 0.8).
    kp, kd : float, optional
        The tracking controller's gains, 1/s^2 and 1/s (default 4, 4).
    optimize_order : bool, optional
        Reorder waypoints by a nearest-neighbour plus 2-opt tour over rail distances (else the
        file's order).
    return_to_start : bool, optional
        Add a last leg back to the field's start (the field must have one).
    turning_radii_m : tuple of float, optional
        Radii of the car-like (Dubins) family, m.
    engagement_speed_m_s : float, optional
        Below this speed the controller does not invert delta, so kappa is not bounded there.
    score_step_m : float, optional
        Arc-length step of the scoring samples, m (default 0.05).
    planner_resolution_m : float, optional
        OMPL's motion-check resolution, m (default 0.05).
    steering_pair : {"paper", "best"}, optional
        The chart of the tracking controller the plan is for (controller.
        FeedbackLinearizingController): "paper" (wheels 1, 2, default) or "best" (the
        best-conditioned pair at each state). Paths are scored with that controller's kappa.

    Raises
    ------
    PlanConfigError
        If a setting is out of range.
    """

    candidates_per_leg: int = 8
    planners: tuple = ("RRTConnect", "RRTstar")
    time_budget_s: float = 60.0
    seed: int = 0
    kappa_max: float | str | None = None
    uncertainty: UncertaintySpec | str = "eta=0.1,steer=0.02"
    d_min_m: float = 0.3
    cruise_speed_m_s: float = 0.8
    kp: float = 4.0
    kd: float = 4.0
    optimize_order: bool = False
    return_to_start: bool = False
    turning_radii_m: tuple = (1.2, 2.0, 3.0)
    engagement_speed_m_s: float = 0.2
    score_step_m: float = 0.05
    planner_resolution_m: float = 0.05
    steering_pair: str = "paper"
    _kappa_limit: float = field(init=False, repr=False, compare=False, default=math.nan)
    _kappa_source: str = field(init=False, repr=False, compare=False, default="")

    def __post_init__(self):
        def num(name, lo, hi, lo_open=True, integer=False):
            v = getattr(self, name)
            ok_type = isinstance(v, int) if integer else isinstance(v, (int, float))
            if isinstance(v, bool) or not ok_type or not math.isfinite(v) or \
                    (v <= lo if lo_open else v < lo) or v > hi:
                kind = "an integer" if integer else "a number"
                raise PlanConfigError(f"plan setting {name!r} = {v!r}: expected {kind} in "
                                      f"{'(' if lo_open else '['}{lo:g}, {hi:g}]")
        num("candidates_per_leg", 1, 200, lo_open=False, integer=True)
        num("time_budget_s", 0, 3600)
        num("seed", 0, 2 ** 31 - 1, lo_open=False, integer=True)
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
        num("d_min_m", 0, 100, lo_open=False)
        num("cruise_speed_m_s", 0, 20)
        num("kp", 0, 1e4)
        num("kd", 0, 1e4)
        num("engagement_speed_m_s", 0, 5, lo_open=False)
        num("score_step_m", 0, 0.05)
        num("planner_resolution_m", 0, 1.0)
        if self.steering_pair not in STEERING_PAIR_CHOICES:
            raise PlanConfigError(f"plan setting 'steering_pair' = {self.steering_pair!r}: expected one of "
                                  f"{', '.join(STEERING_PAIR_CHOICES)}")
        source = None
        if isinstance(self.kappa_max, str):
            text = self.kappa_max.strip()
            if not text.startswith("calibrated:") or not text[len("calibrated:"):]:
                raise PlanConfigError(f"plan setting 'kappa_max' = {self.kappa_max!r}: expected a number "
                                      "or calibrated:FILE (a calibration.json of 'fieldplan calibrate')")
            from .calibration import CalibrationError, load_limit
            try:
                calibrated, source = load_limit(text[len("calibrated:"):], self.steering_pair)
            except CalibrationError as exc:
                raise PlanConfigError(f"plan setting 'kappa_max': {exc}") from None
        elif self.kappa_max is not None:
            num("kappa_max", 1.0, 1e12, lo_open=False)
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
        if self.kappa_max is None and not self.uncertainty.nonscalar_bound > 0:
            raise PlanConfigError(f"plan setting 'uncertainty' = {self.uncertainty}: the certified kappa "
                                  "limit guards against actuator errors (eta, steer); with none, give "
                                  "kappa_max (--kappa-max)")
        if source is not None:
            limit = calibrated
        elif self.kappa_max is not None:
            limit, source = float(self.kappa_max), "given"
        else:
            limit = controller.certified_kappa_limit(self.kp, self.kd, self.uncertainty.nonscalar_bound)
            source = f"certified for kp {self.kp:g}, kd {self.kd:g} under {self.uncertainty}"
        object.__setattr__(self, "_kappa_limit", limit)
        object.__setattr__(self, "_kappa_source", source)

    @property
    def kappa_source(self) -> str:
        """Where the kappa limit in force comes from: certified, given, or a calibration file."""
        return self._kappa_source

    @property
    def kappa_limit(self) -> float:
        """The kappa_max in force: the given one, or the certified limit (computed once, when
        the configuration is made)."""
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
        import dataclasses
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """The settings as plain values (the uncertainty as its SPEC text).

        Returns
        -------
        dict
            ``{name: value}``.
        """
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        out["uncertainty"] = str(self.uncertainty)
        return out
