"""Field GeoJSON in (RFC 7946, WGS84 lon/lat): the fields of a file as FeatureCollections.

Feature roles (``properties.role``): ``boundary`` (Polygon or MultiPolygon; holes are keep-out;
field-wide settings ``row_width_m``, ``headland_m``, ``clearance_m`` in its properties; its
``name`` or FieldView's ``fieldName`` names the field), ``row`` (LineString, optional ``width``
m), ``obstacle`` (Polygon, or Point with ``radius`` m), ``waypoint`` (Point with ``id``,
optional ``heading_deg`` clockwise from true North, optional ``dwell_s``), ``start`` (Point,
optional ``heading_deg``: the robot's gate or depot, the first leg starts there),
``guidance`` (LineString, an AB line, or a Point with ``heading_deg``, an A+ line: the row
angle of generated rows), ``headland`` (Polygon: the headland strip, or the worked area inside
it; its mean width becomes ``headland_m`` unless the boundary gives one). Without roles:
polygons are the boundary, lines rows, points waypoints.

A file may hold a FeatureCollection, a bare Feature or a bare (Multi)Polygon; several
boundaries are several fields (each other feature belongs to the boundary its ``field``
property names, else to the nearest one).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import shapely

from .features import short
from .field import FieldError

ROLES = ("boundary", "row", "obstacle", "waypoint", "start", "guidance", "headland")


def _reject_constant(name):
    raise FieldError(f"field file is not valid GeoJSON: the literal {name} is not allowed in JSON")


#: Digits of a whole number read exactly; a longer one is read as a float (inf when too large),
#: which the coordinate checks then refuse by name (Python's own limit on converting digits to an
#: integer is 4300).
MAX_INT_DIGITS = 400


def _parse_int(text):
    return int(text) if len(text) <= MAX_INT_DIGITS else float(text)


def _read(source):
    if isinstance(source, dict):
        return source, "field"
    path = os.fspath(source)
    try:
        with open(path, "r", encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise FieldError(f"cannot read field file {path!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise FieldError(f"field file {path!r} is not UTF-8 text") from None
    try:
        data = json.loads(text, parse_constant=_reject_constant, parse_int=_parse_int)
    except RecursionError:
        raise FieldError(f"field file {path!r} is nested too deeply to be GeoJSON") from None
    except json.JSONDecodeError as exc:
        raise FieldError(f"field file {path!r} is not valid JSON: {exc.msg} at line {exc.lineno} "
                         f"column {exc.colno}") from None
    name = os.path.splitext(os.path.basename(path))[0]
    return data, name



def read_json(source):
    """(data, name) of a GeoJSON file (path) or dict: the parsed JSON and the file's stem."""
    return _read(source)


def as_collection(data) -> dict:
    """A FeatureCollection of a GeoJSON FeatureCollection, a bare Feature or a bare Polygon or
    MultiPolygon (a FieldView export, a drawn boundary); FieldError for anything else."""
    if not isinstance(data, dict):
        raise FieldError(f"field file: expected a GeoJSON object, got {type(data).__name__}")
    kind = data.get("type")
    if kind == "FeatureCollection":
        return data
    if kind == "Feature":
        out = {"type": "FeatureCollection", "features": [data]}
        if "crs" in data:
            out["crs"] = data["crs"]
        return out
    if kind in ("Polygon", "MultiPolygon"):
        out = {"type": "FeatureCollection",
               "features": [{"type": "Feature", "geometry": data, "properties": {"role": "boundary"}}]}
        if "crs" in data:
            out["crs"] = data["crs"]
        return out
    raise FieldError(f"field file: expected a GeoJSON FeatureCollection, Feature or (Multi)Polygon, "
                     f"got {short(kind)}")


#: The properties that name a field, in order, matched without case: ``name`` (QGIS and KML
#: write ``Name``, others ``NAME``), FieldView's ``fieldName``, ``field_name``, ``title``.
NAME_KEYS = ("name", "fieldname", "field_name", "title")


def field_name(props) -> str | None:
    """The field's name given by a boundary's properties (:data:`NAME_KEYS`, any case).

    Parameters
    ----------
    props : dict or None
        The properties.

    Returns
    -------
    str or None

    Examples
    --------
    >>> field_name({"NAME": "North 40"}), field_name({"fieldName": " Lagerfeld "}), field_name({"id": 3})
    ('North 40', 'Lagerfeld', None)
    """
    if not isinstance(props, dict):
        return None
    lower = {}
    for k, v in props.items():
        lower.setdefault(str(k).lower(), v)
    for k in NAME_KEYS:
        v = lower.get(k)
        if isinstance(v, (str, int)) and not isinstance(v, bool) and str(v).strip():
            return str(v).strip()
    return None


def role_of(feat):
    """A feature's role: its ``role`` property, or one read from its geometry type (None when
    neither says).

    Parameters
    ----------
    feat : dict
        A GeoJSON Feature.

    Returns
    -------
    str or None
    """
    props = feat.get("properties") if isinstance(feat, dict) else None
    role = props.get("role") if isinstance(props, dict) else None
    if role is not None:
        return role
    geom = feat.get("geometry") if isinstance(feat, dict) else None
    kind = geom.get("type") if isinstance(geom, dict) else None
    return {"Polygon": "boundary", "MultiPolygon": "boundary", "LineString": "row",
            "MultiLineString": "row", "Point": "waypoint"}.get(kind)


def split_fields(data, name) -> list[tuple[str, dict]]:
    """(name, FeatureCollection) of each field of a collection: one per boundary. Every other
    feature goes to the boundary whose name its ``field`` property gives, else to the nearest
    boundary (distance in lon/lat of the first position, enough to tell fields apart)."""
    feats = data.get("features")
    if not isinstance(feats, list):
        return [(name, data)]
    bidx = [i for i, f in enumerate(feats) if role_of(f) == "boundary"]
    if len(bidx) <= 1:
        b = feats[bidx[0]].get("properties") if bidx else None
        return [(field_name(b) or data.get("name") or name, data)]
    names = []
    for k, i in enumerate(bidx):
        n = field_name(feats[i].get("properties")) or f"{name} {k + 1}"
        names.append(n if n not in names else f"{n} ({k + 1})")
    shapes = []
    for i in bidx:
        try:
            shapes.append(shapely.geometry.shape(feats[i]["geometry"]))
        except Exception:                   # an unreadable boundary: its own error comes later
            shapes.append(None)
    groups = [[i] for i in bidx]
    for i, f in enumerate(feats):
        if i in bidx:
            continue
        props = f.get("properties") if isinstance(f, dict) else None
        want = props.get("field") if isinstance(props, dict) else None
        k = names.index(str(want)) if want is not None and str(want) in names else None
        if k is None:
            k = _nearest(shapes, f)
        groups[k].append(i)
    out = []
    for n, g in zip(names, groups):
        sub = {k: v for k, v in data.items() if k != "features"}
        sub["features"] = [feats[i] for i in sorted(g)]
        sub["fieldplan_feature_index"] = sorted(g)
        out.append((n, sub))
    return out


def _nearest(shapes, feat):
    try:
        g = shapely.geometry.shape(feat["geometry"])
        p = shapely.Point(shapely.get_coordinates(g)[0])
    except Exception:
        return 0
    d = [math.inf if s is None else s.distance(p) for s in shapes]
    return int(np.argmin(d))

