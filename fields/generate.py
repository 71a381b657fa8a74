"""What a bare boundary lacks, generated: crop rows, the row angle, and sampling waypoints.

Everything here is deterministic (no random state): the same field and options give the same
rows and points. Angles are true bearings in degrees clockwise from true North, as farm
software gives them; the geometry is the field's local metres.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
from dataclasses import dataclass

import numpy as np
import shapely

from .field import Field, FieldError, Row, Waypoint

#: One acre in square metres (international acre).
ACRE_M2 = 4046.8564224
#: Units of a grid cell area.
AREA_UNITS_M2 = {"ha": 1e4, "ac": ACRE_M2, "acre": ACRE_M2, "acres": ACRE_M2, "m2": 1.0}
#: A grid cell with less than this share of its area in the worked area gets no point.
MIN_CELL_SHARE = 0.25
#: Reach (m) within which a point looks for crop rows to snap between.
SNAP_REACH_M = 3.0
#: Shifts along the row (m) tried when the robot does not fit at the snapped point.
ALONG_SHIFTS_M = (0.0, 1.0, -1.0, 2.0, -2.0, 4.0, -4.0, 8.0, -8.0)
#: Most points generated.
MAX_POINTS = 2000


def generate_rows(field: Field, spacing: float, width: float, angle_deg: float,
                  headland: float | None = None) -> Field:
    """A copy of ``field`` with parallel crop rows clipped to the boundary minus the headland.

    The rows are straight in the field's UTM grid and lie at offsets k * spacing + spacing / 2
    from the boundary's centroid, so a robot whose track is a multiple of the spacing straddles
    them.

    Parameters
    ----------
    field : Field
        The field.
    spacing, width : float
        Row spacing and crop band width, m.
    angle_deg : float
        Row direction, a true bearing (degrees clockwise from true North) at the centroid.
    headland : float, optional
        Headland width, m (default the field's).

    Returns
    -------
    Field
        The field with the rows.

    Raises
    ------
    FieldError
        If a size is not positive or no row fits.
    """
    for nm, v, lo in (("spacing", spacing, 0.0), ("width", width, 0.0)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > lo):
            raise FieldError(f"generate_rows: {nm} = {v!r}, expected a positive number of metres")
    if not width < spacing:
        raise FieldError(f"generate_rows: width {width:g} m must be less than the spacing {spacing:g} m")
    if not (isinstance(angle_deg, (int, float)) and math.isfinite(angle_deg)):
        raise FieldError(f"generate_rows: angle_deg = {angle_deg!r}, expected degrees")
    hl = field.headland_m if headland is None else float(headland)
    if not (math.isfinite(hl) and hl >= 0):
        raise FieldError(f"generate_rows: headland = {headland!r}, expected metres >= 0")
    inner = field.boundary.buffer(-hl) if hl > 0 else field.boundary
    if inner.is_empty:
        raise FieldError(f"generate_rows: headland {hl:g} m is wider than the field")
    for ob in field.obstacles:
        inner = inner.difference(ob.buffer(hl))
    c = np.asarray(field.boundary.centroid.coords[0])
    h = float(field.heading_from_bearing(angle_deg, c[None])[0])
    u = np.array([math.cos(h), math.sin(h)])           # along the rows
    nrm = np.array([-u[1], u[0]])
    minx, miny, maxx, maxy = field.boundary.bounds
    half = math.hypot(maxx - minx, maxy - miny)
    n_max = int(half / spacing) + 1
    if 2 * n_max > 200_000:
        raise FieldError(f"generate_rows: {2 * n_max} rows of {spacing:g} m would be needed; "
                         "is the spacing in metres?")
    k = np.arange(-n_max, n_max)
    offs = (k + 0.5) * spacing
    starts = c + offs[:, None] * nrm - half * u
    ends = c + offs[:, None] * nrm + half * u
    lines = shapely.linestrings(np.stack([starts, ends], 1))
    clipped = shapely.intersection(lines, inner)
    rows = []
    for g in clipped:
        for part in getattr(g, "geoms", [g]):
            if part.geom_type == "LineString" and part.length > 1e-6:
                rows.append(Row(line=part, width_m=float(width), feature_index=-1))
    return dataclasses.replace(field, rows=tuple(rows), row_width_m=float(width),
                               headland_m=hl, _cache={})


def row_angle_deg(field: Field) -> tuple[float, str]:
    """The row direction for generated rows, and where it comes from.

    The first guidance (AB) line of the field when it has one, else the long axis of the
    boundary's minimum rotated rectangle.

    Parameters
    ----------
    field : Field
        The field.

    Returns
    -------
    angle_deg : float
        A true bearing in [0, 180) degrees.
    source : str
        Where it comes from, in words.
    """
    if field.guidance:
        line = field.guidance[0]
        xy = np.asarray(line.coords)
        d = xy[-1] - xy[0]
        source = "the guidance line"
    else:
        rect = np.asarray(shapely.minimum_rotated_rectangle(field.boundary).exterior.coords)[:4]
        e = np.diff(np.vstack([rect, rect[:1]]), axis=0)
        d = e[int(np.argmax(np.hypot(e[:, 0], e[:, 1])))]
        xy = rect
        source = "the long axis of the boundary's minimum rotated rectangle"
    mid = np.asarray(field.boundary.centroid.coords[0])[None]
    bearing = float(field.bearing_from_heading(math.atan2(d[1], d[0]), mid)[0]) % 180.0
    return (0.0 if bearing > 180.0 - 1e-9 else bearing), source


# -- waypoints ----------------------------------------------------------------------------------

class WaypointKind(enum.StrEnum):
    GRID = "grid"          # one point per cell of a regular grid
    COUNT = "count"        # N points spread evenly (a Halton sequence)
    ZONES = "zones"        # one point per management zone
    W = "w"                # N stops along a W-shaped scouting walk


@dataclass(frozen=True)
class WaypointSpec:
    """How to generate sampling points.

    Parameters
    ----------
    kind : WaypointKind
        grid, count, zones or w.
    value : float, optional
        The cell area in m^2 for a grid, a count for count and w.
    path : str or None, optional
        The zones file.
    """

    kind: WaypointKind
    value: float = 0.0
    path: str | None = None

    @classmethod
    def parse(cls, text: str) -> "WaypointSpec":
        """A waypoint spec from its text.

        Parameters
        ----------
        text : str
            ``grid:AREA`` (AREA a number with ha, ac or m2: grid:1ha, grid:2.5ac), ``count:N``,
            ``zones:FILE`` or ``w:N``.

        Returns
        -------
        WaypointSpec
            The spec.

        Raises
        ------
        FieldError
            If the text is not one of these.
        """
        if not isinstance(text, str) or ":" not in text:
            raise FieldError(f"waypoints {text!r}: expected grid:AREA (1ha, 2.5ac, 5000m2), count:N, "
                             "zones:FILE or w:N")
        kind, _, arg = text.partition(":")
        kind = kind.strip().lower()
        if kind == "grid":
            m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z0-9]+)\s*", arg)
            if not m or m.group(2).lower() not in AREA_UNITS_M2:
                raise FieldError(f"waypoints {text!r}: a grid cell area is a number and a unit "
                                 f"({', '.join(AREA_UNITS_M2)}), e.g. grid:1ha or grid:2.5ac")
            area = float(m.group(1)) * AREA_UNITS_M2[m.group(2).lower()]
            if not (math.isfinite(area) and area >= 1.0):
                raise FieldError(f"waypoints {text!r}: the cell area must be at least 1 m^2")
            return cls(WaypointKind.GRID, area)
        if kind in ("count", "w"):
            try:
                n = int(arg)
            except ValueError:
                raise FieldError(f"waypoints {text!r}: {kind}:N needs a whole number N") from None
            if not 2 <= n <= MAX_POINTS:
                raise FieldError(f"waypoints {text!r}: N must be between 2 and {MAX_POINTS}")
            return cls(WaypointKind(kind), float(n))
        if kind == "zones":
            if not arg.strip():
                raise FieldError(f"waypoints {text!r}: zones:FILE needs a file of zone polygons")
            return cls(WaypointKind.ZONES, 0.0, arg.strip())
        raise FieldError(f"waypoints {text!r}: unknown kind {kind!r}; expected grid, count, zones or w")

    def __str__(self):
        if self.kind is WaypointKind.GRID:
            return f"grid:{self.value / 1e4:g}ha"
        if self.kind is WaypointKind.ZONES:
            return f"zones:{self.path}"
        return f"{self.kind.value}:{int(self.value)}"


class RejectReason(enum.StrEnum):
    OUTSIDE = "outside"          # no part of the worked area near it
    NO_FIT = "no_fit"            # the robot fits nowhere near it


@dataclass(frozen=True)
class RejectedPoint:
    """A point that could not be placed.

    Parameters
    ----------
    xy : tuple of 2 floats
        Where it was asked for, local m.
    reason : RejectReason
        Why, as a kind.
    message : str
        Why, in words.
    """

    xy: tuple[float, float]
    reason: RejectReason
    message: str


@dataclass(frozen=True)
class GeneratedWaypoints:
    """The field with its generated waypoints, the points that could not be placed, and notes.

    Parameters
    ----------
    field : Field
        The field with the waypoints.
    rejected : tuple of RejectedPoint
        The points that could not be placed.
    notes : tuple of str
        What was done, in words.
    """

    field: Field
    rejected: tuple[RejectedPoint, ...]
    notes: tuple[str, ...]


def worked_area(field: Field):
    """The area where generated points may lie: the boundary minus the headland and obstacles.

    Parameters
    ----------
    field : Field
        The field.

    Returns
    -------
    shapely.Polygon or shapely.MultiPolygon
        Local metres (may be empty).
    """
    g = field.boundary.buffer(-field.headland_m) if field.headland_m > 0 else field.boundary
    if field.obstacles:
        g = g.difference(shapely.union_all(field.obstacles))
    return g


def generate_waypoints(field: Field, spec: WaypointSpec, robot, zones=None) -> GeneratedWaypoints:
    """Sampling points for ``field`` by ``spec``, each moved to the nearest pose where the robot
    stands.

    That is: in a crop gap (its wheels between the bands, or straddling a row), heading along
    the row, outside the headland and clear of obstacles by its footprint (``field.pose_clear``).

    Parameters
    ----------
    field : Field
        The field, with rows.
    spec : WaypointSpec
        How many points and how they are laid out.
    robot : RobotParams
        The footprint.
    zones : sequence of (str, shapely.Polygon), optional
        For ``zones``: names and polygons in local metres (one point per polygon, its
        representative point within the worked area).

    Returns
    -------
    GeneratedWaypoints
        The field with its waypoints, the points that could not be placed, notes.

    Raises
    ------
    FieldError
        If the field has no rows or no worked area, or zones are missing for a zones spec.
    """
    work = worked_area(field)
    shapely.prepare(work)                               # every point below is tested against it
    if work.is_empty:
        raise FieldError(f"field {field.name!r}: nothing is left inside the {field.headland_m:g} m headland")
    notes = []
    asked = _asked_points(field, spec, work, zones, notes)
    rows = [r.line for r in field.rows]
    tree = shapely.STRtree(rows) if rows else None
    placed, rejected = [], []
    for name, xy in asked:
        if xy is None:
            rejected.append(RejectedPoint((math.nan, math.nan), RejectReason.OUTSIDE,
                                          f"zone {name!r} has no part in the worked area"))
            continue
        pose, why = _place(field, robot, work, tree, rows, np.asarray(xy, dtype=float))
        if pose is None:
            rejected.append(RejectedPoint((float(xy[0]), float(xy[1])), RejectReason.NO_FIT, why))
            continue
        placed.append(Waypoint(id=name, xy=(float(pose[0]), float(pose[1])),
                               heading_rad=None if pose[2] is None else float(pose[2]),
                               dwell_s=0.0, feature_index=-1))
    ids = [w.id for w in placed]
    if len(set(ids)) != len(ids):
        placed = [dataclasses.replace(w, id=f"{w.id}-{k + 1}") for k, w in enumerate(placed)]
    out = dataclasses.replace(field, waypoints=tuple(placed))
    return GeneratedWaypoints(field=out, rejected=tuple(rejected), notes=tuple(notes))


def _frame(field):
    """(centre, u along the rows, n across) of the row direction, local metres."""
    bearing, _ = row_angle_deg(field) if not field.rows else (None, None)
    c = np.asarray(field.boundary.centroid.coords[0])
    if field.rows:
        xy = np.asarray(max(field.rows, key=lambda r: r.line.length).line.coords)
        d = xy[-1] - xy[0]
        h = math.atan2(d[1], d[0])
    else:
        h = float(field.heading_from_bearing(bearing, c[None])[0])
    u = np.array([math.cos(h), math.sin(h)])
    return c, u, np.array([-u[1], u[0]])


def _asked_points(field, spec, work, zones, notes):
    """(name, xy) of the points asked for, before they are fitted; xy None for a zone with no
    part in the worked area."""
    kind = spec.kind
    if kind is WaypointKind.GRID:
        c, u, n = _frame(field)
        a = math.sqrt(spec.value)
        pts = np.asarray(work.exterior.coords if hasattr(work, "exterior") else
                         shapely.get_coordinates(work))
        su, sn = (pts - c) @ u, (pts - c) @ n
        iu = np.arange(math.floor(su.min() / a), math.ceil(su.max() / a))
        jn = np.arange(math.floor(sn.min() / a), math.ceil(sn.max() / a))
        if len(iu) * len(jn) > 50 * MAX_POINTS:
            raise FieldError(f"waypoints {spec}: {len(iu) * len(jn)} grid cells; choose a larger cell")
        out, skipped = [], 0
        for j in jn:
            for i in iu:
                corners = c + np.outer([i, i + 1, i + 1, i], u * a) + np.outer([j, j, j + 1, j + 1], n * a)
                cell = shapely.Polygon(corners)
                part = cell.intersection(work)
                if part.area < MIN_CELL_SHARE * a * a:
                    if part.area > 0:
                        skipped += 1
                    continue
                centre = c + (i + 0.5) * a * u + (j + 0.5) * a * n
                if not work.contains(shapely.Point(centre)):     # the middle of the cell's part
                    mid = part.centroid
                    centre = np.asarray((mid if work.contains(mid) else part.representative_point()).coords[0])
                xy = centre
                out.append(xy)
        if len(out) > MAX_POINTS:
            raise FieldError(f"waypoints {spec}: {len(out)} points; at most {MAX_POINTS} (choose a larger cell)")
        notes.append(f"grid of {a:.1f} m cells ({spec.value / 1e4:.3g} ha) along the rows: {len(out)} cells"
                     + (f", {skipped} edge cell(s) with less than {MIN_CELL_SHARE:.0%} of their area "
                        "in the worked area left out" if skipped else ""))
        return [(f"g{k + 1}", xy) for k, xy in enumerate(out)]
    if kind is WaypointKind.COUNT:
        want = int(spec.value)
        minx, miny, maxx, maxy = work.bounds
        from scipy.stats import qmc                     # scipy.stats takes 0.7 s to import
        halton = qmc.Halton(d=2, scramble=False)
        halton.fast_forward(1)                      # the first point is the corner (0, 0)
        out = []
        for _ in range(200):
            s = halton.random(max(64, 4 * want))
            xy = np.column_stack([minx + s[:, 0] * (maxx - minx), miny + s[:, 1] * (maxy - miny)])
            inside = shapely.contains_xy(work, xy[:, 0], xy[:, 1])
            out.extend(xy[inside][: want - len(out)])
            if len(out) >= want:
                break
        notes.append(f"{len(out)} points spread evenly over the worked area (Halton sequence)")
        return [(f"p{k + 1}", xy) for k, xy in enumerate(out)]
    if kind is WaypointKind.W:
        want = int(spec.value)
        rect = shapely.minimum_rotated_rectangle(work)
        r = np.asarray(rect.exterior.coords)[:4]
        e0, e1 = r[1] - r[0], r[3] - r[0]                  # e0 the long side
        if np.hypot(*e0) < np.hypot(*e1):
            e0, e1 = e1, e0
        st = np.array([[0.1, 0.9], [0.3, 0.1], [0.5, 0.9], [0.7, 0.1], [0.9, 0.9]])
        w = shapely.LineString(r[0] + st[:, :1] * e0 + st[:, 1:] * e1)
        out = []
        for k in range(want):
            p = w.interpolate((k + 0.5) / want, normalized=True)
            if not work.contains(p):
                p = shapely.ops.nearest_points(work, p)[0]
            out.append(np.asarray(p.coords[0]))
        notes.append(f"{want} stops along a W across the field ({w.length:.0f} m walk)")
        return [(f"w{k + 1}", xy) for k, xy in enumerate(out)]
    if kind is WaypointKind.ZONES:
        if not zones:
            raise FieldError(f"waypoints {spec}: no zone polygons")
        out = []
        for name, poly in zones:
            part = poly.intersection(work)
            out.append((str(name), None if part.is_empty or part.area <= 0 else
                        np.asarray(part.representative_point().coords[0])))
        notes.append(f"one point in each of {len(zones)} management zones")
        return out
    raise FieldError(f"waypoints: unknown kind {kind!r}")


def _place(field, robot, work, tree, rows, xy):
    """The pose (x, y, heading or None) nearest ``xy`` where the robot stands clear in a gap,
    and '' ; or None and why not."""
    if tree is None:
        for d in ALONG_SHIFTS_M:
            for h in (0.0, math.pi / 2):
                q = xy + d * np.array([math.cos(h), math.sin(h)])
                if work.contains(shapely.Point(q)) and field.clearance(robot).pose_clear(np.array([[q[0], q[1], 0.0]]))[0]:
                    return (q[0], q[1], None), ""
        return None, "the robot does not fit within 8 m of it (field edge or obstacle)"
    j = int(tree.nearest(shapely.Point(xy)))
    line = rows[j]
    s = line.project(shapely.Point(xy))
    a = np.asarray(line.interpolate(max(s - 0.5, 0.0)).coords[0])
    b = np.asarray(line.interpolate(min(s + 0.5, line.length)).coords[0])
    d = b - a
    if np.hypot(*d) < 1e-9:
        d = np.asarray(line.coords[-1]) - np.asarray(line.coords[0])
    h = math.atan2(d[1], d[0])
    if h <= -math.pi / 2 or h > math.pi / 2:             # one of the two ways along the row
        h = math.atan2(-d[1], -d[0])
    u = np.array([math.cos(h), math.sin(h)])
    n = np.array([-u[1], u[0]])
    near = tree.query(shapely.Point(xy).buffer(SNAP_REACH_M))
    offs = []
    for k in near:
        ln = rows[int(k)]
        c = np.asarray(ln.interpolate(ln.project(shapely.Point(xy))).coords[0])
        if abs(float((c - xy) @ u)) < 0.5:               # a row beside the point, not one ending
            offs.append(float((c - xy) @ n))
    offs = np.sort(np.asarray(offs))
    lateral = list(0.5 * (offs[1:] + offs[:-1])) + list(offs)
    lateral = sorted(lateral, key=abs)[:8] or [0.0]
    for along in ALONG_SHIFTS_M:
        for lat in lateral:
            q = xy + along * u + lat * n
            if not work.contains(shapely.Point(q)):
                continue
            if field.clearance(robot).pose_clear(np.array([[q[0], q[1], h]]))[0]:
                return (q[0], q[1], h), ""
    return None, (f"the robot fits in no crop gap within {SNAP_REACH_M:g} m across and "
                  f"{max(ALONG_SHIFTS_M):g} m along the rows of it")
