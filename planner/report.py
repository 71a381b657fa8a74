"""A survey plan as data: the report (JSON-ready dict) and the sampled trajectory table."""

from __future__ import annotations


import math
import os

import numpy as np

from fieldplan.angles import wrap_mpi_pi
from fieldplan.outputs import Column, csv_text, finite_or_none

from .timed_score import travel_direction

#: How trajectory.csv writes the direction of travel.
DIRECTIONS = {1: "forward", -1: "reverse", 0: "rest"}

#: Columns of the trajectory table with their units (name_unit).
COLUMNS = ("t_s", "leg", "x_m", "y_m", "lon_deg", "lat_deg", "theta_rad", "heading_deg", "v_m_s", "direction",
           "omega_rad_s",
           "beta1_rad", "beta2_rad", "beta3_rad", "beta4_rad",
           "phi1_rad_s", "phi2_rad_s", "phi3_rad_s", "phi4_rad_s", "kappa", "icr_distance_m")


#: Decimal places of written degrees of lon/lat (1e-9 degrees is about 0.1 mm).
DEGREE_DECIMALS = 9


def lonlat_of(field, xy) -> list | None:
    """A local point as [lon, lat] in degrees (WGS84, DEGREE_DECIMALS places), None for none.

    Parameters
    ----------
    field : Field
        The field whose local metres ``xy`` is in.
    xy : sequence of 2 floats or None
        The point, m.

    Returns
    -------
    list of 2 floats or None
    """
    if xy is None:
        return None
    ll = field.to_lonlat(np.asarray(xy, dtype=float).reshape(1, 2))[0]
    return [round(float(ll[0]), DEGREE_DECIMALS), round(float(ll[1]), DEGREE_DECIMALS)]


def _reason(r, field) -> dict:
    return {**r.as_dict(), "lonlat_deg": lonlat_of(field, r.xy)}


def _timed(ts, field) -> dict:
    """The timed score's figures for the report (None where there is none)."""
    d = ts.as_dict() if ts is not None else {}
    return {"max_kappa": finite_or_none(d.get("max_kappa")), "max_kappa_t_s": finite_or_none(d.get("t_s")),
            "max_kappa_at_m": finite_or_none(d.get("s_m")), "max_kappa_xy_m": d.get("xy_m"),
            "max_kappa_lonlat_deg": lonlat_of(field, d.get("xy_m")),
            "max_kappa_speed_m_s": finite_or_none(d.get("speed_m_s")),
            "distance_m": finite_or_none(d.get("distance_m")), "reverse_m": finite_or_none(d.get("reverse_m")),
            "reverse_share": finite_or_none(d.get("reverse_share")), "reverse_from": d.get("reverse_from")}


def leg_report(leg, field) -> dict:
    """One leg of report.json: its status, figures, where its largest kappa is (on the timed
    trajectory, with the cruise-speed score beside it; local metres and lon/lat), and every
    candidate with its reasons and worst point (local metres and lon/lat).

    Parameters
    ----------
    leg : LegPlan
        The leg.
    field : Field
        The field planned (for lon/lat).

    Returns
    -------
    dict
    """
    c = leg.chosen
    sc = c.score if c is not None else None
    timed = _timed(c.timed if c is not None else None, field)
    return {
        "leg": leg.index, "from": leg.from_id, "to": leg.to_id, "status": leg.status,
        "reason": leg.reason,
        "length_m": finite_or_none(leg.length_m), "duration_s": finite_or_none(leg.duration_s),
        **timed,
        "max_kappa": finite_or_none(leg.max_kappa),
        "cruise_max_kappa": finite_or_none(sc.max_kappa) if sc else None,
        "cruise_max_kappa_at_m": finite_or_none(sc.max_kappa_at_m) if sc else None,
        "cruise_max_kappa_xy_m": list(sc.max_kappa_xy) if sc else None,
        "cruise_max_kappa_lonlat_deg": lonlat_of(field, sc.max_kappa_xy) if sc else None,
        "min_icr_distance_m": finite_or_none(sc.min_icr_distance_m) if sc else None,
        "min_icr_at_m": finite_or_none(sc.min_icr_at_m) if sc else None,
        "min_wheel_clearance_m": finite_or_none(sc.min_wheel_clearance_m) if sc else None,
        "min_body_clearance_m": finite_or_none(sc.min_body_clearance_m) if sc else None,
        "family": c.family if c is not None else None,
        "candidates": leg.counts(),
        "candidate_details": [{"family": x.family, "route": x.route, "verdict": x.verdict,
                               "reasons": [_reason(r, field) for r in x.reasons],
                               "worst_xy_m": None if x.worst_xy is None else [float(v) for v in x.worst_xy],
                               "worst_lonlat_deg": lonlat_of(field, x.worst_xy),
                               "max_kappa": finite_or_none(x.timed.max_kappa) if x.timed else None,
                               "cruise_max_kappa": finite_or_none(x.score.max_kappa) if x.score else None,
                               "reverse_share": finite_or_none(x.timed.reverse_share) if x.timed else None,
                               "min_icr_distance_m": finite_or_none(x.score.min_icr_distance_m) if x.score else None,
                               "length_m": finite_or_none(x.score.length_m) if x.score else None,
                               "duration_s": finite_or_none(x.duration_s)}
                              for x in leg.candidates],
        "planning_time_s": round(leg.planning_time_s, 3),
        "planning_time_breakdown_s": {k: round(v, 3) for k, v in leg.timings_s.items()},
        "sampling_cut_by_clock": bool(leg.sampling_cut_by_clock),
        "raw_candidates": int(leg.raw_candidates),
    }


def survey_report(plan) -> dict:
    """report.json: the provenance, the field, the settings, the robot, the totals and every leg.

    Parameters
    ----------
    plan : SurveyPlan
        The plan.

    Returns
    -------
    dict
        Plain values (finite numbers or None).
    """
    legs = [leg_report(leg, plan.field) for leg in plan.legs]
    kmax = [leg["max_kappa"] for leg in legs if leg["max_kappa"] is not None]
    cruise = [leg["cruise_max_kappa"] for leg in legs if leg["cruise_max_kappa"] is not None]
    dist = sum(leg["distance_m"] or 0.0 for leg in legs)
    rev = sum(leg["reverse_m"] or 0.0 for leg in legs)
    icr = [leg["min_icr_distance_m"] for leg in legs if leg["min_icr_distance_m"] is not None]
    return {
        "provenance": dict(plan.provenance),
        "field": plan.field.name, "epsg": plan.field.epsg,
        "origin_utm": [float(plan.field.origin_utm[0]), float(plan.field.origin_utm[1])],
        "order": list(plan.order), "turned": list(plan.turned),
        "status": plan.status, "kappa_limit": plan.config.kappa_limit,
        "kappa_limit_source": plan.config.kappa_source, "steering_pair": plan.config.controller.steering_pair,
        "d_min_m": plan.config.d_min_m, "config": {k: (list(v) if isinstance(v, tuple) else v)
                                                   for k, v in plan.config.as_dict().items()},
        "robot": plan.robot.as_dict(),
        "totals": {"legs": len(legs), "planned": sum(leg["status"] == "planned" for leg in legs),
                   "failed": sum(leg["status"] != "planned" for leg in legs),
                   "length_m": round(plan.total_length_m, 3),
                   "duration_s": round(plan.total_duration_s, 3),
                   "max_kappa": max(kmax) if kmax else None,
                   "cruise_max_kappa": max(cruise) if cruise else None,
                   "min_icr_distance_m": min(icr) if icr else None,
                   "distance_m": round(dist, 3), "reverse_m": round(rev, 3),
                   "reverse_share": round(rev / dist, 4) if dist > 0 else 0.0,
                   "planning_time_s": round(plan.planning_time_s, 3)},
        "legs": legs,
    }


def leg_starts(plan) -> list:
    """When each planned leg starts on the survey's clock: the legs before it, each followed by
    its end waypoint's dwell.

    Parameters
    ----------
    plan : SurveyPlan
        The plan.

    Returns
    -------
    list of (LegPlan, float)
        The planned legs in driving order with their start times, s.
    """
    dwell = {w.id: w.dwell_s for w in plan.field.waypoints}
    out, t0 = [], 0.0
    for leg in plan.legs:
        if leg.trajectory is None:
            continue
        out.append((leg, t0))
        t0 += leg.trajectory.duration_s + dwell.get(leg.to_id, 0.0)
    return out


def trajectory_table(plan, dt_s: float = 0.1) -> np.ndarray:
    """The planned legs on one clock: a row every ``dt_s`` from 0 (t = k dt_s, no step longer or
    shorter, no time written twice), legs one after another; through a waypoint's dwell the
    leg's last state is held (at rest, direction 0), and the last row is the first step at or
    after the end of the last leg (its end state). The speed is signed: negative where the
    robot drives in reverse; ``direction`` is +1 forward, -1 reverse, 0 at rest
    (:func:`fieldplan.planner.timed_score.travel_direction`); theta is wrapped to [-pi, pi);
    kappa is NaN below the engagement speed and the ICR distance inf where there is no ICR
    (straight motion).

    Parameters
    ----------
    plan : SurveyPlan
        The plan.
    dt_s : float, optional
        The step, s.

    Returns
    -------
    numpy.ndarray, shape (K, len(COLUMNS))
    """
    return np.concatenate([np.empty((0, len(COLUMNS))), *trajectory_blocks(plan, dt_s)])


def trajectory_blocks(plan, dt_s: float = 0.1):
    """The rows of :func:`trajectory_table` a leg at a time (each leg's trajectory sampled
    once, the legs one after another: what a long survey holds at a time).

    Parameters
    ----------
    plan : SurveyPlan
        The plan.
    dt_s : float, optional
        The step, s.

    Yields
    ------
    numpy.ndarray, shape (K_leg, len(COLUMNS))
        The rows of each leg that has any, in the order of the table.
    """
    timed = leg_starts(plan)
    if not timed:
        return
    legs, starts = [leg for leg, _ in timed], [t for _, t in timed]
    end = starts[-1] + legs[-1].trajectory.duration_s
    t_all = np.arange(int(np.ceil(end / dt_s - 1e-9)) + 1) * dt_s
    which = np.searchsorted(np.asarray(starts), t_all + 1e-9 * dt_s, side="right") - 1
    for k, leg in enumerate(legs):
        t = t_all[which == k]
        if not len(t):
            continue
        traj = leg.trajectory
        smp = traj.sample(np.clip(t - starts[k], 0.0, traj.duration_s))
        ll = plan.field.to_lonlat(smp["pose"][:, :2])
        bearing = plan.field.bearing_from_heading(smp["pose"][:, 2], smp["pose"][:, :2])
        way = travel_direction(smp["twist"], smp["v"])
        yield np.column_stack([
            t, np.full(len(t), leg.index), smp["pose"][:, 0], smp["pose"][:, 1], ll[:, 0], ll[:, 1],
            wrap_mpi_pi(smp["pose"][:, 2]), bearing, np.where(way < 0, -smp["v"], smp["v"]), way, smp["omega"],
            smp["beta"], smp["wheel_speed"],
            np.where(smp["v"] > plan.config.controller.engagement_speed_m_s, smp["kappa"], np.nan),
            smp["icr_distance_m"]])


#: How trajectory.csv writes each column: fixed decimals fit for the unit (time to the
#: millisecond, metres to the millimetre, angles to 1e-6 rad, degrees of lon/lat to 1e-9, speeds
#: to 0.1 mm/s); an empty cell for kappa below the engagement speed and for the ICR distance of
#: straight motion (no ICR).
CSV_COLUMNS = tuple(Column(c, {"t_s": ".3f", "leg": "d", "x_m": ".3f", "y_m": ".3f", "lon_deg": ".9f",
                               "lat_deg": ".9f", "heading_deg": ".6f", "v_m_s": ".4f", "kappa": ".4f",
                               "icr_distance_m": ".3f", "direction": "d"}.get(c, ".6f"),
                           DIRECTIONS if c == "direction" else None)
                    for c in COLUMNS)


def table_csv(table: np.ndarray) -> str:
    """trajectory.csv: a header of COLUMNS, then the rows of :func:`trajectory_table` (kappa
    empty below the engagement speed).

    Parameters
    ----------
    table : numpy.ndarray, shape (K, len(COLUMNS))
        The rows.

    Returns
    -------
    str
    """
    return csv_text(CSV_COLUMNS, table)


def write_trajectory_csv(plan, fh, dt_s: float = 0.1) -> None:
    """trajectory.csv (:func:`table_csv` of :func:`trajectory_table`) written into a binary file
    a leg at a time (:func:`trajectory_blocks`), the same bytes without the whole table in
    memory.

    Parameters
    ----------
    plan : SurveyPlan
        The plan.
    fh : binary file
        Where to write.
    dt_s : float, optional
        The step, s.
    """
    fh.write(csv_text(CSV_COLUMNS, ()).encode("utf-8"))
    for block in trajectory_blocks(plan, dt_s):
        fh.write(csv_text(CSV_COLUMNS, block, header=False).encode("utf-8"))


def plan_table(plan) -> str:
    """The plan for a person at a terminal: a line per leg (status, length, time, the largest
    kappa on the timed trajectory and the path's at the cruise speed, least ICR distance, share
    driven in reverse, candidates accepted of all), the reason of a failed leg under it, and
    the totals.

    Parameters
    ----------
    plan : SurveyPlan
        The plan.

    Returns
    -------
    str
        The lines, without a final newline.
    """
    w = max([6] + [len(str(x)) for leg in plan.legs for x in (leg.from_id, leg.to_id)])
    lines = [f"{'leg':>3s}  {'from':>{w}s} {'to':>{w}s}  {'status':8s} {'length m':>9s} {'time s':>7s} "
             f"{'max kappa':>9s} {'cruise k':>8s} {'ICR m':>6s} {'rev %':>5s}  {'cands':>5s}"]
    for leg in plan.legs:
        c = leg.counts()
        n = len(leg.candidates)
        cell = lambda v, width, fmt: (f"{v:{width}{fmt}}" if v is not None and math.isfinite(v) else
                                      f"{'none' if v == math.inf else '-':>{width}s}")
        ic = leg.min_icr_distance_m
        rev = None if leg.reverse_share is None else 100 * leg.reverse_share
        lines.append(f"{leg.index:3d}  {leg.from_id:>{w}s} {leg.to_id:>{w}s}  {leg.status:8s} "
                     f"{cell(leg.length_m, 9, '.1f')} {cell(leg.duration_s, 7, '.1f')} "
                     f"{cell(leg.max_kappa, 9, '.2f')} {cell(leg.cruise_kappa, 8, '.2f')} {cell(ic, 6, '.2f')} "
                     f"{cell(rev, 5, '.0f')}  {c['accepted']:>2d}/{n:<2d}")
        if not leg.success:
            lines.append(f"     {leg.reason}")
    if plan.turned:
        lines.append(f"taken the other way round (faster): {', '.join(plan.turned)}")
    cut = [str(leg.index) for leg in plan.legs if leg.sampling_cut_by_clock]
    if cut:
        lines.append(f"sampling of leg {', '.join(cut)} was cut by the {plan.config.time_budget_s:g} s budget: "
                     "another run may plan it differently (raise --time-budget for a reproducible plan)")
    dist = sum(leg.chosen.timed.distance_m for leg in plan.legs if leg.chosen is not None and leg.chosen.timed)
    rev = sum(leg.reverse_m or 0.0 for leg in plan.legs)
    lines.append(f"total: {sum(leg.success for leg in plan.legs)}/{len(plan.legs)} legs, "
                 f"{plan.total_length_m:.0f} m ({100 * rev / dist if dist > 0 else 0:.0f} % in reverse), "
                 f"{plan.total_duration_s / 60:.1f} min driving, "
                 f"kappa limit {plan.config.kappa_limit:.1f}, planned in {plan.planning_time_s:.1f} s")
    return "\n".join(lines)


#: The columns of tracking.csv (fieldplan simulate): every tenth control step of each leg.
TRACKING_COLUMNS = (Column("leg", "d"), Column("t_s", ".2f"), Column("x_m", ".4f"), Column("y_m", ".4f"),
                    Column("theta_rad", ".5f"), Column("x_ref_m", ".4f"), Column("y_ref_m", ".4f"),
                    Column("theta_ref_rad", ".5f"), Column("error_m", ".4f"), Column("kappa", ".4g"),
                    Column("status", "s"))


def tracking_csv(runs, every: int = 10) -> str:
    """tracking.csv of closed-loop runs, a row every ``every`` control steps.

    Parameters
    ----------
    runs : sequence of (int, SimResult)
        Each leg's index and run.
    every : int, optional
        Control steps between rows (default 10).

    Returns
    -------
    str
    """
    rows = []
    for i, res in runs:
        e = np.hypot(res.error[:, 0], res.error[:, 1])
        for k in range(0, len(res.t), every):
            rows.append((i, res.t[k], *res.pose[k], *res.reference[k], e[k], res.kappa[k], res.status))
    return csv_text(TRACKING_COLUMNS, rows)


def field_check(source, completion, notes, robot) -> tuple[list, list]:
    """What ``fieldplan check`` says of one field of a file: its format, area, zone, rows,
    obstacles, start, waypoints with their true bearings, the points that could not be
    placed, every note of reading and completing it, and the problems that keep it from being
    planned (a waypoint where the robot cannot stand, too few waypoints).

    Parameters
    ----------
    source : FieldSource
        The field as the file gives it (fieldplan.fields.read_fields).
    completion : Completion
        It loaded and completed (fieldplan.fields.complete_field).
    notes : sequence of str
        What reading and completing it said.
    robot : RobotParams
        The robot whose footprint must fit at every waypoint.

    Returns
    -------
    lines : list of str
        The text, a line each.
    problems : list of str
        The problems (also in ``lines``).
    """
    from .config import PlanConfig
    from .leg import pose_problem
    from .results import PlanError
    from .survey import survey_waypoints
    from .tour import waypoint_pose
    f, comp = completion.field, completion
    bearing = lambda w: float(f.bearing_from_heading(w.heading_rad, [w.xy])[0])
    lines = [f"field {f.name} ({source.format}): {f.area_ha:.2f} ha"
             + (f" (the file states {source.stated_area_m2 / 1e4:.2f} ha)" if source.stated_area_m2 else "")
             + f", UTM EPSG:{f.epsg}, local origin E {f.origin_utm[0]:.0f} N {f.origin_utm[1]:.0f}"]
    widths = sorted({r.width_m for r in f.rows})
    lines.append(f"rows: {len(f.rows)}" + (f" (crop band {', '.join(f'{w:g}' for w in widths)} m)" if f.rows else "")
                 + (f", generated at {comp.row_angle_deg:.1f} deg from {comp.row_angle_source}"
                    if comp.rows_generated else ""))
    if f.guidance:
        lines.append(f"guidance lines: {len(f.guidance)}")
    lines.append(f"obstacles: {len(f.obstacles)}; headland {f.headland_m:g} m, clearance {f.clearance_m:g} m")
    if f.start is not None:
        lines.append(f"start: {bearing(f.start):.1f} deg at x {f.start.xy[0]:.1f}, y {f.start.xy[1]:.1f} m")
    gen = f" generated by {comp.waypoint_spec}" if comp.waypoints_generated else ""
    lines.append(f"waypoints: {len(f.waypoints)}{gen}: " + ", ".join(
        w.id + ("" if w.heading_rad is None else f" ({bearing(w):.1f} deg)") for w in f.waypoints))
    lines += [f"rejected point: {r.message} ({r.reason.value})" for r in comp.rejected]
    lines += [f"note: {n}" for n in notes]
    problems = []
    for w in ([f.start] if f.start is not None else []) + list(f.waypoints):
        why = pose_problem(f, robot, waypoint_pose(w))
        if why:
            problems.append(f"waypoint {w.id!r}: the robot cannot stand there: {why}")
    try:
        survey_waypoints(f, PlanConfig())
    except PlanError as exc:
        problems.append(str(exc))
    return lines + [f"problem: {p}" for p in problems], problems


def farm_table(planned, skipped) -> tuple[str, list]:
    """The summary of planning every field of a file (``fieldplan plan --all-fields``).

    Parameters
    ----------
    planned : sequence of (str, Field, SurveyPlan, str)
        Each planned field's "index:name", field, plan and output folder.
    skipped : sequence of (int, str, str)
        Each field not planned: index, name, why.

    Returns
    -------
    text : str
        A line per field.
    summary : list of dict
        The same as data (summary.json), by index.
    """
    lines = [f"{'field':>5s}  {'name':24s} {'ha':>7s} {'legs':>7s} {'length m':>9s} {'time min':>8s} "
             f"{'max kappa':>9s}  folder"]
    summary = []
    for name, f, plan, folder in planned:
        idx, nm = name.split(":", 1)
        ok = sum(leg.success for leg in plan.legs)
        mk = [leg.max_kappa for leg in plan.legs if leg.max_kappa]
        lines.append(f"{idx:>5s}  {nm[:24]:24s} {f.area_ha:7.2f} {ok:>3d}/{len(plan.legs):<3d} "
                     f"{plan.total_length_m:9.0f} {plan.total_duration_s / 60:8.1f} "
                     f"{max(mk) if mk else float('nan'):9.2f}  {os.path.basename(folder)}")
        summary.append({"index": int(idx), "name": nm, "area_ha": round(f.area_ha, 4), "status": plan.status,
                        "legs": len(plan.legs), "planned": ok, "length_m": round(plan.total_length_m, 3),
                        "duration_s": round(plan.total_duration_s, 3), "max_kappa": max(mk) if mk else None,
                        "folder": os.path.basename(folder)})
    for idx, nm, why in skipped:
        lines.append(f"{idx:>5d}  {nm[:24]:24s} not planned: {why}")
        summary.append({"index": idx, "name": nm, "status": "skipped", "reason": why})
    return "\n".join(lines), sorted(summary, key=lambda r: r["index"])
