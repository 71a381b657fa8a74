"""The kappa the controller meets: on every accepted timed trajectory of a field's plan, the
largest kappa above the engagement speed sampled every 2 ms against the limit and against the
reported one (fieldplan.planner.timed_score), and trajectory.csv's largest (every 0.1 s)
beside it; the cruise-speed score each path was accepted by, for comparison.

Run: python benchmarks/timed_kappa.py [FIELD ...] [--workers W] [--profile OUT.prof]
(FIELD: an example name or a field file; default foulum)
"""

from __future__ import annotations

import argparse
import cProfile
import sys
import time
import warnings

import numpy as np

SAMPLE_DT = 0.002
KAPPA_TOL = 0.01


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fields", nargs="*", default=["foulum"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--profile", metavar="OUT.prof", help="write a cProfile of the run")
    args = ap.parse_args(argv)
    prof = cProfile.Profile() if args.profile else None
    if prof:
        prof.enable()
    from fieldplan import controller, fields, planner
    from fieldplan.planner import report
    robot, bad = controller.RobotParams.default(), 0
    for name in args.fields:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            f = fields.load_field(fields.example_path(name) if name in fields.EXAMPLES else name)
        t0 = time.perf_counter()
        plan = planner.plan_survey(f, robot, planner.PlanConfig(), workers=args.workers)
        wall = time.perf_counter() - t0
        v_eng, limit = plan.config.controller.engagement_speed_m_s, plan.config.kappa_limit
        ratios, sampled, cruise = [], [], []
        for leg in plan.legs:
            for c in (c.in_full() for c in leg.candidates):
                if c.trajectory is None:
                    continue
                smp = c.trajectory.sample(np.arange(0.0, c.trajectory.duration_s, SAMPLE_DT))
                k = float(smp["kappa"][smp["v"] > v_eng].max())
                sampled.append(k)
                ratios.append(c.timed.max_kappa / k)
                cruise.append(c.score.max_kappa)
                if not (k <= limit and abs(ratios[-1] - 1) <= KAPPA_TOL):
                    bad += 1
                    print(f"  leg {leg.index} {c.family}: sampled {k:.4f}, reported {c.timed.max_kappa:.4f}")
        table = report.trajectory_table(plan)
        col = report.COLUMNS.index("kappa")
        csv_max = [np.nanmax(table[table[:, 1] == leg.index, col]) / leg.max_kappa for leg in plan.legs if leg.success]
        r, s_ = np.array(ratios), np.array(sampled)
        print(f"{name}: {len(plan.legs)} legs in {wall:.1f} s; {len(r)} accepted timed trajectories: largest kappa "
              f"above {v_eng:g} m/s {s_.min():.2f}-{s_.max():.2f} (limit {limit:.1f}; their cruise-speed scores "
              f"{min(cruise):.2f}-{max(cruise):.2f}, timed / cruise median {np.median(s_ / np.array(cruise)):.2f}, "
              f"largest {np.max(s_ / np.array(cruise)):.2f}); reported / sampled every {SAMPLE_DT * 1e3:g} ms "
              f"{r.min():.5f}-{r.max():.5f}; trajectory.csv's largest (every 0.1 s) / reported "
              f"{min(csv_max):.3f}-{max(csv_max):.3f}")
    if prof:
        prof.disable()
        prof.dump_stats(args.profile)
        print(f"profile written to {args.profile} (python -m pstats {args.profile})")
    print(f"violations: {bad}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
