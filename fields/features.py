"""A field file's features checked, whatever their format: positions, geometries (repaired
where a repair keeps their meaning), numbers of their properties, legacy CRS members, and the
conversion of coordinates to WGS84 lon/lat. Every error names the feature and what is wrong.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from .field import FieldError

#: Polygons with more vertices are simplified (tolerance reported).
MAX_VERTICES = 20_000


def label(i, feat):
    """How a message names a feature: its index, and its id or else its name when it has one.

    >>> label(3, {"properties": {"name": "pole"}})
    "feature 3 ('pole')"
    """
    props = feat.get("properties")
    props = props if isinstance(props, dict) else {}
    fid = feat.get("id", props.get("id"))
    if fid is not None:
        return f"feature {i} (id {short(fid)})"
    name = props.get("name")
    return f"feature {i}" + (f" ({short(name)})" if isinstance(name, str) and name.strip() else "")


def positions(coords, where, depth, notes):
    """Nested coordinate arrays to float arrays of 2D positions, checked."""
    if depth == 0:
        if not isinstance(coords, (list, tuple)) or len(coords) not in (2, 3) or \
                not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in coords):
            raise FieldError(f"{where}: expected a position [lon, lat] or [lon, lat, z], got {coords!r}")
        vals = [finite(v) for v in coords]
        if any(v is None for v in vals):
            raise FieldError(f"{where}: coordinate out of range in {short(coords)}")
        if len(coords) == 3:
            notes.add("3d")
        return vals[:2]
    if not isinstance(coords, (list, tuple)):
        raise FieldError(f"{where}: expected an array of coordinates, got {coords!r}")
    return [positions(c, where, depth - 1, notes) for c in coords]


def finite(v):
    """float(v) when v is a finite number (a huge integer is not), else None."""
    try:
        f = float(v)
    except (OverflowError, TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def short(value, n=60):
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


_DEPTH = {"Point": 0, "MultiPoint": 1, "LineString": 1, "MultiLineString": 2, "Polygon": 2,
          "MultiPolygon": 3}


def geometry(feat, where, notes):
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
    pos = positions(coords, where, _DEPTH[kind], dim3)
    if dim3:
        notes.append(f"{where}: 3D positions, elevation ignored")
    return kind, pos


def check_lonlat(pos_list, where):
    a = np.asarray([p for p in flatten(pos_list)])
    if a.size and (np.any(np.abs(a[:, 0]) > 180) or np.any(np.abs(a[:, 1]) > 90)):
        raise FieldError(f"{where}: coordinates outside the lon/lat range (e.g. {a[np.argmax(np.abs(a).max(1))].tolist()}); "
                         "GeoJSON is WGS84 lon/lat (RFC 7946), or name a projected CRS in a 'crs' member")


def flatten(pos):
    if pos and isinstance(pos[0], float):
        yield pos
    else:
        for p in pos:
            yield from flatten(p)


def legacy_crs(data):
    """The projected CRS named by a legacy 'crs' member, or None (WGS84 lon/lat)."""
    crs = data.get("crs")
    if crs is None:
        return None
    try:
        name = crs["properties"]["name"]
        c = CRS.from_user_input(name)
    except (KeyError, TypeError, CRSError):
        raise FieldError(f"field file: cannot understand its 'crs' member {short(crs)}") from None
    if c.is_geographic:
        return None
    if not c.is_projected:
        raise FieldError(f"field file: 'crs' {name!r} is neither lon/lat nor a projected CRS")
    return c


def map_positions(pos, fn):
    """Apply fn ((K, 2) array -> (K, 2) array) to every run of positions of a nested list."""
    if pos and isinstance(pos[0], float):
        return fn(np.asarray([pos]))[0].tolist()
    if pos and isinstance(pos[0], list) and pos[0] and isinstance(pos[0][0], float):
        return fn(np.asarray(pos)).tolist()
    return [map_positions(p, fn) for p in pos]



def simplified(g, where, notes, inwards):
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


def polygonal(kind, pos, where, notes, to_xy, keep_in=False):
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
        reason = invalid_reason(g)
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
    g = simplified(g, where, notes, inwards=keep_in)
    return shapely.orient_polygons(g) if hasattr(shapely, "orient_polygons") else g


#: Invalid polygons that no repair can guess the meaning of.
UNREPAIRABLE = ("Hole lies outside shell", "Nested holes", "Nested shells")


def invalid_reason(g) -> str:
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


def number(props, key, where, default, lo=0.0, hi=1e4, allow_zero=True):
    v = props.get(key, default)
    if v is None:
        return default
    f = None if isinstance(v, bool) or not isinstance(v, (int, float)) else finite(v)
    if f is None or f < lo or f > hi or (not allow_zero and f == 0):
        raise FieldError(f"{where}: property {key!r} = {short(v)}, expected a number in "
                         f"{'(' if not allow_zero else '['}{lo:g}, {hi:g}]")
    return f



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

