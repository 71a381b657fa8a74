"""The metric world the planner plans in: a field projected to its UTM zone around a local
origin, with boundary, keep-out zones, crop bands and waypoints, and the footprint queries.

Coordinates: local East-North metres (x East, y North) from ``origin_utm``; headings in rad
counter-clockwise from East. The footprint queries of a robot are its :class:`Clearance`
(:meth:`Field.clearance`); the indexes they read are built on first use
(:mod:`fieldplan.fields.indexes`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from pyproj import Proj, Transformer

from fieldplan import FieldplanError
from fieldplan.angles import wrap_mpi_pi
from . import footprint, indexes


class FieldError(FieldplanError):
    """A field file, a field feature or a field query is wrong; the message names it."""


class FieldWarning(UserWarning):
    """Something in a field file was accepted with a repair or a guess."""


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
    either_way : bool, optional
        Its heading may be taken either way (turned half a turn): the planner chooses the
        faster (the file's ``direction`` property "either"; default False).
    """
    id: str
    xy: tuple[float, float]
    heading_rad: float | None      # CCW from East, None: free
    dwell_s: float
    feature_index: int
    either_way: bool = False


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

    Examples
    --------
    >>> from fieldplan.fields import example_path, load_field
    >>> field = load_field(example_path("small"))
    >>> lonlat = field.to_lonlat([[0.0, 0.0], [10.0, 0.0]])
    >>> bool(abs(field.from_lonlat(lonlat) - [[0.0, 0.0], [10.0, 0.0]]).max() < 1e-6)
    True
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
        state["_cache"] = {k: v for k, v in self._cache.items() if k in ("rows", "sdf")}   # not the tree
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
        idx = self.row_index
        if idx is None:
            return np.full(p.shape[0], np.inf)
        out = np.empty(p.shape[0])
        footprint.band_clearance(p, idx.table, idx.segs, indexes.kernel_params(idx, None), out)
        return out


    def row_heading(self, xy) -> tuple:
        """The direction of the crop row nearest a point, and how far it is.

        Parameters
        ----------
        xy : array_like, shape (2,)
            Local metres.

        Returns
        -------
        heading_rad : float or None
            The row's direction there, rad in (-pi/2, pi/2] (a row runs both ways); None without rows.
        distance_m : float
            From the point to the row's centreline, m (inf without rows).

        Examples
        --------
        >>> from fieldplan.fields import example_path, load_field
        >>> field = load_field(example_path("small"))
        >>> h, d = field.row_heading(field.waypoints[0].xy)
        >>> round(math.degrees(abs(h)), 3), d < 0.5         # the plot's rows run North
        (90.0, True)
        """
        if not self.rows:
            return None, math.inf
        if "row_tree" not in self._cache:
            self._cache["row_tree"] = shapely.STRtree([r.line for r in self.rows])
        p = shapely.Point(float(xy[0]), float(xy[1]))
        line = self.rows[int(self._cache["row_tree"].nearest(p))].line
        s = line.project(p)
        a = np.asarray(line.interpolate(max(s - 0.5, 0.0)).coords[0])
        b = np.asarray(line.interpolate(min(s + 0.5, line.length)).coords[0])
        d = b - a
        heading = math.atan2(d[1], d[0])
        if heading <= -math.pi / 2 or heading > math.pi / 2:     # one of the two ways
            heading = math.atan2(-d[1], -d[0])
        return heading, float(line.distance(p))

    def clearance(self, robot):
        """The footprint queries of ``robot`` on this field (made once per footprint).

        Parameters
        ----------
        robot : RobotParams
            The footprint (wheel positions and width, body).

        Returns
        -------
        Clearance
            :class:`fieldplan.fields.clearance.Clearance`.
        """
        from .clearance import Clearance, footprint_key
        key = ("clearance", footprint_key(robot))
        cl = self._cache.get(key)
        if cl is None:
            cl = self._cache[key] = Clearance(self, robot)
        return cl

    # -- indexes --------------------------------------------------------------------------------
    @property
    def row_index(self):
        """The crop rows' cell index (:class:`fieldplan.fields.indexes.RowIndex`, built on
        first use), or None without rows."""
        if "rows" not in self._cache:
            self._cache["rows"] = indexes.row_index(self.rows, self.boundary.bounds)
        return self._cache["rows"]

    @property
    def free_ground_raster(self):
        """The signed distance to the edge of free ground on a grid
        (:class:`fieldplan.fields.indexes.FreeGroundRaster`, built on first use)."""
        if "sdf" not in self._cache:
            self._cache["sdf"] = indexes.free_ground_raster(self.free, self.boundary.bounds)
        return self._cache["sdf"]


def _rows(name, value, width, what):
    a = np.asarray(value, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != width or not np.all(np.isfinite(a)):
        raise FieldError(f"{name}: expected finite shape (N, {width}){what}, got {np.shape(value)}")
    return a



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

