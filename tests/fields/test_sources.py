"""Field files people have: ISOXML task data exported by farm software, GIS files written by
GDAL, bare GeoJSON features, several fields in one file. Areas against the geodesic area of
the file's own coordinates (pyproj.Geod) and the area the exporter states; angles against
geodesic azimuths."""

import json
import re
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyproj import Geod, Transformer

from fieldplan import fields
from fieldplan.fields import FieldError

DATA = Path(__file__).parents[1] / "data"
ISOXML = DATA / "isoxml"
GEOD = Geod(ellps="WGS84")


def quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


def boundary_lonlat(xml_text):
    """The first PLN type 1 exterior ring of a task data file, read with a regex (not with
    fieldplan's reader): (N, 2) lon, lat."""
    pln = re.search(r'<PLN A="1"[^>]*>(.*?)</PLN>', xml_text, re.S).group(1)
    pts = re.findall(r'<PNT A="\d+" C="([-0-9.]+)" D="([-0-9.]+)"', pln)
    return np.array([[float(d), float(c)] for c, d in pts])


def geodesic_area(lonlat):
    return abs(GEOD.polygon_area_perimeter(lonlat[:, 0], lonlat[:, 1])[0])


# Each sample: folder, the file holding the partfield, the area the exporter states (m^2).
SAMPLES = {"farmdok_field_export": ("TASKDATA.XML", 64104.0), "agco_guidance_v3": ("TASKDATA.XML", None),
           "agco_guidance_v4": ("TASKDATA.XML", None), "farmdok_deutz_xfr": ("PFD00000.XML", 21340.0)}


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_isoxml_exports_load_to_their_geodesic_area(name):
    holder, stated = SAMPLES[name]
    truth = geodesic_area(boundary_lonlat((ISOXML / name / holder).read_text()))
    src = quiet(fields.read_fields, ISOXML / name)
    assert len(src) == 1 and src[0].format.startswith("ISOXML v")
    f = src[0].load()
    # UTM areas are smaller than geodesic ones by the square of the scale factor (0.9996 on the
    # central meridian, these fields lie 0.15 deg from it)
    assert abs(f.area_ha * 1e4 / truth - 0.9992) < 5e-4
    if stated:
        assert src[0].stated_area_m2 == stated
        assert abs(f.area_ha * 1e4 / stated - 1) < 5e-3


def test_the_ab_line_of_version_3_and_4_files_sets_the_row_angle():
    text = (ISOXML / "agco_guidance_v4" / "TASKDATA.XML").read_text()
    a, b = re.findall(r'<PNT A="[67]" C="([-0-9.]+)" D="([-0-9.]+)"', text)
    az, _, _ = GEOD.inv(float(a[1]), float(a[0]), float(b[1]), float(b[0]))
    for name in ("agco_guidance_v3", "agco_guidance_v4"):
        f = quiet(fields.load_field, ISOXML / name)
        assert len(f.guidance) == 1
        angle, source = fields.row_angle_deg(f)
        assert source == "the guidance line"
        # a straight grid line and the geodesic differ by far less than 0.05 deg over 340 m
        assert abs((angle - az % 180.0 + 90) % 180 - 90) < 0.05


def test_a_zipped_task_data_set_reads_like_its_folder(tmp_path):
    z = tmp_path / "export.zip"
    with zipfile.ZipFile(z, "w") as zf:
        for p in (ISOXML / "farmdok_deutz_xfr").iterdir():
            zf.write(p, f"TASKDATA/{p.name}")
    a = quiet(fields.load_field, ISOXML / "farmdok_deutz_xfr")
    b = quiet(fields.load_field, z)
    assert a.name == b.name == "TESTFELD"
    assert a.boundary.equals(b.boundary)


def _write_gis(path, driver, geoms_lonlat, names, epsg, layer=None):
    """Write polygons/points/lines given in lon/lat with GDAL (pyogrio) in EPSG ``epsg``."""
    import pyogrio.raw
    tr = Transformer.from_crs(4326, epsg, always_xy=True)
    geoms = [shapely.transform(g, lambda a: np.column_stack(tr.transform(a[:, 0], a[:, 1]))) for g in geoms_lonlat]
    kinds = {g.geom_type for g in geoms}
    pyogrio.raw.write(str(path), np.array(shapely.to_wkb(geoms), dtype=object),
                      field_data=[np.array(names, dtype=object)], fields=["Name"], driver=driver,
                      crs=f"EPSG:{epsg}", geometry_type=kinds.pop() if len(kinds) == 1 else "Unknown",
                      layer=layer)


@pytest.mark.parametrize("kind", ["kml", "kmz", "shp", "zip", "gpkg"])
def test_gis_files_written_by_gdal_load_to_the_geodesic_area(tmp_path, kind):
    ring = boundary_lonlat((ISOXML / "farmdok_field_export" / "TASKDATA.XML").read_text())
    truth = geodesic_area(ring)
    poly = shapely.Polygon(ring)
    if kind in ("kml", "kmz"):
        _write_gis(tmp_path / "f.kml", "KML", [poly], ["Lagerfeld"], 4326)
        path = tmp_path / "f.kml"
        if kind == "kmz":
            path = tmp_path / "f.kmz"
            with zipfile.ZipFile(path, "w") as z:
                z.write(tmp_path / "f.kml", "doc.kml")
    elif kind in ("shp", "zip"):
        _write_gis(tmp_path / "f.shp", "ESRI Shapefile", [poly], ["Lagerfeld"], 31256)   # MGI / Austria GK East
        path = tmp_path / "f.shp"
        if kind == "zip":
            path = tmp_path / "f.zip"
            with zipfile.ZipFile(path, "w") as z:
                for e in ("shp", "shx", "dbf", "prj"):
                    z.write(tmp_path / f"f.{e}", f"f.{e}")
    else:
        _write_gis(tmp_path / "f.gpkg", "GPKG", [poly], ["Lagerfeld"], 3857)
        path = tmp_path / "f.gpkg"
    src = quiet(fields.read_fields, path)
    assert [s.name for s in src] == ["Lagerfeld"]
    f = src[0].load()
    assert abs(f.area_ha * 1e4 / truth - 0.9992) < 5e-4
    if kind in ("shp", "zip", "gpkg"):
        assert any("transformed to WGS84" in r for r in src[0].read)


def test_gis_roles_by_name_and_layer(tmp_path):
    ring = boundary_lonlat((ISOXML / "farmdok_field_export" / "TASKDATA.XML").read_text())
    poly = shapely.Polygon(ring)
    c = np.asarray(poly.centroid.coords[0])
    pond = shapely.Point(c).buffer(2e-4)
    path = tmp_path / "farm.gpkg"
    _write_gis(path, "GPKG", [poly, pond], ["Lagerfeld", "Pond"], 4326, layer="parcels")
    a, b = c + [-5e-4, 2e-4], c + [6e-4, 2e-4]
    _write_gis(path, "GPKG", [shapely.Point(a), shapely.Point(b)], ["S1", "S2"], 4326, layer="samples")
    import pyogrio.raw
    _write_gis(tmp_path / "ab.gpkg", "GPKG", [shapely.LineString([a, b])], ["AB line"], 4326)
    meta, _, g, v = pyogrio.raw.read(tmp_path / "ab.gpkg")
    pyogrio.raw.write(str(path), g, field_data=v, fields=meta["fields"], layer="guidance", driver="GPKG",
                      crs="EPSG:4326", geometry_type="LineString", append=True)
    src = quiet(fields.read_fields, path)
    assert len(src) == 1
    f = src[0].load()
    assert len(f.obstacles) == 1 and abs(f.obstacles[0].area / quiet(fields.load_field, path).obstacles[0].area - 1) < 1e-9
    assert [w.id for w in f.waypoints] == ["S1", "S2"]
    assert len(f.guidance) == 1 and not f.rows
    rules = " ".join(src[0].read)
    assert "keep-out" in rules and "guidance" in rules and "waypoint" in rules


def test_fieldview_feature_with_a_crs_in_its_geometry(tmp_path):
    ring = boundary_lonlat((ISOXML / "farmdok_field_export" / "TASKDATA.XML").read_text())
    tr = Transformer.from_crs(4326, 3857, always_xy=True)
    xy = np.column_stack(tr.transform(ring[:, 0], ring[:, 1]))
    feat = {"type": "Feature", "properties": {"fieldName": "North 40", "farmName": "Home"},
            "geometry": {"type": "Polygon", "coordinates": [xy.tolist()],
                         "crs": {"type": "name", "properties": {"name": "EPSG:3857"}}}}
    p = tmp_path / "fv.geojson"
    p.write_text(json.dumps(feat))
    f = quiet(fields.load_field, p)
    assert f.name == "North 40"
    assert abs(f.area_ha * 1e4 / geodesic_area(ring) - 0.9992) < 5e-4
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({"type": "Polygon", "coordinates": [ring.tolist()]}))
    g = quiet(fields.load_field, bare)
    assert g.name == "bare" and abs(g.area_ha / f.area_ha - 1) < 1e-6


def _two_fields():
    def square(lon, lat, d=0.0015):
        return [[lon, lat], [lon + d, lat], [lon + d, lat + d * 0.6], [lon, lat + d * 0.6], [lon, lat]]
    feats = [{"type": "Feature", "properties": {"role": "boundary", "name": "East"},
              "geometry": {"type": "Polygon", "coordinates": [square(9.60, 56.49)]}},
             {"type": "Feature", "properties": {"role": "boundary", "name": "West"},
              "geometry": {"type": "Polygon", "coordinates": [square(9.57, 56.49)]}}]
    for k, (lon, lat) in enumerate([(9.6004, 56.4904), (9.6010, 56.4904), (9.5704, 56.4904), (9.5710, 56.4904)]):
        feats.append({"type": "Feature", "properties": {"role": "waypoint", "id": f"w{k}"},
                      "geometry": {"type": "Point", "coordinates": [lon, lat]}})
    feats.append({"type": "Feature", "properties": {"role": "waypoint", "id": "x", "field": "East"},
                  "geometry": {"type": "Point", "coordinates": [9.6007, 56.4905]}})
    return {"type": "FeatureCollection", "features": feats}


def test_several_fields_in_one_file_are_listed_and_chosen(tmp_path):
    p = tmp_path / "farm.geojson"
    p.write_text(json.dumps(_two_fields()))
    src = quiet(fields.read_fields, p)
    assert [(s.index, s.name) for s in src] == [(0, "East"), (1, "West")]
    east = src[0].load()
    west = quiet(fields.load_field, p, field="West")
    assert [w.id for w in east.waypoints] == ["w0", "w1", "x"]
    assert [w.id for w in west.waypoints] == ["w2", "w3"]
    assert quiet(fields.load_field, p, field=1).boundary.equals(west.boundary)
    assert quiet(fields.load_field, p, field="1").boundary.equals(west.boundary)
    with pytest.raises(FieldError, match=r"holds 2 fields \(0 'East', 1 'West'\)"):
        quiet(fields.load_field, p)
    with pytest.raises(FieldError, match="no field named 'North'"):
        quiet(fields.load_field, p, field="North")
    with pytest.raises(FieldError, match="index 5 is out of range"):
        quiet(fields.load_field, p, field=5)


BAD_FILES = {
    "broken.xml": ("<ISO11783_TaskData VersionMajor='4'><PFD A='PFD1'", "not well-formed XML"),
    "TASKDATA.XML": ("<ISO11783_TaskData VersionMajor='4'></ISO11783_TaskData>", "no partfield (PFD element)"),
    "letters.xml": ("<ISO11783_TaskData VersionMajor='3'><PFD A='PFD1' C='F'><PLN A='1'><LSG A='1'>"
                    "<PNT A='2' C='north' D='9.5'/></LSG></PLN></PFD></ISO11783_TaskData>",
                    "attribute C = 'north' is not a number"),
    "missing.xml": ("<ISO11783_TaskData VersionMajor='4'><XFR A='PFD00000' B='1'/></ISO11783_TaskData>",
                    "PFD00000.XML' is referenced by missing.xml but missing"),
    "nolatlon.xml": ("<ISO11783_TaskData VersionMajor='3'><PFD A='PFD1' C='F'><PLN A='1'><LSG A='1'>"
                     "<PNT A='2' C='95' D='9.5'/></LSG></PLN></PFD></ISO11783_TaskData>",
                     "outside the lon/lat range"),
    "field.kml": ("<kml><Document><Placemark>", "cannot read"),
    "notes.txt": ("just some words", "unknown format"),
    "empty.zip": (b"PK\x05\x06" + b"\0" * 18, "the zip holds no Shapefile"),
    "broken.zip": (b"PK\x03\x04 truncated", "not a readable zip file"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_of_every_format_give_one_line(tmp_path, name):
    text, want = BAD_FILES[name]
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(FieldError) as err:
        quiet(fields.load_field, p)
    assert want in str(err.value) and "\n" not in str(err.value)


def test_a_partfield_without_a_boundary_says_so(tmp_path):
    p = tmp_path / "TASKDATA.XML"
    p.write_text("<ISO11783_TaskData VersionMajor='4'><PFD A='PFD7' C='Meadow'/></ISO11783_TaskData>")
    src = quiet(fields.read_fields, p)
    assert src[0].problem and "no boundary polygon" in src[0].problem
    with pytest.raises(FieldError, match="partfield PFD7 \\(Meadow\\): no boundary polygon"):
        src[0].load()


def _pnts(ring, kind=2):
    return "".join(f'<PNT A="{kind}" C="{lat:.9f}" D="{lon:.9f}"/>' for lon, lat in ring)


def test_isoxml_keep_out_holes_flags_and_headland(tmp_path):
    """A task data file in the published element structure: a boundary with a hole (LSG type
    2), a building and a road (PLN 4, 5), a treatment zone (PLN 2, ignored), a headland (PLN
    10) 8 m inside the boundary, two flags (PNT 1) and a field access point (PNT 3)."""
    f0 = quiet(fields.load_field, ISOXML / "farmdok_deutz_xfr")
    lonlat = lambda g: f0.to_lonlat(np.asarray(g.exterior.coords))
    outer = shapely.box(-60, -25, 60, 25)
    hole = shapely.box(-50, -5, -40, 5)
    building = shapely.box(20, -5, 30, 5)
    road = shapely.box(-10, 10, 10, 14)
    zone = shapely.box(0, -20, 50, 0)
    inner = shapely.Polygon(outer.exterior).buffer(-8.0, join_style="mitre")
    a, b = (-20.0, 0.0), (5.0, -10.0)
    ll = f0.to_lonlat(np.array([a, b]))
    xml = (f'<ISO11783_TaskData VersionMajor="4" VersionMinor="3"><PFD A="PFD1" C="Plot 7" D="11900">'
           f'<PLN A="1"><LSG A="1">{_pnts(lonlat(outer))}</LSG><LSG A="2">{_pnts(lonlat(hole))}</LSG></PLN>'
           f'<PLN A="4" B="barn"><LSG A="1">{_pnts(lonlat(building))}</LSG></PLN>'
           f'<PLN A="5"><LSG A="1">{_pnts(lonlat(road))}</LSG></PLN>'
           f'<PLN A="2"><LSG A="1">{_pnts(lonlat(zone))}</LSG></PLN>'
           f'<PLN A="10"><LSG A="1">{_pnts(lonlat(inner))}</LSG></PLN>'
           f'<PNT A="1" B="soil A" C="{ll[0, 1]:.9f}" D="{ll[0, 0]:.9f}"/>'
           f'<PNT A="1" B="soil B" C="{ll[1, 1]:.9f}" D="{ll[1, 0]:.9f}"/>'
           f'<PNT A="3" C="{ll[0, 1]:.9f}" D="{ll[0, 0]:.9f}"/>'
           '</PFD></ISO11783_TaskData>')
    p = tmp_path / "TASKDATA.XML"
    p.write_text(xml)
    f = quiet(fields.load_field, p)
    assert f.name == "Plot 7"
    assert len(f.boundary.interiors) == 1
    local = lambda g: shapely.Polygon(f.from_lonlat(lonlat(g)))
    assert abs(f.boundary.area - (local(outer).area - local(hole).area)) < 0.5
    assert sorted(round(o.area) for o in f.obstacles) == sorted(round(local(g).area) for g in (building, road))
    assert abs(f.headland_m - 8.0) < 0.05
    assert [w.id for w in f.waypoints] == ["soil A", "soil B"]
    np.testing.assert_allclose([w.xy for w in f.waypoints], f.from_lonlat(ll), atol=2e-4)   # 1e-9 deg


KML = DATA / "kml" / "stara_planting_fields.kml"


def test_a_real_kml_of_planting_plots_is_four_fields_at_their_geodesic_areas():
    text = KML.read_text()
    rings = [np.array([[float(v) for v in p.split(",")[:2]] for p in c.split()])
             for c in re.findall(r"<coordinates>(.*?)</coordinates>", text, re.S)]
    names = re.findall(r"<Placemark>\s*<name>(.*?)</name>", text)
    src = quiet(fields.read_fields, KML)
    assert [s.name for s in src] == names == ["BRT - T1A", "BRT - T1B", "BRT - T2", "BRT - T3"]
    for s, ring in zip(src, rings):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            f = s.load()
        assert f.epsg == 32723                      # UTM 23 South: 47 W, 17 S
        if s.name == "BRT - T2":                   # its outline crosses itself: repaired, and said so
            assert any("repaired" in str(w.message) for w in caught)
            continue
        # 2 degrees west of the zone's central meridian areas grow by about 0.035 %
        assert abs(f.area_ha * 1e4 / geodesic_area(ring) - 1.00035) < 2e-4


@pytest.mark.parametrize("key", ["name", "Name", "NAME", "fieldName", "FIELD_NAME"])
def test_field_names_in_the_keys_and_cases_exports_write(tmp_path, key):
    """QGIS and Fields2Cover write ``Name`` or ``NAME``, FieldView ``fieldName``: each names the
    field, and ``--field`` picks it by that name."""
    ring = boundary_lonlat((ISOXML / "farmdok_field_export" / "TASKDATA.XML").read_text())
    east = ring + [0.01, 0.0]
    feats = [{"type": "Feature", "properties": {"role": "boundary", key: nm},
              "geometry": {"type": "Polygon", "coordinates": [r.tolist()]}}
             for nm, r in (("field1", ring), ("field2", east))]
    path = tmp_path / "two.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    src = quiet(fields.read_fields, path)
    assert [s.name for s in src] == ["field1", "field2"]
    f = quiet(fields.load_field, path, "field2")
    assert abs(f.area_ha * 1e4 / geodesic_area(east) - 1) < 2e-3


def _small_with_heading(tmp_path, offset_deg):
    """The small example with waypoint P01's heading turned ``offset_deg`` off its row, whose
    true bearing is the geodesic azimuth of the row's own two ends (pyproj.Geod)."""
    data = json.loads(fields.example_path("small").read_text())
    wp = next(f for f in data["features"] if f["properties"].get("id") == "P01")
    p = np.asarray(wp["geometry"]["coordinates"])
    rows = [np.asarray(f["geometry"]["coordinates"]) for f in data["features"] if f["properties"]["role"] == "row"]
    row = min(rows, key=lambda r: shapely.LineString(r).distance(shapely.Point(p)))
    azimuth = GEOD.inv(row[0, 0], row[0, 1], row[1, 0], row[1, 1])[0]
    wp["properties"]["heading_deg"] = azimuth + offset_deg
    path = tmp_path / "small.geojson"
    path.write_text(json.dumps(data))
    return path, azimuth


@pytest.mark.parametrize("offset_deg", [0.9, -2.0, 6.0])
def test_a_heading_a_few_degrees_off_its_row_is_driven_along_it(tmp_path, offset_deg):
    path, azimuth = _small_with_heading(tmp_path, offset_deg)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = fields.load_field(path)
    w = next(w for w in f.waypoints if w.id == "P01")
    bearing = float(f.bearing_from_heading(w.heading_rad, [w.xy])[0])
    assert abs((bearing - azimuth + 180) % 360 - 180) < 0.02          # along the row, as it was heading
    note = next(str(m.message) for m in caught if "P01" in str(m.message))
    assert f"{abs(offset_deg):.1f} deg off its row" in note


def test_a_heading_beyond_the_tolerance_is_refused_naming_both_angles(tmp_path):
    path, azimuth = _small_with_heading(tmp_path, 12.0)
    with pytest.raises(FieldError) as err:
        quiet(fields.load_field, path)
    msg = str(err.value)
    assert f"heads {azimuth + 12.0:.1f} deg" in msg and f"its row runs {azimuth:.1f} deg" in msg and "12.0 deg off" in msg
    # a wider tolerance takes it
    f = quiet(fields.load_field, path, settings=fields.ReadSettings(heading_tolerance_deg=15.0))
    w = next(w for w in f.waypoints if w.id == "P01")
    assert abs((float(f.bearing_from_heading(w.heading_rad, [w.xy])[0]) - azimuth + 180) % 360 - 180) < 0.02
