"""Field files in, the metric world, footprint queries against shapely, plans out via GDAL."""

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st

from fieldplan import fields
from fieldplan.controller import RobotParams
from fieldplan.fields import FieldError, FieldWarning

CORPUS = Path(__file__).parent / "corpus"
R0 = RobotParams.default()
BAD = json.loads((CORPUS / "expected.json").read_text())
OK = json.loads((CORPUS / "accepted.json").read_text())


def load_quiet(src):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FieldWarning)
        return fields.load_field(src)


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_field_files_give_one_clear_error(name):
    with pytest.raises(FieldError) as err:
        load_quiet(CORPUS / f"{name}.geojson")
    msg = str(err.value)
    assert BAD[name] in msg
    assert "\n" not in msg and "Traceback" not in msg


@pytest.mark.parametrize("name", sorted(OK))
def test_accepted_field_files_say_what_was_repaired(name):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = fields.load_field(CORPUS / f"ok_{name}.geojson")
    notes = [str(w.message) for w in caught if issubclass(w.category, FieldWarning)]
    if OK[name]:
        assert any(OK[name] in n for n in notes), notes
        assert any(OK[name] in n for n in f.notes)
    assert f.boundary.is_valid and f.boundary.area > 100
    assert len(f.waypoints) == 2


def test_projection_round_trip_and_zone():
    f = load_quiet(fields.example_path("foulum"))
    assert f.epsg == 32632                       # UTM 32N at 9.57 E
    assert 5.0 <= f.area_ha <= 10.0
    rng = np.random.default_rng(0)
    xy = rng.uniform(-200, 200, (1000, 2))
    ll = f.to_lonlat(xy)
    assert np.all(np.abs(ll[:, 0] - 9.57) < 0.01) and np.all(np.abs(ll[:, 1] - 56.49) < 0.01)
    back = f.from_lonlat(ll[:, 0], ll[:, 1])
    assert np.abs(back - xy).max() < 0.01
    # local metres are metres: compare with the geodesic distance on the WGS84 ellipsoid
    from pyproj import Geod
    _, _, dist = Geod(ellps="WGS84").inv(ll[0, 0], ll[0, 1], ll[1, 0], ll[1, 1])
    grid = np.linalg.norm(xy[0] - xy[1])
    assert abs(dist - grid) / grid < 1e-3          # UTM scale factor near the zone centre


def test_example_field_content():
    f = load_quiet(fields.example_path("foulum"))
    assert 15 <= len(f.waypoints) <= 25
    assert len(f.obstacles) >= 1
    lines = [r.line for r in f.rows]
    # rows run North-South, 0.5 m apart
    d = np.asarray(lines[0].coords)
    assert abs(d[1, 0] - d[0, 0]) < 1e-3 * abs(d[1, 1] - d[0, 1])
    xs = sorted({round(np.asarray(l.coords)[0, 0], 3) for l in lines})
    assert np.allclose(np.diff(xs), 0.5, atol=1e-3)
    # waypoints sit between rows with the robot's wheels off the bands, heading along them
    poses = np.array([[w.xy[0], w.xy[1], w.heading_rad] for w in f.waypoints])
    assert np.all(np.isclose(np.abs(np.sin(poses[:, 2])), 1.0))
    assert np.all(f.clearance(R0).pose_clear(poses))


def _grid_angle_of_true_north(lon, lat, epsg):
    """Grid heading (rad, CCW from grid East) of a step towards true North, by finite
    differences of the projection (independent of pyproj's convergence factor)."""
    from pyproj import Transformer
    tr = Transformer.from_crs(4326, epsg, always_xy=True)
    e0, n0 = tr.transform(lon, lat)
    e1, n1 = tr.transform(lon, lat + 1e-6)
    return math.atan2(n1 - n0, e1 - e0)


def test_heading_is_a_true_bearing_turned_by_the_meridian_convergence():
    f = load_quiet(CORPUS / "good.geojson")
    a = [w for w in f.waypoints if w.id == "A"][0]
    lon, lat = f.to_lonlat(np.array([a.xy]))[0]
    north = _grid_angle_of_true_north(lon, lat, f.epsg)
    assert abs(north - math.pi / 2) > 1e-3                       # the convergence is not nil here
    assert a.heading_rad == pytest.approx(north, abs=1e-7)       # 0 deg = true North
    data = json.loads((CORPUS / "good.geojson").read_text())
    data["features"][2]["properties"]["heading_deg"] = 90.0      # true East
    f = load_quiet(data)
    a = [w for w in f.waypoints if w.id == "A"][0]
    assert a.heading_rad == pytest.approx(north - math.pi / 2, abs=1e-7)
    # and back: the plan file writes true bearings
    assert f.bearing_from_heading(a.heading_rad, np.array([a.xy]))[0] == pytest.approx(90.0, abs=1e-9)


@pytest.mark.parametrize("lon,lat", [(9.0, 56.5), (11.99, 56.5), (6.01, -40.0), (-71.9, 45.0), (177.01, -17.8)])
def test_meridian_convergence_at_the_centre_and_the_edge_of_a_zone(lon, lat):
    data = json.loads((CORPUS / "good.geojson").read_text())
    f0 = load_quiet(data)
    c = np.asarray(f0.to_lonlat(np.array([[0.0, 0.0]]))[0])

    def shift(pos):
        if isinstance(pos[0], (int, float)):
            return [pos[0] - c[0] + lon, pos[1] - c[1] + lat]
        return [shift(p) for p in pos]
    for feat in data["features"]:
        feat["geometry"]["coordinates"] = shift(feat["geometry"]["coordinates"])
    data["features"] = [ft for ft in data["features"] if ft["properties"].get("role") != "row"]
    f = load_quiet(data)
    zone_centre = ((f.epsg % 100) - 1) * 6 - 180 + 3
    for w in f.waypoints:
        if w.heading_rad is None:
            continue
        wl = f.to_lonlat(np.array([w.xy]))[0]
        north = _grid_angle_of_true_north(wl[0], wl[1], f.epsg)
        hdg = [ft for ft in data["features"] if ft["properties"].get("id") == w.id][0]["properties"]["heading_deg"]
        assert w.heading_rad == pytest.approx(wrap(north - math.radians(hdg)), abs=1e-7)
    conv = math.degrees(f.meridian_convergence_rad(np.array([[0.0, 0.0]]))[0])
    # the convergence grows towards a zone's edge: about (lon - lon0) sin(lat)
    assert conv == pytest.approx((lon - zone_centre) * math.sin(math.radians(lat)), abs=0.05)


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def exact_wheel_clear(f, poses, robot):
    bands = shapely.union_all([r.line.buffer(r.width_m / 2 + robot.wheel_width_m / 2 + f.clearance_m)
                               for r in f.rows])
    pts = f.clearance(robot).wheel_points(poses).reshape(-1, 2)
    return ~shapely.intersects_xy(bands, pts[:, 0], pts[:, 1]).reshape(-1, 4).any(1)


def exact_body_clear(f, poses, robot):
    free = f.free.buffer(-f.clearance_m)
    rects = []
    for x, y, th in poses:
        c, s = math.cos(th), math.sin(th)
        hl, hw = robot.body_length_m / 2, robot.body_width_m / 2
        rects.append(shapely.Polygon([(x + c * a - s * b, y + s * a + c * b)
                                      for a, b in ((-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw))]))
    return shapely.contains(free, np.array(rects))


def test_footprint_queries_against_shapely():
    f = load_quiet(fields.example_path("foulum"))
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-150, 150, (4000, 2)), rng.uniform(-np.pi, np.pi, 4000)])
    cl = f.clearance(R0)
    fast = cl.wheel_clearance(poses) >= f.clearance_m
    exact = exact_wheel_clear(f, poses, R0)
    assert np.array_equal(fast, exact)
    fast_b = cl.body_clearance(poses) >= f.clearance_m
    exact_b = exact_body_clear(f, poses, R0)
    assert not np.any(fast_b & ~exact_b)                  # never clear when it is not
    assert (fast_b == exact_b).mean() > 0.97              # and rarely too cautious


@st.composite
def field_dicts(draw):
    """A convex-ish random field: a polygon around a centre, a few rows, one waypoint."""
    lon0 = draw(st.floats(-170, 170))
    lat0 = draw(st.floats(-60, 60))
    n = draw(st.integers(4, 9))
    radii = draw(st.lists(st.floats(40, 80), min_size=n, max_size=n))
    k = 1.0 / (111320.0 * max(math.cos(math.radians(lat0)), 0.2))
    ring = [[lon0 + r * k * math.cos(2 * math.pi * i / n), lat0 + r / 111320.0 * math.sin(2 * math.pi * i / n)]
            for i, r in enumerate(radii)]
    if draw(st.booleans()):
        ring = ring[::-1]
    ring.append(ring[0])
    feats = [{"type": "Feature", "properties": {"role": "boundary", "headland_m": 3.0},
              "geometry": {"type": "Polygon", "coordinates": [ring]}},
             {"type": "Feature", "properties": {"role": "waypoint", "id": "c"},
              "geometry": {"type": "Point", "coordinates": [lon0, lat0]}}]
    return {"type": "FeatureCollection", "features": feats}


@given(field_dicts(), st.floats(0, 90))
def test_generated_fields_and_rows(data, angle):
    f = load_quiet(data)
    assert f.boundary.is_valid and f.boundary.area > 0
    assert abs(f.to_lonlat(np.array([f.waypoints[0].xy]))[0, 0] - data["features"][1]["geometry"]["coordinates"][0]) < 1e-7
    g = fields.generate_rows(f, spacing=0.5, width=0.15, angle_deg=angle, headland=3.0)
    inner = f.boundary.buffer(-3.0 + 1e-6)
    assert len(g.rows) > 50
    assert all(inner.covers(r.line) for r in g.rows)
    # rows are parallel along the true bearing at the centroid (true North found by projecting
    # a step along the meridian)
    lon, lat = f.to_lonlat(np.asarray(f.boundary.centroid.coords))[0]
    h = _grid_angle_of_true_north(lon, lat, f.epsg) - math.radians(angle)
    d = np.diff(np.asarray(g.rows[0].line.coords), axis=0)[0]
    assert abs(d[0] * math.sin(h) - d[1] * math.cos(h)) < 1e-6 * np.linalg.norm(d)


def test_generate_rows_bad_arguments():
    f = load_quiet(CORPUS / "good.geojson")
    with pytest.raises(FieldError, match="spacing"):
        fields.generate_rows(f, spacing=0, width=0.1, angle_deg=0)
    with pytest.raises(FieldError, match="less than the spacing"):
        fields.generate_rows(f, spacing=0.5, width=0.6, angle_deg=0)
    with pytest.raises(FieldError, match="wider than the field"):
        fields.generate_rows(f, spacing=0.5, width=0.1, angle_deg=0, headland=100)


def test_legacy_projected_crs_is_honoured_with_a_warning():
    f0 = load_quiet(CORPUS / "good.geojson")
    data = json.loads((CORPUS / "good.geojson").read_text())
    from pyproj import Transformer
    tr = Transformer.from_crs(4326, 25832, always_xy=True)

    def conv(c):
        if isinstance(c[0], (int, float)):
            return list(tr.transform(c[0], c[1]))
        return [conv(x) for x in c]

    for feat in data["features"]:
        feat["geometry"]["coordinates"] = conv(feat["geometry"]["coordinates"])
    data["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::25832"}}
    with pytest.warns(FieldWarning, match="EPSG:25832"):
        f = fields.load_field(data)
    assert f.epsg == 32632                       # reprojected into the UTM zone
    assert f.boundary.area == pytest.approx(f0.boundary.area, rel=1e-3)
    a = f.to_lonlat(np.array([f.waypoints[0].xy]))
    b = f0.to_lonlat(np.array([f0.waypoints[0].xy]))
    assert np.abs(a - b).max() < 1e-7


def test_query_shape_errors():
    f = load_quiet(CORPUS / "good.geojson")
    with pytest.raises(FieldError, match=r"poses: expected finite shape \(N, 3\)"):
        f.clearance(R0).wheel_clearance(np.zeros((3, 2)))
    with pytest.raises(FieldError, match="poses"):
        f.clearance(R0).body_clearance([[0, 0, np.nan]])
    assert f.clearance(R0).pose_clear(np.zeros((0, 3))).shape == (0,)


class _Leg:
    def __init__(self, i, xy):
        self.index, self.from_id, self.to_id, self.path_xy = i, "A", "B", xy
        self.length_m, self.duration_s, self.max_kappa = 12.5, 20.0, 3.1
        self.min_icr_distance_m, self.status = float("inf"), "planned"
        self.rejected = [(xy + 1.0, ["max kappa 400 > 14.4 at s = 3.0 m"])]


class _Plan:
    def __init__(self, f, legs):
        self.field, self.legs = f, legs


def test_save_plan_opens_in_gdal(tmp_path):
    pyogrio = pytest.importorskip("pyogrio")
    f = load_quiet(CORPUS / "good.geojson")
    xy = np.array([f.waypoints[0].xy, [0.0, 0.0], f.waypoints[1].xy])
    path = tmp_path / "plan.geojson"
    fields.save_plan(_Plan(f, [_Leg(0, xy)]), path)
    meta, _, geom_wkb, field_data = pyogrio.raw.read(path)
    names = list(meta["fields"])
    kinds = list(field_data[names.index("kind")])
    # one leg, one rejected candidate, two waypoints, the boundary and each obstacle
    assert sorted(kinds) == sorted(["leg", "rejected", "waypoint", "waypoint", "boundary"]
                                   + ["obstacle"] * len(f.obstacles))
    legs = [shapely.from_wkb(g) for g, k in zip(geom_wkb, kinds) if k == "leg"]
    got = np.asarray(legs[0].coords)
    np.testing.assert_allclose(f.from_lonlat(got[:, 0], got[:, 1]), xy, atol=0.01)
    k = kinds.index("leg")
    assert field_data[names.index("from_id")][k] == "A" and field_data[names.index("to_id")][k] == "B"
    assert field_data[names.index("min_icr_m")][k] is None or np.isnan(field_data[names.index("min_icr_m")][k])
    bnd = shapely.from_wkb(geom_wkb[kinds.index("boundary")])
    local = shapely.transform(bnd, lambda a: f.from_lonlat(a))
    assert local.symmetric_difference(f.boundary).area < 1e-4 * f.boundary.area
    assert not list(tmp_path.glob(".tmp-*"))


def test_save_plan_is_atomic(tmp_path):
    f = load_quiet(CORPUS / "good.geojson")
    path = tmp_path / "plan.geojson"
    path.write_text("old")
    bad = _Leg(0, np.array([[0.0, 0.0], [np.nan, 1.0]]))
    with pytest.raises(Exception), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # shapely's, of the nan it is given
        fields.save_plan(_Plan(f, [bad]), path)
    assert path.read_text() == "old"
    assert not list(tmp_path.glob(".tmp-*"))


def test_headland_lane_is_the_edge_moved_inwards():
    f = load_quiet(fields.example_path("foulum"))
    edge = shapely.LinearRing(f.boundary.exterior.coords)
    for d in (2.0, 3.0, 4.5):
        lane = f.headland_lane(d)
        assert lane.is_closed and shapely.LinearRing(lane.coords).is_ccw
        assert f.boundary.contains(lane)
        # its vertices lie exactly d from the edge; between them (chords of the arcs round
        # the concave corners) no farther than d and closer by at most a chord's sagitta
        assert np.allclose(shapely.distance(edge, shapely.points(shapely.get_coordinates(lane))), d, atol=1e-6)
        dense = shapely.points(shapely.get_coordinates(shapely.segmentize(lane, 0.2)))
        dist = shapely.distance(edge, dense)
        assert dist.max() <= d + 1e-6 and dist.min() >= d * math.cos(math.pi / 32) - 1e-6
    assert f.headland_lane(1000.0) is None                   # nothing is left of the field
    with pytest.raises(FieldError, match="lane distance"):
        f.headland_lane(-1.0)


@given(field_dicts(), st.floats(0.5, 20.0))
def test_headland_lanes_of_generated_fields(data, d):
    f = load_quiet(data)
    lane = f.headland_lane(d)
    edge = shapely.LinearRing(f.boundary.exterior.coords)
    assert lane is not None and f.boundary.contains(lane)      # fields of 40-80 m radius
    assert np.allclose(shapely.distance(edge, shapely.points(shapely.get_coordinates(lane))), d, atol=1e-6)


def _geodesic_area(ring_lonlat):
    from pyproj import Geod
    lon, lat = np.asarray(ring_lonlat, dtype=float).T
    return abs(Geod(ellps="WGS84").polygon_area_perimeter(lon, lat)[0])


def _rect_field(lon0, lat0, w_deg, h_deg, crs=None):
    """A rectangle of lon/lat degrees, a waypoint at its centre; written in ``crs`` (an EPSG
    code) with a legacy 'crs' member when given."""
    ring = [[lon0, lat0], [lon0 + w_deg, lat0], [lon0 + w_deg, lat0 + h_deg], [lon0, lat0 + h_deg], [lon0, lat0]]
    ring = [[((x + 180.0) % 360.0) - 180.0, y] for x, y in ring]
    mid = [((lon0 + w_deg / 2 + 180.0) % 360.0) - 180.0, lat0 + h_deg / 2]
    data = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"role": "boundary", "headland_m": 2.0},
         "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"role": "waypoint", "id": "c", "heading_deg": 0},
         "geometry": {"type": "Point", "coordinates": mid}}]}
    if crs is not None:
        from pyproj import Transformer
        tr = Transformer.from_crs(4326, crs, always_xy=True)
        for ft in data["features"]:
            g = ft["geometry"]
            if g["type"] == "Point":
                g["coordinates"] = list(tr.transform(*g["coordinates"]))
            else:
                g["coordinates"] = [[list(tr.transform(x, y)) for x, y in r] for r in g["coordinates"]]
        data["crs"] = {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{crs}"}}
    return data, ring


@pytest.mark.parametrize("crs", [3857, 2263, 25832, 27700])
def test_any_projected_crs_is_reprojected_to_true_metres(crs):
    lon0, lat0 = {3857: (9.57, 56.49), 2263: (-73.9, 40.7), 25832: (9.57, 56.49), 27700: (-1.5, 52.0)}[crs]
    data, ring = _rect_field(lon0, lat0, 0.004, 0.003, crs)
    f = load_quiet(data)
    assert f.epsg // 100 in (326, 327)                           # a UTM zone, whatever the input
    # the field's metres are ground metres: area within 0.1 % of the geodesic area
    assert f.boundary.area == pytest.approx(_geodesic_area(ring), rel=2e-3)
    # and the waypoint lands where it was, in lon/lat
    got = f.to_lonlat(np.array([f.waypoints[0].xy]))[0]
    assert np.abs(got - [lon0 + 0.002, lat0 + 0.0015]).max() < 1e-7


@pytest.mark.parametrize("lon0,lat0,zone", [(179.998, -17.8, (60, 1)),     # Fiji, on the 180th meridian
                                            (-179.999, 65.0, (60, 1)),
                                            (11.998, 56.49, (32, 33))])   # straddling zones 32 and 33
def test_zone_from_a_longitude_wrapped_centre(lon0, lat0, zone):
    data, ring = _rect_field(lon0, lat0, 0.004, 0.003)
    f = load_quiet(data)
    assert f.epsg % 100 in zone
    # UTM's scale error is up to 0.1 % at a zone's edge (0.2 % in area)
    assert f.boundary.area == pytest.approx(_geodesic_area(ring), rel=2e-3)
    w, h = np.ptp(np.asarray(f.boundary.exterior.coords), axis=0)
    assert w < 500 and h < 500                                   # a small field, not a band round the globe


def test_huge_boundaries_are_simplified_inwards_and_say_so():
    n = 200_000
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    r = 60.0 + 0.5 * np.sin(40 * a)                              # a wavy field of about 1.1 ha
    k = 1.0 / (111320.0 * math.cos(math.radians(56.49)))
    ring = np.column_stack([9.57 + r * np.cos(a) * k, 56.49 + r * np.sin(a) / 111320.0]).tolist()
    ring.append(ring[0])
    data = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"role": "boundary"}, "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"role": "waypoint", "id": "c"}, "geometry": {"type": "Point", "coordinates": [9.57, 56.49]}}]}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = fields.load_field(data)
    notes = [str(w.message) for w in caught]
    assert any("simplified" in m and "tolerance" in m for m in notes), notes
    assert shapely.get_num_coordinates(f.boundary) <= 20_001
    exact = shapely.Polygon(f.from_lonlat(np.asarray(ring)))
    assert exact.buffer(1e-6).covers(f.boundary)                 # never more ground than there is
    assert f.boundary.area > 0.98 * exact.area


def test_a_waypoint_without_heading_between_rows_heads_along_them():
    data = json.loads((CORPUS / "good.geojson").read_text())
    data["features"][3]["geometry"]["coordinates"] = [9.57424 + 0.25 / 61500.0, 56.49215]   # 0.25 m East of the row
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = fields.load_field(data)
    assert any("heads along its row" in str(w.message) for w in caught)
    b = [w for w in f.waypoints if w.id == "B"][0]
    row = np.asarray(f.rows[0].line.coords)
    d = row[-1] - row[0]
    assert b.heading_rad is not None
    assert abs(math.sin(b.heading_rad - math.atan2(d[1], d[0]))) < 1e-9   # along the row, one way or the other


def test_all_clear_gives_the_verdict_of_checking_every_pose():
    """all_clear skips the poses a clear pose's slack covers: its verdict must be that of
    pose_clear on every pose, on paths that stay in a gap, cross bands, brush them by a few
    millimetres for one pose only, or leave the field."""
    f = load_quiet(fields.example_path("foulum"))
    rng = np.random.default_rng(7)
    wp = f.waypoints
    verdicts = []
    for trial in range(300):
        w = wp[trial % len(wp)]
        x0, y0, h = w.xy[0], w.xy[1], w.heading_rad
        kind = trial % 4
        n = int(rng.integers(200, 3000))
        s = np.linspace(0.0, rng.uniform(1.0, 30.0), n)
        if kind == 0:            # along the gap, a gentle weave
            ang = h + 0.02 * np.sin(s / rng.uniform(1, 5))
        elif kind == 1:          # across the rows at some angle
            ang = np.full(n, h + rng.uniform(0.2, 1.5))
        else:                    # along the gap with a turn somewhere
            ang = h + rng.uniform(-0.6, 0.6) * np.clip((s - s[-1] / 2) / 3.0, 0, 1)
        ds = np.diff(s, prepend=0.0)
        xy = np.column_stack([x0 + np.cumsum(np.cos(ang) * ds), y0 + np.cumsum(np.sin(ang) * ds)])
        poses = np.column_stack([xy, ang + (math.pi if trial % 7 == 0 else 0.0)])
        if kind == 3:            # one pose nudged sideways by a little, towards a band
            k = int(rng.integers(1, n - 1))
            nudge = rng.uniform(0.0, 0.3)
            poses[k, 0] += -math.sin(ang[k]) * nudge
            poses[k, 1] += math.cos(ang[k]) * nudge
        want = bool(f.clearance(R0).pose_clear(poses).all())
        assert f.clearance(R0).all_clear(poses) == want, trial
        verdicts.append(want)
    assert 30 < sum(verdicts) < 270                 # both verdicts are met often


def test_motion_clear_gives_the_verdict_of_checking_every_pose():
    """motion_clear covers poses with a clear pose's slack: its verdict must be that of
    pose_clear on each of the n interpolated poses, for edges in gaps, across bands, turning on
    the spot and leaving the field."""
    f = load_quiet(fields.example_path("foulum"))
    rng = np.random.default_rng(11)
    wp = f.waypoints
    motion_check, pose_check = f.clearance(R0).motion_checker(), f.clearance(R0).pose_checker()
    # bound once a clearance, one checker serves every search in turn (its queue is scratch)
    assert f.clearance(R0).motion_checker() is motion_check and f.clearance(R0).pose_checker() is pose_check
    verdicts = []
    for trial in range(600):
        w = wp[trial % len(wp)]
        h = w.heading_rad
        p0 = np.array([w.xy[0], w.xy[1], h + rng.normal(0, 0.05)])
        kind = trial % 3
        if kind == 0:                        # along the gap
            length = rng.uniform(0.0, 8.0)
            p1 = p0 + np.array([length * math.cos(h), length * math.sin(h), rng.normal(0, 0.05)])
        elif kind == 1:                      # anywhere nearby, any heading
            p1 = p0 + np.array([*rng.normal(0, 3.0, 2), rng.uniform(-math.pi, math.pi)])
        else:                                # a turn on the spot
            p1 = p0 + np.array([0.0, 0.0, rng.uniform(-3.0, 3.0)])
        n = int(rng.integers(1, 200))
        poses = p0 + np.linspace(0.0, 1.0, n)[:, None] * (p1 - p0) if n > 1 else p0[None]
        want = bool(f.clearance(R0).pose_clear(poses).all())
        assert f.clearance(R0).motion_clear(p0, p1, n) == want, trial
        # the planner's bound checkers give the same verdicts
        assert bool(motion_check(tuple(p0), tuple(p1), n)) == want, trial
        assert [bool(pose_check(*p)) for p in poses[::17]] == list(f.clearance(R0).pose_clear(poses[::17]))
        verdicts.append(want)
    assert 60 < sum(verdicts) < 540


def test_a_search_s_edge_check_is_the_verdict_of_every_pose_of_the_edge_as_ompl_interpolates_it():
    """Clearance.edge_checker: the edge's heading turned the shorter way round (as OMPL's SE2
    space interpolates), n = max(2, ceil(length / resolution) + 1) poses, the verdict of
    pose_clear on each of them, returned as n or -n; headings given beyond [-pi, pi) too."""
    f = load_quiet(fields.example_path("foulum"))
    rng = np.random.default_rng(13)
    for resolution in (0.05, 0.2):
        check = f.clearance(R0).edge_checker(resolution)
        assert f.clearance(R0).edge_checker(resolution) is check
        verdicts = []
        for trial in range(300):
            w = f.waypoints[trial % len(f.waypoints)]
            h = w.heading_rad + rng.choice([0.0, 2 * math.pi, -4 * math.pi])
            x0, y0, t0 = w.xy[0], w.xy[1], h + rng.normal(0, 0.05)
            if trial % 2:                                    # along the gap
                length = rng.uniform(0.0, 6.0)
                x1, y1, t1 = x0 + length * math.cos(h), y0 + length * math.sin(h), t0 + rng.normal(0, 0.05)
            else:                                            # anywhere near, any heading
                x1, y1, t1 = x0 + rng.normal(0, 2.0), y0 + rng.normal(0, 2.0), rng.uniform(-7.0, 7.0)
            turn = (t1 - t0 + math.pi) % (2 * math.pi) - math.pi   # the shorter way, [-pi, pi)
            n = max(2, math.ceil(math.hypot(x1 - x0, y1 - y0) / resolution) + 1)
            poses = np.array([x0, y0, t0]) + np.linspace(0.0, 1.0, n)[:, None] * np.array([x1 - x0, y1 - y0, turn])
            want = bool(f.clearance(R0).pose_clear(poses).all())
            assert check(x0, y0, t0, x1, y1, t1) == (n if want else -n), (resolution, trial)
            verdicts.append(want)
        assert 30 < sum(verdicts) < 270


def test_grid_contains_is_shapely_s_answer_at_every_grid_point():
    """fieldplan.fields.indexes.grid_contains against shapely.contains_xy point by point: the example
    fields' free ground, and polygons with holes whose vertices and edges lie on the grid's
    rows and columns (where a row meets a vertex, or a point is on the boundary: not inside)."""
    from fieldplan.fields.indexes import grid_contains
    for name in ("foulum", "small"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            f = fields.load_field(fields.example_path(name))
        minx, miny, maxx, maxy = f.free.bounds
        xs, ys = np.linspace(minx - 2, maxx + 2, 401), np.linspace(miny - 2, maxy + 2, 301)
        gx, gy = np.meshgrid(xs, ys)
        want = shapely.contains_xy(f.free, gx.ravel(), gy.ravel()).reshape(gy.shape)
        assert np.array_equal(grid_contains(f.free, xs, ys), want) and want.any() and not want.all()
    xs = ys = np.arange(0.0, 10.01, 0.5)
    gx, gy = np.meshgrid(xs, ys)
    rng = np.random.default_rng(3)
    shapes = [shapely.Polygon([(1, 1), (9, 1), (9, 9), (1, 9)], [[(3, 3), (3, 6), (6, 6), (6, 3)]]),
              shapely.MultiPolygon([shapely.box(0.5, 0.5, 3, 3), shapely.box(5, 5, 9.5, 8)]),
              shapely.Polygon([(0, 0), (10, 5), (0, 10), (5, 5)])]
    for _ in range(20):                                 # random stars, vertices on the grid
        ang = np.sort(rng.uniform(0, 2 * np.pi, 9))
        r = rng.integers(2, 10, 9) * 0.5
        pts = np.round((5 + r[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])) * 2) / 2
        shapes.append(shapely.Polygon(pts).buffer(0))
    for g in shapes:
        want = shapely.contains_xy(g, gx.ravel(), gy.ravel()).reshape(gy.shape)
        assert np.array_equal(grid_contains(g, xs, ys), want)
    assert not grid_contains(shapely.Polygon(), xs, ys).any()


def test_a_motion_longer_than_the_checkers_queue_gets_the_verdict_of_checking_every_pose():
    """A motion checker's queue holds MOTION_QUEUE_ROWS intervals: a motion of more poses is
    checked pose after pose, with the same verdict as pose_clear on each of them."""
    from fieldplan.fields.clearance import MOTION_QUEUE_ROWS
    f = load_quiet(fields.example_path("foulum"))
    rng = np.random.default_rng(12)
    motion_check = f.clearance(R0).motion_checker()
    verdicts = []
    for trial, w in enumerate(f.waypoints * 2):
        h = w.heading_rad
        p0 = np.array([w.xy[0], w.xy[1], h])
        length = rng.uniform(5.0, 120.0)
        turn = rng.normal(0, 0.3) if trial % 2 else 0.0
        p1 = p0 + np.array([length * math.cos(h + turn), length * math.sin(h + turn), turn])
        n = int(rng.integers(MOTION_QUEUE_ROWS - 2, 2 * MOTION_QUEUE_ROWS))
        poses = p0 + np.linspace(0.0, 1.0, n)[:, None] * (p1 - p0)
        want = bool(f.clearance(R0).pose_clear(poses).all())
        assert bool(motion_check(tuple(p0), tuple(p1), n)) == want, trial
        assert f.clearance(R0).motion_clear(p0, p1, n) == want, trial
        verdicts.append(want)
    assert 0 < sum(verdicts) < len(verdicts)        # both verdicts are met
