"""Field GeoJSON in, the planner's metric world, plan GeoJSON out."""

from importlib import resources

from .field import Field, FieldError, Row, Waypoint
from .geojson import FieldWarning, generate_rows, load_field
from .plan_io import atomic_write, plan_features, save_plan

EXAMPLES = ("foulum", "small")


def example_path(name: str = "foulum"):
    """Path of a shipped example field: 'foulum' (about 7 ha near Foulum, DK) or 'small'."""
    if name not in EXAMPLES:
        raise FieldError(f"unknown example field {name!r}; expected one of {', '.join(EXAMPLES)}")
    return resources.files(__package__) / "examples" / f"{name}.geojson"


__all__ = ["EXAMPLES", "Field", "FieldError", "FieldWarning", "Row", "Waypoint", "atomic_write",
           "example_path", "generate_rows", "load_field", "plan_features", "save_plan"]
