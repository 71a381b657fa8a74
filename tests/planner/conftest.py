"""Shared fixtures of the planner's tests: the small example field and its plan (planned once
for every module that only reads it)."""

import warnings

import pytest

from fieldplan import fields, planner
from fieldplan.controller import RobotParams


@pytest.fixture(scope="session")
def small_field():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fields.load_field(fields.example_path("small"))


@pytest.fixture(scope="session")
def small_plan(small_field):
    """The small example planned with a 10 s budget in this process."""
    return planner.plan_survey(small_field, RobotParams.default(), planner.PlanConfig(time_budget_s=10), workers=1)
