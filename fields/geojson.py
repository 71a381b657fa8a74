"""Field GeoJSON in (RFC 7946, WGS84 lon/lat), plan GeoJSON out.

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

import dataclasses
import json
import math
import os
import warnings

import numpy as np
import shapely
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from .field import Field, FieldError, Row, Waypoint

ROLES = ("boundary", "row", "obstacle", "waypoint", "start", "guidance", "headland")
#: Largest bounding box of a field (km^2): no crop field is larger; coordinates that give a
#: larger one were misread (local metres taken for degrees, say).
MAX_EXTENT_KM2 = 100.0
#: Polygons with more vertices are simplified (tolerance reported).
MAX_VERTICES = 20_000
#: Latitudes beyond which UTM is not defined.
MAX_UTM_LAT_DEG = 84.0
DEFAULTS = {"row_width_m": 0.15, "headland_m": 6.0, "clearance_m": 0.02}


class FieldWarning(UserWarning):
    """Something in a field file was accepted with a repair or a guess."""


def _reject_constant(name):
    raise FieldError(f"field file is not valid GeoJSON: the literal {name} is not allowed in JSON")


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
        data = json.loads(text, parse_constant=_reject_constant)
    except RecursionError:
        raise FieldError(f"field file {path!r} is nested too deeply to be GeoJSON") from None
    except json.JSONDecodeError as exc:
        raise FieldError(f"field file {path!r} is not valid JSON: {exc.msg} at line {exc.lineno} "
                         f"column {exc.colno}") from None
    name = os.path.splitext(os.path.basename(path))[0]
    return data, name


def _label(i, feat):
    props = feat.get("properties")
    fid = feat.get("id", props.get("id") if isinstance(props, dict) else None)
    return f"feature {i}" + (f" (id {fid!r})" if fid is not None else "")


def _positions(coords, where, depth, notes):
    """Nested coordinate arrays to float arrays of 2D positions, checked."""
    if depth == 0:
        if not isinstance(coords, (list, tuple)) or len(coords) not in (2, 3) or \
                not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in coords):
            raise FieldError(f"{where}: expected a position [lon, lat] or [lon, lat, z], got {coords!r}")
        vals = [_finite(v) for v in coords]
        if any(v is None for v in vals):
            raise FieldError(f"{where}: coordinate out of range in {_short(coords)}")
        if len(coords) == 3:
            notes.add("3d")
        return vals[:2]
    if not isinstance(coords, (list, tuple)):
        raise FieldError(f"{where}: expected an array of coordinates, got {coords!r}")
    return [_positions(c, where, depth - 1, notes) for c in coords]


def _finite(v):
    """float(v) when v is a finite number (a huge integer is not), else None."""
    try:
        f = float(v)
    except (OverflowError, TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _short(value, n=60):
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


_DEPTH = {"Point": 0, "MultiPoint": 1, "LineString": 1, "MultiLineString": 2, "Polygon": 2,
          "MultiPolygon": 3}


def _geometry(feat, where, notes):
    geom = feat.get("geometry")
    if geom is None:
        raise FieldError(f"{where}: geometry is null")
    if not isinstance(geom, dict) or geom.get("type") not in _DEPTH:
        raise FieldError(f"{where}: unsupported geometry {geom.get('type') if isinstance(geom, dict) else geom!r}; "
                         f"expected one of {', '.join(_DEPTH)}")
    kind = geom["type"]
    coords = geom.get("coordinates")
    if coords is None or (isinstance(coords, list) and len(coords) == 0):
        raise FieldError(f"{where}: {kind} geometry is empty")
    dim3 = set()
    pos = _positions(coords, where, _DEPTH[kind], dim3)
    if dim3:
        notes.append(f"{where}: 3D positions, elevation ignored")
    return kind, pos


def _check_lonlat(pos_list, where):
    a = np.asarray([p for p in _flatten(pos_list)])
    if a.size and (np.any(np.abs(a[:, 0]) > 180) or np.any(np.abs(a[:, 1]) > 90)):
        raise FieldError(f"{where}: coordinates outside the lon/lat range (e.g. {a[np.argmax(np.abs(a).max(1))].tolist()}); "
                         "GeoJSON is WGS84 lon/lat (RFC 7946), or name a projected CRS in a 'crs' member")


def _flatten(pos):
    if pos and isinstance(pos[0], float):
        yield pos
    else:
        for p in pos:
            yield from _flatten(p)


def _legacy_crs(data):
    """The projected CRS named by a legacy 'crs' member, or None (WGS84 lon/lat)."""
    crs = data.get("crs")
    if crs is None:
        return None
    try:
        name = crs["properties"]["name"]
        c = CRS.from_user_input(name)
    except (KeyError, TypeError, CRSError):
        raise FieldError(f"field file: cannot understand its 'crs' member {_short(crs)}") from None
    if c.is_geographic:
        return None
    if not c.is_projected:
        raise FieldError(f"field file: 'crs' {name!r} is neither lon/lat nor a projected CRS")
    return c


def _map_positions(pos, fn):
    """Apply fn ((K, 2) array -> (K, 2) array) to every run of positions of a nested list."""
    if pos and isinstance(pos[0], float):
        return fn(np.asarray([pos]))[0].tolist()
    if pos and isinstance(pos[0], list) and pos[0] and isinstance(pos[0][0], float):
        return fn(np.asarray(pos)).tolist()
    return [_map_positions(p, fn) for p in pos]


def _utm_epsg(lon, lat, where):
    """The WGS84 / UTM zone (EPSG 326xx north, 327xx south) of positions (N,) degrees: the zone
    of their centre, the longitudes averaged on the circle (a field on the 180th meridian has
    longitudes near +180 and -180)."""
    lon0 = math.degrees(math.atan2(np.mean(np.sin(np.radians(lon))), np.mean(np.cos(np.radians(lon)))))
    lat0 = float(np.mean(lat))
    if abs(lat0) > MAX_UTM_LAT_DEG:
        raise FieldError(f"{where}: at latitude {lat0:.2f} the field lies outside the UTM zones "
                         f"(|latitude| <= {MAX_UTM_LAT_DEG:g})")
    zone = int((lon0 + 180.0) // 6.0) % 60 + 1
    return (32600 if lat0 >= 0 else 32700) + zone


def _simplified(g, where, notes, inwards):
    """g, or g simplified to at most MAX_VERTICES vertices and then moved by the tolerance
    (inwards for a boundary, outwards for a keep-out zone) so that it stays conservative."""
    n = int(shapely.get_num_coordinates(g))
    if n <= MAX_VERTICES:
        return g
    tol = 0.01
    while True:
        h = shapely.simplify(g, tol, preserve_topology=True)
        if shapely.get_num_coordinates(h) <= MAX_VERTICES:
            break
        tol *= 2.0
    h = h.buffer(-tol if inwards else tol, join_style="mitre")
    if h.is_empty:
        raise FieldError(f"{where}: {n} vertices could not be simplified (nothing is left)")
    notes.append(f"{where}: {n} vertices simplified to {int(shapely.get_num_coordinates(h))} "
                 f"(tolerance {tol:g} m, moved {'inwards' if inwards else 'outwards'} by it)")
    return h


def _polygonal(kind, pos, where, notes, to_xy, keep_in=False):
    def ring(r, what):
        a = to_xy(np.asarray(r))
        if len(a) >= 2 and np.allclose(a[0], a[-1]):
            a = a[:-1]
        keep = np.r_[True, np.any(np.abs(np.diff(a, axis=0)) > 1e-9, axis=1)]
        if not keep.all():
            notes.append(f"{where}: duplicate vertices removed")
        a = a[keep]
        if len(np.unique(np.round(a, 6), axis=0)) < 3:
            raise FieldError(f"{where}: {what} ring has fewer than 3 distinct vertices")
        return a

    polys = [pos] if kind == "Polygon" else pos
    out = []
    for p in polys:
        if not p:
            raise FieldError(f"{where}: polygon without rings")
        shell = ring(p[0], "outer")
        holes = [ring(h, "hole") for h in p[1:]]
        out.append(shapely.Polygon(shell, holes))
    g = out[0] if kind == "Polygon" else shapely.MultiPolygon(out)
    if not g.is_valid:
        reason = _invalid_reason(g)
        if shapely.is_valid_reason(g).startswith(UNREPAIRABLE):
            raise FieldError(f"{where}: invalid {kind} ({reason}); fix the geometry")
        fixed = shapely.make_valid(g)
        if fixed.geom_type != g.geom_type or fixed.is_empty or fixed.area <= 1e-6:
            what = "nothing with an area" if fixed.is_empty or fixed.area <= 1e-6 else f"a {fixed.geom_type}"
            raise FieldError(f"{where}: invalid {kind} ({reason}); repairing it would leave "
                             f"{what}, so it is refused: fix the geometry")
        notes.append(f"{where}: invalid {kind} ({reason}) repaired")
        g = fixed
    if g.area <= 1e-6:
        raise FieldError(f"{where}: {kind} has zero area (all its vertices on one line)")
    g = _simplified(g, where, notes, inwards=keep_in)
    return shapely.orient_polygons(g) if hasattr(shapely, "orient_polygons") else g


#: Invalid polygons that no repair can guess the meaning of.
UNREPAIRABLE = ("Hole lies outside shell", "Nested holes", "Nested shells")


def _invalid_reason(g) -> str:
    """What is wrong with an invalid polygon, in words (GEOS's reason, explained)."""
    reason = shapely.is_valid_reason(g)
    for key, words in (("Self-intersection", "its outline crosses itself, like a bow-tie"),
                       ("Ring Self-intersection", "a ring touches itself"),
                       ("Hole lies outside shell", "a hole lies outside its outer ring"),
                       ("Nested holes", "a hole lies inside another hole"),
                       ("Nested shells", "one part lies inside another"),
                       ("Interior is disconnected", "its holes cut it apart"),
                       ("Too few points", "a ring has too few points")):
        if reason.startswith(key):
            return f"{words}: {reason}"
    return reason


def _number(props, key, where, default, lo=0.0, hi=1e4, allow_zero=True):
    v = props.get(key, default)
    if v is None:
        return default
    f = None if isinstance(v, bool) or not isinstance(v, (int, float)) else _finite(v)
    if f is None or f < lo or f > hi or (not allow_zero and f == 0):
        raise FieldError(f"{where}: property {key!r} = {_short(v)}, expected a number in "
                         f"{'(' if not allow_zero else '['}{lo:g}, {hi:g}]")
    return f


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
                     f"got {_short(kind)}")


def field_name(props) -> str | None:
    """The field's name given by a boundary's properties: ``name``, FieldView's ``fieldName``,
    ``field_name`` or ``title``."""
    if not isinstance(props, dict):
        return None
    for k in ("name", "fieldName", "field_name", "title"):
        v = props.get(k)
        if isinstance(v, (str, int)) and not isinstance(v, bool) and str(v).strip():
            return str(v).strip()
    return None


def _role_of(feat):
    """A feature's role: its ``role`` property, or one read from its geometry type (None when
    neither says)."""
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
    bidx = [i for i, f in enumerate(feats) if _role_of(f) == "boundary"]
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


def build_field(data: dict, name: str) -> Field:
    """A :class:`Field` in local metres from a GeoJSON FeatureCollection (dict) of one field.

    Projects to the field's UTM zone (WGS84 / UTM, EPSG 326xx north or 327xx south, the zone
    of the boundary's centre) around a local origin at the boundary centroid rounded to the
    metre. Coordinates in a projected CRS named by a legacy ``crs`` member (of the file or of
    a geometry) are reprojected through lon/lat. ``heading_deg`` is a true bearing (clockwise
    from true North, as GNSS and farm software write it), turned into a grid heading with the
    meridian convergence at the waypoint. Raises FieldError naming the feature (index and id)
    and what is wrong, also for extents no crop field has.
    """
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise FieldError("field file: expected a GeoJSON FeatureCollection, got "
                         f"{data.get('type') if isinstance(data, dict) else type(data).__name__}")
    feats = data.get("features")
    if not isinstance(feats, list) or not feats:
        raise FieldError("field file: the FeatureCollection has no features")
    index = data.get("fieldplan_feature_index") or list(range(len(feats)))
    file_crs = _legacy_crs(data)
    notes: list[str] = []
    parsed = []
    for i, feat in zip(index, feats):
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise FieldError(f"feature {i}: expected a GeoJSON Feature")
        where = _label(i, feat)
        props = feat.get("properties")
        props = {} if props is None else props
        if not isinstance(props, dict):
            raise FieldError(f"{where}: properties must be an object, got {type(props).__name__}")
        kind, pos = _geometry(feat, where, notes)
        geom_crs = _legacy_crs(feat["geometry"])
        crs = geom_crs if geom_crs is not None else file_crs
        if crs is not None:
            pos = _map_positions(pos, _reprojector(crs, where, notes))
        _check_lonlat(pos, where)
        role = props.get("role")
        if role is None:
            role = {"Polygon": "boundary", "MultiPolygon": "boundary", "LineString": "row",
                    "MultiLineString": "row", "Point": "waypoint"}.get(kind)
            if role is None:
                raise FieldError(f"{where}: no role and a {kind} geometry; set properties.role to "
                                 f"one of {', '.join(ROLES)}")
            notes.append(f"{where}: no role given, read as {role} ({kind})")
        elif role not in ROLES:
            raise FieldError(f"{where}: unknown role {_short(role)}; expected one of {', '.join(ROLES)}")
        parsed.append((i, where, props, role, kind, pos))

    boundaries = [p for p in parsed if p[3] == "boundary"]
    if not boundaries:
        raise FieldError("field file: no boundary (a Polygon feature with role 'boundary')")
    if len(boundaries) > 1:
        raise FieldError(f"field file: {len(boundaries)} boundaries ({', '.join(b[1] for b in boundaries)}); "
                         "expected one (use a MultiPolygon for several parts)")

    # projection: the UTM zone of the boundary's centre, around a local origin
    bi, bwhere, bprops, _, bkind, bpos_ = boundaries[0]
    bpos = np.asarray(list(_flatten(bpos_)))
    epsg = _utm_epsg(bpos[:, 0], bpos[:, 1], bwhere)
    to_utm = Transformer.from_crs(4326, epsg, always_xy=True)
    e, n = to_utm.transform(bpos[:, 0], bpos[:, 1], errcheck=True)
    origin = (float(np.round(np.mean(e))), float(np.round(np.mean(n))))
    to_lonlat = Transformer.from_crs(epsg, 4326, always_xy=True)

    def to_xy(a):
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        x, y = to_utm.transform(a[:, 0], a[:, 1], errcheck=True)
        return np.stack([np.asarray(x) - origin[0], np.asarray(y) - origin[1]], -1)

    if bkind not in ("Polygon", "MultiPolygon"):
        raise FieldError(f"{bwhere}: a boundary must be a Polygon or MultiPolygon, got {bkind}")
    _check_extent(to_xy(bpos), bpos, bwhere, epsg, file_crs is not None)
    boundary = _polygonal(bkind, bpos_, bwhere, notes, to_xy, keep_in=True)
    settings = {k: _number(bprops, k, bwhere, v) for k, v in DEFAULTS.items()}
    headlands = [p for p in parsed if p[3] == "headland"]
    if headlands and bprops.get("headland_m") is None:
        settings["headland_m"] = _headland_width(boundary, headlands, notes, to_xy)
    if settings["row_width_m"] <= 0:
        raise FieldError(f"{bwhere}: property 'row_width_m' must be positive")
    inner = boundary.buffer(-settings["headland_m"])
    if settings["headland_m"] > 0 and inner.is_empty:
        raise FieldError(f"{bwhere}: headland_m = {settings['headland_m']:g} m is wider than the field "
                         f"(nothing is left inside it; the field is at most "
                         f"{2 * _inradius(boundary):.1f} m across)")

    obstacles, rows, waypoints, guidance, starts = [], [], [], [], []
    by_index = dict(zip(index, feats))
    for i, where, props, role, kind, pos in parsed:
        if role == "obstacle":
            if kind == "Point":
                r = _number(props, "radius", where, None, lo=0.0, hi=1e4, allow_zero=False)
                if r is None:
                    raise FieldError(f"{where}: a Point obstacle needs a 'radius' in metres")
                obstacles.append(shapely.Point(to_xy(pos)[0]).buffer(r, quad_segs=16))
            elif kind in ("Polygon", "MultiPolygon"):
                g = _polygonal(kind, pos, where, notes, to_xy)
                obstacles.extend(list(g.geoms) if g.geom_type == "MultiPolygon" else [g])
            else:
                raise FieldError(f"{where}: an obstacle must be a Polygon or a Point with a radius, got {kind}")
        elif role == "row":
            if kind not in ("LineString", "MultiLineString"):
                raise FieldError(f"{where}: a row must be a LineString, got {kind}")
            width = _number(props, "width", where, settings["row_width_m"], lo=0.0, hi=100.0, allow_zero=False)
            lines = [pos] if kind == "LineString" else pos
            for ln in lines:
                xy = to_xy(np.asarray(ln))
                keep = np.r_[True, np.any(np.abs(np.diff(xy, axis=0)) > 1e-9, axis=1)]
                xy = xy[keep]
                if len(xy) < 2:
                    raise FieldError(f"{where}: a row needs at least 2 distinct positions")
                out = float(np.max(shapely.distance(boundary, shapely.points(xy))))
                if out > settings["headland_m"] + ROW_OUTSIDE_SLACK_M:
                    raise FieldError(f"{where}: the row reaches {out:.1f} m outside the field boundary "
                                     f"(more than the {settings['headland_m']:g} m headland): "
                                     "is it a row of this field?")
                rows.append(Row(line=shapely.LineString(xy), width_m=width, feature_index=i))
        elif role == "guidance":
            guidance.append(_guidance_line(kind, pos, props, where, to_xy, boundary))
        elif role == "start":
            if kind != "Point":
                raise FieldError(f"{where}: a start must be a Point, got {kind}")
            starts.append((where, props, pos))
        elif role == "waypoint":
            if kind != "Point":
                raise FieldError(f"{where}: a waypoint must be a Point, got {kind}")
            wid = props.get("id", by_index[i].get("id"))
            if wid is None:
                wid = f"wp{len(waypoints) + 1}"
                notes.append(f"{where}: waypoint without id, named {wid!r}")
            wid = str(wid)
            hdg = props.get("heading_deg")
            if hdg is not None:
                hdg = _number(props, "heading_deg", where, None, lo=-360.0, hi=360.0)
            dwell = _number(props, "dwell_s", where, 0.0, lo=0.0, hi=86400.0)
            xy = to_xy(pos)[0]
            waypoints.append((Waypoint(id=wid, xy=(float(xy[0]), float(xy[1])), heading_rad=None,
                                       dwell_s=dwell, feature_index=i), hdg))

    ids = [w.id for w, _ in waypoints]
    dup = sorted({x for x in ids if ids.count(x) > 1})
    if dup:
        raise FieldError(f"field file: duplicate waypoint id(s) {', '.join(map(repr, dup))}")
    if len(starts) > 1:
        raise FieldError(f"field file: {len(starts)} start points ({', '.join(w for w, _, _ in starts)}); "
                         "expected at most one")
    start = None
    if starts:
        where, props, pos = starts[0]
        xy = to_xy(pos)[0]
        hdg = _number(props, "heading_deg", where, None, lo=-360.0, hi=360.0)
        i = parsed[[p[1] for p in parsed].index(where)][0]
        start = (Waypoint(id=str(props.get("id", "start")), xy=(float(xy[0]), float(xy[1])),
                          heading_rad=None, dwell_s=0.0, feature_index=i), hdg)
    fld = Field(name=name, epsg=epsg, origin_utm=origin, boundary=boundary,
                obstacles=tuple(obstacles), rows=tuple(rows), waypoints=(),
                row_width_m=settings["row_width_m"], headland_m=settings["headland_m"],
                clearance_m=settings["clearance_m"], notes=(), guidance=tuple(guidance),
                _to_utm=to_utm, _to_lonlat=to_lonlat)
    if any(isinstance(g, tuple) for g in guidance):
        r = math.hypot(*np.ptp(np.asarray(boundary.bounds).reshape(2, 2), axis=0))
        lines = []
        for g in guidance:
            if isinstance(g, tuple):
                p, hdg = g
                h = float(fld.heading_from_bearing(hdg, p[None])[0])
                u = np.array([math.cos(h), math.sin(h)])
                g = shapely.LineString([p - r * u, p + r * u])
            lines.append(g)
        fld = dataclasses.replace(fld, guidance=tuple(lines))
    fld = _with_headings(fld, waypoints, by_index, notes)
    if start is not None:
        fld = dataclasses.replace(fld, start=_with_headings(fld, [start], by_index, notes).waypoints[0],
                                  waypoints=fld.waypoints, notes=fld.notes)
    _check_waypoints(fld, by_index)
    for n in notes:
        warnings.warn(n, FieldWarning, stacklevel=2)
    return fld


#: A row may reach this far (m) beyond the headland outside the boundary before it is refused.
ROW_OUTSIDE_SLACK_M = 1.0
#: A waypoint this close (m) to a row's centreline stands between rows: its default heading
#: is along that row.
ROW_HEADING_REACH_M = 1.0


def _reprojector(crs, where, notes):
    """fn ((K, 2) in ``crs`` -> (K, 2) lon/lat degrees), noting the reprojection once."""
    epsg = crs.to_epsg()
    label = f"EPSG:{epsg}" if epsg else crs.name
    unit = crs.axis_info[0].unit_name if crs.axis_info else "unknown unit"
    msg = (f"field file names the projected CRS {label} ({unit}) in a legacy 'crs' member; "
           "its coordinates are reprojected through lon/lat into the field's UTM zone")
    if msg not in notes:
        notes.append(msg)
    return lonlat_converter(crs, f"{where}: cannot reproject from {label}")


def lonlat_converter(crs, failure: str):
    """fn ((K, 2) coordinates in ``crs`` -> (K, 2) WGS84 lon/lat degrees); a point it cannot
    transform raises FieldError(``failure``: pyproj's reason)."""
    tr = Transformer.from_crs(crs, 4326, always_xy=True)

    def fn(a):
        try:
            lon, lat = tr.transform(a[:, 0], a[:, 1], errcheck=True)
        except Exception as exc:   # pyproj.ProjError
            raise FieldError(f"{failure}: {exc}") from None
        return np.stack([lon, lat], -1)
    return fn


def _check_extent(xy, lonlat, where, epsg, projected):
    """Refuse a boundary whose bounding box is larger than any crop field, saying how its
    coordinates were read."""
    w, h = np.ptp(xy[:, 0]), np.ptp(xy[:, 1])
    if w * h <= MAX_EXTENT_KM2 * 1e6 and max(w, h) <= 2e3 * math.sqrt(MAX_EXTENT_KM2):
        return
    how = ("reprojected from its 'crs'" if projected else
           f"read as WGS84 lon/lat degrees, e.g. {np.round(lonlat[0], 6).tolist()}")
    hint = "" if projected else ("; coordinates in metres need a 'crs' member naming their projected CRS")
    raise FieldError(f"{where}: the boundary spans {w / 1e3:.1f} x {h / 1e3:.1f} km in EPSG:{epsg} "
                     f"(coordinates {how}): larger than a crop field (at most {MAX_EXTENT_KM2:g} km^2)"
                     + hint)


def _guidance_line(kind, pos, props, where, to_xy, boundary):
    """A guidance line in local metres: an AB line (LineString), or for an A+ line (a Point
    with ``heading_deg``, a true bearing) its point and bearing, drawn across the field once
    the field is projected."""
    if kind == "LineString":
        xy = to_xy(np.asarray(pos))
        if len(xy) < 2 or np.allclose(xy[0], xy[-1]):
            raise FieldError(f"{where}: a guidance line needs two distinct ends")
        return shapely.LineString(xy)
    if kind == "Point":
        hdg = _number(props, "heading_deg", where, None, lo=-360.0, hi=360.0)
        if hdg is None:
            raise FieldError(f"{where}: a guidance Point (an A+ line) needs a 'heading_deg'")
        return (to_xy(pos)[0], hdg)          # an A+ line: drawn once the field is projected
    raise FieldError(f"{where}: a guidance must be a LineString (AB) or a Point with heading_deg (A+), got {kind}")


def _headland_width(boundary, headlands, notes, to_xy):
    """Width (m) of a headland polygon: the inward offset of the boundary whose strip has the
    polygon's area (bisection), the polygon read as the strip when it has holes (or does not
    cover the field's middle), else as the worked area inside the strip."""
    i, where, props, role, kind, pos = headlands[0]
    if kind not in ("Polygon", "MultiPolygon"):
        raise FieldError(f"{where}: a headland must be a Polygon, got {kind}")
    h = _polygonal(kind, pos, where, notes, to_xy)
    strip = h if any(len(p.interiors) for p in shapely.get_parts(h)) or \
        not h.covers(boundary.representative_point()) else boundary.difference(h)
    shell = shapely.union_all([shapely.Polygon(p.exterior) for p in shapely.get_parts(boundary)])
    target = float(strip.intersection(shell).area)
    lo, hi = 0.0, _inradius(shell)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        inner = shell.buffer(-mid, join_style="mitre")
        lo, hi = (mid, hi) if shell.area - inner.area < target else (lo, mid)
    width = round(0.5 * (lo + hi), 2)
    notes.append(f"{where}: headland polygon read as a {width:g} m wide headland")
    return width


def _with_headings(fld, waypoints, feats, notes):
    """The field with its waypoints, headings turned from true bearings into grid headings; a
    waypoint without a heading that stands between rows heads along its row."""
    lines = [r.line for r in fld.rows]
    tree = shapely.STRtree(lines) if lines else None
    out = []
    for w, hdg in waypoints:
        heading = None
        if hdg is not None:
            heading = float(fld.heading_from_bearing(hdg, np.array([w.xy]))[0])
        elif tree is not None:
            p = shapely.Point(w.xy)
            j = tree.nearest(p)
            line = lines[j]
            if line.distance(p) <= ROW_HEADING_REACH_M:
                s = line.project(p)
                a = np.asarray(line.interpolate(max(s - 0.5, 0.0)).coords[0])
                b = np.asarray(line.interpolate(min(s + 0.5, line.length)).coords[0])
                d = b - a
                heading = math.atan2(d[1], d[0])
                if heading <= -math.pi / 2 or heading > math.pi / 2:     # one of the two ways
                    heading = math.atan2(-d[1], -d[0])
                bearing = float(fld.bearing_from_heading(heading, np.array([w.xy]))[0])
                notes.append(f"{_label(w.feature_index, feats[w.feature_index])}: waypoint {w.id!r} "
                             f"has no heading_deg; it heads along its row ({bearing:.1f} deg)")
        out.append(dataclasses.replace(w, heading_rad=heading))
    return dataclasses.replace(fld, waypoints=tuple(out), notes=tuple(notes))


def _inradius(poly) -> float:
    lo, hi = 0.0, max(poly.bounds[2] - poly.bounds[0], poly.bounds[3] - poly.bounds[1])
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if not poly.buffer(-mid).is_empty else (lo, mid)
    return lo


def _check_waypoints(fld: Field, feats):
    for w in fld.waypoints + ((fld.start,) if fld.start is not None else ()):
        where = _label(w.feature_index, feats[w.feature_index])
        p = shapely.Point(w.xy)
        if not fld.boundary.covers(p):
            raise FieldError(f"{where}: waypoint {w.id!r} is outside the field boundary "
                             f"({fld.boundary.exterior.distance(p) if hasattr(fld.boundary, 'exterior') else fld.boundary.distance(p):.2f} m from it)")
        for ob in fld.obstacles:
            if ob.covers(p):
                raise FieldError(f"{where}: waypoint {w.id!r} is on an obstacle "
                                 f"({ob.exterior.distance(p):.2f} m from free ground)")
        if fld.rows:
            c = float(fld.band_clearance(np.array([w.xy]))[0])
            if c < 0:
                raise FieldError(f"{where}: waypoint {w.id!r} is on a crop band "
                                 f"({-c:.2f} m from free ground between the rows)")
