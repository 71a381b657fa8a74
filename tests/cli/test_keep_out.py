"""Nothing a field file says is dropped: every element kind of the public task files is listed
by ``fieldplan check``, and obstacle points, lines and polygons of each format keep the
robot's body out. The truth is the file itself (parsed here with ElementTree or written here
with GDAL) and shapely on the written trajectory, projected here with pyproj."""

import csv
import re
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyproj import Transformer

from fieldplan import controller, fields

ROOT = Path(__file__).resolve().parents[2]
ISOXML = ROOT / "tests" / "data" / "isoxml"
FARMDOK = ISOXML / "farmdok_field_export" / "TASKDATA.XML"
TYPED = ("PLN", "LSG", "PNT", "GPN")


def run(*args):
    return subprocess.run([sys.executable, str(ROOT / "cli.py"), *map(str, args)], capture_output=True,
                          text=True, timeout=600)


def element_kinds(path):
    """Every element tag of a task data file and its partfield files (with the type of the
    typed ones), parsed here."""
    root = ET.parse(path).getroot()
    trees = [root] + [ET.parse(path.parent / f"{x.get('A')}.XML").getroot()
                      for x in root.iter("XFR") if (path.parent / f"{x.get('A')}.XML").exists()]
    kinds = set()
    for tree in trees:
        for el in tree.iter():
            if el is tree:
                continue
            kinds.add(f"{el.tag} type {el.get('A' if el.tag != 'GPN' else 'C')}" if el.tag in TYPED else el.tag)
    return kinds


def check_notes(path):
    proc = run("check", path)
    return proc, [line for line in proc.stdout.splitlines() if line.startswith("note:")]


@pytest.mark.parametrize("name", sorted(p.name for p in ISOXML.iterdir()))
def test_check_lists_every_element_kind_of_the_public_task_files(name):
    folder = ISOXML / name
    main = folder / "TASKDATA.XML"
    kinds = element_kinds(main)
    proc, notes = check_notes(folder)
    text = "\n".join(notes)
    for kind in kinds - {"XFR"}:
        assert re.search(rf"\b{kind}\b", text), (kind, text)
    for x in ET.parse(main).getroot().iter("XFR"):            # external files: each named with its outcome
        assert re.search(rf"XFR of .*\({x.get('A')[:3]}\)|XFR of partfields", text)
    # every attribute a partfield element has that is not one fieldplan reads is named
    for el in ET.parse(folder / "PFD00000.XML" if (folder / "PFD00000.XML").exists() else main).getroot().iter("PFD"):
        for attr in set(el.attrib) - {"A", "C", "D"}:
            assert f"PFD attribute {attr}" in text


def _pnt(lon, lat, kind, name=None):
    return f'<PNT A="{kind}"' + (f' B="{name}"' if name else "") + f' C="{lat:.9f}" D="{lon:.9f}"/>'


def _ring(ll, kind=2):
    return "".join(_pnt(lo, la, kind) for lo, la in ll)


@pytest.fixture(scope="module")
def keep_out_field(tmp_path_factory):
    """The Farmdok export with a survey added: five flags, a field access point, a pole (PNT 5),
    a buffer zone (PLN 11), a windbreak (PLN 12), a fence (LSG 7, 2 m wide) and an obstacle
    line (LSG 9, no width) across the straight lines between the points."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f0 = fields.load_field(FARMDOK)
    ll = lambda xy: f0.to_lonlat(np.atleast_2d(np.asarray(xy, float)))
    access, flags = (-60.0, -70.0), [(-60.0, -25.0), (-15.0, -25.0), (-15.0, 20.0), (35.0, 20.0), (35.0, 60.0)]
    pole = (-37.0, -25.0)
    buffer_zone = shapely.box(-20.0, -5.0, -10.0, 0.0)
    windbreak = shapely.box(8.0, 14.0, 12.0, 26.0)
    fence = [(-70.0, -48.0), (-50.0, -48.0)]
    line = [(25.0, 40.0), (45.0, 40.0)]
    poly = lambda g: f'<LSG A="1">{_ring(ll(np.asarray(g.exterior.coords)))}</LSG>'
    extra = (_pnt(*ll(access)[0], 3) + "".join(_pnt(*ll(p)[0], 1, f"S{k + 1}") for k, p in enumerate(flags))
             + _pnt(*ll(pole)[0], 5, "pole")
             + f'<PLN A="11" B="buffer">{poly(buffer_zone)}</PLN><PLN A="12" B="hedge">{poly(windbreak)}</PLN>'
             + f'<LSG A="7" B="fence" C="2000">{_ring(ll(fence))}</LSG>'
             + f'<LSG A="9" B="wire">{_ring(ll(line))}</LSG>')
    text = FARMDOK.read_text().replace("</PFD>", extra + "</PFD>")
    folder = tmp_path_factory.mktemp("keepout")
    (folder / "TASKDATA.XML").write_text(text)
    # the truth in lon/lat, as written into the file
    truth = {"pole": (shapely.Point(ll(pole)[0]), 1.0), "buffer": (shapely.Polygon(ll(buffer_zone.exterior.coords)), 0.0),
             "windbreak": (shapely.Polygon(ll(windbreak.exterior.coords)), 0.0),
             "fence": (shapely.LineString(ll(fence)), 1.0), "line": (shapely.LineString(ll(line)), 0.5)}
    return folder / "TASKDATA.XML", truth, ll(access)[0], [tuple(ll(p)[0]) for p in flags]


def test_check_lists_each_added_element(keep_out_field):
    path, *_ = keep_out_field
    proc, notes = check_notes(path)
    assert proc.returncode == 0, proc.stderr
    text = "\n".join(notes)
    for kind, outcome in (("PNT type 5", "keep-out disc"), ("PLN type 11", "keep-out zone"),
                          ("PLN type 12", "keep-out zone"), ("LSG type 7", "keep-out line"),
                          ("LSG type 9", "keep-out line"), ("PNT type 3", "start of the survey"),
                          ("PNT type 1", "waypoint")):
        assert re.search(rf"{kind} \(.*\) x\d+: .*{outcome}", text), (kind, text)
    for kind in element_kinds(path):
        assert re.search(rf"\b{kind}\b", text), (kind, text)
    assert "keep-out disc of 1 m radius" in text                 # the default radius, said
    assert "without a 'width_m'" in text                          # the line without a width
    assert re.search(r"obstacles: 5\b", proc.stdout)


def body_rectangles(x, y, theta, robot):
    """The robot's body (length x width about its reference point) at each pose."""
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [robot.body_length_m / 2, robot.body_width_m / 2]
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    px = x[:, None] + c * half[:, 0] - s * half[:, 1]
    py = y[:, None] + s * half[:, 0] + c * half[:, 1]
    return shapely.polygons(np.stack([px, py], -1))


def read_trajectory(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("lon_deg", "lat_deg", "theta_rad")}


def test_every_obstacle_kind_keeps_the_robot_out_and_the_access_point_starts(keep_out_field, tmp_path):
    path, truth, access, flags = keep_out_field
    out = tmp_path / "plan"
    proc = run("plan", path, "-o", out, "--time-budget", "20")
    assert proc.returncode == 0, proc.stderr
    traj = read_trajectory(out / "trajectory.csv")
    to_utm = Transformer.from_crs(4326, 32633, always_xy=True)        # UTM 33 N: 15.15 E, 48.13 N
    utm = lambda g: shapely.transform(g, lambda a: np.column_stack(to_utm.transform(a[:, 0], a[:, 1])))
    x, y = to_utm.transform(traj["lon_deg"], traj["lat_deg"])
    bodies = body_rectangles(np.asarray(x), np.asarray(y), traj["theta_rad"], controller.RobotParams.default())
    for name, (geom, keep_m) in truth.items():
        d = shapely.distance(utm(geom), bodies)
        assert d.min() >= keep_m - 1e-3, (name, d.min())
    # the survey starts at the field access point and passes every flag
    ax, ay = to_utm.transform(*access)
    assert np.hypot(x[0] - ax, y[0] - ay) < 1e-3
    for lon, lat in flags:
        fx, fy = to_utm.transform(lon, lat)
        assert np.hypot(np.asarray(x) - fx, np.asarray(y) - fy).min() < 0.05


def _write_gdal(path, driver, geoms, names):
    import pyogrio.raw
    pyogrio.raw.write(str(path), np.array(shapely.to_wkb(geoms), dtype=object),
                      field_data=[np.array(names, dtype=object)], fields=["Name"], driver=driver,
                      crs="EPSG:4326", geometry_type="Unknown")


@pytest.mark.parametrize("fmt", ["geojson", "kml", "gpkg"])
def test_point_and_line_obstacles_of_other_formats_keep_the_robot_out(fmt, keep_out_field, tmp_path):
    """The Farmdok boundary with three points to visit, a pole (a point), a pond (a polygon)
    and a fence (a line) across the straight lines between them: GeoJSON with roles, KML and
    GeoPackage written by GDAL with names (the keep-outs by the words of their names)."""
    path0, truth, _, flags = keep_out_field
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f0 = fields.load_field(path0)
    pond = shapely.Polygon(f0.to_lonlat(np.asarray(shapely.box(-28.0, -27.0, -24.0, -23.0).exterior.coords)))
    ring = [(float(d), float(c)) for c, d in re.findall(r'<PNT A="2" C="([-0-9.]+)" D="([-0-9.]+)"',
                                                        FARMDOK.read_text())]
    stops = [flags[0], flags[1], flags[2]]
    pole, fence = truth["pole"][0], truth["buffer"][0].centroid          # a fence across leg S2-S3
    fence_line = shapely.LineString([(fence.x - 1e-4, fence.y), (fence.x + 1e-4, fence.y)])
    if fmt == "geojson":
        import json
        feats = [{"type": "Feature", "properties": {"role": "boundary", "name": "Lagerfeld"},
                  "geometry": {"type": "Polygon", "coordinates": [ring]}}]
        feats += [{"type": "Feature", "properties": {"role": "waypoint", "id": f"S{k + 1}"},
                   "geometry": {"type": "Point", "coordinates": list(p)}} for k, p in enumerate(stops)]
        feats += [{"type": "Feature", "properties": {"role": "obstacle", "name": "pole"},
                   "geometry": {"type": "Point", "coordinates": [pole.x, pole.y]}},
                  {"type": "Feature", "properties": {"role": "obstacle", "name": "pond"},
                   "geometry": shapely.geometry.mapping(pond)},
                  {"type": "Feature", "properties": {"role": "obstacle", "name": "fence", "width_m": 2.0},
                   "geometry": {"type": "LineString", "coordinates": list(map(list, fence_line.coords))}}]
        path = tmp_path / "f.geojson"
        path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
        keep_line = 1.0
    else:
        path = tmp_path / f"f.{fmt}"
        _write_gdal(path, "KML" if fmt == "kml" else "GPKG",
                    [shapely.Polygon(ring)] + [shapely.Point(p) for p in stops] + [pole, pond, fence_line],
                    ["Lagerfeld", "S1", "S2", "S3", "pole", "pond", "fence"])
        keep_line = 0.5                                   # the default width, 1 m
    proc, notes = check_notes(path)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"obstacles: 3\b", proc.stdout), proc.stdout
    out = tmp_path / "plan"
    proc = run("plan", path, "-o", out, "--time-budget", "20")
    assert proc.returncode == 0, proc.stderr
    traj = read_trajectory(out / "trajectory.csv")
    to_utm = Transformer.from_crs(4326, 32633, always_xy=True)
    utm = lambda g: shapely.transform(g, lambda a: np.column_stack(to_utm.transform(a[:, 0], a[:, 1])))
    x, y = to_utm.transform(traj["lon_deg"], traj["lat_deg"])
    bodies = body_rectangles(np.asarray(x), np.asarray(y), traj["theta_rad"], controller.RobotParams.default())
    assert shapely.distance(utm(pole), bodies).min() >= 1.0 - 1e-3
    assert shapely.distance(utm(fence_line), bodies).min() >= keep_line - 1e-3
    assert not shapely.intersects(utm(pond), bodies).any()
    # both lie across the legs: without them the straight line would pass within the keep-out
    straight = shapely.LineString([to_utm.transform(*p) for p in stops])
    assert straight.distance(utm(pole)) < 0.5 and straight.distance(utm(fence_line)) < 0.5
    assert straight.intersects(utm(pond))
