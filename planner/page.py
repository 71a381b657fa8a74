"""plan.html: the whole plan on one page that a browser opens from disk with no network.

The page is a small hand-written SVG viewer (``plan_page.html`` beside this module) over a JSON
of the plan embedded in it: no script, style, font or tile is fetched (its Content-Security-Policy
forbids it), so it opens on a laptop in the field. It shows the field, its rows and obstacles,
the waypoints with their headings, every leg coloured by its largest kappa with arrows of the
direction of travel (dashed where driven in reverse), every rejected candidate (hover: its
reasons with lon/lat; a red cross at its worst point), a leg table that highlights its leg on
the map, and kappa and the ICR-to-wheel distance along the selected leg.

Straight motion has no ICR: the ICR distance is null in the page's data and a gap in its plot,
as in every other output.
"""

from __future__ import annotations

from importlib import resources

import numpy as np

from fieldplan.outputs import dumps_json, finite_or_none

from .plots import ICR_STRAIGHT_M, direction_arrows, turning_icr
from .report import lonlat_of, survey_report
from .timed_score import travel_direction
from .verdicts import Verdict

#: Samples along a leg's timed trajectory for its line and its plots.
SAMPLES_PER_LEG = 400
#: Points of a rejected candidate's drawn path.
POINTS_PER_CANDIDATE = 200
#: Decimal places of drawn local metres (1 cm).
DRAWN_DECIMALS = 2


def _xy(a) -> list:
    return np.round(np.asarray(a, dtype=float), DRAWN_DECIMALS).tolist()


def _nulls(a, decimals: int) -> list:
    """Finite values rounded, the rest (no ICR, kappa at rest) None."""
    a = np.asarray(a, dtype=float)
    return [round(float(v), decimals) if np.isfinite(v) else None for v in a]


def _rings(poly) -> list:
    return [_xy(np.asarray(poly.exterior.coords)[:, :2])] + [_xy(np.asarray(h.coords)[:, :2]) for h in poly.interiors]


def _polygons(geom) -> list:
    return [_rings(g) for g in getattr(geom, "geoms", [geom])]


def _leg_samples(leg, engagement_m_s: float) -> dict | None:
    traj = leg.trajectory
    if traj is None:
        return None
    smp = traj.sample(np.linspace(0.0, traj.duration_s, SAMPLES_PER_LEG))
    way = travel_direction(smp["twist"], smp["v"])
    kappa = np.where(smp["v"] > engagement_m_s, smp["kappa"], np.nan)
    return {"x_m": _xy(smp["pose"][:, 0]), "y_m": _xy(smp["pose"][:, 1]), "s_m": _nulls(smp["s"], 3),
            "kappa": _nulls(kappa, 4), "icr_distance_m": _nulls(turning_icr(smp["icr_distance_m"]), 3),
            "direction": way.astype(int).tolist()}, smp, way


def page_data(plan) -> dict:
    """What plan.html draws, as plain values: the report's figures and the geometry in local
    metres (the field's origin is in ``field.origin_utm``).

    Parameters
    ----------
    plan : SurveyPlan
        The plan.

    Returns
    -------
    dict
        ``field`` (name, epsg, origin_utm, bounds, boundary and obstacles as lists of rings,
        rows as segments), ``waypoints``, ``legs`` (the report's legs with ``samples`` along the
        timed trajectory and ``arrows``), ``rejected`` (every rejected candidate with a path:
        leg, candidate number, family, reasons with lon/lat, ``path`` and ``worst``), ``totals``,
        ``status``, ``kappa_limit``, ``kappa_source``, ``d_min_m``, ``icr_straight_m`` (ICR
        distances beyond it are left out of the samples: straight driving) and ``provenance``.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10), workers=1)
    >>> d = page_data(plan)
    >>> len(d["legs"]), str(d["legs"][0]["status"]), len(d["legs"][0]["samples"]["x_m"])
    (2, 'planned', 400)
    """
    f = plan.field
    rep = survey_report(plan)
    engage = plan.config.controller.engagement_speed_m_s
    legs = []
    for leg, row in zip(plan.legs, rep["legs"]):
        row = {k: v for k, v in row.items() if k != "candidate_details"} | {"n_candidates": len(leg.candidates)}
        got = _leg_samples(leg, engage)
        row["samples"], row["arrows"] = None, []
        if got is not None:
            row["samples"], smp, way = got
            at, u = direction_arrows(smp)
            row["arrows"] = [[*_xy(smp["pose"][i, :2]), round(float(a), 4), round(float(b), 4), int(way[i])]
                             for i, (a, b) in zip(at, u)]
        legs.append(row)
    rejected = []
    for leg, row in zip(plan.legs, rep["legs"]):
        for j, (c, cd) in enumerate(zip(leg.candidates, row["candidate_details"])):
            if c.verdict is not Verdict.REJECTED or not c.smoothed:
                continue
            xy = c.path_xy
            keep = np.unique(np.linspace(0, len(xy) - 1, min(len(xy), POINTS_PER_CANDIDATE)).round().astype(int))
            w = c.worst_xy
            rejected.append({"leg": int(leg.index), "candidate": j, "family": c.family, "reasons": cd["reasons"],
                             "path": _xy(xy[keep]),
                             "worst": None if w is None else {"x_m": round(float(w[0]), 3), "y_m": round(float(w[1]), 3),
                                                              "lonlat_deg": lonlat_of(f, w)}})
    points = ([f.start] if f.start is not None else []) + list(f.waypoints)
    waypoints = []
    for k, w in enumerate(points):
        lon, lat = lonlat_of(f, w.xy)
        hdg = None if w.heading_rad is None else \
            round(float(f.bearing_from_heading(w.heading_rad, np.array([w.xy]))[0]), 3)
        waypoints.append({"id": str(w.id), "kind": "start" if k == 0 and f.start is not None else "waypoint",
                          "x_m": round(float(w.xy[0]), 3), "y_m": round(float(w.xy[1]), 3),
                          "lon_deg": lon, "lat_deg": lat,
                          "heading_rad": finite_or_none(w.heading_rad), "hdg_deg": hdg,
                          "dwell_s": float(w.dwell_s)})
    rows = [_xy(np.asarray(r.line.coords)[[0, -1], :2].ravel()) for r in f.rows]
    return {"field": {"name": str(f.name), "epsg": f.epsg, "origin_utm": [float(v) for v in f.origin_utm],
                      "bounds": _xy(f.boundary.bounds), "boundary": _polygons(f.boundary),
                      "obstacles": [_rings(ob) for ob in f.obstacles], "rows": rows},
            "waypoints": waypoints, "legs": legs, "rejected": rejected, "totals": rep["totals"],
            "status": rep["status"], "kappa_limit": rep["kappa_limit"], "kappa_source": rep["kappa_limit_source"],
            "d_min_m": rep["d_min_m"], "icr_straight_m": ICR_STRAIGHT_M, "provenance": rep["provenance"]}


def plan_html(plan) -> str:
    """plan.html: the page with the plan's data in it.

    Parameters
    ----------
    plan : SurveyPlan
        The plan.

    Returns
    -------
    str
        One self-contained HTML document.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10), workers=1)
    >>> page = plan_html(plan)
    >>> page.startswith("<!DOCTYPE html>"), "src=" in page or "href=" in page    # nothing loaded from elsewhere
    (True, False)
    """
    data = dumps_json(page_data(plan))
    data = data.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    page = resources.files(__package__).joinpath("plan_page.html").read_text(encoding="utf-8")
    title = str(plan.field.name).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return page.replace("__TITLE__", f"{title}: fieldplan plan").replace("__DATA__", data)
