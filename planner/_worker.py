"""Candidate sampling in a fresh process: ``python -m planner._worker IN OUT``.

IN holds a pickled (field, robot, queries, config); OUT receives the pickled list of candidate
lists. A fresh interpreter gives OMPL's process-global random numbers a known seed and keeps its
native objects (and their exit-time reports) out of the caller's process.
"""

import pickle
import sys


def main(argv) -> int:
    src, dst = argv
    with open(src, "rb") as fh:
        field_, robot, queries, config = pickle.load(fh)
    from ompl import util
    util.setLogLevel(util.LOG_ERROR)
    util.RNG.setSeed(int(config.seed) + 1)
    from .candidates import leg_candidates
    out = [leg_candidates(field_, robot, a, b, config) for a, b in queries]
    with open(dst, "wb") as fh:
        pickle.dump(out, fh, protocol=pickle.HIGHEST_PROTOCOL)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
