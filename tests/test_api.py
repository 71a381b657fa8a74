"""The public API as a whole: every exported name exists, every error of the library is a
FieldplanError (a ValueError), so a caller catches bad input with one except clause."""

import inspect

import pytest

import controller
import fieldplan
import fields
import planner

PACKAGES = (controller, fields, planner)


@pytest.mark.parametrize("pkg", PACKAGES, ids=lambda p: p.__name__)
def test_every_exported_name_exists(pkg):
    missing = [n for n in pkg.__all__ if not hasattr(pkg, n)]
    assert not missing


@pytest.mark.parametrize("pkg", PACKAGES, ids=lambda p: p.__name__)
def test_every_exported_error_is_a_fieldplan_error(pkg):
    errors = [getattr(pkg, n) for n in pkg.__all__
              if inspect.isclass(getattr(pkg, n)) and issubclass(getattr(pkg, n), Exception)
              and not issubclass(getattr(pkg, n), Warning)]
    assert errors
    for e in errors:
        assert issubclass(e, fieldplan.FieldplanError) and issubclass(e, ValueError), e
    assert pkg.FieldplanError is fieldplan.FieldplanError


def test_errors_raised_for_bad_input_are_caught_as_one():
    with pytest.raises(fieldplan.FieldplanError):
        fields.load_field({"type": "FeatureCollection", "features": []})
    with pytest.raises(fieldplan.FieldplanError):
        planner.PlanConfig(candidates_per_leg=0)
    with pytest.raises(fieldplan.FieldplanError):
        controller.RobotParams.default().replace(track_m=-1.0)
