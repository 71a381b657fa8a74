"""The tracking runtime on a whole survey: Tracker.command in a 100 Hz loop on each plant against
simulate's compiled closed loop, and what one call costs.

Plans the example field (Foulum by default: 19 legs and their dwells), makes the survey one
reference (fieldplan.planner.survey_trajectory), then for each plant runs simulate and a Python
loop of Tracker.command with the plant's step (the robot's loop), and prints the largest
differences of pose, torques and steering rates, the per-call cost of command (median, 99th
percentile, max, in microseconds) and both wall times with their ratio.

Run: python benchmarks/bench_tracker.py [foulum|small] [--profile]
(--profile writes bench_tracker.prof of the tracker loops, for python -m pstats)
"""

import cProfile
import sys
import time
import warnings

import numpy as np

from fieldplan import controller as C
from fieldplan import fields, planner
from fieldplan.controller.dynamics import pack_robot
from fieldplan.controller.loop_kernels import plant_step


def loop(tracker, plant, x0, steps, dt=0.01):
    lim, integ, pp = pack_robot(plant.robot), pack_robot(plant.integrated_robot), plant.packed(1)[0]
    x, nxt = np.array(x0, dtype=float), np.empty(len(x0))
    poses, torques, rates = np.empty((steps + 1, 3)), np.empty((steps + 1, 4)), np.empty((steps + 1, 4))
    cost = np.empty(steps + 1)
    clock = time.perf_counter
    for k in range(steps + 1):
        t0 = clock()
        out = tracker.command(k * dt, x)
        cost[k] = clock() - t0
        poses[k], torques[k], rates[k] = x[:3], out[0:4], out[4:8]
        if k == steps:
            break
        plant_step(int(plant.kind), x, tracker.raw, lim, bool(plant.saturate), pp, integ, dt, 1, nxt)
        x, nxt = nxt, x
    return poses, torques, rates, cost


def main(name="foulum", profile=False):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        field = fields.load_field(fields.example_path(name))
    robot = C.RobotParams.default()
    plan = planner.plan_survey(field, robot, planner.PlanConfig())
    ref = planner.survey_trajectory(plan)
    n_dwell = sum(isinstance(p, planner.Dwell) for p in ref.parts)
    print(f"{name}: {sum(leg.success for leg in plan.legs)} legs, {n_dwell} dwells, {ref.duration_s:.0f} s "
          f"({int(round(ref.duration_s / 0.01)) + 1} control steps at 100 Hz)")
    plants = {"kinematic, the paper's case": C.UncertainPlant(robot, delta_g=(1.1, 0.98, 0.98)),
              "kinematic, steering lag 0.05 s": C.UncertainPlant(robot, delta_g=(0.95, 1.02, 0.98), delta_f=0.1,
                                                                 steering_lag_s=0.05),
              "full dynamics, frame mass +20 %": C.FullDynamicsPlant(robot,
                                                                    robot.replace(frame_mass_kg=1.2 * robot.frame_mass_kg))}
    ctl = plan.config.controller.controller(robot)
    prof = cProfile.Profile() if profile else None
    for label, plant in plants.items():
        t0 = time.perf_counter()
        sim = C.simulate(ref, robot, ctl, plant)
        t_sim = time.perf_counter() - t0
        t0 = time.perf_counter()
        tracker = C.Tracker(ref, robot, plan.config.controller)
        t_make = time.perf_counter() - t0
        if prof:
            prof.enable()
        t0 = time.perf_counter()
        poses, torques, rates, cost = loop(tracker, plant, C.initial_state(ref, robot), len(sim.t) - 1)
        t_loop = time.perf_counter() - t0
        if prof:
            prof.disable()
        us = 1e6 * cost[1:]                       # the first call compiles nothing (cached) but warms up
        print(f"  {label}: {sim.status}; largest difference from simulate: pose "
              f"{np.abs(poses - sim.pose).max():.1e}, torques {np.abs(torques - sim.wheel_torques).max():.1e} N m, "
              f"steering rates {np.abs(rates - sim.steering_rates).max():.1e} rad/s")
        print(f"    Tracker.command: median {np.median(us):.1f} us, 99th percentile {np.percentile(us, 99):.1f} us, "
              f"max {us.max():.0f} us per call; making the tracker {t_make:.2f} s")
        print(f"    wall time: tracker loop {t_loop:.1f} s (with the plant's steps) against simulate {t_sim:.2f} s: "
              f"ratio {t_loop / t_sim:.0f}")
    if prof:
        prof.dump_stats("bench_tracker.prof")
        print("profile of the tracker loops: bench_tracker.prof (python -m pstats bench_tracker.prof)")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(*(args[:1] or ["foulum"]), profile="--profile" in sys.argv)
