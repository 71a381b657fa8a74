"""A bare boundary made plannable: generated rows, row angle and sampling points, checked
against arithmetic on a known rectangle, geodesic azimuths and shapely geometry."""

import math
import warnings

import numpy as np
import pytest
import shapely
from pyproj import Geod

from fieldplan import fields
from fieldplan.controller import RobotParams
from fieldplan.fields import FieldError, WaypointKind, WaypointSpec

R0 = RobotParams.default()
GEOD = Geod(ellps="WGS84")
ANGLE = math.radians(30.0)            # long axis of the test rectangle, CCW from grid East
U = np.array([math.cos(ANGLE), math.sin(ANGLE)])
N = np.array([-U[1], U[0]])


def quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


def local_to_lonlat_field(corners_xy, extra=()):
    """A field GeoJSON dict whose boundary has the given local corners, placed near Foulum
    through the projection of a shipped example (so that local metres are UTM metres)."""
    ref = quiet(fields.load_field, fields.example_path("small"))
    ll = ref.to_lonlat(np.vstack([corners_xy, corners_xy[:1]]))
    feats = [{"type": "Feature", "properties": {"role": "boundary", "name": "rect", "headland_m": 6.0},
              "geometry": {"type": "Polygon", "coordinates": [ll.tolist()]}}]
    for role, g, props in extra:
        feats.append({"type": "Feature", "properties": {"role": role, **props},
                      "geometry": shapely.geometry.mapping(shapely.transform(g, lambda a: ref.to_lonlat(a)))})
    return {"type": "FeatureCollection", "features": feats}, ref


def rect(length=200.0, width=100.0, centre=(0.0, 0.0)):
    c = np.asarray(centre)
    return np.array([c + sa * length / 2 * U + sb * width / 2 * N for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def centre_of(f):
    """Where the rectangle's centre (0, 0 in the shipped example's frame) is in f's frame."""
    ref = quiet(fields.load_field, fields.example_path("small"))
    return f.from_lonlat(ref.to_lonlat(np.zeros((1, 2))))[0]


@pytest.fixture(scope="module")
def bare():
    data, _ = local_to_lonlat_field(rect())
    return quiet(fields.load_field, data)


def test_auto_row_angle_is_the_long_axis_as_a_true_bearing(bare):
    angle, source = fields.row_angle_deg(bare)
    assert "long axis" in source
    c = centre_of(bare)
    a, b = bare.to_lonlat(np.array([c - 100 * U, c + 100 * U]))
    az = GEOD.inv(a[0], a[1], b[0], b[1])[0] % 180.0
    assert abs(angle - az) < 0.02


def test_generated_rows_fill_the_worked_area(bare):
    angle, _ = fields.row_angle_deg(bare)
    f = fields.generate_rows(bare, spacing=0.5, width=0.15, angle_deg=angle)
    # 88 m across inside the 6 m headland, rows at (k + 1/2) 0.5 m from the centre: 176 rows
    assert len(f.rows) == 176
    lengths = np.array([r.line.length for r in f.rows])
    np.testing.assert_allclose(lengths, 188.0, atol=0.05)
    d = np.array([np.subtract(*np.asarray(r.line.coords)[[1, 0]]) for r in f.rows])
    assert np.abs(d @ N).max() < 1e-6 * lengths.max()


def wheel_centres(pose):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    return np.asarray(pose[:2]) + R0.wheel_xy @ rot.T


def assert_fits(f, w):
    """The robot stands at w: every wheel's contact patch off the crop bands with the
    clearance, the body inside the worked area's boundary minus the obstacles, heading along
    the rows (shapely geometry, not fieldplan's footprint kernels)."""
    lines = shapely.MultiLineString([r.line for r in f.rows])
    pose = (w.xy[0], w.xy[1], w.heading_rad)
    need = f.row_width_m / 2 + R0.wheel_width_m / 2 + f.clearance_m
    for c in wheel_centres(pose):
        assert lines.distance(shapely.Point(c)) >= need - 1e-9
    body = shapely.affinity.rotate(shapely.box(-R0.body_length_m / 2, -R0.body_width_m / 2, R0.body_length_m / 2,
                                               R0.body_width_m / 2), w.heading_rad, use_radians=True, origin=(0, 0))
    body = shapely.affinity.translate(body, *w.xy)
    free = f.boundary.difference(shapely.union_all(f.obstacles)) if f.obstacles else f.boundary
    assert free.contains(body)
    assert f.boundary.exterior.distance(shapely.Point(w.xy)) >= f.headland_m - 1e-9
    d = np.subtract(*np.asarray(f.rows[0].line.coords)[[1, 0]])
    assert abs(math.sin(w.heading_rad - math.atan2(d[1], d[0]))) < 1e-6


def rows_field(bare):
    return fields.generate_rows(bare, spacing=0.5, width=0.15, angle_deg=fields.row_angle_deg(bare)[0])


def test_a_one_hectare_grid_gives_one_point_per_cell_in_a_gap(bare):
    f = rows_field(bare)
    gen = fields.generate_waypoints(f, WaypointSpec.parse("grid:1ha"), R0)
    # the worked area is 188 x 88 m; 100 m cells from the centre: four cells of 94 x 44 m
    assert len(gen.field.waypoints) == 4 and not gen.rejected
    c = np.asarray(f.boundary.centroid.coords[0])          # cells are laid from the centroid
    xy = np.array([w.xy for w in gen.field.waypoints]) - c
    cells = {(int(np.floor(p @ U / 100.0)), int(np.floor(p @ N / 100.0))) for p in xy}
    assert cells == {(-1, -1), (-1, 0), (0, -1), (0, 0)}
    for w, p in zip(gen.field.waypoints, xy):
        assert_fits(f, w)
        # each cell reaches past the worked area (94 x 44 m of it inside): the point is the
        # middle of that part, (+-47, +-22) m, moved into a gap by less than a row spacing
        moved = p - (np.sign(p @ U) * 47.0 * U + np.sign(p @ N) * 22.0 * N)
        assert abs(moved @ N) <= 0.5 + 1e-9 and abs(moved @ U) < 1e-6


def test_acres_are_international_acres():
    spec = WaypointSpec.parse("grid:2.5ac")
    assert spec.kind is WaypointKind.GRID and abs(spec.value - 2.5 * 4046.8564224) < 1e-9
    assert WaypointSpec.parse("grid:5000m2").value == 5000.0


def test_count_and_w_points(bare):
    f = rows_field(bare)
    gen = fields.generate_waypoints(f, WaypointSpec.parse("count:7"), R0)
    xy = np.array([w.xy for w in gen.field.waypoints]) - centre_of(f)
    assert len(xy) == 7 and len(np.unique(np.round(xy, 3), axis=0)) == 7
    for w in gen.field.waypoints:
        assert_fits(f, w)
    # a low-discrepancy design covers the field: every quarter (along x across) holds a point
    q = {(p @ U > 0, p @ N > 0) for p in xy}
    assert len(q) == 4
    gen = fields.generate_waypoints(f, WaypointSpec.parse("w:5"), R0)
    xy = np.array([w.xy for w in gen.field.waypoints]) - centre_of(f)
    along, across = xy @ U, xy @ N
    assert len(xy) == 5
    assert np.all(np.diff(along) * np.sign(along[-1] - along[0]) > 0)          # left to right
    s = np.sign(across - across.mean())
    assert np.all(s[1:] != s[:-1])                                            # down, up, down, ...
    for w in gen.field.waypoints:
        assert_fits(f, w)


def test_zone_points_lie_in_their_zones(bare):
    f = rows_field(bare)
    c = centre_of(f)
    thirds = [shapely.Polygon([c + p * U + q * N for p, q in ((a, -50), (a + 200 / 3, -50), (a + 200 / 3, 50), (a, 50))])
              for a in (-100, -100 + 200 / 3, -100 + 400 / 3)]
    in_headland = shapely.Polygon([c + p * U + q * N for p, q in ((-100, -50), (-96, -50), (-96, 50), (-100, 50))])
    zones = [("z1", thirds[0]), ("z2", thirds[1]), ("z3", thirds[2]), ("edge", in_headland)]
    gen = fields.generate_waypoints(f, WaypointSpec.parse("zones:z.geojson"), R0, zones=zones)
    assert [w.id for w in gen.field.waypoints] == ["z1", "z2", "z3"]
    for (name, z), w in zip(zones, gen.field.waypoints):
        assert z.buffer(0.5).contains(shapely.Point(w.xy))       # snapped into a gap of its zone
        assert_fits(f, w)
    assert [(r.reason.value, "edge" in r.message) for r in gen.rejected] == [("outside", True)]


def test_points_keep_clear_of_an_obstacle(bare):
    pond = shapely.Point(-50 * U + 25 * N).buffer(8.0)
    data, _ = local_to_lonlat_field(rect(), extra=[("obstacle", pond, {})])
    f = rows_field(quiet(fields.load_field, data))
    gen = fields.generate_waypoints(f, WaypointSpec.parse("count:40"), R0)
    assert len(gen.field.waypoints) == 40
    for w in gen.field.waypoints:
        assert_fits(f, w)


@pytest.mark.parametrize("text,want", [("grid:1", "a number and a unit"), ("grid:xha", "a number and a unit"),
                                       ("grid:0.00001m2", "at least 1 m"), ("count:1", "between 2"),
                                       ("count:abc", "whole number"), ("foo:3", "unknown kind"),
                                       ("zones:", "needs a file"), ("grid", "expected grid:AREA")])
def test_bad_waypoint_specs(text, want):
    with pytest.raises(FieldError, match=want):
        WaypointSpec.parse(text)


def test_completion_keeps_what_the_file_has_and_orients_the_start(bare):
    f = rows_field(bare)
    c = fields.complete_field(f, R0, row_spacing_m=0.75, waypoints="count:3",
                              start=",".join(map(str, bare.to_lonlat(np.array([centre_of(f) - 97 * U]))[0])))
    assert len(c.field.rows) == len(f.rows) and c.rows_generated == 0
    assert any("ignored" in n for n in c.notes)
    assert c.waypoints_generated == 3
    s, w = np.asarray(c.field.start.xy), np.asarray(c.field.waypoints[0].xy)
    d = w - s
    assert abs(math.remainder(c.field.start.heading_rad - math.atan2(d[1], d[0]), 2 * math.pi)) < 1e-9
    with pytest.raises(FieldError, match="outside the field boundary"):
        fields.complete_field(f, R0, start="9.0,56.0")
    with pytest.raises(FieldError, match="expected LON,LAT"):
        fields.complete_field(f, R0, start="9.0")
    with pytest.raises(FieldError, match="out of range"):
        fields.complete_field(f, R0, start="56.5,100")
