"""A closed-loop run gives the same bits whether numba compiles its kernels in the process or
loads them from its cache: the kernels are compiled without contraction into fused
multiply-adds, which the optimizer would otherwise apply differently where it inlines a
helper compiled in the same process than where it calls one loaded from the cache (a run that
diverges grows such last-bit differences into visible ones). With contraction allowed in the
kernels (fieldplan.controller.kernel_base), the first test fails."""

import os
import subprocess
import sys

import numpy as np

RUN = '''
import hashlib
import numpy as np
from fieldplan import controller as C
from fieldplan.controller.references import CurveReference
robot = C.RobotParams.default()
ref = CurveReference(min_radius_m=1.0, turn_rad=np.pi, straight_m=5.0)
h = hashlib.sha256()
for pair in ("paper", "best"):
    ctl = C.FeedbackLinearizingController(robot, C.ControllerSpec(steering_pair=pair))
    plant = C.UncertainPlant(robot, delta_g=np.array([[1.05, 0.99, 1.01], [0.3, 3.0, 0.3], [8.0, 0.1, 0.1]]))
    res = C.simulate_batch(ref, robot, ctl, plant)
    for name in ("max_position_error", "rms_position_error", "max_kappa", "status", "diverged_at",
                 "clipped_fraction"):
        h.update(repr(np.asarray(getattr(res, name)).tolist()).encode())    # floats to the last bit
print(h.hexdigest())
'''


def _in_process():
    scope = {}
    lines = []
    exec(RUN.replace("print(h.hexdigest())", "lines.append(h.hexdigest())"), {"lines": lines}, scope)
    return lines[0]


def _in_child(cache_dir):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    out = subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


def test_a_run_is_the_same_compiled_in_the_process_and_loaded_from_the_cache(tmp_path):
    compiled = _in_child(tmp_path)           # an empty cache: every kernel compiled in the child
    assert any(tmp_path.rglob("*.nbi"))      # ... and written to it
    loaded = _in_child(tmp_path)             # every kernel loaded from that cache
    here = _in_process()                     # this process's kernels, however they came
    assert (compiled, loaded) == (here, here)


def test_the_runs_hashed_include_one_that_diverges():
    """The check above is sharp only if a run diverges (where last bits grow)."""
    from fieldplan import controller as C
    from fieldplan.controller.references import CurveReference
    robot = C.RobotParams.default()
    ref = CurveReference(min_radius_m=1.0, turn_rad=np.pi, straight_m=5.0)
    ctl = C.FeedbackLinearizingController(robot, C.ControllerSpec(steering_pair="paper"))
    plant = C.UncertainPlant(robot, delta_g=np.array([[1.05, 0.99, 1.01], [0.3, 3.0, 0.3], [8.0, 0.1, 0.1]]))
    res = C.simulate_batch(ref, robot, ctl, plant)
    assert list(res.status) == ["tracked", "diverged", "diverged"]
