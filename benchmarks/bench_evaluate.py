"""Closed-loop runs per second of fieldplan.planner.evaluate on an example field, 1 and 2 workers.

Plans the field once, then evaluates every candidate with M trials using 1 and then 2 local
worker processes, and prints runs per second, the ratio, and whether both gave the same runs.
Run: python benchmarks/bench_evaluate.py [small|foulum] [TRIALS]
"""

import sys
import time
import warnings

import numpy as np

from fieldplan import controller
from fieldplan import fields
from fieldplan import planner
from fieldplan.planner.montecarlo import evaluate


def main(name="small", trials=50):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(fields.example_path(name))
    robot = controller.RobotParams.default()
    plan = planner.plan_survey(f, robot, planner.PlanConfig(time_budget_s=30.0))
    rates, keys, walls = {}, {}, {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        ev = evaluate(plan, trials=trials, seed=0, workers=workers)
        dt = time.perf_counter() - t0
        n = sum(len(r["status"]) for r in ev.runs)
        steps = sum(len(r["status"]) * (r["window_s"][1] - r["window_s"][0]) / 0.01 for r in ev.runs)
        rates[workers], walls[workers] = n / dt, dt
        keys[workers] = [(r["leg"], r["candidate"], tuple(r["status"]), tuple(np.round(r["max_error"], 12)))
                         for r in ev.runs]
        print(f"{workers} worker(s): {n} runs ({len(ev.runs)} candidates x {trials}) in {dt:.1f} s: "
              f"{rates[workers]:.1f} runs/s, {steps / dt / 1e3:.0f} k controller steps/s")
    print(f"ratio 2 / 1 workers: {rates[2] / rates[1]:.2f}; same results: {keys[1] == keys[2]}")
    if name == "foulum" and trials == 50:
        print(f"2 workers: {walls[2]:.1f} s for 50 runs a candidate (target <= 80 s; `fieldplan evaluate` "
              f"adds reading the plan and writing its outputs)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "small", int(sys.argv[2]) if len(sys.argv) > 2 else 50)
