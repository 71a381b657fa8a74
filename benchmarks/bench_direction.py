"""Direction of travel: reverse share, driving time and legs planned on Foulum and the public
ISOXML fields with each choice of --direction (either, forward) and --waypoint-direction
(given, either).

The ISOXML fields are bare boundaries made plannable as the README shows (rows 0.5 m apart,
a point per 2.5 acres). Every plan is also checked: no accepted trajectory of a forward plan
drives in reverse faster than the engagement speed (sampled every 10 ms here).

Run: python benchmarks/bench_direction.py [--workers W] [--fields foulum,farmdok_field_export,...]
[--profile OUT.prof]
"""

from __future__ import annotations

import argparse
import cProfile
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ISOXML = ROOT / "tests" / "data" / "isoxml"
CHOICES = [("either", "given"), ("forward", "given"), ("either", "either"), ("forward", "either")]


def load(name, robot):
    from fieldplan import fields
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if name in fields.EXAMPLES:
            return fields.load_field(fields.example_path(name))
        f = fields.load_field(ISOXML / name)
        return fields.complete_field(f, robot, row_spacing_m=0.5, waypoints="grid:2.5ac").field


def reversing_at_speed(plan) -> int:
    """Legs whose trajectory drives backwards faster than the engagement speed (10 ms samples)."""
    from fieldplan.planner.timed_score import travel_direction
    bad = 0
    for leg in plan.legs:
        if leg.trajectory is None:
            continue
        smp = leg.trajectory.sample(np.arange(0.0, leg.trajectory.duration_s, 0.01))
        fast = smp["v"] > plan.config.controller.engagement_speed_m_s
        bad += bool(np.any((travel_direction(smp["twist"], smp["v"]) < 0) & fast))
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fields", default="foulum," + ",".join(sorted(p.name for p in ISOXML.iterdir())))
    ap.add_argument("--profile", metavar="OUT.prof", help="write a cProfile of the whole run")
    args = ap.parse_args(argv)
    prof = cProfile.Profile() if args.profile else None
    if prof:
        prof.enable()
    from fieldplan import controller, planner
    robot = controller.RobotParams.default()
    print(f"{'field':22s} {'direction':9s} {'waypoint':8s} {'legs':>7s} {'driving min':>11s} "
          f"{'reverse %':>9s} {'turned':>6s} {'planning s':>10s} {'bad':>3s}")
    bad_total = 0
    for name in args.fields.split(","):
        field = load(name, robot)
        base = None
        for direction, wdir in CHOICES:
            cfg = planner.PlanConfig(direction=direction, waypoint_direction=wdir, optimize_order=name != "foulum")
            t0 = time.perf_counter()
            plan = planner.plan_survey(field, robot, cfg, workers=args.workers)
            wall = time.perf_counter() - t0
            dist = sum(leg.chosen.timed.distance_m for leg in plan.legs if leg.chosen is not None)
            rev = sum(leg.reverse_m or 0.0 for leg in plan.legs)
            bad = reversing_at_speed(plan) if direction == "forward" else 0
            bad_total += bad
            ok = sum(leg.success for leg in plan.legs)
            base = base or plan.total_duration_s
            print(f"{name[:22]:22s} {direction:9s} {wdir:8s} {ok:3d}/{len(plan.legs):<3d} "
                  f"{plan.total_duration_s / 60:11.1f} {100 * rev / dist if dist else 0:9.1f} {len(plan.turned):6d} "
                  f"{wall:10.1f} {bad:3d}   (driving x{plan.total_duration_s / base:.2f} of either/given)",
                  flush=True)
    if prof:
        prof.disable()
        prof.dump_stats(args.profile)
        print(f"profile written to {args.profile} (python -m pstats {args.profile})")
    return 1 if bad_total else 0


if __name__ == "__main__":
    sys.exit(main())
