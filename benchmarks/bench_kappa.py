"""kappa(delta) against numpy.linalg.cond on one million samples, side by side in one run.

Prints both rates, their ratio (target: at least 50x on one core; the kernel runs on one core)
and the accuracy against numpy (target: relative error at most 1e-9 where kappa <= 1e6, inf
where delta is singular).
Run: python benchmarks/bench_kappa.py [N] [--profile]
"""

import cProfile
import pstats
import sys
import time

import numpy as np

from fieldplan import controller
def main(n: int = 1_000_000, repeats: int = 5, profile: bool = False) -> float:
    robot = controller.RobotParams.default()
    rng = np.random.default_rng(1)
    b1 = rng.uniform(-np.pi / 2, np.pi / 2, n)
    b2 = rng.uniform(-np.pi / 2, np.pi / 2, n)
    eta = rng.uniform(-3.0, 3.0, n)
    theta = rng.uniform(-np.pi, np.pi, n)
    delta = controller.decoupling_matrix(theta, b1, b2, eta, robot)
    t_ours, t_np = [], []
    prof = cProfile.Profile() if profile else None
    if prof:
        prof.enable()
    for _ in range(repeats):            # interleaved, best of each: the machine is noisy
        t0 = time.perf_counter()
        ours = controller.kappa(b1, b2, eta, robot)
        t_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref = np.linalg.cond(delta)
        t_np.append(time.perf_counter() - t0)
    if prof:
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(15)
    a, b = min(t_ours), min(t_np)
    # singular: standing still (delta exactly singular), and wheel 1 or 2 at float(pi/2), whose
    # cosine is 6e-17 in floating point: kappa about 1e16, as numpy's
    sb1, sb2 = np.array([0.3, np.pi / 2, 0.2, -np.pi / 2]), np.array([0.1, 0.2, np.pi / 2, 0.0])
    seta = np.array([0.0, 1.0, -2.0, 0.5])
    sing = controller.kappa(sb1, sb2, seta, robot)
    sing_np = np.linalg.cond(controller.decoupling_matrix(np.zeros(4), sb1, sb2, seta, robot))
    ok = ref <= 1e6
    rel = np.abs(ours[ok] - ref[ok]) / ref[ok]
    print(f"samples                     {n}")
    print(f"fieldplan.controller.kappa            {n / a / 1e6:8.2f} M/s  ({a * 1e3:.1f} ms)")
    print(f"numpy.linalg.cond           {n / b / 1e6:8.2f} M/s  ({b * 1e3:.1f} ms)")
    print(f"ratio                       {b / a:8.1f} x   (target >= 50, one core)")
    print(f"max relative error (<=1e6)  {rel.max():.2e}   (target <= 1e-9)")
    print(f"min kappa where numpy > 1e6 {ours[~ok].min() if (~ok).any() else float('nan'):.3g}")
    print(f"eta = 0                     {sing[0]}   (target: inf)")
    print(f"a wheel at float(pi/2)      {', '.join(f'{v:.2e}' for v in sing[1:])}   "
          f"(numpy: {', '.join(f'{v:.2e}' for v in sing_np[1:])})")
    return b / a


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(int(args[0]) if args else 1_000_000, profile="--profile" in sys.argv)
