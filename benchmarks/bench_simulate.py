"""simulate_batch against a loop of simulate: M runs of a 30 s trajectory at 100 Hz.

Both run the one compiled closed loop (fieldplan.controller.loop_kernels.run_chunk); the loop of single runs
keeps every run's time series, the batch only the summaries. Prints both times, their ratio
and the largest difference of the per-run results (target <= 1e-9: the batch is the loop, run
by run). The one-off compilation (cached on disk after the first run) is timed apart.
Run: python benchmarks/bench_simulate.py [M] [--profile] [--baseline=SITE ...]
(--baseline=SITE: the batch of M runs also timed, in turn with this one, 3 times each, in a
child process on the fieldplan installed in SITE by pip install --target SITE, of this layout or
of the one with top-level controller/planner/fields: each side's least time a step and the
ratios)
"""

import cProfile
import os
import pstats
import subprocess
import sys
import tempfile
import time

import numpy as np

if os.environ.get("BENCH_TOP_LEVEL"):          # a baseline of the layout with top-level packages
    import controller
    from controller.references import CurveReference
else:
    from fieldplan import controller
    from fieldplan.controller.references import CurveReference


def batch_s(m: int, reps: int = 3) -> float:
    """Least wall time of simulate_batch of the M runs of :func:`main` (compiled first)."""
    robot = controller.RobotParams.default()
    ctl = controller.FeedbackLinearizingController(robot)
    ref = CurveReference(min_radius_m=1.0, turn_rad=np.pi, straight_m=15.0)
    rng = np.random.default_rng(0)
    g = np.column_stack([rng.uniform(0.9, 1.1, m), rng.uniform(0.98, 1.02, (m, 2))])
    controller.simulate_batch(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g[:2]))
    plant = controller.UncertainPlant(robot, delta_g=g)
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        controller.simulate_batch(ref, robot, ctl, plant)
        best = min(best, time.perf_counter() - t0)
    return best


def compare(m: int, sites) -> None:
    """This fieldplan's batch against each SITE's, in turn, three rounds: ns a step and ratios."""
    best = {"this": float("inf"), **{site: float("inf") for site in sites}}
    for _ in range(3):
        best["this"] = min(best["this"], batch_s(m))
        for site in sites:
            env = dict(os.environ, PYTHONPATH=site)
            if os.path.isdir(os.path.join(site, "controller")):
                env["BENCH_TOP_LEVEL"] = "1"
            out = subprocess.run([sys.executable, __file__, str(m), "--batch-only"], env=env, check=True,
                                 capture_output=True, text=True, cwd=tempfile.gettempdir()).stdout
            best[site] = min(best[site], float(out.split()[-1]))
    steps = m * 3000
    for side, t in best.items():
        print(f"{side:<40} batch {t:6.2f} s  {t / steps * 1e9:6.0f} ns a control step"
              + ("" if side == "this" else f"   this / it {best['this'] / t:.2f}"))


def main(m: int = 1000, profile: bool = False) -> None:
    robot = controller.RobotParams.default()
    ctl = controller.FeedbackLinearizingController(robot)
    ref = CurveReference(min_radius_m=1.0, turn_rad=np.pi, straight_m=15.0)   # 30 s at 1 m/s
    rng = np.random.default_rng(0)
    g = np.column_stack([rng.uniform(0.9, 1.1, m), rng.uniform(0.98, 1.02, (m, 2))])
    t0 = time.perf_counter()
    controller.simulate_batch(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g[:1]), duration_s=0.1)
    t_compile = time.perf_counter() - t0
    prof = cProfile.Profile() if profile else None
    if prof:
        prof.enable()
    t0 = time.perf_counter()
    batch = controller.simulate_batch(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g))
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    single = [controller.simulate(ref, robot, ctl, controller.UncertainPlant(robot, delta_g=g[i]))
              for i in range(m)]
    t_loop = time.perf_counter() - t0
    if prof:
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
    diff = max(max(abs(s.max_position_error - batch.max_position_error[i]),
                   abs(s.rms_position_error - batch.rms_position_error[i])) for i, s in enumerate(single))
    same_status = all(s.status == batch.status[i] for i, s in enumerate(single))
    tracked = int(np.sum(batch.status == "tracked"))
    print(f"runs M                      {m}  (30 s at 100 Hz each, {ref.duration_s:.0f} s)")
    print(f"simulate_batch              {t_batch:8.2f} s  (+ {t_compile:.1f} s compilation, once)")
    print(f"loop of simulate            {t_loop:8.2f} s  (time series of every run kept)")
    print(f"ratio loop / batch          {t_loop / t_batch:8.1f} x")
    print(f"tracked                     {tracked} / {m}, max position error "
          f"{batch.max_position_error.max():.4f} m")
    print(f"max |difference|            {diff:.2e}   (target <= 1e-9), same status: {same_status}")


if __name__ == "__main__":
    flags = [a for a in sys.argv[1:] if a.startswith("--")]
    args = [int(a) for a in sys.argv[1:] if not a.startswith("--")]
    sites = [a.split("=", 1)[1] for a in flags if a.startswith("--baseline=")]
    if "--batch-only" in flags:
        print(batch_s(*args[:1]))
    elif sites:
        compare(args[0] if args else 1000, sites)
    else:
        main(*args, profile="--profile" in flags)
