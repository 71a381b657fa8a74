"""Field files in (GeoJSON, ISOXML, KML, Shapefile, GeoPackage), the planner's metric world,
generated rows and waypoints, plans out."""

from fieldplan import FieldplanError

from importlib import resources

from .field import Field, FieldError, FieldWarning, Row, Waypoint
from .generate import (GeneratedWaypoints, RejectedPoint, RejectReason, WaypointKind, WaypointSpec,
                       generate_rows, generate_waypoints, row_angle_deg, worked_area)
from .complete import Completion, StartSpec, complete_field
from .reading import ReadSettings, align_headings
from .sources import FieldSource, file_format, load_field, pick_field, read_fields, read_zones
from .plan_io import (LAYERS, kappa_colour, layer_name, plan_features, plan_gpkg, plan_kml,
                      plan_records, save_plan)

EXAMPLES = ("foulum", "small")


def example_path(name: str = "foulum"):
    """Path of a shipped example field.

    Parameters
    ----------
    name : str, optional
        'foulum' (about 7 ha near Foulum, DK; the default) or 'small'.

    Returns
    -------
    importlib.resources.abc.Traversable
        The GeoJSON file.

    Raises
    ------
    FieldError
        If there is no such example.

    Examples
    --------
    >>> from fieldplan.fields import example_path
    >>> example_path("small").name
    'small.geojson'
    """
    if name not in EXAMPLES:
        raise FieldError(f"unknown example field {name!r}; expected one of {', '.join(EXAMPLES)}")
    return resources.files(__package__) / "examples" / f"{name}.geojson"


__all__ = ["FieldplanError", "complete_field", "Completion", "example_path", "EXAMPLES", "Field",
           "FieldError", "FieldSource", "FieldWarning", "file_format", "generate_rows",
           "generate_waypoints", "GeneratedWaypoints", "kappa_colour", "layer_name", "LAYERS",
           "load_field", "pick_field", "plan_features", "plan_gpkg", "plan_kml", "plan_records",
           "ReadSettings", "align_headings", "read_fields", "read_zones", "RejectedPoint", "RejectReason", "Row", "row_angle_deg",
           "save_plan", "StartSpec", "Waypoint", "WaypointKind", "WaypointSpec", "worked_area"]
