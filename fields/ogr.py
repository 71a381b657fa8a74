"""GIS files in through GDAL (pyogrio): KML/KMZ, Shapefile (.shp or a .zip of one),
GeoPackage, GPX, and any other vector format GDAL reads, as one GeoJSON FeatureCollection in
WGS84 lon/lat with fieldplan's roles.

Roles, in this order (the rule applied to each feature is reported):

1. an attribute ``role`` (any case) naming a role is used as is;
2. polygons whose name, description or layer name says obstacle (``KEEP_OUT_WORDS``) are
   keep-out zones; other polygons are boundaries (holes keep-out);
3. lines whose name or layer says guidance (``GUIDANCE_WORDS``, an AB line) give the row
   angle; lines named as a keep-out (a fence, a wall) are keep-out lines; other lines are crop
   rows;
4. points named as a keep-out (a pole, a tree) are keep-out discs; other points are
   waypoints, their name the id.

Every layer's CRS is honoured: coordinates are transformed to WGS84 lon/lat with pyproj; a
layer without one (a Shapefile without its .prj) is read as lon/lat and said so.
"""

from __future__ import annotations

import math
import os
import re
import warnings

import numpy as np
import shapely
from pyproj import CRS
from pyproj.exceptions import CRSError

from .field import FieldError
from .features import lonlat_converter
from .geojson import ROLES

#: File name endings read through GDAL.
SUFFIXES = (".kml", ".kmz", ".shp", ".zip", ".gpkg", ".gpx", ".gml", ".fgb", ".sqlite")
KEEP_OUT_WORDS = ("obstacle", "keep-out", "keepout", "keep out", "exclusion", "exclude", "no-go",
                  "pond", "water", "building", "tree", "pole", "mast", "rock", "wetland", "fence", "wall",
                  "windbreak", "buffer zone", "ditch", "pylon")
GUIDANCE_WORDS = ("guidance", "ab line", "ab-line", "a-b", "a+b", "abline", "wayline", "track line")
#: Most features read from one file.
MAX_FEATURES = 200_000


def _has_word(text, words):
    t = text.lower()
    return any(re.search(r"(^|[^a-z])" + re.escape(w) + r"($|[^a-z])", t) for w in words)


def read_gis(path) -> dict:
    """All layers of a GIS file as one GeoJSON FeatureCollection (dict) in lon/lat, each
    feature with a ``role`` and ``fieldplan_rule`` (why that role). Raises FieldError naming
    the file, layer and feature, with GDAL's message in words."""
    import pyogrio
    from pyogrio.errors import DataSourceError, DataLayerError

    path = os.fspath(path)
    src = path
    if path.lower().endswith(".zip"):
        import zipfile
        if not zipfile.is_zipfile(path):
            raise FieldError(f"{path!r} is not a readable zip file")
        with zipfile.ZipFile(path) as z:
            if not any(n.lower().endswith((".shp", ".gpkg", ".kml", ".geojson")) for n in z.namelist()):
                raise FieldError(f"{path!r}: the zip holds no Shapefile (.shp), GeoPackage, KML or TASKDATA.XML")
    try:
        layers = pyogrio.list_layers(src)
    except (DataSourceError, DataLayerError, OSError) as exc:
        raise FieldError(f"cannot read {path!r} as a GIS file: {_gdal_words(exc)}") from None
    feats, notes = [], []
    for lname, _gtype in layers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                meta, _, geoms, values = pyogrio.raw.read(src, layer=lname, max_features=MAX_FEATURES + 1)
        except (DataSourceError, DataLayerError, OSError, ValueError) as exc:
            raise FieldError(f"{path!r}, layer {lname!r}: cannot read it: {_gdal_words(exc)}") from None
        if len(geoms) > MAX_FEATURES:
            raise FieldError(f"{path!r}, layer {lname!r}: more than {MAX_FEATURES} features; "
                             "is this a field file?")
        to_lonlat = _to_lonlat(meta.get("crs"), path, lname, notes)
        names = list(meta["fields"])
        for k, wkb in enumerate(geoms):
            where = f"{path!r}, layer {lname!r}, feature {k}"
            if wkb is None:
                continue
            try:
                g = shapely.from_wkb(wkb)
            except shapely.errors.GEOSException as exc:
                raise FieldError(f"{where}: unreadable geometry ({exc})") from None
            if g.is_empty:
                continue
            g = shapely.force_2d(g)
            if to_lonlat is not None:
                g = shapely.transform(g, to_lonlat)
            props = {n: _plain(values[j][k]) for j, n in enumerate(names)}
            for part in _parts(g):
                feats.append(_feature(part, props, lname, where))
    if not feats:
        raise FieldError(f"{path!r}: no features with a geometry in {len(layers)} layer(s)")
    return {"type": "FeatureCollection", "features": feats, "fieldplan_notes": notes}


def _parts(g):
    """Geometries fieldplan has roles for: a collection is split, multi-lines and
    multi-points are split into their parts; (multi)polygons stay whole."""
    kind = g.geom_type
    if kind == "GeometryCollection":
        return [p for q in g.geoms for p in _parts(q)]
    if kind in ("MultiPoint", "MultiLineString"):
        return list(g.geoms)
    if kind == "LinearRing":
        return [shapely.LineString(g.coords)]
    return [g]


def _feature(g, props, layer, where):
    lower = {str(k).lower(): v for k, v in props.items()}
    name = next((str(lower[k]) for k in ("name", "id", "fieldname", "field_name", "title") if lower.get(k)), "")
    text = " ".join(str(v) for v in (name, lower.get("description", ""), layer) if v)
    kind = g.geom_type
    role = lower.get("role")
    if isinstance(role, str) and role.lower() in ROLES:
        role, rule = role.lower(), f"its 'role' attribute says {role.lower()}"
    elif kind in ("Polygon", "MultiPolygon"):
        if _has_word(text, KEEP_OUT_WORDS):
            role, rule = "obstacle", f"a polygon named or layered as a keep-out zone ({_short(text)})"
        else:
            role, rule = "boundary", "a polygon: the boundary (holes keep-out)"
    elif kind == "LineString":
        if _has_word(text, GUIDANCE_WORDS):
            role, rule = "guidance", f"a line named or layered as guidance ({_short(text)}): the row angle"
        elif _has_word(text, KEEP_OUT_WORDS):
            role, rule = "obstacle", f"a line named or layered as a keep-out ({_short(text)}): a keep-out line"
        else:
            role, rule = "row", "a line: a crop row"
    elif kind == "Point":
        if _has_word(text, KEEP_OUT_WORDS):
            role, rule = "obstacle", f"a point named or layered as a keep-out ({_short(text)}): a keep-out disc"
        else:
            role, rule = "waypoint", "a point: a waypoint"
    else:
        raise FieldError(f"{where}: a {kind} geometry has no meaning for a field")
    out = {k: v for k, v in props.items() if str(k).lower() != "role"}
    out["role"] = role
    if role == "waypoint" and "id" not in lower and name:
        out["id"] = name
    if role == "boundary" and name and "name" not in out:
        out["name"] = name
    out["fieldplan_rule"] = rule
    return {"type": "Feature", "geometry": shapely.geometry.mapping(g), "properties": out}


def _short(text, n=40):
    t = " ".join(text.split())
    return t if len(t) <= n else t[: n - 3] + "..."


def _plain(v):
    """An attribute value as a JSON value (numpy scalars, dates and bytes made plain)."""
    if v is None:
        return None
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return str(v)


def _to_lonlat(crs_text, path, layer, notes):
    """fn((N, 2) -> (N, 2) lon/lat) for a layer's CRS, or None when it already is WGS84 lon/lat."""
    if not crs_text:
        notes.append(f"{path!r}, layer {layer!r}: no CRS (a Shapefile without its .prj?); "
                     "read as WGS84 lon/lat")
        return None
    try:
        crs = CRS.from_user_input(crs_text)
    except CRSError as exc:
        raise FieldError(f"{path!r}, layer {layer!r}: cannot understand its CRS ({exc})") from None
    if crs.equals(CRS.from_epsg(4326), ignore_axis_order=True) or crs.to_epsg() in (4326, 4979):
        return None
    label = f"EPSG:{crs.to_epsg()}" if crs.to_epsg() else crs.name
    notes.append(f"{path!r}, layer {layer!r}: coordinates in {label}, transformed to WGS84 lon/lat")
    return lonlat_converter(crs, f"{path!r}, layer {layer!r}: cannot transform from {label}")


def _gdal_words(exc) -> str:
    """GDAL's message, one line, without the path repeated."""
    msg = " ".join(str(exc).split())
    return msg or type(exc).__name__
