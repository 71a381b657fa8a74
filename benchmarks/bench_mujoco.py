"""The physics plant's speed and its time step: one run in MuJoCo against the model plants on
the same trajectories, and the same run at half the time step.

Plans the example field (small by default; foulum for its 19 legs) and tracks each planned leg
with the plan's controller on: the kinematic plant (18) in the compiled loop, the same plant in
the robot's loop (the Tracker called from Python every control period, the path the physics
and sensing take), and MuJoCo at its time step (fieldplan.controller.mjcf.TIMESTEP_S) and at
half of it. Prints per plant the legs tracked, max and 95th-percentile error, physics steps per
second and the real-time factor on one core, and the largest pose difference between the two
MuJoCo steps (the convergence check: within 1 mm). With --batch N: N drawn physics runs of
every candidate of every leg (evaluate, which spreads the legs over its workers) on 1 worker and
on every core, wall times and their ratio. With --cases: the plan tracked on the named cases instead (the model plant; MuJoCo
on flat ground with ideal sensing; with RTK sensing; on rough ground with RTK sensing) by the
plan's controller and by the other steering-pair choice, legs tracked, max and
95th-percentile error, for the README's table.

Run: python benchmarks/bench_mujoco.py [small|foulum] [--batch N] [--cases] [--profile]
(--profile writes bench_mujoco.prof of the MuJoCo runs, for python -m pstats)
"""

import cProfile
import dataclasses
import os
import sys
import time
import warnings

import numpy as np

from fieldplan import controller as C
from fieldplan import fields, planner


def track(legs, robot, ctl, plant, sensing=None, prof=None):
    errs, tracked, sim_s, wall = [], 0, 0.0, 0.0
    poses = []
    for leg in legs:
        if prof:
            prof.enable()
        t0 = time.perf_counter()
        res = C.simulate(leg.trajectory, robot, ctl, plant, sensing=sensing)
        wall += time.perf_counter() - t0
        if prof:
            prof.disable()
        e = np.hypot(*res.error[:, :2].T)
        errs.append(e)
        poses.append(res.pose)
        tracked += res.status == "tracked"
        sim_s += res.t[-1]
    e = np.concatenate(errs)
    return tracked, e.max(), np.percentile(e, 95), sim_s, wall, poses


#: The named cases of --cases: RTK-GNSS (2 cm, 0.3 deg heading, 20 Hz, 80 ms late) fused with
#: wheel odometry, the controller at 50 Hz; rough ground: a 3 degree slope rising to the North,
#: 2 cm bumps every 3 m, wet soil (tyre friction 0.5).
RTK = "gnss=0.02,heading=0.3,rate=20,delay=0.08,control=50"
ROUGH = "slope=3,uphill=90,bumps=0.02,wavelength=3,friction=0.5"


def cases(plan, legs, robot, ctl):
    """Each named case tracked by the plan's controller and by the one that chooses its steering
    pair (the same trajectories)."""
    rtk = C.SensingSpec.parse(RTK)
    rows = [("model plant (18), ideal sensing", C.UncertainPlant(robot), None),
            ("MuJoCo, flat, ideal sensing", C.MujocoPlant(robot), None),
            (f"MuJoCo, flat, RTK ({RTK})", C.MujocoPlant(robot), rtk),
            (f"MuJoCo, rough ({ROUGH}), RTK", C.MujocoPlant(robot, terrain=C.TerrainSpec.parse(ROUGH)), rtk)]
    spec = plan.config.controller
    other = dataclasses.replace(spec, steering_pair="best" if spec.steering_pair != "best" else "paper")
    for name, controller in ((spec.steering_pair, ctl), (other.steering_pair, other.controller(robot))):
        for label, plant, sensing in rows:
            errs, tracked, wall = [], 0, 0.0
            for leg in legs:
                t0 = time.perf_counter()
                res = C.simulate(leg.trajectory, robot, controller, plant,
                                 dt_control_s=sensing.dt_control_s if sensing else 0.01, sensing=sensing)
                wall += time.perf_counter() - t0
                errs.append(np.hypot(*res.error[:, :2].T))
                tracked += res.status == "tracked"
            e = np.concatenate(errs)
            print(f"  | {name} pair | {label} | {tracked}/{len(legs)} | {e.max():.3f} | {np.percentile(e, 95):.3f} | "
                  f"{wall:.0f} s |", flush=True)


def main(name="small", batch=0, profile=False, table=False):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        field = fields.load_field(fields.example_path(name))
    robot = C.RobotParams.default()
    plan = planner.plan_survey(field, robot, planner.PlanConfig(time_budget_s=15 if name == "small" else 60))
    legs = [leg for leg in plan.legs if leg.trajectory is not None]
    ctl = plan.config.controller.controller(robot)
    step = C.mjcf.TIMESTEP_S
    ideal_but_looped = C.SensingSpec(rate_hz=100.0, control_hz=100.0)     # fixes every step, no noise, no delay
    for leg in legs[:1]:                                                  # compile and load everything first
        C.simulate(leg.trajectory, robot, ctl, C.MujocoPlant(robot), duration_s=1.0)
        C.simulate(leg.trajectory, robot, ctl, C.UncertainPlant(robot), duration_s=1.0, sensing=ideal_but_looped)
    if table:
        print(f"{name}: {len(legs)} legs, {sum(leg.trajectory.duration_s for leg in legs):.0f} s of driving")
        print("  | controller | plant, ground, sensing | legs tracked | max error, m | 95th percentile, m | wall time |")
        cases(plan, legs, robot, ctl)
        return
    prof = cProfile.Profile() if profile else None
    rows = [("kinematic (18), compiled loop", C.UncertainPlant(robot), None, None),
            ("kinematic (18), the robot's loop", C.UncertainPlant(robot), ideal_but_looped, None),
            (f"MuJoCo, step {1e3 * step:g} ms", C.MujocoPlant(robot, timestep_s=step), None, step),
            (f"MuJoCo, step {1e3 * step / 2:g} ms", C.MujocoPlant(robot, timestep_s=step / 2), None, step / 2)]
    print(f"{name}: {len(legs)} legs, {sum(leg.trajectory.duration_s for leg in legs):.0f} s of driving; control at 100 Hz")
    poses = {}
    for label, plant, sensing, dt in rows:
        tracked, mx, p95, sim_s, wall, ps = track(legs, robot, ctl, plant, sensing, prof if dt == step else None)
        poses[label] = ps
        rate = f", {sim_s / dt / wall:,.0f} physics steps/s" if dt else ""
        print(f"  {label}: {tracked}/{len(legs)} tracked, max error {mx:.3f} m, 95th percentile {p95:.3f} m; "
              f"{wall:.2f} s for {sim_s:.0f} s: {sim_s / wall:.0f}x real time{rate}")
    a, b = poses[rows[2][0]], poses[rows[3][0]]
    gaps = np.array([np.hypot(*(p[:, :2] - q[:, :2]).T).max() for p, q in zip(a, b)])
    worst = int(np.argmax(gaps))
    print(f"  convergence: {1e3 * step:g} ms against {1e3 * step / 2:g} ms, largest pose difference {1e3 * gaps.max():.2f} mm "
          f"on leg {legs[worst].index}; within 1 mm on {int((gaps < 1e-3).sum())}/{len(legs)} legs "
          f"(the others' largest {1e3 * np.delete(gaps, worst).max() if len(gaps) > 1 else 0.0:.2f} mm)")
    if batch:
        one = dataclasses.replace(plan, legs=tuple(legs))
        spec = planner.UncertaintySpec.parse("mass=0.2,friction=0.05")
        times = {}
        for workers in (1, os.cpu_count() or 1):
            t0 = time.perf_counter()
            ev = planner.evaluate(one, trials=batch, uncertainty=spec, workers=workers, terrain=C.TerrainSpec())
            times[workers] = time.perf_counter() - t0
            acc = ev.summary()["overall"]
            print(f"  batch: {sum(len(r['status']) for r in ev.runs)} physics runs on {workers} worker(s) in "
                  f"{times[workers]:.1f} s; accepted {acc['accepted']['stable']}/{acc['accepted']['runs']} stable, "
                  f"rejected {acc['rejected']['stable']}/{acc['rejected']['runs']}")
        if len(times) == 2:
            w = max(times)
            print(f"  batch speed-up on {w} workers: {times[1] / times[w]:.2f}x")
    if prof:
        prof.dump_stats("bench_mujoco.prof")
        print("profile of the MuJoCo runs: bench_mujoco.prof (python -m pstats bench_mujoco.prof)")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    batch = int(sys.argv[sys.argv.index("--batch") + 1]) if "--batch" in sys.argv else 0
    if batch:
        args = [a for a in args if a != str(batch)]
    main(*(args[:1] or ["small"]), batch=batch, profile="--profile" in sys.argv, table="--cases" in sys.argv)
