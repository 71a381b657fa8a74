import importlib.machinery
import os
import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

settings.register_profile("ci", max_examples=60, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=30, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

ROOT = Path(__file__).resolve().parents[1]
#: The repository's folders that are installed as fieldplan's subpackages only.
ROOMS = ("controller", "fields", "planner", "cli")


class _OneName:
    """The suite imports the package under one name: ``fieldplan.planner``, never the folder
    ``planner`` of the repository as a top-level module (which would load every module twice,
    with two copies of each class)."""

    @staticmethod
    def find_spec(fullname, path=None, target=None):
        if fullname in ROOMS:
            spec = importlib.machinery.PathFinder.find_spec(fullname, path)
            if spec is not None and spec.origin and Path(spec.origin).resolve().is_relative_to(ROOT):
                raise ImportError(f"import fieldplan.{fullname}, not the repository's {fullname!r} folder")
        return None


sys.meta_path.insert(0, _OneName)
