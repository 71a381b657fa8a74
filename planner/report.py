"""A survey plan as data: the report (JSON-ready dict) and the sampled trajectory table."""

from __future__ import annotations

import math

import numpy as np

#: Columns of the trajectory table with their units (name_unit).
COLUMNS = ("t_s", "leg", "x_m", "y_m", "lon_deg", "lat_deg", "theta_rad", "heading_deg", "v_m_s", "omega_rad_s",
           "beta1_rad", "beta2_rad", "beta3_rad", "beta4_rad",
           "phi1_rad_s", "phi2_rad_s", "phi3_rad_s", "phi4_rad_s", "kappa", "icr_distance_m")


def _num(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def leg_report(leg) -> dict:
    c = leg.chosen
    sc = c.score if c is not None else None
    return {
        "leg": leg.index, "from": leg.from_id, "to": leg.to_id, "status": leg.status,
        "reason": leg.reason,
        "length_m": _num(leg.length_m), "duration_s": _num(leg.duration_s),
        "max_kappa": _num(sc.max_kappa) if sc else None,
        "max_kappa_at_m": _num(sc.max_kappa_at_m) if sc else None,
        "max_kappa_xy_m": list(sc.max_kappa_xy) if sc else None,
        "min_icr_distance_m": _num(sc.min_icr_distance_m) if sc else None,
        "min_icr_at_m": _num(sc.min_icr_at_m) if sc else None,
        "min_wheel_clearance_m": _num(sc.min_wheel_clearance_m) if sc else None,
        "min_body_clearance_m": _num(sc.min_body_clearance_m) if sc else None,
        "family": c.family if c is not None else None,
        "candidates": leg.counts(),
        "candidate_details": [{"family": x.family, "route": x.route, "verdict": x.verdict,
                               "reasons": [r.as_dict() for r in x.reasons],
                               "max_kappa": _num(x.score.max_kappa) if x.score else None,
                               "min_icr_distance_m": _num(x.score.min_icr_distance_m) if x.score else None,
                               "length_m": _num(x.score.length_m) if x.score else None,
                               "duration_s": _num(x.trajectory.duration_s) if x.trajectory else None}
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
            np.minimum(smp["icr_distance"], 1e6)]))
        t0 += traj.duration_s + dwell.get(leg.to_id, 0.0)
    return np.concatenate(rows) if rows else np.empty((0, len(COLUMNS)))


def table_csv(table: np.ndarray) -> str:
    """CSV text: a header of COLUMNS, then rows (kappa empty below the engagement speed)."""
    lines = [",".join(COLUMNS)]
    for r in table:
        cells = []
        for j, v in enumerate(r):
            if j == 1:
                cells.append(str(int(v)))
            elif not np.isfinite(v):
                cells.append("")
            elif COLUMNS[j] in ("lon_deg", "lat_deg"):
                cells.append(f"{v:.9f}")
            else:
                cells.append(f"{v:.6g}")
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"
