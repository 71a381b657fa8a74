"""The metric world the planner plans in: a field projected to its UTM zone around a local
origin, with boundary, keep-out zones, crop bands and waypoints, and the footprint queries.

Coordinates: local East-North metres (x East, y North) from ``origin_utm``; headings in rad
counter-clockwise from East. The footprint queries take poses (N, 3) = (x, y, theta) and a
robot with ``wheel_xy`` (4, 2), ``wheel_width_m``, ``wheel_radius_m``, ``body_length_m``,
``body_width_m`` (fieldplan.controller.RobotParams fits; fields/ itself knows no robot model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from pyproj import Proj, Transformer
from scipy import ndimage

from fieldplan import FieldplanError
from fieldplan.angles import wrap_mpi_pi
from . import footprint


class FieldError(FieldplanError):
    """A field file, a field feature or a field query is wrong; the message names it."""


@dataclass(frozen=True)
class Waypoint:
    """A measurement point of the survey.

    Parameters
    ----------
    id : str
        Its name.
    xy : tuple of 2 floats
        Position in the field's local metres.
    heading_rad : float or None
        Heading to stand in, rad counter-clockwise from grid East; None for a free heading.
    dwell_s : float
        Time to stand there, s.
    feature_index : int
        The feature of the file it came from (-1 when generated).
    """
    id: str
    xy: tuple[float, float]
    heading_rad: float | None      # CCW from East, None: free
    dwell_s: float
    feature_index: int


@dataclass(frozen=True)
class Row:
    """A crop row.

    Parameters
    ----------
    line : shapely.LineString
        Its centreline, local metres.
    width_m : float
        Width of the crop band, m.
    feature_index : int
        The feature of the file it came from (-1 when generated).
    """
    line: shapely.LineString       # centreline, local metres
    width_m: float                 # crop band width
    feature_index: int


#: A row index up to this size (bytes) lists every cell of its grid, so that a query finds its
#: cell by the cell's id; a larger one (a large, sparsely planted bounding box) lists only the
#: cells some row reaches and finds them by binary search.
DENSE_ROW_INDEX_BYTES = 64 * 2 ** 20


@dataclass
class _RowIndex:
    """Row segments binned into square cells, each cell with its id iy * nx + ix and its padded
    list of segment ids (-1 empty), sorted by id: every cell of the grid when that fits in
    DENSE_ROW_INDEX_BYTES (row = id), else only the cells that some segment reaches, so the
    index grows with the rows, not with the field's bounding box. Packed for the compiled
    queries (fieldplan.fields.footprint)."""

    table: np.ndarray              # (U, 1 + K) int64: cell id, then segment ids
    segs: np.ndarray               # (S, 6) float64: start, vector, squared length, half width
    nx: int
    ny: int
    x0: float
    y0: float
    cell: float
    reach: float                   # distance beyond which a cell's list may be incomplete


@dataclass
class _Sdf:
    """Signed distance to the edge of free ground (inside boundary, off keep-out), m."""

    values: np.ndarray             # (ny, nx) float32
    x0: float
    y0: float
    res: float


@dataclass(frozen=True)
class Field:
    """A field in local metres with its CRS transform. Build with :func:`fieldplan.fields.load_field`.

    Parameters
    ----------
    name : str
        The field's name.
    epsg : int
        EPSG code of its UTM zone (WGS84).
    origin_utm : tuple of 2 floats
        The local origin, UTM easting and northing in m.
    boundary : shapely.Polygon or shapely.MultiPolygon
        The outer boundary in local metres; holes are keep-out.
    obstacles : tuple of shapely.Polygon
        Keep-out polygons, local metres.
    rows : tuple of Row
        Crop rows.
    waypoints : tuple of Waypoint
        Measurement points, in the file's order.
    row_width_m : float
        Default crop band width, m.
    headland_m : float
        Headland width inside the boundary, m.
    clearance_m : float
        Margin kept between the robot and crop bands and the edge of free ground, m.
    notes : tuple of str, optional
        What the reader repaired or guessed, in words.
    guidance : tuple of shapely.LineString, optional
        Guidance (AB) lines, local metres.
    start : Waypoint or None, optional
        The robot's gate or depot.
    """

    name: str
    epsg: int
    origin_utm: tuple[float, float]
    boundary: shapely.Polygon | shapely.MultiPolygon    # outer boundary, holes are keep-out
    obstacles: tuple                                     # keep-out polygons
    rows: tuple[Row, ...]
    waypoints: tuple[Waypoint, ...]
    row_width_m: float
    headland_m: float
    clearance_m: float
    notes: tuple[str, ...] = ()
    guidance: tuple = ()                                 # guidance (AB) lines, local metres
    start: Waypoint | None = None                        # the robot's gate or depot
    _to_utm: Transformer = field(repr=False, compare=False, default=None)
    _to_lonlat: Transformer = field(repr=False, compare=False, default=None)
    _cache: dict = field(repr=False, compare=False, default_factory=dict)

    def __getstate__(self):
        # the compiled queries' indexes travel with the field (a worker process then need not
        # build them again: 0.8 s for the Foulum example); the rest is rebuilt on first use
        state = dict(self.__dict__)
        state["_cache"] = {k: v for k, v in self._cache.items() if k in ("rows", "sdf")}
        return state

    def __setstate__(self, state):
        for k, v in state.items():
            object.__setattr__(self, k, v)

    # -- coordinates --------------------------------------------------------------------------
    def from_lonlat(self, lon, lat=None) -> np.ndarray:
        """Local metres from WGS84 degrees.

        Parameters
        ----------
        lon, lat : array_like, shape (N,)
            Degrees; or ``lon`` an (N, 2) array of (lon, lat) rows and ``lat`` None.

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Local metres.

        Raises
        ------
        FieldError
            If the shapes do not match.
        """
        lon, lat = _pairs("lon/lat", lon, lat)
        try:
            e, n = self._to_utm.transform(lon, lat, errcheck=True)
        except Exception as exc:   # pyproj.ProjError and friends
            raise FieldError(f"cannot project lon/lat to EPSG:{self.epsg}: {exc}") from None
        return np.stack([np.asarray(e) - self.origin_utm[0], np.asarray(n) - self.origin_utm[1]], -1)

    def to_lonlat(self, x, y=None) -> np.ndarray:
        """WGS84 (lon, lat) degrees from local metres.

        Parameters
        ----------
        x, y : array_like, shape (N,)
            Local metres; or ``x`` an (N, 2) array of (x, y) rows and ``y`` None.

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            (lon, lat) degrees.

        Raises
        ------
        FieldError
            If the shapes do not match.
        """
        x, y = _pairs("x/y", x, y)
        try:
            lon, lat = self._to_lonlat.transform(x + self.origin_utm[0], y + self.origin_utm[1],
                                                 errcheck=True)
        except Exception as exc:
            raise FieldError(f"cannot project EPSG:{self.epsg} to lon/lat: {exc}") from None
        return np.stack([np.asarray(lon), np.asarray(lat)], -1)

    def meridian_convergence_rad(self, x, y=None) -> np.ndarray:
        """Meridian convergence at local points: the angle from true North to grid North, clockwise.

        Positive east of the zone's central meridian in the northern hemisphere, so that grid
        bearing = true bearing - convergence.

        Parameters
        ----------
        x, y : array_like, shape (N,)
            Local metres; or ``x`` an (N, 2) array of (x, y) rows and ``y`` None.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Convergence in rad.
        """
        ll = self.to_lonlat(x, y)
        proj = self._cache.get("proj")
        if proj is None:
            proj = self._cache["proj"] = Proj(f"EPSG:{self.epsg}")
        return np.radians(np.asarray(proj.get_factors(ll[:, 0], ll[:, 1]).meridian_convergence,
                                     dtype=float).reshape(-1))

    def heading_from_bearing(self, bearing_deg, x, y=None) -> np.ndarray:
        """Local headings of true bearings at local points.

        Parameters
        ----------
        bearing_deg : array_like, shape (N,)
            True bearings, degrees clockwise from true North (as GNSS and farm software give them).
        x, y : array_like, shape (N,)
            Local metres; or ``x`` an (N, 2) array of (x, y) rows and ``y`` None.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Headings, rad counter-clockwise from grid East.
        """
        grid = np.radians(np.asarray(bearing_deg, dtype=float)) - self.meridian_convergence_rad(x, y)
        return wrap_mpi_pi(0.5 * np.pi - grid)

    def bearing_from_heading(self, heading_rad, x, y=None) -> np.ndarray:
        """True bearings of local headings at local points: the inverse of :meth:`heading_from_bearing`.

        Parameters
        ----------
        heading_rad : array_like, shape (N,)
            Headings, rad counter-clockwise from grid East.
        x, y : array_like, shape (N,)
            Local metres; or ``x`` an (N, 2) array of (x, y) rows and ``y`` None.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Bearings in [0, 360) degrees, clockwise from true North.
        """
        grid = 0.5 * np.pi - np.asarray(heading_rad, dtype=float)
        b = np.mod(np.degrees(grid + self.meridian_convergence_rad(x, y)), 360.0)
        return np.where(b > 360.0 - 1e-9, 0.0, b)        # North is 0, not 360 - epsilon

    # -- derived geometry ---------------------------------------------------------------------
    @property
    def free(self):
        """Free ground for the body: boundary minus obstacles (holes already excluded)."""
        if "free" not in self._cache:
            g = self.boundary
            if self.obstacles:
                g = shapely.difference(g, shapely.union_all(self.obstacles))
            self._cache["free"] = g
        return self._cache["free"]

    @property
    def bands(self):
        """Crop bands as polygons (row centrelines buffered by half their width, flat ends)."""
        if "bands" not in self._cache:
            self._cache["bands"] = shapely.union_all(
                [r.line.buffer(r.width_m / 2.0, cap_style="flat") for r in self.rows]) \
                if self.rows else shapely.Polygon()
        return self._cache["bands"]

    @property
    def area_ha(self) -> float:
        return float(self.boundary.area) / 1e4

    def headland_lane(self, distance_m: float):
        """A lane round the headland: the closed line at ``distance_m`` inside the field's outer edge.

        Of a boundary that falls apart when shrunk, the largest piece's.

        Parameters
        ----------
        distance_m : float
            Distance inside the outer edge, m.

        Returns
        -------
        shapely.LineString or None
            Counter-clockwise, local metres; None when nothing is left.

        Raises
        ------
        FieldError
            If ``distance_m`` is not a positive number.
        """
        d = float(distance_m)
        if not (math.isfinite(d) and d > 0):
            raise FieldError(f"headland lane distance: expected a positive number of metres, got {distance_m!r}")
        key = ("lane", d)
        if key not in self._cache:
            outer = shapely.union_all([shapely.Polygon(p.exterior) for p in shapely.get_parts(self.boundary)])
            inner = outer.buffer(-d)
            parts = [p for p in shapely.get_parts(inner) if not p.is_empty]
            lane = None
            if parts:
                ring = shapely.LinearRing(max(parts, key=lambda p: p.area).exterior)
                if not ring.is_ccw:
                    ring = ring.reverse()
                lane = shapely.LineString(ring.coords)
            self._cache[key] = lane
        return self._cache[key]

    def edge_distance(self, xy) -> np.ndarray:
        """Distance from points to the field's edge (outer ring and holes).

        Parameters
        ----------
        xy : array_like, shape (N, 2)
            Local metres.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Distance in m.
        """
        p = _points(xy)
        edge = self._cache.get("edge")
        if edge is None:
            edge = self._cache["edge"] = self.boundary.boundary
            shapely.prepare(edge)
        return shapely.distance(edge, shapely.points(p))

    # -- footprint queries ---------------------------------------------------------------------
    def band_clearance(self, xy) -> np.ndarray:
        """Distance from points to the nearest crop band edge, negative inside a band.

        Points farther than the index reach get a lower bound (the reach).

        Parameters
        ----------
        xy : array_like, shape (N, 2)
            Local metres.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Distance in m.
        """
        p = np.ascontiguousarray(_points(xy))
        idx = self._row_index()
        if idx is None:
            return np.full(p.shape[0], np.inf)
        out = np.empty(p.shape[0])
        footprint.band_clearance(p, idx.table, idx.segs, self._kernel_params(None), out)
        return out

    def wheel_points(self, poses, robot) -> np.ndarray:
        """Wheel centres of poses.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        robot : RobotParams
            The wheel layout.

        Returns
        -------
        numpy.ndarray, shape (N, 4, 2)
            Local metres.
        """
        q = _poses(poses)
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        wx, wy = robot.wheel_xy[:, 0], robot.wheel_xy[:, 1]
        return np.stack([q[:, 0:1] + c[:, None] * wx - s[:, None] * wy,
                         q[:, 1:2] + s[:, None] * wx + c[:, None] * wy], -1)

    def footprint_clearance(self, poses, robot, wheels: bool = True, body: bool = True):
        """Wheel and body clearances of poses, in one compiled pass.

        The wheel clearance is the least distance between a wheel's contact patch (a disc of the
        wheel width around its centre, since wheels steer) and a crop band (negative on a band; inf
        without rows); the body clearance the distance from the body to the edge of free ground
        (boundary, holes, obstacles; negative when it sticks out), conservative: the body is covered
        by discs and the signed-distance raster is lowered by its cell diagonal.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        robot : RobotParams
            The footprint.
        wheels, body : bool, optional
            Which parts to compute (a part not asked for is inf).

        Returns
        -------
        wheel, body : numpy.ndarray, shape (N,)
            Clearances in m.
        """
        q = np.ascontiguousarray(_poses(poses))
        wheel_xy, offsets, table, segs, sdf, prm, _, _ = self._packed(robot)
        out = np.empty((q.shape[0], 2))
        footprint.pose_clearance(q, wheel_xy if wheels else _NO_WHEELS, offsets if body else _NO_DISCS,
                                 table, segs, sdf, prm, out)
        return out[:, 0] - robot.wheel_width_m / 2.0, out[:, 1]

    def all_clear(self, poses, robot) -> bool:
        """Whether :meth:`pose_clear` holds for every pose; stops at the first that is not.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        robot : RobotParams
            The footprint.

        Returns
        -------
        bool
            True when all are clear.
        """
        q = np.ascontiguousarray(_poses(poses))
        return footprint.all_clear(q, *self._packed(robot))

    def clear_at(self, x: float, y: float, theta: float, robot) -> bool:
        """:meth:`pose_clear` of one pose given as three numbers, without the array checks.

        The state-by-state validity check of a sampling planner.

        Parameters
        ----------
        x, y : float
            Local metres.
        theta : float
            Heading, rad.
        robot : RobotParams
            The footprint.

        Returns
        -------
        bool
            True when the pose is clear.
        """
        return footprint.pose_clear(float(x), float(y), float(theta), *self._packed(robot))

    def pose_checker(self, robot):
        """A fast :meth:`clear_at` for ``robot``: the compiled query with its inputs bound once.

        For a sampling planner's validity callback, called hundreds of thousands of times.

        Parameters
        ----------
        robot : RobotParams
            The footprint.

        Returns
        -------
        callable
            ``check(x, y, theta) -> bool`` (floats, local metres and rad).
        """
        return self.bind(footprint.pose_clear, robot)

    def motion_checker(self, robot):
        """A fast :meth:`motion_clear` for ``robot``: the compiled query with its inputs bound.

        Parameters
        ----------
        robot : RobotParams
            The footprint.

        Returns
        -------
        callable
            ``check(start, end, n) -> bool`` with start, end poses (3,) (float arrays or tuples)
            and n an int.
        """
        return self.bind(footprint.motion_clear, robot)

    def bind(self, query, robot):
        """A compiled query of fieldplan.fields.footprint's form, ``query(a, b, c, *inputs)`` with the
        field's footprint inputs for ``robot`` (wheel positions, body discs, row index, raster,
        packed scalars, margins) after its own three arguments, bound to them once (the form
        of :func:`fieldplan.fields.footprint.pose_clear` and ``motion_clear``; a compiled query elsewhere
        that calls them, too).

        Parameters
        ----------
        query : callable
            The compiled query.
        robot : RobotParams
            The footprint.

        Returns
        -------
        callable
            ``check(a, b, c)``: ``query(a, b, c, *inputs)``.
        """
        w, o, t, sg, sdf, prm, wm, bm = self._packed(robot)

        def check(a, b, c):
            return query(a, b, c, w, o, t, sg, sdf, prm, wm, bm)
        return check

    def motion_clear(self, start, end, n: int, robot) -> bool:
        """Whether the n poses start + f (end - start), f = 0 .. 1 evenly, are all clear.

        Stops at the first pose that is not, checking coarse to fine.

        Parameters
        ----------
        start, end : numpy.ndarray, shape (3,)
            Poses x, y (m), theta (rad).
        n : int
            Number of poses.
        robot : RobotParams
            The footprint.

        Returns
        -------
        bool
            True when all are clear (:meth:`pose_clear`).
        """
        return footprint.motion_clear(np.asarray(start, dtype=float), np.asarray(end, dtype=float),
                                      int(n), *self._packed(robot))

    def _packed(self, robot):
        """The compiled queries' inputs for ``robot``: wheel positions, body disc offsets, the
        row index (table, segments), the raster, packed scalars, and the wheel-centre and body
        margins of :meth:`pose_clear`."""
        key = ("packed", robot.body_length_m, robot.body_width_m, robot.wheel_width_m,
               robot.wheel_xy.tobytes())
        packed = self._cache.get(key)
        if packed is None:
            offsets, radius = _body_disc_offsets(robot)
            idx = self._row_index()
            table, segs = (idx.table, idx.segs) if idx is not None else (_NO_TABLE, _NO_SEGS)
            packed = self._cache[key] = (np.ascontiguousarray(robot.wheel_xy, dtype=float), offsets,
                                         table, segs, self._sdf().values, self._kernel_params(radius),
                                         self.clearance_m + robot.wheel_width_m / 2.0, self.clearance_m)
        return packed

    def _kernel_params(self, disc_radius):
        """The packed scalars of fieldplan.fields.footprint's kernels for this field (and a disc radius)."""
        idx = self._row_index()
        sdf = self._sdf() if disc_radius is not None else None
        prm = np.zeros(footprint.P_SIZE)
        if idx is not None:
            prm[[footprint.P_NX, footprint.P_NY, footprint.P_X0, footprint.P_Y0, footprint.P_CELL,
                 footprint.P_REACH]] = idx.nx, idx.ny, idx.x0, idx.y0, idx.cell, idx.reach
        if sdf is not None:
            prm[[footprint.P_SX0, footprint.P_SY0, footprint.P_SRES, footprint.P_RADIUS]] = \
                sdf.x0, sdf.y0, sdf.res, disc_radius
        return prm

    def wheel_clearance(self, poses, robot) -> np.ndarray:
        """Least distance between a wheel's contact patch and a crop band, negative on a band
        (see :meth:`footprint_clearance`).

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        robot : RobotParams
            The footprint.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Distance in m.
        """
        return self.footprint_clearance(poses, robot, body=False)[0]

    def wheels_clear(self, poses, robot) -> np.ndarray:
        """Whether no wheel's contact patch is on a crop band, with the field's clearance margin.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        robot : RobotParams
            The footprint.

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
        """
        return self.wheel_clearance(poses, robot) >= self.clearance_m

    def body_clearance(self, poses, robot) -> np.ndarray:
        """Distance from the body to the edge of free ground, negative when it sticks out
        (see :meth:`footprint_clearance`).

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        robot : RobotParams
            The footprint.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Distance in m.
        """
        return self.footprint_clearance(poses, robot, wheels=False)[1]

    def body_clear(self, poses, robot) -> np.ndarray:
        """Whether the body rectangle lies on free ground with the clearance margin.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        robot : RobotParams
            The footprint.

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
        """
        return self.body_clearance(poses, robot) >= self.clearance_m

    def pose_clear(self, poses, robot) -> np.ndarray:
        """Whether the robot can stand at the poses: :meth:`wheels_clear` and :meth:`body_clear`.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        robot : RobotParams
            The footprint.

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
        """
        wheel, body = self.footprint_clearance(poses, robot)
        return (wheel >= self.clearance_m) & (body >= self.clearance_m)

    # -- indexes --------------------------------------------------------------------------------
    def _row_index(self) -> _RowIndex | None:
        if "rows" in self._cache:
            return self._cache["rows"]
        if not self.rows:
            self._cache["rows"] = None
            return None
        segs, half = [], []
        for r in self.rows:
            c = np.asarray(r.line.coords)[:, :2]
            segs.append(np.stack([c[:-1], c[1:]], 1))
            half.append(np.full(len(c) - 1, r.width_m / 2.0))
        segs = np.concatenate(segs)
        half = np.concatenate(half)
        keep = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1) > 1e-9
        segs, half = segs[keep], half[keep]
        cell = 1.0                      # m: a cell lists the few rows within reach of it
        reach = 0.5                     # distances beyond this are reported as this lower bound
        minx, miny, maxx, maxy = self.boundary.bounds
        minx, miny = min(minx, segs[..., 0].min()) - 1, min(miny, segs[..., 1].min()) - 1
        maxx, maxy = max(maxx, segs[..., 0].max()) + 1, max(maxy, segs[..., 1].max()) + 1
        nx, ny = int(np.ceil((maxx - minx) / cell)), int(np.ceil((maxy - miny) / cell))
        # each segment goes into every cell its capsule of radius (reach + half width) touches:
        # per strip of cells in y, the x-range of the segment clipped to the strip's y-range
        # widened by the radius (a superset, exact enough to keep the lists short)
        rad = reach + half
        ay, by = segs[:, 0, 1], segs[:, 1, 1]
        iy_lo = np.floor((np.minimum(ay, by) - rad - miny) / cell).astype(np.int64).clip(0, ny - 1)
        iy_hi = np.floor((np.maximum(ay, by) + rad - miny) / cell).astype(np.int64).clip(0, ny - 1)
        nstrip = iy_hi - iy_lo + 1
        sid = np.repeat(np.arange(len(segs)), nstrip)
        iy = iy_lo[sid] + (np.arange(nstrip.sum()) - np.repeat(np.cumsum(nstrip) - nstrip, nstrip))
        y_lo = miny + iy * cell - rad[sid]
        y_hi = miny + (iy + 1) * cell + rad[sid]
        a, b = segs[sid, 0], segs[sid, 1]
        dy = b[:, 1] - a[:, 1]
        flat = np.abs(dy) < 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = np.where(flat, 0.0, (y_lo - a[:, 1]) / dy)
            t1 = np.where(flat, 1.0, (y_hi - a[:, 1]) / dy)
        tmin = np.clip(np.minimum(t0, t1), 0.0, 1.0)
        tmax = np.clip(np.maximum(t0, t1), 0.0, 1.0)
        xa = a[:, 0] + tmin * (b[:, 0] - a[:, 0])
        xb = a[:, 0] + tmax * (b[:, 0] - a[:, 0])
        ix_lo = np.floor((np.minimum(xa, xb) - rad[sid] - minx) / cell).astype(np.int64).clip(0, nx - 1)
        ix_hi = np.floor((np.maximum(xa, xb) + rad[sid] - minx) / cell).astype(np.int64).clip(0, nx - 1)
        ncell = ix_hi - ix_lo + 1
        sid2 = np.repeat(sid, ncell)
        ix = np.repeat(ix_lo, ncell) + (np.arange(ncell.sum()) - np.repeat(np.cumsum(ncell) - ncell, ncell))
        cell_id = np.repeat(iy, ncell) * nx + ix
        order = np.lexsort((sid2, cell_id))
        cell_id, seg_id = cell_id[order], sid2[order]
        starts = np.searchsorted(cell_id, cell_id, side="left")
        slot = np.arange(len(cell_id)) - starts
        k = int(slot.max()) + 1 if len(slot) else 1
        ids, row = np.unique(cell_id, return_inverse=True)
        table = np.full((len(ids), 1 + k), -1, dtype=np.int64)
        table[:, 0] = ids
        table[row, 1 + slot] = seg_id
        if nx * ny * (1 + k) * 8 <= DENSE_ROW_INDEX_BYTES:
            # every cell of the grid a row of its own, found by its id without a search
            dense = np.full((nx * ny, 1 + k), -1, dtype=np.int64)
            dense[:, 0] = np.arange(nx * ny)
            dense[ids] = table
            table = dense
        d = segs[:, 1] - segs[:, 0]
        packed = np.column_stack([segs[:, 0], d, np.einsum("ij,ij->i", d, d), half])
        idx = _RowIndex(table=table, segs=np.ascontiguousarray(packed), nx=nx, ny=ny, x0=float(minx),
                        y0=float(miny), cell=cell, reach=reach)
        self._cache["rows"] = idx
        return idx

    def _sdf(self) -> _Sdf:
        if "sdf" in self._cache:
            return self._cache["sdf"]
        minx, miny, maxx, maxy = self.boundary.bounds
        area = (maxx - minx + 4) * (maxy - miny + 4)
        res = max(0.05, float(np.sqrt(area / 2.5e6)))
        x0, y0 = minx - 2.0, miny - 2.0
        nx, ny = int(np.ceil((maxx + 2 - x0) / res)) + 1, int(np.ceil((maxy + 2 - y0) / res)) + 1
        xs = x0 + np.arange(nx) * res
        ys = y0 + np.arange(ny) * res
        inside = grid_contains(self.free, xs, ys)
        d_in = _cell_distance(inside) * res
        d_out = _cell_distance(~inside) * res
        values = np.where(inside, d_in - 0.5 * res, -(d_out - 0.5 * res)).astype(np.float32)
        sdf = _Sdf(values=values, x0=x0, y0=y0, res=res)
        self._cache["sdf"] = sdf
        return sdf


#: A grid point this close (m) to a polygon's edge along its row, or a row this close to a
#: vertex's height, is decided by shapely itself in :func:`grid_contains`.
GRID_EDGE_TOLERANCE_M = 1e-6


def grid_contains(geometry, xs, ys) -> np.ndarray:
    """``shapely.contains_xy(geometry, x, y)`` at every point of the grid xs x ys, by rows.

    Each row counts the polygon edges it crosses left of each point (even-odd: a point inside
    has crossed an odd number of rings' edges, holes included); a point within
    GRID_EDGE_TOLERANCE_M of a crossing, or on a row that close to a vertex's height, gets
    shapely's answer instead, so the result is shapely's (a point on the boundary is not
    contained) at a small share of the cost of asking shapely for every point.

    Parameters
    ----------
    geometry : shapely.Polygon or shapely.MultiPolygon
        The area.
    xs : numpy.ndarray, shape (W,)
        Increasing x of the grid's columns.
    ys : numpy.ndarray, shape (H,)
        y of its rows.

    Returns
    -------
    numpy.ndarray of bool, shape (H, W)
        True where the point is inside.
    """
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    rings = [shapely.get_coordinates(r) for p in shapely.get_parts(geometry) if not p.is_empty
             for r in (p.exterior, *p.interiors)]
    out = np.zeros((len(ys), len(xs)), dtype=bool)
    if not rings:
        return out
    a = np.concatenate([r[:-1] for r in rings])
    b = np.concatenate([r[1:] for r in rings])
    lo, hi = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    heights = np.sort(a[:, 1])
    tol = GRID_EDGE_TOLERANCE_M
    unsure = np.zeros_like(out)
    for j, y in enumerate(ys):
        near = np.searchsorted(heights, [y - tol, y + tol])
        if near[1] > near[0]:                          # a vertex at this height
            unsure[j] = True
            continue
        cross = (lo < y) & (y < hi)
        e0, e1 = a[cross], b[cross]
        xc = np.sort(e0[:, 0] + (y - e0[:, 1]) * (e1[:, 0] - e0[:, 0]) / (e1[:, 1] - e0[:, 1]))
        k = np.searchsorted(xc, xs)
        out[j] = k % 2 == 1
        if len(xc):
            gap = np.minimum(np.abs(xs - xc[np.maximum(k - 1, 0)]), np.abs(xc[np.minimum(k, len(xc) - 1)] - xs))
            unsure[j] = gap < tol
    if unsure.any():
        jj, ii = np.nonzero(unsure)
        out[jj, ii] = shapely.contains_xy(geometry, xs[ii], ys[jj])
    return out


def _cell_distance(mask) -> np.ndarray:
    """For each cell of ``mask`` (H, W) the distance (in cells) to the nearest cell where it is
    False: scipy.ndimage.distance_transform_edt's values, from its feature transform with the
    squared distances summed in integers (the same numbers, at less than half the cost)."""
    ft = ndimage.distance_transform_edt(mask, return_distances=False, return_indices=True)
    dy = ft[0] - np.arange(mask.shape[0], dtype=ft.dtype)[:, None]
    dx = ft[1] - np.arange(mask.shape[1], dtype=ft.dtype)[None, :]
    return np.sqrt((dy * dy + dx * dx).astype(np.float64))


def _rows(name, value, width, what):
    a = np.asarray(value, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != width or not np.all(np.isfinite(a)):
        raise FieldError(f"{name}: expected finite shape (N, {width}){what}, got {np.shape(value)}")
    return a


def _body_disc_offsets(robot):
    """Offsets (D,) m along the body axis of discs covering the body rectangle, and their
    radius: D = ceil(length / width) discs of equal length."""
    n = max(1, int(np.ceil(robot.body_length_m / robot.body_width_m)))
    seg = robot.body_length_m / n
    offs = (np.arange(n) + 0.5) * seg - robot.body_length_m / 2.0
    return offs, float(np.hypot(seg / 2.0, robot.body_width_m / 2.0))


#: Empty inputs of the compiled queries: no rows, no wheels or no body discs to check.
_NO_TABLE = np.zeros((0, 2), np.int64)
_NO_SEGS = np.zeros((0, 6))
_NO_WHEELS = np.zeros((0, 2))
_NO_DISCS = np.zeros(0)


def _pairs(name, a, b):
    """Coordinates as two float arrays (N,): from separate arrays (a, b), or from one (N, 2)
    array ``a`` when ``b`` is None."""
    if b is None:
        p = np.asarray(a, dtype=float)
        if p.ndim == 1 and p.shape[0] == 2:
            p = p[None]
        if p.ndim != 2 or p.shape[1] != 2:
            raise FieldError(f"{name}: expected an array of shape (N, 2) or two arrays, got shape {p.shape}")
        return p[:, 0], p[:, 1]
    a, b = np.broadcast_arrays(np.atleast_1d(np.asarray(a, dtype=float)), np.atleast_1d(np.asarray(b, dtype=float)))
    if a.ndim != 1:
        raise FieldError(f"{name}: expected arrays of shape (N,), got shape {a.shape}")
    return a, b


def _points(xy) -> np.ndarray:
    return _rows("points", xy, 2, "")


def _poses(poses) -> np.ndarray:
    return _rows("poses", poses, 3, " (x, y, theta)")
