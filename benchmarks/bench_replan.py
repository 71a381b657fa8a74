"""Re-planning from a moving robot: latency of planner.Replanner.plan_from from states drawn
along the planned trajectories of a field's survey, and whether each new trajectory starts at
its state.

Plans the survey (Foulum by default), draws N states (seeded) uniformly in time along the legs'
trajectories where the robot moves (pose and signed speed along its body axis), and re-plans
each to its leg's goal in one warm Replanner (this process), given the trajectory it was
following (the rest of its path is tried first; --search-only: without it, the search from the
moving state alone). Prints the latency (median, 90th percentile, max), how many were planned
and by which family, the largest start pose and speed errors of the planned ones, and the
reasons of the others.

Run: python benchmarks/bench_replan.py [foulum|small] [N] [--search-only] [--profile]
(--profile writes bench_replan.prof, for python -m pstats)
"""

import cProfile
import collections
import sys
import time
import warnings

import numpy as np

from fieldplan import fields, planner
from fieldplan.controller import RobotParams
from fieldplan.planner.timed_score import travel_direction


def main(name="foulum", n=200, profile=False, along=True):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        field = fields.load_field(fields.example_path(name))
    robot = RobotParams.default()
    config = planner.PlanConfig()
    plan = planner.plan_survey(field, robot, config)
    legs = [leg for leg in plan.legs if leg.trajectory is not None]
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    rp = planner.Replanner(plan.field, robot, config)
    warm = time.perf_counter() - t0
    rp.plan_from(legs[0].start, 0.0, legs[0].goal)               # the kernels loaded, as a robot's first call
    lat, errs, speeds, failed, families = [], [], [], collections.Counter(), collections.Counter()
    cases = []
    prof = cProfile.Profile() if profile else None
    for i in range(n):
        leg = legs[i % len(legs)]
        while True:
            t = rng.uniform(0.0, leg.trajectory.duration_s)
            smp = leg.trajectory.sample(np.array([t]))
            way = travel_direction(smp["twist"], smp["v"])[0]
            if way != 0:
                break
        v = float(way * smp["v"][0])
        if prof:
            prof.enable()
        t0 = time.perf_counter()
        new = rp.plan_from(smp["pose"][0], v, leg.goal, along=leg.trajectory if along else None)
        lat.append(time.perf_counter() - t0)
        cases.append((lat[-1], leg.index, new.chosen.family if new.chosen is not None else str(new.status)))
        if prof:
            prof.disable()
        if new.trajectory is None:
            failed[new.reason.split(": ", 1)[-1] if new.reason else str(new.status)] += 1
            continue
        families[new.chosen.family if new.chosen is not None else "-"] += 1
        s0 = new.trajectory.sample(np.array([0.0]))
        d = np.abs(s0["pose"][0] - smp["pose"][0])
        errs.append(max(d[0], d[1]))
        speeds.append(abs(float(s0["v"][0]) - abs(v)))
    lat = np.array(lat)
    print(f"{name}: {len(legs)} legs; Replanner made in {warm:.2f} s; {n} states along the trajectories "
          "(where the robot moves; seed 0)")
    print(f"latency: median {np.median(lat):.3f} s, 90th percentile {np.percentile(lat, 90):.3f} s, max {lat.max():.3f} s "
          f"(targets: median 0.2 s, max 1 s)")
    print(f"planned {len(errs)} of {n}; start pose error at most {max(errs):.1e} m, start speed error at most "
          f"{max(speeds):.1e} m/s")
    print("chosen: " + ", ".join(f"{f} {k}" for f, k in families.most_common()))
    print("slowest: " + ", ".join(f"{dt:.2f} s (leg {k}, {fam})" for dt, k, fam in sorted(cases, reverse=True)[:5]))
    for why, k in failed.most_common():
        print(f"  not planned ({k}): {why}")
    if prof:
        prof.dump_stats("bench_replan.prof")
        print("profile: bench_replan.prof (python -m pstats bench_replan.prof)")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else "foulum", int(args[1]) if len(args) > 1 else 200, "--profile" in sys.argv,
         along="--search-only" not in sys.argv)
