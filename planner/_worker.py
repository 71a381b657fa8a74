"""Legs planned in a fresh process: ``python -m planner._worker IN OUTDIR PARENT_PID``.

IN holds a pickled (field, robot, config, legs), legs a list of (index, from_id, to_id, start,
goal). Several workers may share OUTDIR: each takes the next leg k that nobody has claimed
(OUTDIR/claim{k}, created exclusively), plans it with planner.survey.plan_leg and writes
OUTDIR/leg{k}.pkl, the pickled LegPlan, whole (temporary file and rename). A leg's plan depends
on its own seed only, so who plans it does not matter. A fresh interpreter keeps OMPL's native
objects (and their exit-time reports) out of the caller's process.

A worker ends with its parent: on SIGTERM it exits, and when its parent died without cleaning
up (killed hard) it removes OUTDIR first.
"""

import os
import pickle
import shutil
import signal
import sys

from .lifetime import die_with_parent, parent_alive


def main(argv) -> int:
    src, outdir = argv[0], argv[1]
    parent = int(argv[2]) if len(argv) > 2 else os.getppid()

    def on_term(signum, frame):
        if not parent_alive(parent):                 # nobody left to clean up
            shutil.rmtree(outdir, ignore_errors=True)
        os._exit(128 + signum)

    # the handler first, then the request: a parent dying in between still finds the handler
    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGHUP, on_term)
    die_with_parent(signal.SIGTERM)
    if not parent_alive(parent):                     # it died before the request above
        on_term(signal.SIGTERM, None)
    with open(src, "rb") as fh:
        field_, robot, config, legs = pickle.load(fh)
    from .survey import plan_leg
    for k, (index, from_id, to_id, start, goal) in enumerate(legs):
        if not parent_alive(parent):
            on_term(signal.SIGTERM, None)
        try:
            os.close(os.open(os.path.join(outdir, f"claim{k}"), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue                                 # another worker has it
        leg = plan_leg(field_, robot, start, goal, config, index=index, from_id=from_id, to_id=to_id)
        tmp = os.path.join(outdir, f".leg{k}.tmp")
        with open(tmp, "wb") as fh:
            pickle.dump(leg, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, os.path.join(outdir, f"leg{k}.pkl"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
