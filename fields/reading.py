"""How a field file's loose ends are read, stated once: the size of an obstacle the file gives
no size (a pole as a point, a fence as a line) and how far a waypoint's heading between crop
rows may be off its row (:class:`ReadSettings`), and the headings turned onto their rows
(:func:`align_headings`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from fieldplan.checks import Range, setting, validate

from .field import Field, FieldError

#: How far (degrees) a given heading of a waypoint between rows may be off its row and still
#: be driven along it: a heading measured with a GNSS receiver by hand scatters by a degree or
#: two, and the grid convergence of a zone's edge is up to 2.5 degrees.
HEADING_TOLERANCE_DEG = 8.0
#: A waypoint this close (m) to a row's centreline stands between rows.
AMONG_ROWS_M = 1.0
#: A heading this close (degrees) to its row's is along it already (a file's rounding).
ALIGNED_DEG = 0.01


@dataclass(frozen=True)
class ReadSettings:
    """What a field file leaves open, and how it is read.

    Parameters
    ----------
    obstacle_radius_m : float, optional
        Keep-out radius of an obstacle point that states none (a pole; ISOXML's PNT type 5,
        which the standard gives no size), m (default 1).
    obstacle_width_m : float, optional
        Keep-out width of an obstacle line that states none (a fence; ISOXML's LSG types 7 and
        9 without their width C), kept out half of it on either side, m (default 1).
    heading_tolerance_deg : float, optional
        A waypoint between rows whose heading is this close to its row's is driven along the
        row (noted); further off it is refused, degrees (default HEADING_TOLERANCE_DEG).

    Raises
    ------
    FieldError
        If a value is out of its range.

    Examples
    --------
    >>> ReadSettings(obstacle_radius_m=2.5).obstacle_radius_m
    2.5
    >>> ReadSettings(heading_tolerance_deg=120)
    Traceback (most recent call last):
    ...
    fieldplan.fields.field.FieldError: read setting 'heading_tolerance_deg' = 120: expected a number in [0, 90] deg
    """

    obstacle_radius_m: float = setting(1.0, rng=Range(0.0, 1e4, lo_open=True, unit="m"), flag="--obstacle-radius",
                                       help="keep-out radius of an obstacle point that states none (a pole; "
                                            "ISOXML PNT type 5)")
    obstacle_width_m: float = setting(1.0, rng=Range(0.0, 1e3, lo_open=True, unit="m"), flag="--obstacle-width",
                                      help="keep-out width of an obstacle line that states none (a fence; "
                                           "ISOXML LSG types 7, 9)")
    heading_tolerance_deg: float = setting(HEADING_TOLERANCE_DEG, rng=Range(0.0, 90.0, unit="deg"),
                                           flag="--heading-tolerance",
                                           help="a waypoint between rows whose heading is this close to its "
                                                "row's is driven along the row (noted); further off it is refused")

    def __post_init__(self) -> None:
        validate(self, what="read setting ", error=FieldError)


def align_headings(field: Field, tolerance_deg: float = HEADING_TOLERANCE_DEG) -> tuple:
    """The field with the headings of its waypoints (and start) between rows along their rows.

    Between crop rows a robot that straddles them can face only along the row: a heading
    within ``tolerance_deg`` of the row's (either way) is turned onto it, which is noted with
    its deviation; one further off is refused, naming both angles.

    Parameters
    ----------
    field : Field
        The field.
    tolerance_deg : float, optional
        The largest deviation turned onto the row, degrees (default HEADING_TOLERANCE_DEG).

    Returns
    -------
    field : Field
        The field, headings aligned.
    notes : list of str
        One per heading turned onto its row.

    Raises
    ------
    FieldError
        If a waypoint between rows heads further off its row than the tolerance.

    Examples
    --------
    >>> import dataclasses, math
    >>> from fieldplan.fields import example_path, load_field
    >>> field = load_field(example_path("small"))
    >>> w = field.waypoints[0]
    >>> off = dataclasses.replace(field, waypoints=(dataclasses.replace(w, heading_rad=w.heading_rad
    ...                                                                  + math.radians(2.0)),))
    >>> aligned, notes = align_headings(off)
    >>> abs(math.degrees(aligned.waypoints[0].heading_rad - w.heading_rad)) < 0.01, notes[0][:44]
    (True, "waypoint 'P01': heading 358.5 deg is 2.0 deg")
    """
    if not (isinstance(tolerance_deg, (int, float)) and 0 <= tolerance_deg <= 90):
        raise FieldError(f"heading tolerance {tolerance_deg!r}: expected degrees in [0, 90]")
    notes, out = [], {}
    points = list(field.waypoints) + ([field.start] if field.start is not None else [])
    for w in points:
        if w.heading_rad is None:
            continue
        row, dist = field.row_heading(w.xy)
        if row is None or dist > AMONG_ROWS_M:
            continue
        along = min((row, row + math.pi), key=lambda h: abs(math.remainder(w.heading_rad - h, 2 * math.pi)))
        off = abs(math.remainder(w.heading_rad - along, 2 * math.pi))
        if math.degrees(off) <= ALIGNED_DEG:
            continue
        bearing = lambda h: float(field.bearing_from_heading(h, [w.xy])[0])
        if math.degrees(off) > tolerance_deg:
            raise FieldError(f"waypoint {w.id!r} heads {bearing(w.heading_rad):.1f} deg, its row runs "
                             f"{bearing(along):.1f} deg: {math.degrees(off):.1f} deg off, more than the "
                             f"{tolerance_deg:g} deg tolerance (--heading-tolerance); between rows the robot "
                             "can only face along them")
        notes.append(f"waypoint {w.id!r}: heading {bearing(w.heading_rad):.1f} deg is {math.degrees(off):.1f} deg "
                     f"off its row ({bearing(along):.1f} deg): driven along the row")
        out[w.id] = dataclasses.replace(w, heading_rad=float(math.remainder(along, 2 * math.pi)))
    if not out:
        return field, notes
    start = field.start
    if start is not None and start.id in out and start not in field.waypoints:
        start = out[start.id]
    return dataclasses.replace(field, waypoints=tuple(out.get(w.id, w) for w in field.waypoints),
                               start=start), notes
