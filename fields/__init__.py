"""Field files in (GeoJSON, ISOXML, KML, Shapefile, GeoPackage), the planner's metric world,
generated rows and waypoints, plans out."""

from importlib import resources

from .field import Field, FieldError, Row, Waypoint
from .generate import (GeneratedWaypoints, RejectedPoint, RejectReason, WaypointKind, WaypointSpec,
                       generate_rows, generate_waypoints, row_angle_deg, worked_area)
from .geojson import FieldWarning
from .sources import FieldSource, file_format, load_field, pick_field, read_fields
from .plan_io import atomic_write, plan_features, save_plan

EXAMPLES = ("foulum", "small")


def example_path(name: str = "foulum"):
    """Path of a shipped example field: 'foulum' (about 7 ha near Foulum, DK) or 'small'."""
    if name not in EXAMPLES:
        raise FieldError(f"unknown example field {name!r}; expected one of {', '.join(EXAMPLES)}")
    return resources.files(__package__) / "examples" / f"{name}.geojson"


__all__ = ["EXAMPLES", "Field", "FieldError", "FieldSource", "FieldWarning", "GeneratedWaypoints",
           "RejectReason", "RejectedPoint", "Row", "Waypoint", "WaypointKind", "WaypointSpec",
           "atomic_write", "example_path", "file_format", "generate_rows", "generate_waypoints",
           "load_field", "pick_field", "plan_features", "read_fields", "row_angle_deg", "save_plan",
           "worked_area"]
