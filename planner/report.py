"""A survey plan as data: the report (JSON-ready dict) and the sampled trajectory table."""

from __future__ import annotations


import os

import numpy as np

from fieldplan.outputs import Column, csv_text, finite_or_none

#: Columns of the trajectory table with their units (name_unit).
COLUMNS = ("t_s", "leg", "x_m", "y_m", "lon_deg", "lat_deg", "theta_rad", "heading_deg", "v_m_s", "omega_rad_s",
           "beta1_rad", "beta2_rad", "beta3_rad", "beta4_rad",
           "phi1_rad_s", "phi2_rad_s", "phi3_rad_s", "phi4_rad_s", "kappa", "icr_distance_m")


def leg_report(leg) -> dict:
    c = leg.chosen
    sc = c.score if c is not None else None
    return {
        "leg": leg.index, "from": leg.from_id, "to": leg.to_id, "status": leg.status,
        "reason": leg.reason,
        "length_m": finite_or_none(leg.length_m), "duration_s": finite_or_none(leg.duration_s),
        "max_kappa": finite_or_none(sc.max_kappa) if sc else None,
        "max_kappa_at_m": finite_or_none(sc.max_kappa_at_m) if sc else None,
        "max_kappa_xy_m": list(sc.max_kappa_xy) if sc else None,
        "min_icr_distance_m": finite_or_none(sc.min_icr_distance_m) if sc else None,
        "min_icr_at_m": finite_or_none(sc.min_icr_at_m) if sc else None,
        "min_wheel_clearance_m": finite_or_none(sc.min_wheel_clearance_m) if sc else None,
        "min_body_clearance_m": finite_or_none(sc.min_body_clearance_m) if sc else None,
        "family": c.family if c is not None else None,
        "candidates": leg.counts(),
        "candidate_details": [{"family": x.family, "route": x.route, "verdict": x.verdict,
                               "reasons": [r.as_dict() for r in x.reasons],
                               "max_kappa": finite_or_none(x.score.max_kappa) if x.score else None,
                               "min_icr_distance_m": finite_or_none(x.score.min_icr_distance_m) if x.score else None,
                               "length_m": finite_or_none(x.score.length_m) if x.score else None,
                               "duration_s": finite_or_none(x.trajectory.duration_s) if x.trajectory else None}
                              for x in leg.candidates],
        "planning_time_s": round(leg.planning_time_s, 3),
        "planning_time_breakdown_s": {k: round(v, 3) for k, v in leg.timings_s.items()},
        "sampling_cut_by_clock": bool(leg.sampling_cut_by_clock),
        "raw_candidates": int(leg.raw_candidates),
    }


def survey_report(plan) -> dict:
    legs = [leg_report(leg) for leg in plan.legs]
    kmax = [leg["max_kappa"] for leg in legs if leg["max_kappa"] is not None]
    icr = [leg["min_icr_distance_m"] for leg in legs if leg["min_icr_distance_m"] is not None]
    return {
        "provenance": dict(plan.provenance),
        "field": plan.field.name, "epsg": plan.field.epsg,
        "origin_utm": [float(plan.field.origin_utm[0]), float(plan.field.origin_utm[1])],
        "order": list(plan.order),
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
                   "min_icr_distance_m": min(icr) if icr else None,
                   "planning_time_s": round(plan.planning_time_s, 3)},
        "legs": legs,
    }


def trajectory_table(plan, dt_s: float = 0.1) -> np.ndarray:
    """The planned legs sampled every dt_s, legs one after another (dwell at waypoints
    included as time at rest): array (K, len(COLUMNS))."""
    rows = []
    t0 = 0.0
    dwell = {w.id: w.dwell_s for w in plan.field.waypoints}
    for leg in plan.legs:
        if leg.trajectory is None:
            continue
        traj = leg.trajectory
        t = np.arange(0.0, traj.duration_s, dt_s)
        t = np.append(t, traj.duration_s)
        smp = traj.sample(t)
        ll = plan.field.to_lonlat(smp["pose"][:, :2])
        bearing = plan.field.bearing_from_heading(smp["pose"][:, 2], smp["pose"][:, :2])
        rows.append(np.column_stack([
            t0 + t, np.full(len(t), leg.index), smp["pose"][:, 0], smp["pose"][:, 1], ll[:, 0], ll[:, 1],
            smp["pose"][:, 2], bearing, smp["v"], smp["omega"], smp["beta"], smp["wheel_speed"],
            np.where(smp["v"] > plan.config.controller.engagement_speed_m_s, smp["kappa"], np.nan),
            np.minimum(smp["icr_distance_m"], 1e6)]))
        t0 += traj.duration_s + dwell.get(leg.to_id, 0.0)
    return np.concatenate(rows) if rows else np.empty((0, len(COLUMNS)))


#: How trajectory.csv writes each column.
CSV_COLUMNS = tuple(Column(c, "d" if c == "leg" else ".9f" if c in ("lon_deg", "lat_deg") else ".6g")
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


def plan_table(plan) -> str:
    """The plan for a person at a terminal: a line per leg (status, length, time, max kappa,
    least ICR distance, candidates accepted of all), the reason of a failed leg under it, and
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
    lines = [f"{'leg':>3s}  {'from':>6s} {'to':>6s}  {'status':8s} {'length m':>9s} {'time s':>7s} "
             f"{'max kappa':>9s} {'ICR m':>6s}  {'cands':>5s}"]
    for leg in plan.legs:
        c = leg.counts()
        n = sum(c.values())
        ln = f"{leg.length_m:9.1f}" if leg.length_m else f"{'-':>9s}"
        du = f"{leg.duration_s:7.1f}" if leg.duration_s else f"{'-':>7s}"
        mk = f"{leg.max_kappa:9.2f}" if leg.max_kappa else f"{'-':>9s}"
        ic = f"{min(leg.min_icr_distance_m, 999):6.2f}" if leg.min_icr_distance_m else f"{'-':>6s}"
        lines.append(f"{leg.index:3d}  {leg.from_id:>6s} {leg.to_id:>6s}  {leg.status:8s} {ln} {du} {mk} {ic}  "
                     f"{c['accepted']:>2d}/{n:<2d}")
        if not leg.success:
            lines.append(f"     {leg.reason}")
    cut = [str(leg.index) for leg in plan.legs if leg.sampling_cut_by_clock]
    if cut:
        lines.append(f"sampling of leg {', '.join(cut)} was cut by the {plan.config.time_budget_s:g} s budget: "
                     "another run may plan it differently (raise --time-budget for a reproducible plan)")
    lines.append(f"total: {sum(leg.success for leg in plan.legs)}/{len(plan.legs)} legs, "
                 f"{plan.total_length_m:.0f} m, {plan.total_duration_s / 60:.1f} min driving, "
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
