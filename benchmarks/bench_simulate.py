"""simulate_batch against a loop of simulate: M runs of a 30 s trajectory at 100 Hz.

The batch runs both ways: compiled (the default engine) and in array operations across runs
(engine="numpy"); the loop of single runs too (the compiled one keeps every run's time series,
so it is a fast simulate, not a batch). Prints the times, the ratios (target: the batch at
least 30x faster than the loop of single runs in array operations) and the largest difference
of the per-run results (target <= 1e-9). The compiled loop's one-off compilation (cached on
disk after the first run) is timed apart. The loop is timed on the first ``loop_runs`` runs
and scaled to M (a full loop of 1,000 runs takes most of an hour on a 2-core machine); pass
loop_runs = M to time all of it.
Run: python benchmarks/bench_simulate.py [M] [loop_runs]
"""

import sys
import time

import numpy as np

import controller
from controller.references import CurveReference


def main(m: int = 1000, loop_runs: int = 20) -> None:
    robot = controller.RobotParams.default()
    ctl = controller.FeedbackLinearizingController(robot)
    ref = CurveReference(min_radius_m=1.0, turn_rad=np.pi, straight_m=15.0)   # 30 s at 1 m/s
    rng = np.random.default_rng(0)
    g = np.column_stack([rng.uniform(0.9, 1.1, m), rng.uniform(0.98, 1.02, (m, 2))])
    t0 = time.perf_counter()
    controller.simulate_batch(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g[:1]), duration=0.1)
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    batch = controller.simulate_batch(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g))
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    arrays = controller.simulate_batch(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g),
                                       engine="numpy")
    t_arrays = time.perf_counter() - t0
    loop_runs = min(loop_runs, m)
    t0 = time.perf_counter()
    single = [controller.simulate(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g[i]),
                                  engine="numpy") for i in range(loop_runs)]
    t_loop = (time.perf_counter() - t0) * m / loop_runs
    t0 = time.perf_counter()
    fast = [controller.simulate(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g[i]))
            for i in range(m)]
    t_fast = time.perf_counter() - t0
    diff = max(max(abs(s.max_position_error - b.max_position_error[i]),
                   abs(s.rms_position_error - b.rms_position_error[i]))
               for i, s in enumerate(single + fast[loop_runs:]) for b in (batch, arrays))
    same_status = all(s.status == b.status[i] for i, s in enumerate(single + fast[loop_runs:])
                      for b in (batch, arrays))
    print(f"runs M                      {m}  (30 s at 100 Hz each, {ref.duration:.0f} s)")
    print(f"simulate_batch, compiled    {t_batch:8.2f} s  (+ {t_compile:.1f} s compilation, once)")
    print(f"simulate_batch, arrays      {t_arrays:8.2f} s")
    print(f"loop of simulate, arrays    {t_loop:8.2f} s  (timed on {loop_runs} runs, scaled)")
    print(f"loop of simulate, compiled  {t_fast:8.2f} s  (time series of every run kept)")
    print(f"ratio loop / batch          {t_loop / t_batch:8.1f} x compiled, {t_loop / t_arrays:.1f} x arrays"
          f"   (target >= 30)")
    print(f"ratio arrays / compiled     {t_arrays / t_batch:8.1f} x (batch), {t_loop / t_fast:.1f} x (loop)")
    print(f"max |difference|            {diff:.2e}   (target <= 1e-9), same status: {same_status}")


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:]]
    main(*args)
