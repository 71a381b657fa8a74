"""The paper's steering pair against the best-conditioned pair, side by side in one run.

Two demonstrations under the paper's uncertainty (eta=0.1,steer=0.02 drawn per run, actuator
limits on): a pure 90-degree crab from rest to rest (1.5 m sideways across a headland, 0.5 m/s
peak) and a left turn tightening until the ICR lies on the line through wheels 1 and 2
(0.8 m/s). For each controller: runs tracked with the Wilson 95 % interval, the 95th
percentile and largest position error, the largest kappa met, and the share of steps in each
steering pair. Then, with --calibrate, `fieldplan calibrate`'s limits for both controllers.
Run: python benchmarks/bench_steering_pair.py [TRIALS] [--calibrate] [--profile]
"""

import cProfile
import math
import pstats
import sys
import time

import numpy as np

from fieldplan import controller as C
from fieldplan.controller.references import ShiftReference
from fieldplan.controller.references import SpiralReference as Spiral
from fieldplan.planner.calibration import calibrate
from fieldplan.planner.manoeuvres import Manoeuvre, ManoeuvreKind
from fieldplan.planner.montecarlo import wilson
from fieldplan.planner.uncertainty import UncertaintySpec


def demonstrations(robot):
    g = 0.5 * robot.track_m
    return {"90-degree crab, 1.5 m": ShiftReference(1.5, math.pi / 2, 0.5),
            "curve onto the wheel-1-2 line": Manoeuvre(ManoeuvreKind.LINE12_INSIDE, 0.0,
                                                       Spiral(0.8, 1.0 / (0.6 * g), 1.0 / g, 2.0))}


def run(trials):
    robot = C.RobotParams.default()
    spec = UncertaintySpec.parse("eta=0.1,steer=0.02")
    plant = spec.plant(robot, spec.draw(np.random.default_rng(0), trials))
    for name, ref in demonstrations(robot).items():
        print(f"{name} ({ref.duration_s:.1f} s), {trials} runs under {spec}:")
        for pair in ("paper", "best"):
            ctl = C.FeedbackLinearizingController(robot, C.ControllerSpec(steering_pair=pair))
            t0 = time.perf_counter()
            res = C.simulate_batch(ref, robot, ctl, plant, record=True)
            dt = time.perf_counter() - t0
            ok = int((res.status == "tracked").sum())
            lo, hi = wilson(ok, trials)
            used = res.series["pair"][res.series["command_status"] >= 0]
            share = ", ".join(f"{C.STEERING_PAIRS[p]} {np.mean(used == p):.0%}" for p in np.unique(used))
            print(f"  {pair:5s}: tracked {ok}/{trials} ({100 * lo:.1f}-{100 * hi:.1f} %), position error "
                  f"p95 {np.percentile(res.max_position_error, 95):.3f} m, max {res.max_position_error.max():.3f} m, "
                  f"max kappa {np.max(res.max_kappa):.3g}; pairs {share}; {dt:.1f} s")


def calibrations(trials):
    robot = C.RobotParams.default()
    fmt = lambda v: "none" if v is None else f"{v:.3g}"
    for pair in ("paper", "best"):
        t0 = time.perf_counter()
        cal = calibrate(robot, trials=trials, steering_pair=pair)
        runs = sum(b["runs"] for b in cal.bins)
        tracked = sum(b["tracked"] for b in cal.bins)
        print(f"calibration, steering pair {pair}: {runs} runs, tracked {tracked / runs:.1%}, "
              f"kappa_stable {fmt(cal.kappa_stable)}, kappa_precise {fmt(cal.kappa_precise)} "
              f"(budget {100 * cal.error_budget_m:.1f} cm), nominal kappa of the library "
              f"{min(b['lo'] for b in cal.bins):.3g} to {max(b['hi'] for b in cal.bins):.3g}; "
              f"{time.perf_counter() - t0:.1f} s")


def main(argv):
    trials = int(next((a for a in argv if a.isdigit()), 200))
    work = (lambda: (run(trials), calibrations(trials) if "--calibrate" in argv else None))
    if "--profile" in argv:
        prof = cProfile.Profile()
        prof.runcall(work)
        prof.dump_stats("bench_steering_pair.prof")
        pstats.Stats(prof).sort_stats("cumulative").print_stats(15)
    else:
        work()


if __name__ == "__main__":
    main(sys.argv[1:])
