"""Candidate sampling in a fresh process: ``python -m planner._worker IN OUTDIR``.

IN holds a pickled (field, robot, queries, config); for each query i the worker writes
OUTDIR/leg{i}.pkl, a pickled (candidates, sampling seconds, cut by the clock), whole (temporary
file and rename), as soon as it is done. A fresh interpreter gives OMPL's process-global random
numbers a known seed and keeps its native objects (and their exit-time reports) out of the
caller's process. The seed generator is re-seeded for every leg, so a leg whose sampling the
clock cuts short does not change the legs after it.

The worker ends with its parent: on SIGTERM it exits, and when its parent died without cleaning
up (killed hard) it removes OUTDIR first.
"""

import os
import pickle
import shutil
import signal
import sys
import time

from .lifetime import die_with_parent, parent_alive


def main(argv) -> int:
    src, outdir = argv
    parent = die_with_parent(signal.SIGTERM)

    def on_term(signum, frame):
        if not parent_alive(parent):                 # nobody left to clean up
            shutil.rmtree(outdir, ignore_errors=True)
        os._exit(128 + signum)

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGHUP, on_term)
    if not parent_alive(parent):
        on_term(signal.SIGTERM, None)
    with open(src, "rb") as fh:
        field_, robot, queries, config, seeds = pickle.load(fh)
    from ompl import util
    from .candidates import leg_candidates
    for i, (a, b) in enumerate(queries):
        if not parent_alive(parent):
            on_term(signal.SIGTERM, None)
        # OMPL logs an error when the seed changes after the first draw, and re-seeds anyway
        util.setLogLevel(util.LOG_NONE)
        util.RNG.setSeed(int(seeds[i]))
        util.setLogLevel(util.LOG_ERROR)
        t0 = time.perf_counter()
        raws, cut = leg_candidates(field_, robot, a, b, config)
        tmp = os.path.join(outdir, f".leg{i}.tmp")
        with open(tmp, "wb") as fh:
            pickle.dump((raws, time.perf_counter() - t0, cut), fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, os.path.join(outdir, f"leg{i}.pkl"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
