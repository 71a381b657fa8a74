"""kappa(delta) against numpy.linalg.cond on one million samples, side by side in one run.

Prints both rates, their ratio (target: at least 50x on one core) and the accuracy against numpy
(target: relative error at most 1e-9 where kappa <= 1e6).
Run: python benchmarks/bench_kappa.py [N]
"""

import sys
import time

import numpy as np

import controller


def main(n: int = 1_000_000, repeats: int = 5) -> float:
    robot = controller.RobotParams.default()
    rng = np.random.default_rng(1)
    b1 = rng.uniform(-np.pi / 2, np.pi / 2, n)
    b2 = rng.uniform(-np.pi / 2, np.pi / 2, n)
    eta = rng.uniform(-3.0, 3.0, n)
    theta = rng.uniform(-np.pi, np.pi, n)
    delta = controller.decoupling_matrix(theta, b1, b2, eta, robot)
    t_ours, t_np = [], []
    for _ in range(repeats):            # interleaved, best of each: the machine is noisy
        t0 = time.perf_counter()
        ours = controller.kappa(b1, b2, eta, robot)
        t_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref = np.linalg.cond(delta)
        t_np.append(time.perf_counter() - t0)
    a, b = min(t_ours), min(t_np)
    ok = ref <= 1e6
    rel = np.abs(ours[ok] - ref[ok]) / ref[ok]
    print(f"samples                     {n}")
    print(f"controller.kappa            {n / a / 1e6:8.2f} M/s  ({a * 1e3:.1f} ms)")
    print(f"numpy.linalg.cond           {n / b / 1e6:8.2f} M/s  ({b * 1e3:.1f} ms)")
    print(f"ratio                       {b / a:8.1f} x   (target >= 50, one core)")
    print(f"max relative error (<=1e6)  {rel.max():.2e}   (target <= 1e-9)")
    print(f"min kappa where numpy > 1e6 {ours[~ok].min() if (~ok).any() else float('nan'):.3g}")
    return b / a


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000)
