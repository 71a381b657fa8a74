"""trajectory.csv of a plan written by the compiled writer (fieldplan.outputs.csv_text, with
fieldplan.decimals) against the same table written cell by cell by Python's format
(fieldplan.outputs.Column.cells), side by side in one run: the time of each (least of 5), their
ratio and whether the two texts are the same.

Run: python benchmarks/bench_csv.py [PLAN_FOLDER] [--profile]
(default: the Foulum example planned first; --profile: cProfile of the compiled writing,
written to fieldplan.csv.prof)
"""

import sys
import time
import warnings

import numpy as np

from fieldplan import controller, fields, planner
from fieldplan.outputs import csv_text
from fieldplan.planner import report


def by_cell(columns, table):
    lines = [",".join(c.name for c in columns)]
    lines += [",".join(row) for row in zip(*(c.cells(table[:, j]) for j, c in enumerate(columns)))]
    return "\n".join(lines) + "\n"


def least(fn, runs=5):
    best = np.inf
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(folder=None, prof=False):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if folder is None:
            field = fields.load_field(fields.example_path("foulum"))
            plan = planner.plan_survey(field, controller.RobotParams.default(), planner.PlanConfig())
        else:
            plan = planner.read_plan(folder)
    table = np.concatenate(list(report.trajectory_blocks(plan)))
    columns = report.CSV_COLUMNS
    csv_text(columns, table[:10_000])                 # the writer loaded once, as in a plan
    if prof:
        import cProfile
        import pstats
        cProfile.runctx("csv_text(columns, table)", globals(), {"columns": columns, "table": table},
                        "fieldplan.csv.prof")
        pstats.Stats("fieldplan.csv.prof").sort_stats("tottime").print_stats(15)
        return
    t_new, new = least(lambda: csv_text(columns, table))
    t_old, old = least(lambda: by_cell(columns, table))
    print(f"trajectory.csv of {plan.field.name}: {table.shape[0]} rows x {table.shape[1]} columns, "
          f"{len(new) / 1e6:.1f} MB")
    print(f"compiled {t_new:.3f} s, cell by cell {t_old:.3f} s (least of 5 each): {t_new / t_old:.2f}x; "
          f"the same text: {'yes' if new == old else 'NO'}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else None, "--profile" in sys.argv)
