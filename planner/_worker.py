"""A survey's worker in a fresh interpreter: ``python -m fieldplan.lifetime PARENT_PID OUTDIR
fieldplan.planner._worker IN OUTDIR PARENT_PID`` (guarded from its first moment by
fieldplan.lifetime), for a caller that cannot fork its workers (fieldplan.planner.survey.stream_legs).

It imports the planner, reads the pickled (field, robot, config, legs) IN and runs
fieldplan.planner.survey.plan_legs_in_worker on them.
"""

import pickle
import sys


def main(argv) -> int:
    src, outdir, parent = argv[0], argv[1], int(argv[2])
    from .survey import plan_legs_in_worker          # which guards the process itself too
    with open(src, "rb") as fh:
        field_, robot, config, legs = pickle.load(fh)
    plan_legs_in_worker(field_, robot, config, legs, outdir, parent)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
