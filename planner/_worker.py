"""Legs planned in a fresh process: ``python -m fieldplan.lifetime PARENT_PID OUTDIR
planner._worker IN OUTDIR PARENT_PID`` (guarded from its first moment by fieldplan.lifetime).

IN holds a pickled (field, robot, config, legs), legs a list of (index, from_id, to_id, start,
goal); a worker imports the planner first and then waits for IN, which its parent may write
after starting it. Several workers may share OUTDIR: each takes the next leg k that nobody has claimed
(OUTDIR/claim{k}, created exclusively), plans it with planner.survey.plan_leg and writes
OUTDIR/leg{k}.pkl, the pickled LegPlan, whole (temporary file and rename). A leg's plan depends
on its own seed only, so who plans it does not matter. A fresh interpreter keeps OMPL's native
objects (and their exit-time reports) out of the caller's process.

A worker ends with its parent: on SIGTERM it exits, and when its parent died without cleaning
up (killed hard) it removes OUTDIR first (fieldplan.lifetime); between legs it also looks.
"""

import os
import pickle
import signal
import sys
import time

from fieldplan.lifetime import guard, parent_alive


def main(argv) -> int:
    src, outdir = argv[0], argv[1]
    parent = int(argv[2]) if len(argv) > 2 else os.getppid()
    guard(parent, outdir)                            # again, when started without fieldplan.lifetime

    from .survey import plan_leg                     # while the parent prepares the legs
    while not os.path.exists(src):                   # written whole, then renamed into place
        if not parent_alive(parent):
            os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.005)
    with open(src, "rb") as fh:
        field_, robot, config, legs = pickle.load(fh)
    for k, (index, from_id, to_id, start, goal) in enumerate(legs):
        if not parent_alive(parent):
            os.kill(os.getpid(), signal.SIGTERM)     # the guard's handler cleans up and exits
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
