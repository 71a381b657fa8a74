"""A field made plannable: rows, waypoints and a start added where the file has none.

:func:`complete_field` is what ``fieldplan plan`` and ``check`` do to a file before planning:
what is in the file wins over the options (and the result says so), what is missing is
generated (fieldplan.fields.generate), and every decision is in the result as data.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import shapely

from .field import Field, FieldError, Waypoint
from . import generate
from .reading import HEADING_TOLERANCE_DEG, align_headings
from .generate import RejectedPoint, WaypointKind, WaypointSpec, generate_rows, generate_waypoints


@dataclass(frozen=True)
class StartSpec:
    """A start pose in WGS84.

    Parameters
    ----------
    lon, lat : float
        Degrees.
    heading_deg : float or None, optional
        A true bearing in degrees; None for a free heading.
    """

    lon: float
    lat: float
    heading_deg: float | None = None

    @classmethod
    def parse(cls, text: str) -> "StartSpec":
        """A start pose from its text.

        Parameters
        ----------
        text : str
            ``LON,LAT`` or ``LON,LAT,HEADING_DEG`` (degrees; heading a true bearing).

        Returns
        -------
        StartSpec
            The pose.

        Raises
        ------
        FieldError
            If the text is not two or three numbers in range.
        """
        parts = [p.strip() for p in str(text).split(",")]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            vals = []
        if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
            raise FieldError(f"start {text!r}: expected LON,LAT or LON,LAT,HEADING_DEG in degrees")
        if not (-180 <= vals[0] <= 180 and -90 <= vals[1] <= 90):
            raise FieldError(f"start {text!r}: longitude {vals[0]:g} or latitude {vals[1]:g} out of range "
                             "(give LON first, then LAT)")
        if len(vals) == 3 and not -360 <= vals[2] <= 360:
            raise FieldError(f"start {text!r}: heading {vals[2]:g} deg out of [-360, 360]")
        return cls(vals[0], vals[1], vals[2] if len(vals) == 3 else None)


@dataclass(frozen=True)
class Completion:
    """The plannable field and what was done to it.

    Parameters
    ----------
    field : Field
        The field, completed.
    rows_generated : int, optional
        How many rows were generated.
    row_angle_deg : float or None, optional
        Their direction, a true bearing in degrees.
    row_angle_source : str or None, optional
        Where the direction came from.
    waypoints_generated : int, optional
        How many waypoints were generated.
    waypoint_spec : str or None, optional
        By which spec.
    rejected : tuple of RejectedPoint, optional
        The points that could not be placed.
    notes : tuple of str, optional
        What was done, in words.
    """

    field: Field
    rows_generated: int = 0
    row_angle_deg: float | None = None
    row_angle_source: str | None = None
    waypoints_generated: int = 0
    waypoint_spec: str | None = None
    rejected: tuple[RejectedPoint, ...] = ()
    notes: tuple[str, ...] = ()


def complete_field(field: Field, robot, *, row_spacing_m: float | None = None,
                   row_width_m: float | None = None, row_angle_deg: float | str = "auto",
                   waypoints: WaypointSpec | str | None = None, zones=None,
                   start: StartSpec | str | None = None,
                   heading_tolerance_deg: float = HEADING_TOLERANCE_DEG) -> Completion:
    """A field made plannable: rows when it has none, waypoints when it has fewer than two, a start.

    Parameters
    ----------
    field : Field
        The field as read.
    robot : RobotParams
        The footprint the generated points must fit.
    row_spacing_m, row_width_m : float, optional
        Spacing and band width of generated rows, m (needed when the field has no rows).
    row_angle_deg : float or 'auto', optional
        Direction of generated rows, a true bearing in degrees; 'auto' takes the guidance line,
        else the long axis of the boundary.
    waypoints : WaypointSpec or str, optional
        How to generate waypoints (``grid:1ha``, ``count:N``, ``zones:FILE``, ``w:N``).
    zones : sequence of (str, shapely.Polygon), optional
        For ``zones:`` waypoints: names and polygons in local metres.
    start : StartSpec or str, optional
        A start pose, which replaces a start of the file.
    heading_tolerance_deg : float, optional
        A given heading of a waypoint between rows this close to its row is driven along the
        row (:func:`align_headings`).

    Returns
    -------
    Completion
        The plannable field and what was done.

    Raises
    ------
    FieldError
        If the field cannot be completed (no rows and no spacing given, a bad spec, a heading
        between rows beyond the tolerance...).

    Examples
    --------
    A bare boundary of about 100 x 100 m made plannable: rows 0.5 m apart, three points.

    >>> from fieldplan import fields
    >>> from fieldplan.controller import RobotParams
    >>> bare = fields.load_field({"type": "Polygon", "coordinates": [[[9.57, 56.49], [9.5716, 56.49],
    ...                           [9.5716, 56.4909], [9.57, 56.4909], [9.57, 56.49]]]})
    >>> done = fields.complete_field(bare, RobotParams.default(), row_spacing_m=0.5, waypoints="count:3")
    >>> done.rows_generated, len(done.field.waypoints)
    (174, 3)
    """
    notes = []
    out = {}
    f = field
    if row_spacing_m is not None:
        if f.rows:
            notes.append(f"the file has {len(f.rows)} rows; they are used and --row-spacing is ignored")
        else:
            width = f.row_width_m if row_width_m is None else float(row_width_m)
            if isinstance(row_angle_deg, str):
                if row_angle_deg != "auto":
                    raise FieldError(f"row angle {row_angle_deg!r}: expected 'auto' or degrees")
                angle, source = generate.row_angle_deg(f)
            else:
                angle, source = float(row_angle_deg), "given"
            f = generate_rows(f, spacing=float(row_spacing_m), width=width, angle_deg=angle)
            if not f.rows:
                raise FieldError(f"field {f.name!r}: no row fits inside the {f.headland_m:g} m headland")
            out.update(rows_generated=len(f.rows), row_angle_deg=angle, row_angle_source=source)
            notes.append(f"{len(f.rows)} rows generated, {row_spacing_m:g} m apart, {width:g} m crop bands, "
                         f"at {angle:.1f} deg ({source})")
    if start is not None:
        s = StartSpec.parse(start) if isinstance(start, str) else start
        if f.start is not None:
            notes.append("the start of --start replaces the file's start")
        xy = f.from_lonlat([s.lon], [s.lat])[0]
        if not f.boundary.covers(shapely.Point(xy)):
            raise FieldError(f"start {s.lon:.7f},{s.lat:.7f} lies {f.boundary.distance(shapely.Point(xy)):.1f} m "
                             "outside the field boundary")
        h = None if s.heading_deg is None else float(f.heading_from_bearing(s.heading_deg, xy[None])[0])
        f = dataclasses.replace(f, start=Waypoint(id="start", xy=(float(xy[0]), float(xy[1])), heading_rad=h,
                                                  dwell_s=0.0, feature_index=-1))
    if waypoints is not None:
        spec = WaypointSpec.parse(waypoints) if isinstance(waypoints, str) else waypoints
        if len(f.waypoints) >= 2:
            notes.append(f"the file has {len(f.waypoints)} waypoints; they are used and --waypoints is ignored")
        else:
            if spec.kind is WaypointKind.ZONES and zones is None:
                raise FieldError(f"waypoints {spec}: the zone polygons were not given")
            gen = generate_waypoints(f, spec, robot, zones=zones)
            f = gen.field
            notes.extend(gen.notes)
            out.update(waypoints_generated=len(f.waypoints), waypoint_spec=str(spec), rejected=gen.rejected)
    f, aligned = align_headings(f, heading_tolerance_deg)
    notes.extend(aligned)
    if f.start is not None and f.start.heading_rad is None:
        # a start without a heading faces the first waypoint
        target = f.waypoints[0].xy if f.waypoints else f.boundary.centroid.coords[0]
        d = np.asarray(target) - np.asarray(f.start.xy)
        f = dataclasses.replace(f, start=dataclasses.replace(f.start, heading_rad=float(math.atan2(d[1], d[0]))))
        notes.append("the start has no heading; it faces the first waypoint")
    return Completion(field=f, notes=tuple(notes), **out)
