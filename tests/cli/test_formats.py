"""The files people have in, and plans out to GIS and ROS 2, end to end in subprocesses: a bare
ISOXML boundary planned with generated rows and points, a farm file with two fields, a start
and a return leg, the GeoPackage and KML read back by GDAL, the ROS 2 bag read back by
rosbags and compared with trajectory.csv."""

import csv
import json
import math
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely

from fieldplan import fields
ROOT = Path(__file__).resolve().parents[2]
ISOXML = ROOT / "tests" / "data" / "isoxml"


def run(*args, cwd=None):
    return subprocess.run([sys.executable, str(ROOT / "cli.py"), *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


def read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def start_return(tmp_path_factory):
    """The small example from a start in its southern headland, back to it, with a bag."""
    tmp = tmp_path_factory.mktemp("start")
    src = tmp / "small.geojson"
    shutil.copy(fields.example_path("small"), src)
    f = quiet(fields.load_field, src)
    minx, miny, maxx, maxy = f.boundary.bounds
    xy = np.array([[0.5 * (minx + maxx), miny + 2.5]])
    lon, lat = f.to_lonlat(xy)[0]
    bearing = float(f.bearing_from_heading(0.0, xy)[0])          # heading grid East, along the edge
    out = tmp / "out"
    proc = run("plan", src, "--start", f"{lon:.9f},{lat:.9f},{bearing:.6f}", "--return", "--ros",
               "--time-budget", "15", "-o", out)
    return f, xy[0], out, proc


def test_a_start_and_a_return_leg(start_return):
    f, xy, out, proc = start_return
    assert proc.returncode == 0, proc.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["order"][0] == "start" and rep["order"][-1] == "start"
    legs = rep["legs"]
    assert legs[0]["from"] == "start" and legs[-1]["to"] == "start"
    assert len(legs) == len(f.waypoints) + 1
    rows = read_csv(out / "trajectory.csv")
    first, last = rows[0], rows[-1]
    for r in (first, last):
        assert math.hypot(float(r["x_m"]) - xy[0], float(r["y_m"]) - xy[1]) < 0.01
        assert abs(math.remainder(float(r["theta_rad"]), 2 * math.pi)) < 1e-3


def _bag(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        assert all(c.ext.serialization_format == "cdr" for c in reader.connections)
        msgs = {c.topic: [] for c in reader.connections}
        for conn, t_ns, raw in reader.messages():
            msgs[conn.topic].append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return msgs


def _seconds(d):
    return d.sec + 1e-9 * d.nanosec


def test_ros2_bag_holds_the_trajectories_the_csv_gives(start_return):
    """Read back with rosbags: per leg a MultiDOFJointTrajectory of the base and a JointTrajectory
    of the wheels that agree with trajectory.csv (interpolated at their times), whose velocities
    are the finite differences of their positions; /tf_static utm -> map offered transient-local;
    the dwell of the field file in the schedule."""
    from ruamel.yaml import YAML
    f, _, out, _ = start_return
    rep = json.loads((out / "report.json").read_text())
    rows = read_csv(out / "trajectory.csv")
    col = {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0] if k != "direction"}
    msgs = _bag(out / "ros2_bag")
    (tf,) = [m for _, m in msgs["/tf_static"]]
    tr = tf.transforms[0]
    assert tr.header.frame_id == "utm" and tr.child_frame_id == "map"
    assert (tr.transform.translation.x, tr.transform.translation.y) == tuple(rep["origin_utm"])
    meta = YAML(typ="safe").load((out / "ros2_bag" / "metadata.yaml").read_text())
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]}
    (qos,) = topics["/tf_static"]["offered_qos_profiles"]
    assert qos["durability"] == "transient_local" and qos["reliability"] == "reliable" and qos["depth"] == 1
    sched = json.loads(msgs["/fieldplan/schedule"][0][1].data)
    src = json.loads((out.parent / "small.geojson").read_text())
    dwell = {p["properties"]["id"]: p["properties"]["dwell_s"] for p in src["features"]
             if p["properties"].get("role") == "waypoint"}
    planned = [leg for leg in rep["legs"] if leg["status"] == "planned"]
    assert [s["leg"] for s in sched["legs"]] == [leg["leg"] for leg in planned]
    for s in sched["legs"]:
        assert s["dwell_after_s"] == dwell.get(s["to"], 0.0)
    from fieldplan.planner import read_plan
    legs = {leg.index: leg for leg in read_plan(out).legs}
    bases = [m for _, m in msgs["/fieldplan/base_trajectory"]]
    wheels = [m for _, m in msgs["/fieldplan/wheel_trajectory"]]
    paths = [m for _, m in msgs["/fieldplan/legs"]]
    assert len(bases) == len(wheels) == len(paths) == len(planned)
    t_csv = col["t_s"]
    theta_csv = np.unwrap(col["theta_rad"])
    for s, base, wheel, path in zip(sched["legs"], bases, wheels, paths):
        assert base.header.frame_id == "map" and base.joint_names == ["base_link"]
        assert wheel.joint_names == ["rear_left_steering_joint", "front_left_steering_joint",
                                     "front_right_steering_joint", "rear_right_steering_joint",
                                     "rear_left_wheel_joint", "front_left_wheel_joint",
                                     "front_right_wheel_joint", "rear_right_wheel_joint"]
        tl = np.array([_seconds(p.time_from_start) for p in base.points])
        assert tl[0] == 0 and np.all(np.diff(tl) > 0) and abs(tl[-1] - s["duration_s"]) < 1e-8
        assert np.array_equal(tl, [_seconds(p.time_from_start) for p in wheel.points])
        T = s["start_s"] + tl
        xy = np.array([[p.transforms[0].translation.x, p.transforms[0].translation.y] for p in base.points])
        yaw = np.array([2 * math.atan2(p.transforms[0].rotation.z, p.transforms[0].rotation.w) for p in base.points])
        # where the CSV's rows bracket the time within the leg (not across its end to the held rows)
        inside = (T <= math.floor((s["start_s"] + s["duration_s"]) / 0.1 + 1e-9) * 0.1) & \
            (T >= math.ceil(s["start_s"] / 0.1 - 1e-9) * 0.1)
        for k, v in ((0, "x_m"), (1, "y_m")):        # the CSV's 0.1 s samples, linearly: within 2 mm
            assert np.abs(xy[inside, k] - np.interp(T[inside], t_csv, col[v])).max() < 2e-3
        # (a spin's angular acceleration makes linear interpolation err by up to omega' dt^2 / 8)
        assert np.abs(np.angle(np.exp(1j * (yaw[inside] - np.interp(T[inside], t_csv, theta_csv))))).max() < 1e-2
        # velocities (body frame) against the positions' central differences
        vel = np.array([[p.velocities[0].linear.x, p.velocities[0].linear.y, p.velocities[0].angular.z]
                        for p in base.points])
        acc = np.array([[p.accelerations[0].linear.x, p.accelerations[0].linear.y, p.accelerations[0].angular.z]
                        for p in base.points])
        h = np.diff(tl)[:-1]
        ok = np.abs(h - 0.1) < 1e-9
        dxy = (xy[2:] - xy[:-2]) / (2 * 0.1)
        c, sn = np.cos(yaw[1:-1]), np.sin(yaw[1:-1])
        body = np.column_stack([c * dxy[:, 0] + sn * dxy[:, 1], -sn * dxy[:, 0] + c * dxy[:, 1]])
        assert np.percentile(np.abs(body[ok] - vel[1:-1][ok][:, :2]), 95) < 5e-3
        dv = (vel[2:] - vel[:-2]) / (2 * 0.1)
        assert np.percentile(np.abs(dv[ok] - acc[1:-1][ok]), 90) < 0.02
        # wheels: angles, steering rates and spin rates of the plan read back (plan.npz) at the
        # points' times (kept to the nanosecond); drive positions the spin integrated
        pos = np.array([p.positions for p in wheel.points])
        rate = np.array([p.velocities for p in wheel.points])
        smp = legs[s["leg"]].trajectory.sample(np.r_[tl[:-1], s["duration_s"]], rates=True)
        np.testing.assert_allclose(pos[:, :4], smp["beta"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(rate[:, :4], smp["beta_rate"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(rate[:, 4:], smp["wheel_speed"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(xy, smp["pose"][:, :2], rtol=0, atol=1e-8)
        # steering rates against the angles' central differences, where no wheel re-steers fast
        dbeta = (pos[2:, :4] - pos[:-2, :4]) / (2 * 0.1)
        assert np.percentile(np.abs(dbeta[ok] - rate[1:-1, :4][ok]), 90) < 0.02
        dpos = (pos[2:, 4:] - pos[:-2, 4:]) / (2 * 0.1)
        assert np.percentile(np.abs(dpos[ok] - rate[1:-1, 4:][ok]), 95) < 2e-2
        # the Path: the same poses, stamped on the survey's clock
        assert path.header.frame_id == "map" and len(path.poses) == len(base.points)
        assert np.allclose([_seconds(p.header.stamp) for p in path.poses], T, atol=1e-9)


def test_the_bag_frames_are_options(start_return, tmp_path):
    _, _, out, _ = start_return
    proc = run("export-ros", out, "-o", tmp_path / "bag", "--map-frame", "field", "--utm-frame", "utm_32n",
               "--base-frame", "robot")
    assert proc.returncode == 0, proc.stderr
    msgs = _bag(tmp_path / "bag")
    tr = msgs["/tf_static"][0][1].transforms[0]
    assert (tr.header.frame_id, tr.child_frame_id) == ("utm_32n", "field")
    base = msgs["/fieldplan/base_trajectory"][0][1]
    assert base.header.frame_id == "field" and base.joint_names == ["robot"]
    bad = run("export-ros", out, "-o", tmp_path / "bag2", "--map-frame", "map", "--utm-frame", "map")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "differ" in bad.stderr
    assert not (tmp_path / "bag2").exists()


def test_export_ros_writes_the_same_bag_again(start_return, tmp_path):
    _, _, out, _ = start_return
    proc = run("export-ros", out, "-o", tmp_path / "bag")
    assert proc.returncode == 0, proc.stderr
    a = sorted(p.name for p in (out / "ros2_bag").iterdir())
    b = sorted(p.name for p in (tmp_path / "bag").iterdir())
    assert a == ["metadata.yaml", "ros2_bag.mcap"] and b == ["bag.mcap", "metadata.yaml"]   # named after the bag
    ma, mb = _bag(out / "ros2_bag"), _bag(tmp_path / "bag")
    assert {k: len(v) for k, v in ma.items()} == {k: len(v) for k, v in mb.items()}
    again = run("export-ros", out, "-o", tmp_path / "bag")
    assert again.returncode == 2 and "exists" in again.stderr


def test_gpkg_layers_convert_to_shapefile_and_gpx(start_return, tmp_path):
    import pyogrio
    import pyogrio.raw
    _, _, out, _ = start_return
    layers = [name for name, _ in pyogrio.list_layers(out / "plan.gpkg")]
    assert layers in (["legs", "rejected", "worst_points", "waypoints", "field"], ["legs", "waypoints", "field"])
    gj = json.loads((out / "plan.geojson").read_text())
    assert " " not in gj["name"]
    assert all(f["properties"].get("name") for f in gj["features"])
    sql = {"from", "to", "select", "order", "group", "table", "index", "where"}
    for layer in layers:
        meta, _, geoms, values = pyogrio.raw.read(out / "plan.gpkg", layer=layer)
        names = list(meta["fields"])
        assert not sql & {n.lower() for n in names} and all(len(n) <= 10 for n in names)
        # a Shapefile keeps every attribute name and value
        shp = tmp_path / f"{layer}.shp"
        pyogrio.raw.write(str(shp), geoms, field_data=values, fields=names, driver="ESRI Shapefile",
                          crs="EPSG:4326", geometry_type=meta["geometry_type"])
        m2, _, g2, v2 = pyogrio.raw.read(shp)
        assert list(m2["fields"]) == names and len(g2) == len(geoms)
        geojson_kind = [f for f in gj["features"] if f["properties"]["kind"] in
                        {"legs": ("leg",), "rejected": ("rejected",), "worst_points": ("worst_point",),
                         "waypoints": ("waypoint", "start"), "field": ("boundary", "obstacle")}[layer]]
        assert len(geoms) == len(geojson_kind)
    # waypoints and legs as GPX waypoints and routes, every attribute kept as a GPX extension
    for layer, gpx_layer, gtype in (("waypoints", "waypoints", "Point"), ("legs", "routes", "LineString")):
        meta, _, geoms, values = pyogrio.raw.read(out / "plan.gpkg", layer=layer)
        names = list(meta["fields"])
        gpx = tmp_path / f"{layer}.gpx"
        pyogrio.raw.write(str(gpx), geoms, field_data=values, fields=names, driver="GPX", layer=layer,
                          crs="EPSG:4326", geometry_type=gtype, dataset_options={"GPX_USE_EXTENSIONS": "YES"})
        m3, _, g3, v3 = pyogrio.raw.read(gpx, layer=gpx_layer)
        back = dict(zip(m3["fields"], v3))
        assert len(g3) == len(geoms)
        for n, col in zip(names, values):
            got = back["name" if n == "name" else f"ogr_{n}"]
            if col.dtype.kind == "f":
                np.testing.assert_allclose(got.astype(float), col, rtol=1e-12, equal_nan=True)
            else:
                assert [str(x) for x in got] == [str(x) for x in col], n


def test_kml_legs_match_the_geojson_and_are_coloured_by_kappa(start_return):
    import xml.etree.ElementTree as ET
    import pyogrio.raw
    _, _, out, _ = start_return
    gj = json.loads((out / "plan.geojson").read_text())
    legs = [f for f in gj["features"] if f["properties"]["kind"] == "leg"]
    meta, _, geoms, values = pyogrio.raw.read(out / "plan.kml", layer="legs")
    assert len(geoms) == len(legs)
    for g, f in zip(geoms, legs):
        np.testing.assert_allclose(np.asarray(shapely.from_wkb(g).coords)[:, :2],
                                   np.asarray(f["geometry"]["coordinates"]), atol=1e-9)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(out / "plan.kml").getroot()
    colours = {s.get("id"): s.find("k:LineStyle/k:color", ns).text for s in root.iter("{%s}Style" % ns["k"])}
    folder = next(f for f in root.iter("{%s}Folder" % ns["k"]) if f.find("k:name", ns).text == "legs")
    marks = list(folder.iter("{%s}Placemark" % ns["k"]))
    assert len(marks) == len(legs)
    kappa = [float(next(d.text for d in pm.iter("{%s}SimpleData" % ns["k"]) if d.get("name") == "max_kappa"))
             for pm in marks]
    red = [int(colours[pm.find("k:styleUrl", ns).text[1:]][6:8], 16) for pm in marks]   # aabbggrr
    order = np.argsort(kappa)
    assert np.all(np.diff(np.asarray(red)[order]) >= 0)      # more kappa, more red
    limit = json.loads((out / "report.json").read_text())["kappa_limit"]
    assert fields.kappa_colour(1.0, limit) == "ff00ff00" and fields.kappa_colour(limit, limit) == "ff0000ff"


def test_a_bare_isoxml_boundary_plans_with_generated_rows_and_points(tmp_path):
    src = ISOXML / "farmdok_deutz_xfr"
    proc = run("check", src)
    assert proc.returncode == 1 and "--waypoints" in proc.stdout
    opts = ["--row-spacing", "0.5", "--waypoints", "count:3"]
    proc = run("check", src, *opts)
    assert proc.returncode == 0, proc.stdout
    assert "ISOXML v4 from Farmdok" in proc.stdout and "the file states 2.13 ha" in proc.stdout
    assert "generated at" in proc.stdout and "3 generated by count:3" in proc.stdout
    proc = run("plan", src, *opts, "--time-budget", "15", "-o", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["field"] == "TESTFELD" and rep["totals"]["planned"] == 2
    assert rep["config"]["optimize_order"] is True


def two_field_file(tmp_path):
    """The small example twice, the copy 0.01 deg east, each with two waypoints."""
    d = json.loads(fields.example_path("small").read_text())
    feats = []
    for name, dlon in (("West", 0.0), ("East", 0.01)):
        for f in d["features"]:
            if f["properties"].get("id") == "P03":
                continue
            g = json.loads(json.dumps(f))
            g["geometry"]["coordinates"] = json.loads(json.dumps(g["geometry"]["coordinates"]),
                                                      parse_float=float)
            shifted = shapely.transform(shapely.geometry.shape(g["geometry"]), lambda a: a + [dlon, 0.0])
            g["geometry"] = shapely.geometry.mapping(shifted)
            if g["properties"].get("role") == "boundary":
                g["properties"]["name"] = name
            feats.append(g)
    p = tmp_path / "farm.geojson"
    p.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return p


def test_several_fields_listed_picked_and_all_planned(tmp_path):
    p = two_field_file(tmp_path)
    proc = run("check", p)
    assert proc.returncode == 0, proc.stdout
    assert "2 fields" in proc.stdout and "West" in proc.stdout and "East" in proc.stdout
    proc = run("plan", p, "-o", tmp_path / "one")
    assert proc.returncode == 2 and "holds 2 fields" in proc.stderr
    proc = run("plan", p, "--field", "East", "--time-budget", "15", "-o", tmp_path / "one")
    assert proc.returncode == 0, proc.stderr
    one = json.loads((tmp_path / "one" / "report.json").read_text())
    assert one["field"] == "East"
    proc = run("plan", p, "--all-fields", "--time-budget", "15", "-o", tmp_path / "all")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "all" / "summary.json").read_text())
    assert [(s["index"], s["name"], s["status"]) for s in summary] == [(0, "West", "planned"), (1, "East", "planned")]
    east = json.loads((tmp_path / "all" / summary[1]["folder"] / "report.json").read_text())
    assert east["legs"] == one["legs"] or [l["length_m"] for l in east["legs"]] == [l["length_m"] for l in one["legs"]]
    import hashlib
    assert east["provenance"]["input"]["field"] == "East"
    assert east["provenance"]["input"]["sha256"] == hashlib.sha256(Path(p).read_bytes()).hexdigest()
    assert "West" in proc.stdout and "East" in proc.stdout


BAD = [
    ["plan", "{small}", "--waypoints", "grid:abc"],
    ["plan", "{small}", "--start", "9.5"],
    ["plan", "{small}", "--start", "9.5,56.0"],
    ["plan", "{small}", "--row-angle", "north"],
    ["plan", "{small}", "--field", "7"],
    ["plan", "{small}", "--all-fields"],
    ["plan", "{small}", "--return"],
    ["plan", "{small}", "--scheduler", "tcp://127.0.0.1:1"],
    ["plan", "{isoxml}"],
    ["plan", "{isoxml}", "--waypoints", "zones:/nonexistent.geojson"],
    ["check", "{txt}"],
    ["plan", "{badxml}"],
    ["check", "{badzip}"],
    ["plan", "{badkml}"],
    ["export-ros", "/nonexistent-folder"],
]


@pytest.mark.parametrize("args", BAD, ids=lambda a: "-".join(a)[:50])
def test_bad_new_input_exit_2_one_line(args, tmp_path):
    (tmp_path / "notes.txt").write_text("not a field")
    (tmp_path / "TASKDATA.XML").write_text("<ISO11783_TaskData VersionMajor='4'><PFD A='PFD1'")
    (tmp_path / "export.zip").write_bytes(b"PK\x03\x04 truncated")
    (tmp_path / "field.kml").write_text("<kml><Document><Placemark><Polygon>")
    sub = {"{small}": str(fields.example_path("small")), "{isoxml}": str(ISOXML / "farmdok_field_export"),
           "{txt}": str(tmp_path / "notes.txt"), "{badxml}": str(tmp_path / "TASKDATA.XML"),
           "{badzip}": str(tmp_path / "export.zip"), "{badkml}": str(tmp_path / "field.kml")}
    full = [sub.get(a, a) for a in args]
    if full[0] == "plan":
        full += ["-o", tmp_path / "out"] if "--all-fields" not in full else []
    proc = run(*full, cwd=tmp_path)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "out").exists()


def test_kml_holds_rejected_candidates_hidden_waypoint_headings_typed_values_and_provenance(start_return):
    import hashlib
    import xml.etree.ElementTree as ET
    import pyogrio.raw
    _, _, out, _ = start_return
    src = out.parent / "small.geojson"
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(out / "plan.kml").getroot()
    folders = {f.find("k:name", ns).text: f for f in root.iter("{%s}Folder" % ns["k"])}
    gj = json.loads((out / "plan.geojson").read_text())
    rejected = [f for f in gj["features"] if f["properties"]["kind"] == "rejected"]
    assert rejected, "the small example rejects some candidates"
    hidden = folders["rejected"]
    assert hidden.find("k:visibility", ns).text == "0"
    lines = [pm for pm in hidden.iter("{%s}Placemark" % ns["k"]) if pm.find("k:LineString", ns) is not None]
    assert sorted(pm.find("k:name", ns).text for pm in lines) == sorted(f["properties"]["name"] for f in rejected)
    # each waypoint's icon turned to the heading the field file gives (a true bearing)
    given = {f["properties"]["id"]: f["properties"]["heading_deg"] for f in json.loads(Path(src).read_text())["features"]
             if f["properties"].get("role") == "waypoint"}
    styles = {s.get("id"): s for s in root.iter("{%s}Style" % ns["k"])}
    seen = 0
    for pm in folders["waypoints"].iter("{%s}Placemark" % ns["k"]):
        name = pm.find("k:name", ns).text
        if name in given:
            heading = float(styles[pm.find("k:styleUrl", ns).text[1:]].find("k:IconStyle/k:heading", ns).text)
            assert abs(math.remainder(heading - given[name], 360.0)) <= 0.05 + 1e-9
            seen += 1
    assert seen == len(given)
    # typed: GDAL reads numbers back as numbers, equal to report.json's
    meta, _, _, values = pyogrio.raw.read(out / "plan.kml", layer="legs")
    col = dict(zip(meta["fields"], values))
    assert col["max_kappa"].dtype.kind == "f" and col["leg"].dtype.kind == "i"
    report = json.loads((out / "report.json").read_text())
    np.testing.assert_allclose(col["max_kappa"], [leg["max_kappa"] for leg in report["legs"]], rtol=1e-12)
    prov = {d.get("name"): d.find("k:value", ns).text for d in root.find("k:Document/k:ExtendedData", ns)}
    assert prov["input.sha256"] == hashlib.sha256(Path(src).read_bytes()).hexdigest()


def test_worst_points_layer_and_reasons_in_lonlat(start_return):
    import pyogrio
    import pyogrio.raw
    import pyproj
    _, _, out, _ = start_return
    src = out.parent / "small.geojson"
    report = json.loads((out / "report.json").read_text())
    utm = pyproj.Transformer.from_crs(report["epsg"], 4326, always_xy=True)
    ox, oy = report["origin_utm"]

    def lonlat(xy):                                  # the plan's local metres: UTM less its origin
        return np.array(utm.transform(xy[0] + ox, xy[1] + oy))
    worst = [(leg["leg"], c) for leg in report["legs"] for c in leg["candidate_details"]
             if c["verdict"] == "rejected" and c["worst_lonlat_deg"] is not None]
    meta, _, geoms, values = pyogrio.raw.read(out / "plan.gpkg", layer="worst_points")
    col = dict(zip(meta["fields"], values))
    assert len(geoms) == len(worst) > 0
    for g, leg, kinds in zip(geoms, col["leg"], col["kinds"]):
        lon, lat = shapely.from_wkb(g).coords[0]
        match = [c for k, c in worst if k == leg and np.allclose(c["worst_lonlat_deg"], [lon, lat], rtol=0, atol=1e-9)]
        assert match and kinds == ", ".join(dict.fromkeys(r["kind"] for r in match[0]["reasons"]))
        # lon/lat and local metres are one place (pyproj from the report's UTM zone and origin)
        np.testing.assert_allclose(lonlat(match[0]["worst_xy_m"]), [lon, lat], atol=1e-9)
    for leg in report["legs"]:
        for c in leg["candidate_details"]:
            for r in c["reasons"]:
                assert (r["xy_m"] is None) == (r["lonlat_deg"] is None)
                if r["xy_m"] is not None:
                    np.testing.assert_allclose(lonlat(r["xy_m"]), r["lonlat_deg"], atol=1e-9)
    info = pyogrio.read_info(out / "plan.gpkg", layer="legs")
    assert info["dataset_metadata"]["input.path"] == str(Path(src).resolve())


def test_the_nav2_example_lists_legs_with_their_dwell_and_says_in_one_line_that_ros_is_missing(start_return):
    _, _, out, _ = start_return
    example = ROOT / "examples" / "send_legs_nav2.py"
    proc = subprocess.run([sys.executable, str(example), str(out / "ros2_bag")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    src = json.loads((out.parent / "small.geojson").read_text())
    dwell = {p["properties"]["id"]: p["properties"]["dwell_s"] for p in src["features"]
             if p["properties"].get("role") == "waypoint"}
    rep = json.loads((out / "report.json").read_text())
    lines = [l for l in proc.stdout.splitlines() if l.strip().startswith("leg ")]
    assert len(lines) == sum(leg["status"] == "planned" for leg in rep["legs"])
    for line, leg in zip(lines, rep["legs"]):
        assert line.endswith(f"then dwell {dwell.get(leg['to'], 0.0):g} s")
    try:
        import rclpy  # noqa: F401
        pytest.skip("ROS 2 is installed here")
    except ImportError:
        pass
    proc = subprocess.run([sys.executable, str(example), str(out / "ros2_bag"), "--send"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1 and len(proc.stderr.strip().splitlines()) == 1 and "ROS 2" in proc.stderr


def test_the_tracking_node_example_says_what_it_runs_and_in_one_line_that_ros_is_missing(start_return):
    """--dry-run lists the legs with the durations and dwells of report.json and the joints of
    the robot file; without ROS the node says so in one line; a bad plan file is exit 2."""
    _, _, out, _ = start_return
    example = ROOT / "examples" / "track_plan_ros2.py"
    proc = subprocess.run([sys.executable, str(example), str(out / "plan.npz"), "--dry-run"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads((out / "report.json").read_text())
    src = json.loads((out.parent / "small.geojson").read_text())
    dwell = {p["properties"]["id"]: p["properties"]["dwell_s"] for p in src["features"]
             if p["properties"].get("role") == "waypoint"}
    planned = [leg for leg in rep["legs"] if leg["status"] == "planned"]
    lines = [l.strip() for l in proc.stdout.splitlines() if l.strip().startswith("leg ")]
    assert len(lines) == len(planned)
    for line, leg in zip(lines, planned):
        assert f"{leg['from']} -> {leg['to']}, {leg['duration_s']:.1f} s" in line
        assert line.endswith(f"then dwell {dwell.get(leg['to'], 0.0):g} s" if leg is not planned[-1]
                             else "then the survey's end")
    assert "rear_left_wheel_joint" in proc.stdout and "rear_left_steering_joint" in proc.stdout
    bad = subprocess.run([sys.executable, str(example), str(out / "report.json"), "--dry-run"], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    try:
        import rclpy  # noqa: F401
        pytest.skip("ROS 2 is installed here")
    except ImportError:
        pass
    proc = subprocess.run([sys.executable, str(example), str(out / "plan.npz")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1 and len(proc.stderr.strip().splitlines()) == 1 and "ROS 2" in proc.stderr
