"""trajectory.csv and the plan table: the numbers written are the plan's to the stated decimal
(time to the millisecond, metres to the millimetre, angles to 1e-6 rad, lon/lat to 1e-9
degrees), on one clock that steps by exactly 0.100 s however long the survey, with one spelling
of "no ICR"."""

import csv
import dataclasses
import io
import math
import re
from decimal import Decimal

import numpy as np
import pyproj
import pytest

from fieldplan import fields
from fieldplan.planner import report

#: Decimal places each column must have (the unit's fit).
DECIMALS = {"t_s": 3, "x_m": 3, "y_m": 3, "lon_deg": 9, "lat_deg": 9, "theta_rad": 6, "heading_deg": 6,
            "v_m_s": 4, "omega_rad_s": 6, "beta1_rad": 6, "beta4_rad": 6, "phi1_rad_s": 6, "kappa": 4,
            "icr_distance_m": 3}


@pytest.fixture(scope="module")
def plan(small_plan):
    return small_plan


def _rows(plan):
    """trajectory.csv as the command line writes it (a leg at a time), read back."""
    buf = io.BytesIO()
    report.write_trajectory_csv(plan, buf)
    return list(csv.DictReader(io.StringIO(buf.getvalue().decode("utf-8"))))


def test_trajectory_csv_written_a_leg_at_a_time_is_the_whole_table(plan):
    buf = io.BytesIO()
    report.write_trajectory_csv(plan, buf)
    table = report.trajectory_table(plan)
    assert buf.getvalue().decode("utf-8") == report.table_csv(table)
    assert len(table) == len(_rows(plan)) > 100 and set(table[:, 1]) == {leg.index for leg in plan.legs}


def _starts(plan):
    """Each leg's start on the survey's clock: the legs before it and their waypoints' dwell."""
    dwell = {w.id: w.dwell_s for w in plan.field.waypoints}
    out, t = [], 0.0
    for leg in plan.legs:
        out.append(t)
        t += leg.trajectory.duration_s + dwell.get(leg.to_id, 0.0)
    return out


def test_trajectory_csv_is_the_plan_to_the_stated_decimal(plan):
    rows = _rows(plan)
    for name, places in DECIMALS.items():
        pattern = re.compile(rf"^-?\d+\.\d{{{places}}}$")
        assert all(pattern.match(r[name]) for r in rows if r[name] != ""), name
    t = np.array([float(r["t_s"]) for r in rows])
    leg = np.array([int(r["leg"]) for r in rows])
    starts = _starts(plan)
    utm = pyproj.Transformer.from_crs(plan.field.epsg, 4326, always_xy=True)
    ox, oy = plan.field.origin_utm
    engage = plan.config.controller.engagement_speed_m_s
    for k, lg in enumerate(plan.legs):
        sel = leg == k
        local = np.clip(t[sel] - starts[k], 0.0, lg.trajectory.duration_s)
        smp = lg.trajectory.sample(local)
        got = {c: np.array([float(r[c]) if r[c] != "" else np.nan for r, s in zip(rows, sel) if s])
               for c in report.COLUMNS if c != "direction"}
        np.testing.assert_allclose(got["x_m"], smp["pose"][:, 0], rtol=0, atol=5e-4 + 1e-12)
        np.testing.assert_allclose(got["y_m"], smp["pose"][:, 1], rtol=0, atol=5e-4 + 1e-12)
        lon, lat = utm.transform(smp["pose"][:, 0] + ox, smp["pose"][:, 1] + oy)
        np.testing.assert_allclose(got["lon_deg"], lon, rtol=0, atol=5e-10 + 1e-12)
        np.testing.assert_allclose(got["lat_deg"], lat, rtol=0, atol=5e-10 + 1e-12)
        theta = got["theta_rad"]
        assert np.all((theta >= -math.pi - 5e-7) & (theta < math.pi + 5e-7))
        dth = np.angle(np.exp(1j * (theta - smp["pose"][:, 2])))
        assert np.abs(dth).max() <= 5e-7 + 1e-12
        np.testing.assert_allclose(got["beta1_rad"], smp["beta"][:, 0], rtol=0, atol=5e-7 + 1e-12)
        np.testing.assert_allclose(np.abs(got["v_m_s"]), smp["v"], rtol=0, atol=5e-5 + 1e-12)
        # kappa only above the engagement speed; no ICR (straight) is an empty cell
        assert np.array_equal(np.isnan(got["kappa"]), ~(smp["v"] > engage))
        assert np.array_equal(np.isnan(got["icr_distance_m"]), ~np.isfinite(smp["icr_distance_m"]))


def test_one_clock_with_no_time_written_twice(plan):
    rows = _rows(plan)
    t = [Decimal(r["t_s"]) for r in rows]
    assert t[0] == 0 and all(b - a == Decimal("0.100") for a, b in zip(t, t[1:]))
    end = _starts(plan)[-1] + plan.legs[-1].trajectory.duration_s
    assert float(t[-1]) >= end > float(t[-1]) - 0.1
    # the dwell between legs is held at rest, at the waypoint
    legs = [int(r["leg"]) for r in rows]
    first = legs.index(1)
    assert rows[first - 1]["direction"] == "rest" and float(rows[first - 1]["v_m_s"]) == 0.0


def test_a_survey_of_three_hours_still_steps_by_a_tenth_of_a_second(plan):
    long = dataclasses.replace(plan, legs=plan.legs * 90)           # 180 legs, dwells between
    rows = _rows(long)
    t = [Decimal(r["t_s"]) for r in rows]
    assert t[-1] > 10_000
    steps = {b - a for a, b in zip(t, t[1:])}
    assert steps == {Decimal("0.100")}
    x = [r["x_m"] for r in rows]
    assert all(re.match(r"^-?\d+\.\d{3}$", v) for v in x)


def test_the_table_says_none_where_there_is_no_icr(plan):
    straight = dataclasses.replace(plan.legs[0], chosen=dataclasses.replace(
        plan.legs[0].chosen, score=dataclasses.replace(plan.legs[0].chosen.score, min_icr_distance_m=math.inf)))
    text = report.plan_table(dataclasses.replace(plan, legs=(straight,) + plan.legs[1:]))
    line = text.splitlines()[1].split()
    assert line[8] == "none"


def test_every_plan_file_read_back_is_the_plan_in_memory(plan, tmp_path):
    """GeoJSON, GeoPackage, KML and report.json, read back by json, GDAL and ElementTree, give
    the plan's legs to 1e-9 degrees (pyproj from the plan's UTM zone and origin) and its
    figures as they are."""
    import json
    import xml.etree.ElementTree as ET
    import pyogrio.raw
    import shapely
    from fieldplan.outputs import dumps_json
    utm = pyproj.Transformer.from_crs(plan.field.epsg, 4326, always_xy=True)
    ox, oy = plan.field.origin_utm
    gj = json.loads(dumps_json(fields.plan_features(plan)))
    rep = json.loads(dumps_json(report.survey_report(plan)))
    (tmp_path / "plan.gpkg").write_bytes(fields.plan_gpkg(plan))
    (tmp_path / "plan.kml").write_text(fields.plan_kml(plan, plan.config.kappa_limit))
    _, _, gpkg_legs, _ = pyogrio.raw.read(tmp_path / "plan.gpkg", layer="legs")
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(tmp_path / "plan.kml").getroot()
    folder = next(f for f in root.iter("{%s}Folder" % ns["k"]) if f.find("k:name", ns).text == "legs")
    kml_legs = [np.array([[float(v) for v in p.split(",")] for p in ls.find("k:coordinates", ns).text.split()])
                for ls in folder.iter("{%s}LineString" % ns["k"])]
    gj_legs = [np.asarray(f["geometry"]["coordinates"]) for f in gj["features"] if f["properties"]["kind"] == "leg"]
    assert len(gj_legs) == len(gpkg_legs) == len(kml_legs) == len(plan.legs)
    for k, leg in enumerate(plan.legs):
        truth = np.column_stack(utm.transform(leg.path_xy[:, 0] + ox, leg.path_xy[:, 1] + oy))
        for got in (gj_legs[k], np.asarray(shapely.from_wkb(gpkg_legs[k]).coords), kml_legs[k]):
            np.testing.assert_allclose(got[:, :2], truth, rtol=0, atol=5e-10 + 1e-12)
        r = rep["legs"][k]
        assert r["length_m"] == leg.length_m and r["duration_s"] == leg.duration_s
        assert r["max_kappa"] == leg.max_kappa and r["cruise_max_kappa"] == leg.cruise_kappa
        assert r["reverse_share"] == leg.reverse_share
    for w, f in zip(plan.field.waypoints, [f for f in gj["features"] if f["properties"]["kind"] == "waypoint"]):
        np.testing.assert_allclose(f["geometry"]["coordinates"], utm.transform(w.xy[0] + ox, w.xy[1] + oy),
                                   rtol=0, atol=5e-10 + 1e-12)
