"""A small soak run: random plausible fields planned and verified independently of fields/
(benchmarks/soak_random_fields.py, whose N = 1000 figures are in the README)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import soak_random_fields as soak  # noqa: E402


def test_random_fields_plan_without_a_violation():
    for seed in (0, 7):                      # seed 0 is planned twice (same seed, same plan)
        res = soak.soak_one(seed, 60.0, replan=seed == 0)
        assert res.get("skipped") is None
        assert res["violations"] == [], res["violations"]
        assert res["planned"] == res["legs"] >= 2
        assert res["samples"] > 10_000
