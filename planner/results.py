"""What a plan is, as data: each leg's candidates with their scores and verdicts
(:class:`Candidate`), the leg (:class:`LegPlan`) and the survey (:class:`SurveyPlan`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from fieldplan.errors import FieldplanError

from .config import PlanConfig
from .path import SmoothPath, outline
from .scoring import Score
from .timed_score import TimedScore
from .trajectory import Trajectory
from .verdicts import LegStatus, ReasonKind, Verdict


class PlanError(FieldplanError):
    """Bad planning input (poses, waypoints): the message names it."""


@dataclass(frozen=True)
class Light:
    """What the outputs need of a candidate kept on disk, itself on disk too.

    Parameters
    ----------
    outline : fieldplan.planner.spool.Kept
        Its path's outline, (K, 2) m (:attr:`path_xy`; fieldplan.planner.path.outline).
    duration_s : float or None
        Its timed path's duration, s.
    kept : fieldplan.planner.spool.Kept
        The whole candidate, ``kept.load()``.
    """

    outline: object
    duration_s: float | None
    kept: object

    @property
    def path_xy(self):
        """The outline, read back (shared: do not change it)."""
        return self.outline.shared()

    def adopted(self, spool) -> "Light":
        """The same, its handles taken into ``spool`` (:meth:`fieldplan.planner.spool.Spool.adopt`)."""
        return Light(spool.adopt(self.outline), self.duration_s, spool.adopt(self.kept))


@dataclass(frozen=True)
class Candidate:
    """One candidate of a leg, with its scores and why it was kept or not.

    Parameters
    ----------
    family : str
        The family that proposed it (rail, lane, Dubins, OMPL...).
    route : int
        Which route of the family.
    path : SmoothPath or None
        The smoothed path (None when smoothing failed).
    score : Score or None
        Its scores.
    verdict : Verdict
        Accepted, rejected or chosen.
    reasons : tuple of Reason
        Why it was not chosen.
    trajectory : Trajectory or None, optional
        The timed path, for the candidates that were timed and kept.
    timed : TimedScore or None, optional
        What the controller meets along the timed path (largest kappa above the engagement
        speed, the share driven in reverse), for the candidates that were timed.
    light : Light or None, optional
        Set when the candidate is kept on disk (:meth:`lightened`): its path and trajectory are
        then None here, what the outputs need is in ``light``, and :meth:`in_full` reads back
        the whole candidate.
    """

    family: str
    route: int
    path: SmoothPath | None
    score: Score | None
    verdict: Verdict
    reasons: tuple               # Reason records
    trajectory: Trajectory | None = None
    timed: TimedScore | None = None
    light: Light | None = None

    @property
    def smoothed(self) -> bool:
        """Whether the candidate has a smoothed path (in memory or on disk)."""
        return self.path is not None or self.light is not None

    @property
    def path_xy(self):
        """The path's outline (:func:`fieldplan.planner.path.outline`: every 0.25 m of s,
        simplified to within 1 mm), (K, 2) m, or None."""
        if self.light is not None:
            return self.light.path_xy
        if self.path is None:
            return None
        return outline(self.path)

    @property
    def duration_s(self):
        """The timed path's duration, s (None for a candidate not timed or not kept timed)."""
        if self.light is not None:
            return self.light.duration_s
        return self.trajectory.duration_s if self.trajectory is not None else None

    def in_full(self) -> "Candidate":
        """The candidate with its path and trajectory (read back from disk when it is light).

        Returns
        -------
        Candidate
            Itself when it is whole; else a new copy of the candidate that was kept.

        Examples
        --------
        >>> from fieldplan.planner.spool import Spool
        >>> c = Candidate("direct", 0, None, None, Verdict.DROPPED, ())
        >>> c.in_full() is c, c.lightened(Spool()) is c         # nothing to keep of a dropped one
        (True, True)
        """
        return self if self.light is None else self.light.kept.load()

    def lightened(self, spool) -> "Candidate":
        """This candidate kept whole on disk, with what the outputs need in memory.

        Parameters
        ----------
        spool : fieldplan.planner.spool.Spool
            Where it is kept.

        Returns
        -------
        Candidate
            The light candidate (path and trajectory None, ``light`` set); itself when it has
            no path; one light already with what it keeps taken into ``spool``
            (:meth:`Light.adopted`: a worker's candidate, lightened there by a
            :class:`fieldplan.planner.spool.Carrier`).

        Raises
        ------
        fieldplan.planner.spool.SpoolError
            If the disk cannot take it.
        """
        if self.light is not None:
            return dataclasses.replace(self, light=self.light.adopted(spool))
        if self.path is None:
            return self
        light = Light(outline=spool.keep(self.path_xy), duration_s=self.duration_s, kept=spool.keep(self))
        return dataclasses.replace(self, path=None, trajectory=None, light=light)

    @property
    def worst_xy(self):
        if self.score is None:
            return None
        kinds = {r.kind for r in self.reasons}
        placed = [r.xy for r in self.reasons if r.kind in (ReasonKind.TIMED_KAPPA, ReasonKind.DIRECTION)
                  and r.xy is not None]
        if placed and ReasonKind.KAPPA not in kinds and ReasonKind.ICR not in kinds:
            return placed[0]
        if ReasonKind.ICR in kinds and ReasonKind.KAPPA not in kinds:
            return self.score.min_icr_xy
        return self.score.max_kappa_xy


@dataclass(frozen=True)
class LegPlan:
    """The plan of one leg: the chosen trajectory (or none) and all candidates.

    Parameters
    ----------
    index : int
        Its place in the survey.
    from_id, to_id : str
        The waypoints it joins.
    start, goal : tuple of 3 floats
        Poses x, y (m), theta (rad), local metres.
    status : LegStatus
        Planned or failed.
    reason : str
        Why it failed, in words ('' when planned).
    trajectory : Trajectory or None
        The chosen timed path.
    chosen : Candidate or None
        The chosen candidate.
    candidates : tuple of Candidate
        All candidates, accepted and rejected.
    planning_time_s : float
        Wall time, s.
    timings_s : dict, optional
        Wall time by stage, s.
    sampling_cut_by_clock : bool, optional
        The wall-clock budget, not the count of validity checks, ended some candidate search:
        the one case where the same seed and configuration may give another plan of this leg.
    raw_candidates : int, optional
        Distinct candidate paths the search found, before smoothing.
    rails : tuple of 2 tuples of Rail, optional
        The rails of the start and of the goal: the straight runs along their crop gaps that
        every candidate shares (fieldplan.planner.rails; empty where a pose is not between rows).

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> leg = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10)).legs[0]
    >>> smp = leg.trajectory.sample([0.0, leg.duration_s / 2])
    >>> sorted(smp)[:6], smp["pose"].shape
    (['beta', 'eta', 'icr_distance_m', 'kappa', 'omega', 'pose'], (2, 3))
    """

    index: int
    from_id: str
    to_id: str
    start: tuple
    goal: tuple
    status: LegStatus
    reason: str
    trajectory: Trajectory | None
    chosen: Candidate | None
    candidates: tuple
    planning_time_s: float
    timings_s: dict = dataclasses.field(default_factory=dict)
    #: the wall-clock budget, not the count of validity checks, ended some candidate search:
    #: the one case where the same seed and configuration may give another plan of this leg
    sampling_cut_by_clock: bool = False
    #: distinct candidate paths the search found (before smoothing)
    raw_candidates: int = 0
    rails: tuple = ((), ())

    @property
    def success(self) -> bool:
        return self.status is LegStatus.PLANNED

    @property
    def path_xy(self):
        return self.chosen.path_xy if self.chosen is not None else None

    @property
    def length_m(self):
        return self.chosen.score.length_m if self.chosen is not None else None

    @property
    def duration_s(self):
        return self.trajectory.duration_s if self.trajectory is not None else None

    @property
    def max_kappa(self):
        """The largest kappa the controller meets on the chosen trajectory above its engagement
        speed (:class:`fieldplan.planner.timed_score.TimedScore`; the cruise-speed score's when
        the trajectory never exceeds that speed)."""
        if self.chosen is None:
            return None
        if self.chosen.timed is not None and self.chosen.timed.max_kappa is not None:
            return self.chosen.timed.max_kappa
        return self.chosen.score.max_kappa

    @property
    def cruise_kappa(self):
        """The chosen path's largest kappa at the cruise speed (the score it was chosen by)."""
        return self.chosen.score.max_kappa if self.chosen is not None else None

    @property
    def reverse_m(self):
        """Distance of the chosen trajectory driven in reverse (body x axis away from the
        motion), m."""
        return self.chosen.timed.reverse_m if self.chosen is not None and self.chosen.timed else None

    @property
    def reverse_share(self):
        """reverse_m over the distance driven (0 to 1)."""
        return self.chosen.timed.reverse_share if self.chosen is not None and self.chosen.timed else None

    @property
    def min_icr_distance_m(self):
        return self.chosen.score.min_icr_distance_m if self.chosen is not None else None

    @property
    def rejected(self):
        """(path_xy, reasons, worst_xy) of the candidates not kept, for the plan files."""
        return [(c.path_xy, c.reasons, c.worst_xy) for c in self.candidates
                if c.verdict is Verdict.REJECTED and c.smoothed]

    def lightened(self, spool) -> "LegPlan":
        """The leg with every candidate but the chosen one kept on disk, and the chosen path's
        splines.

        Parameters
        ----------
        spool : fieldplan.planner.spool.Spool
            Where they are kept (:meth:`Candidate.lightened`).

        Returns
        -------
        LegPlan
            The same leg; the chosen candidate, with the leg's trajectory, stays whole, its
            path's splines on disk (:meth:`fieldplan.planner.path.SmoothPath.keep_in`).

        Raises
        ------
        fieldplan.planner.spool.SpoolError
            If the disk cannot take them.
        """
        cands = tuple(c if c is self.chosen else c.lightened(spool) for c in self.candidates)
        if self.chosen is not None and self.chosen.path is not None:
            for piece in getattr(self.chosen.path, "pieces", (self.chosen.path,)):
                piece.keep_in(spool)
        return dataclasses.replace(self, candidates=cands)

    def counts(self) -> dict:
        """Candidates by verdict and rejection reason kind.

        Returns
        -------
        dict
            ``{name: count}``.
        """
        return count_candidates(self.candidates)


def count_candidates(cands) -> dict:
    """Candidates by verdict and rejection reason kind (a candidate may have several)."""
    out = {"accepted": 0, "rejected_kappa": 0, "rejected_icr": 0, "rejected_timing": 0,
           "rejected_timed_kappa": 0, "rejected_direction": 0, "dropped": 0}
    for c in cands:
        if c.verdict in (Verdict.ACCEPTED, Verdict.DROPPED):
            out[c.verdict.value] += 1
            continue
        kinds = {r.kind for r in c.reasons}
        for key, kind in (("rejected_kappa", ReasonKind.KAPPA), ("rejected_icr", ReasonKind.ICR),
                          ("rejected_timing", ReasonKind.TIMING), ("rejected_timed_kappa", ReasonKind.TIMED_KAPPA),
                          ("rejected_direction", ReasonKind.DIRECTION)):
            if kind in kinds:
                out[key] += 1
    return out


@dataclass(frozen=True)
class SurveyPlan:
    """All legs of a survey in order, with totals.

    Parameters
    ----------
    field : Field
        The field planned.
    robot : RobotParams
        The robot.
    config : PlanConfig
        The settings.
    order : tuple of str
        Waypoint ids in driving order.
    legs : tuple of LegPlan
        The legs.
    planning_time_s : float
        Wall time, s.
    provenance : dict, optional
        Where the plan comes from (the program's version, the command, the input file and its
        SHA-256, when it was planned), as plain values; the plan files keep it.
    turned : tuple of str, optional
        The waypoints whose heading was taken the other way round (a waypoint that may be
        taken either way, where that is faster); ``field`` holds the headings driven.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10))
    >>> plan.order, plan.success
    (('P01', 'P02', 'P03'), True)
    """

    field: object
    robot: object
    config: PlanConfig
    order: tuple                 # waypoint ids in driving order
    legs: tuple
    planning_time_s: float
    provenance: dict = dataclasses.field(default_factory=dict)
    turned: tuple = ()

    @property
    def success(self) -> bool:
        return all(leg.success for leg in self.legs)

    @property
    def status(self) -> str:
        return "planned" if self.success else "partial"

    @property
    def total_length_m(self) -> float:
        return float(sum(leg.length_m or 0.0 for leg in self.legs))

    @property
    def total_duration_s(self) -> float:
        return float(sum(leg.duration_s or 0.0 for leg in self.legs))

