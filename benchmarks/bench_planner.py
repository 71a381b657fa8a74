"""fieldplan against a car-like planner on the example field, side by side in one run.

fieldplan: the whole survey as `fieldplan plan` does it. Car-like: the same legs along the same
rails, the headland part one OMPL Reeds-Shepp shortest path at the robot's smallest car-like
radius (ICR just outside the wheel track), split at its cusps, timed by TOPPRA, with no kappa or
ICR scoring. Each planner starts from the loaded field and builds the indexes its clearance
queries use (row cells, free-ground raster) in its own time (printed). Prints a table of max
kappa, min ICR distance, duration, length and planning time, and the share of planning time
spent on kappa/ICR scoring and re-verification.
Also: fieldplan.planner.plan_leg on every leg alone (median, max), the distinct raw candidates per leg,
each planner's time split by stage, and the floor of the ratio: the legs' processor time spread
over the cores with no survey overhead, against the car-like planner's time (both evaluate their
paths with the same smoothing, scoring and timing functions, so speeding those up moves both).
Run: python benchmarks/bench_planner.py [foulum|small] [TIME_BUDGET_S] [--repeat=N] [--profile]
(--repeat=N: N runs of both planners in turn after one pair not counted (kernels loaded or
compiled), each run's ratio and their median, the tables of the last, and every leg planned N times by plan_leg, each leg's least time printed too; --profile: cProfile of every leg planned in one process instead, written to
fieldplan.planner.prof)
"""

import dataclasses
import math
import os
import sys
import time
import warnings

import numpy as np

from fieldplan import controller
from fieldplan import fields
from fieldplan import planner
from fieldplan.planner.rails import rails
from fieldplan.planner.search import shortest_dubins
from fieldplan.planner.smoothing import smooth
from fieldplan.planner.scoring import score_path
from fieldplan.planner.timing import time_path


def split_at_cusps(poses):
    """Pieces of a pose path between reversals of the travel direction."""
    d = np.diff(poses[:, :2], axis=0)
    fwd = np.cos(poses[:-1, 2]) * d[:, 0] + np.sin(poses[:-1, 2]) * d[:, 1]
    sign = np.sign(fwd)
    sign[sign == 0] = 1
    cuts = np.flatnonzero(np.diff(sign) != 0) + 1
    return [p for p in np.split(poses, cuts) if len(p) > 2]


def car_like_leg(field, robot, a, b, config, radius):
    t0 = time.perf_counter()
    split = {"rails_s": 0.0, "reeds_shepp_s": 0.0, "smoothing_s": 0.0, "scoring_s": 0.0, "timing_s": 0.0}
    ra, rb = rails(field, robot, a), rails(field, robot, b)
    split["rails_s"] = time.perf_counter() - t0
    if not ra or not rb:
        return None
    best = None
    for x in ra:
        for y in rb:
            d = np.hypot(*(x.poses[-1, :2] - y.poses[-1, :2]))
            if best is None or d < best[0]:
                best = (d, x, y)
    _, x, y = best
    valid = lambda q: bool(field.clearance(robot).pose_clear(q).all())
    t1 = time.perf_counter()
    mid = shortest_dubins(radius, x.end, y.end, valid, 0.05, reeds_shepp=True)
    if mid is None:                                  # the shortest path leaves the field
        mid = shortest_dubins(radius, x.end, y.end, None, 0.05, reeds_shepp=True)
    split["reeds_shepp_s"] = time.perf_counter() - t1
    mid[:, 2] = np.unwrap(mid[:, 2])
    mid[:, 2] += x.poses[-1, 2] - mid[0, 2]
    full = np.concatenate([x.poses, mid, y.poses[::-1]])
    full[:, 2] = np.unwrap(full[:, 2])
    out = {"length": 0.0, "duration": 0.0, "kappa": 0.0, "icr": math.inf, "timed": True, "untimed": 0,
           "split": split}
    for piece in split_at_cusps(full):
        t1 = time.perf_counter()
        path = smooth(piece, robot, 1e-5)
        t2 = time.perf_counter()
        split["smoothing_s"] += t2 - t1
        if path is None:
            continue
        sc = score_path(path, field, robot, config)
        t3 = time.perf_counter()
        split["scoring_s"] += t3 - t2
        out["length"] += path.length_m
        out["kappa"] = max(out["kappa"], sc.max_kappa)
        out["icr"] = min(out["icr"], sc.min_icr_distance_m)
        tr = time_path(path, robot, config)
        split["timing_s"] += time.perf_counter() - t3
        if tr.success:
            out["duration"] += tr.trajectory.duration_s
        else:
            out["timed"] = False
            out["untimed"] += 1
    out["time"] = time.perf_counter() - t0
    return out


def profile_legs(f, robot, config, out="fieldplan.planner.prof", top=25):
    """cProfile of every leg planned in this process (plan_leg, one after another): the top
    functions by cumulative time, and the profile written to ``out`` for pstats."""
    import cProfile
    import pstats
    pr = cProfile.Profile()
    w = f.waypoints
    pr.enable()
    for i in range(len(w) - 1):
        planner.plan_leg(f, robot, planner.waypoint_pose(w[i]), planner.waypoint_pose(w[i + 1]), config, index=i)
    pr.disable()
    pr.dump_stats(out)
    pstats.Stats(out).sort_stats("cumulative").print_stats(top)
    print(f"profile written to {out} (python -m pstats {out})")


def main(name="foulum", budget=60.0, profile=False, repeat=1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(fields.example_path(name))
    robot = controller.RobotParams.default()
    config = planner.PlanConfig(time_budget_s=budget)
    radius = robot.track_m / 2 + robot.wheel_width_m
    if profile:
        profile_legs(f, robot, config)
        return
    from ompl import util

    def fresh():
        # the loaded field without the indexes a planner builds on it (row cells, free-ground
        # raster): each planner builds its own, in its own time
        return dataclasses.replace(f, _cache={})
    g = fresh()
    t0 = time.perf_counter()
    planner.pose_problem(g, robot, planner.waypoint_pose(f.waypoints[0]))
    t_index = time.perf_counter() - t0
    pairs = []
    util.setLogLevel(util.LOG_ERROR)
    # with --repeat, one pair first that is not counted: its kernels loaded from numba's cache
    # or compiled (a changed kernel compiles once, for tens of seconds), as in a planner that runs
    warm_up = repeat > 1
    for run in range(max(1, repeat) + warm_up):
        # fieldplan and the car-like planner in turn, so that each pair sees the machine alike
        f_plan, f_car = fresh(), fresh()
        t0 = time.perf_counter()
        plan = planner.plan_survey(f_plan, robot, config)
        t_plan = time.perf_counter() - t0
        car = [car_like_leg(f_car, robot, planner.waypoint_pose(a), planner.waypoint_pose(b), config, radius)
               for a, b in zip(f.waypoints[:-1], f.waypoints[1:])]
        if run >= warm_up:
            pairs.append((t_plan, sum(c["time"] for c in car if c)))
    legs = [(leg, c) for leg, c in zip(plan.legs, car) if leg.success and c is not None]
    fp = dict(kappa=max(l.max_kappa for l, _ in legs), icr=min(l.min_icr_distance_m for l, _ in legs),
              duration=sum(l.duration_s for l, _ in legs), length=sum(l.length_m for l, _ in legs),
              time=t_plan)
    cl = dict(kappa=max(c["kappa"] for _, c in legs), icr=min(c["icr"] for _, c in legs),
              duration=sum(c["duration"] for _, c in legs), length=sum(c["length"] for _, c in legs),
              time=sum(c["time"] for c in car if c))
    over = []
    for leg in plan.legs:
        tm = leg.timings_s
        base = tm["candidates_s"] + tm["timing_s"]
        over.append(tm["scoring_s"] / base if base > 0 else 0.0)
    tot = {k: sum(l.timings_s[k] for l in plan.legs) for k in plan.legs[0].timings_s}
    raw = [leg.raw_candidates for leg in plan.legs]
    with_path = [sum(c.smoothed for c in leg.candidates) for leg in plan.legs]
    print(f"field {f.name}: {len(plan.legs)} legs, {sum(l.success for l in plan.legs)} planned by fieldplan; "
          f"compared on the {len(legs)} legs both planned")
    print(f"kappa limit {config.kappa_limit:.1f}, car-like radius {radius:.2f} m, "
          f"{os.cpu_count()} worker processes, time budget {budget:g} s per leg")
    print()
    print("| planner | max kappa | min ICR distance (m) | duration (s) | length (m) | planning time (s) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for label, r in (("fieldplan", fp), ("car-like Reeds-Shepp", cl)):
        print(f"| {label} | {r['kappa']:.3g} | {r['icr']:.2f} | {r['duration']:.0f} | {r['length']:.0f} | {r['time']:.1f} |")
    print()
    print(f"planning time fieldplan / car-like: {fp['time'] / cl['time']:.2f} (target <= 1.0 in the median of --repeat); "
          f"each includes building the field's indexes, {t_index:.2f} s")
    if len(pairs) > 1:
        ratios = [a / b for a, b in pairs]
        print(f"{len(pairs)} runs in turn (after one pair not counted): fieldplan {min(a for a, _ in pairs):.1f}-{max(a for a, _ in pairs):.1f} s "
              f"(median {np.median([a for a, _ in pairs]):.1f}), car-like {min(b for _, b in pairs):.1f}-"
              f"{max(b for _, b in pairs):.1f} s (median {np.median([b for _, b in pairs]):.1f}); ratio per run "
              + ", ".join(f"{r:.2f}" for r in ratios) + f"; median {np.median(ratios):.2f}")
    print(f"car-like pieces TOPPRA could not time (their duration is missing from the sum): "
          f"{sum(c['untimed'] for _, c in legs)}")
    print(f"distinct raw candidates per leg: min {min(raw)}, median {int(np.median(raw))} (K = "
          f"{config.candidates_per_leg}); with a path after smoothing: {min(with_path)}-{max(with_path)}, "
          f"{sum(with_path)} in all; cut by the clock: {sum(l.sampling_cut_by_clock for l in plan.legs)} legs")
    print(f"kappa/ICR scoring and re-verification vs candidate generation + timing: "
          f"per-leg median {100 * np.median(over):.1f}%, total "
          f"{100 * tot['scoring_s'] / (tot['candidates_s'] + tot['timing_s']):.1f}% (target <= 25%)")
    print("time split summed over legs (s): " + ", ".join(f"{k} {v:.1f}" for k, v in tot.items()))
    car_tot = {k: sum(c["split"][k] for c in car if c) for k in car[0]["split"]} if car[0] else {}
    print("car-like time split summed over legs (s): " + ", ".join(f"{k} {v:.2f}" for k, v in car_tot.items()))
    # one leg for mission software: plan_leg in this process, after one warm-up leg; with
    # --repeat=N every leg N times, the rounds one after another (the machine's speed drifts:
    # each leg's least of its N runs is the figure the drift moves least)
    w = f.waypoints
    planner.plan_leg(f, robot, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]), config)
    walls, cpus = [], []
    for _ in range(max(1, repeat)):
        wall, cpu = [], []
        for i in range(len(w) - 1):
            t0, c0 = time.perf_counter(), time.process_time()
            leg = planner.plan_leg(f, robot, planner.waypoint_pose(w[i]), planner.waypoint_pose(w[i + 1]), config,
                                   index=i)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            same = leg.trajectory is not None and plan.legs[i].trajectory is not None and \
                leg.trajectory.duration_s == plan.legs[i].trajectory.duration_s
            if not same:
                print(f"  leg {i}: plan_leg alone differs from the survey's leg")
        walls.append(wall)
        cpus.append(cpu)
    least, least_cpu = np.min(walls, axis=0), np.min(cpus, axis=0)
    print(f"fieldplan.planner.plan_leg on each leg: median {np.median(walls[0]):.3f} s, max {max(walls[0]):.3f} s "
          f"(targets: median <= 0.15 s, max <= 0.5 s)")
    if len(walls) > 1:
        print(f"  each leg's least of {len(walls)} runs: median {np.median(least):.3f} s, max {least.max():.3f} s "
              f"(processor time: median {np.median(least_cpu):.3f} s, max {least_cpu.max():.3f} s, "
              f"{least_cpu.sum():.2f} s over the {len(least)} legs); the runs' medians "
              + ", ".join(f"{np.median(r):.3f}" for r in walls) + " s")
    # both planners evaluate their paths with the same functions (smooth, score_path, time_path),
    # so a faster one speeds up both: the legs' processor time spread over the cores with no
    # survey overhead at all bounds the ratio from below, whatever those functions cost
    cores = os.cpu_count() or 1
    car_least = min(b for _, b in pairs)
    print(f"the ratio's floor: the legs' least processor time {least_cpu.sum():.2f} s over {cores} cores, no "
          f"overhead, against the car-like planner's least run {car_least:.2f} s: {least_cpu.sum() / cores / car_least:.2f}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    rep = [int(a.split("=", 1)[1]) for a in sys.argv[1:] if a.startswith("--repeat=")]
    main(args[0] if args else "foulum", float(args[1]) if len(args) > 1 else 60.0, profile="--profile" in sys.argv,
         repeat=rep[0] if rep else 1)
