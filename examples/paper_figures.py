"""The manoeuvre of the paper's Figures 2-4 and the second mitigation in miniature.

A 1 m/s run with heading along the path into a sharp 90-degree curve whose tightest part puts
the ICR 5 cm from the line through wheels 1 and 2 (radius 0.55 m), under the nominal model,
Delta_g = diag(1.1, 0.98, 0.98), diag(1.02, 0.98, 0.98), the 10 % case with the inner eta loop,
and the 10 % case on the same curve widened to a 1.2 m radius. Prints a table and writes
paper_figures.png. Run: python examples/paper_figures.py [OUTDIR] [--saturate]
"""

import os
import sys

import numpy as np

from fieldplan import controller
from fieldplan.controller.references import CurveReference


def cases():
    sharp = CurveReference(min_radius_m=0.55)
    wide = CurveReference(min_radius_m=1.2)
    return [
        ("nominal", sharp, dict()),
        ("Delta_g = diag(1.1, 0.98, 0.98)", sharp, dict(delta_g=(1.1, 0.98, 0.98))),
        ("Delta_g = diag(1.02, 0.98, 0.98)", sharp, dict(delta_g=(1.02, 0.98, 0.98))),
        ("10 % with inner eta loop, gain 4", sharp, dict(delta_g=(1.1, 0.98, 0.98), eta_loop_gain=4.0)),
        ("10 %, curve widened to 1.2 m", wide, dict(delta_g=(1.1, 0.98, 0.98))),
    ]


def main(outdir=".", saturate=False):
    robot = controller.RobotParams.default()
    ctl = controller.FeedbackLinearizingController(robot)
    results = []
    print(f"{'case':36s} {'status':9s} {'max error m':>11s} {'max kappa':>10s}")
    for name, ref, kw in cases():
        res = controller.simulate(ref, robot, ctl, controller.UncertainPlant(robot, saturate=saturate, **kw))
        results.append((name, res))
        print(f"{name:36s} {res.status:9s} {res.max_position_error:11.3f} {res.max_kappa:10.0f}")
    print(f"certified kappa limit (kp = kd = 4, u = 0.06): {controller.certified_kappa_limit():.1f}")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for name, res in results:
        axes[0].plot(res.pose[:, 0], res.pose[:, 1], label=name)
        axes[1].plot(res.t, np.hypot(res.error[:, 0], res.error[:, 1]), label=name)
        axes[2].semilogy(res.t, res.kappa, label=name)
    axes[0].plot(results[0][1].reference[:, 0], results[0][1].reference[:, 1], "k:", label="reference")
    axes[0].set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title="path")
    axes[1].set(xlabel="t [s]", ylabel="position error [m]", title="tracking error")
    axes[2].set(xlabel="t [s]", ylabel="kappa(delta)", title="condition number")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    path = os.path.join(outdir, "paper_figures.png")
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")
    return results


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else ".", saturate="--saturate" in sys.argv)
