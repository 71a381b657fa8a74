"""A :class:`fieldplan.fields.Field` in local metres from the FeatureCollection of one field
(WGS84 lon/lat, roles set): what every format's reader gives (GeoJSON, ISOXML, GDAL formats).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import shapely
from pyproj import Transformer

from .features import (check_lonlat, flatten, geometry, label, legacy_crs, lonlat_converter, map_positions,
                       number, polygonal, short)
from .field import Field, FieldError, FieldWarning, Row, Waypoint
from .geojson import ROLES
from .reading import ReadSettings, align_headings

#: Largest bounding box of a field (km^2): no crop field is larger; coordinates that give a
#: larger one were misread (local metres taken for degrees, say).
MAX_EXTENT_KM2 = 100.0
#: Latitudes beyond which UTM is not defined.
MAX_UTM_LAT_DEG = 84.0
DEFAULTS = {"row_width_m": 0.15, "headland_m": 6.0, "clearance_m": 0.02}


def utm_epsg(lon, lat, where):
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



#: Values of a waypoint's ``direction`` property.
WAYPOINT_DIRECTIONS = ("given", "either")


def build_field(data: dict, name: str, settings: ReadSettings | None = None) -> Field:
    """A :class:`Field` in local metres from a GeoJSON FeatureCollection (dict) of one field.

    Projects to the field's UTM zone (WGS84 / UTM, EPSG 326xx north or 327xx south, the zone
    of the boundary's centre) around a local origin at the boundary centroid rounded to the
    metre. Coordinates in a projected CRS named by a legacy ``crs`` member (of the file or of
    a geometry) are reprojected through lon/lat. ``heading_deg`` is a true bearing (clockwise
    from true North, as GNSS and farm software write it), turned into a grid heading with the
    meridian convergence at the waypoint; one between rows within the settings' heading
    tolerance of its row is turned onto it (:func:`fieldplan.fields.reading.align_headings`,
    noted). An obstacle point without a ``radius`` keeps the robot the settings'
    ``obstacle_radius_m`` away, an obstacle line without a ``width_m`` half their
    ``obstacle_width_m`` on either side (noted). Raises FieldError naming the feature (index and
    id) and what is wrong, also for extents no crop field has.
    """
    settings = ReadSettings() if settings is None else settings
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise FieldError("field file: expected a GeoJSON FeatureCollection, got "
                         f"{data.get('type') if isinstance(data, dict) else type(data).__name__}")
    feats = data.get("features")
    if not isinstance(feats, list) or not feats:
        raise FieldError("field file: the FeatureCollection has no features")
    index = data.get("fieldplan_feature_index") or list(range(len(feats)))
    file_crs = legacy_crs(data)
    notes: list[str] = []
    parsed = []
    for i, feat in zip(index, feats):
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise FieldError(f"feature {i}: expected a GeoJSON Feature")
        where = label(i, feat)
        props = feat.get("properties")
        props = {} if props is None else props
        if not isinstance(props, dict):
            raise FieldError(f"{where}: properties must be an object, got {type(props).__name__}")
        kind, pos = geometry(feat, where, notes)
        geom_crs = legacy_crs(feat["geometry"])
        crs = geom_crs if geom_crs is not None else file_crs
        if crs is not None:
            pos = map_positions(pos, _reprojector(crs, where, notes))
        check_lonlat(pos, where)
        role = props.get("role")
        if role is None:
            role = {"Polygon": "boundary", "MultiPolygon": "boundary", "LineString": "row",
                    "MultiLineString": "row", "Point": "waypoint"}.get(kind)
            if role is None:
                raise FieldError(f"{where}: no role and a {kind} geometry; set properties.role to "
                                 f"one of {', '.join(ROLES)}")
            notes.append(f"{where}: no role given, read as {role} ({kind})")
        elif role not in ROLES:
            raise FieldError(f"{where}: unknown role {short(role)}; expected one of {', '.join(ROLES)}")
        parsed.append((i, where, props, role, kind, pos))

    boundaries = [p for p in parsed if p[3] == "boundary"]
    if not boundaries:
        raise FieldError("field file: no boundary (a Polygon feature with role 'boundary')")
    if len(boundaries) > 1:
        raise FieldError(f"field file: {len(boundaries)} boundaries ({', '.join(b[1] for b in boundaries)}); "
                         "expected one (use a MultiPolygon for several parts)")

    # projection: the UTM zone of the boundary's centre, around a local origin
    bi, bwhere, bprops, _, bkind, bpos_ = boundaries[0]
    bpos = np.asarray(list(flatten(bpos_)))
    epsg = utm_epsg(bpos[:, 0], bpos[:, 1], bwhere)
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
    boundary = polygonal(bkind, bpos_, bwhere, notes, to_xy, keep_in=True)
    given = {k: number(bprops, k, bwhere, v) for k, v in DEFAULTS.items()}
    headlands = [p for p in parsed if p[3] == "headland"]
    if headlands and bprops.get("headland_m") is None:
        given["headland_m"] = _headland_width(boundary, headlands, notes, to_xy)
    if given["row_width_m"] <= 0:
        raise FieldError(f"{bwhere}: property 'row_width_m' must be positive")
    inner = boundary.buffer(-given["headland_m"])
    if given["headland_m"] > 0 and inner.is_empty:
        raise FieldError(f"{bwhere}: headland_m = {given['headland_m']:g} m is wider than the field "
                         f"(nothing is left inside it; the field is at most "
                         f"{2 * _inradius(boundary):.1f} m across)")

    obstacles, rows, waypoints, guidance, starts = [], [], [], [], []
    by_index = dict(zip(index, feats))
    for i, where, props, role, kind, pos in parsed:
        if role == "obstacle":
            if kind == "Point":
                r = number(props, "radius", where, None, lo=0.0, hi=1e4, allow_zero=False)
                if r is None:
                    r = settings.obstacle_radius_m
                    notes.append(f"{where}: a point obstacle without a 'radius': a keep-out disc of {r:g} m "
                                 "radius (the default, --obstacle-radius)")
                obstacles.append(shapely.Point(to_xy(pos)[0]).buffer(r, quad_segs=16))
            elif kind in ("LineString", "MultiLineString"):
                w = number(props, "width_m", where, None, lo=0.0, hi=1e3, allow_zero=False)
                if w is None:
                    w = settings.obstacle_width_m
                    notes.append(f"{where}: a line obstacle (a fence, say) without a 'width_m': kept out "
                                 f"{w / 2:g} m on either side (the default width {w:g} m, --obstacle-width)")
                for ln in ([pos] if kind == "LineString" else pos):
                    xy = to_xy(np.asarray(ln))
                    if len(np.unique(np.round(xy, 6), axis=0)) < 2:
                        raise FieldError(f"{where}: a line obstacle needs at least 2 distinct positions")
                    obstacles.append(shapely.LineString(xy).buffer(w / 2.0, quad_segs=16))
            elif kind in ("Polygon", "MultiPolygon"):
                g = polygonal(kind, pos, where, notes, to_xy)
                obstacles.extend(list(g.geoms) if g.geom_type == "MultiPolygon" else [g])
            else:
                raise FieldError(f"{where}: an obstacle must be a Polygon, a LineString (a fence) or a Point "
                                 f"(a pole), got {kind}")
        elif role == "row":
            if kind not in ("LineString", "MultiLineString"):
                raise FieldError(f"{where}: a row must be a LineString, got {kind}")
            width = number(props, "width", where, given["row_width_m"], lo=0.0, hi=100.0, allow_zero=False)
            lines = [pos] if kind == "LineString" else pos
            for ln in lines:
                xy = to_xy(np.asarray(ln))
                keep = np.r_[True, np.any(np.abs(np.diff(xy, axis=0)) > 1e-9, axis=1)]
                xy = xy[keep]
                if len(xy) < 2:
                    raise FieldError(f"{where}: a row needs at least 2 distinct positions")
                out = float(np.max(shapely.distance(boundary, shapely.points(xy))))
                if out > given["headland_m"] + ROW_OUTSIDE_SLACK_M:
                    raise FieldError(f"{where}: the row reaches {out:.1f} m outside the field boundary "
                                     f"(more than the {given['headland_m']:g} m headland): "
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
                hdg = number(props, "heading_deg", where, None, lo=-360.0, hi=360.0)
            dwell = number(props, "dwell_s", where, 0.0, lo=0.0, hi=86400.0)
            way = props.get("direction", "given")
            if way not in WAYPOINT_DIRECTIONS:
                raise FieldError(f"{where}: property 'direction' = {short(way)}: expected one of "
                                 f"{', '.join(map(repr, WAYPOINT_DIRECTIONS))} (either: the heading may be "
                                 "taken either way)")
            xy = to_xy(pos)[0]
            waypoints.append((Waypoint(id=wid, xy=(float(xy[0]), float(xy[1])), heading_rad=None,
                                       dwell_s=dwell, feature_index=i, either_way=way == "either"), hdg))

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
        hdg = number(props, "heading_deg", where, None, lo=-360.0, hi=360.0)
        i = parsed[[p[1] for p in parsed].index(where)][0]
        start = (Waypoint(id=str(props.get("id", "start")), xy=(float(xy[0]), float(xy[1])),
                          heading_rad=None, dwell_s=0.0, feature_index=i), hdg)
    fld = Field(name=name, epsg=epsg, origin_utm=origin, boundary=boundary,
                obstacles=tuple(obstacles), rows=tuple(rows), waypoints=(),
                row_width_m=given["row_width_m"], headland_m=given["headland_m"],
                clearance_m=given["clearance_m"], notes=(), guidance=tuple(guidance),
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
    fld, aligned = align_headings(fld, settings.heading_tolerance_deg)
    notes.extend(aligned)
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
        hdg = number(props, "heading_deg", where, None, lo=-360.0, hi=360.0)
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
    h = polygonal(kind, pos, where, notes, to_xy)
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
    out = []
    for w, hdg in waypoints:
        heading = None
        if hdg is not None:
            heading = float(fld.heading_from_bearing(hdg, np.array([w.xy]))[0])
        else:
            row, dist = fld.row_heading(w.xy)
            if dist <= ROW_HEADING_REACH_M:
                heading = row
                bearing = float(fld.bearing_from_heading(heading, np.array([w.xy]))[0])
                notes.append(f"{label(w.feature_index, feats[w.feature_index])}: waypoint {w.id!r} "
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
        where = label(w.feature_index, feats[w.feature_index])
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
