"""Several fields: planned on a Dask cluster, each field's plan is the one planned here."""

import warnings

import numpy as np
import pytest

from fieldplan import fields
from fieldplan import planner
from fieldplan.controller import RobotParams


def test_fields_planned_on_a_dask_cluster_match_the_local_plans():
    distributed = pytest.importorskip("distributed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(fields.example_path("small"))
    robot = RobotParams.default()
    config = planner.PlanConfig(time_budget_s=15.0)
    two = [("a", f, config), ("b", f, config.replace(seed=3))]
    local = dict(planner.plan_fields(two, robot, workers=1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                           host="127.0.0.1", dashboard_address=None)
    try:
        remote = dict(planner.plan_fields(two, robot, scheduler=cluster.scheduler_address))
    finally:
        cluster.close()
    assert sorted(remote) == ["a", "b"]
    for k in ("a", "b"):
        for x, y in zip(local[k].legs, remote[k].legs):
            assert x.status == y.status
            np.testing.assert_array_equal(x.path_xy, y.path_xy)


def test_an_unreachable_scheduler_is_one_clear_error():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(fields.example_path("small"))
    with pytest.raises(planner.FarmError, match="cannot reach the Dask scheduler"):
        list(planner.plan_fields([("a", f, planner.PlanConfig())], RobotParams.default(),
                                 scheduler="tcp://127.0.0.1:1"))
