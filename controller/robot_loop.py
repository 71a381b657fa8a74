"""The closed loop as a robot runs it: every control period the tracking runtime
(:class:`fieldplan.controller.Tracker`) commands from what the robot measures, the plant moves
for the period with the command held. :func:`fieldplan.controller.simulate_batch` runs it for
the physics plant (:class:`fieldplan.controller.MujocoPlant`) and for any plant under
non-ideal sensing (:class:`fieldplan.controller.SensingSpec`: the estimator's state between
plant and law); the compiled loop (fieldplan.controller.loop_kernels.run_chunk) stays the path
of the model plants with ideal sensing, with the same per-step accounting
(fieldplan.controller.loop_kernels.account), so summaries and series mean the same.
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import pack_robot
from .kinematics import steering_from_twist
from .layouts import State
from .loop_kernels import account, plant_step
from .mujoco_plant import MujocoPlant, MujocoPlantError
from .sensing import Estimator, SensingSpec


class ModelRun:
    """One run of a model plant (UncertainPlant, FullDynamicsPlant) stepped from Python, with
    the encoders its chart-free state implies (each wheel along its velocity)."""

    def __init__(self, plant, packed, state, substeps=1):
        self.plant, self.substeps = plant, substeps
        self.x = np.array(state, dtype=float)
        self._next = np.empty_like(self.x)
        self._packs = (pack_robot(plant.robot), pack_robot(plant.integrated_robot), packed)

    def state(self) -> np.ndarray:
        return self.x

    def true_pose(self) -> np.ndarray:
        return self.x[:3].copy()

    def encoders(self):
        d = self.x[State.DIRECTION:State.DIRECTION + 3]
        st = steering_from_twist(self.x[State.SPEED] * d, self.plant.robot)
        beta = steering_from_twist(d, self.plant.robot).beta
        return beta, st.wheel_speed, self.x[State.WHEEL_RATES:State.WHEEL_RATES + 4].copy()

    def advance(self, out, cmd, dt_s, saturate):
        lim, integ, pp = self._packs
        plant_step(int(self.plant.kind), self.x, cmd, lim, bool(self.plant.saturate), pp, integ, dt_s, self.substeps,
                   self._next)
        self.x, self._next = self._next, self.x


def _area(reference, duration_s, margin_m=5.0):
    t = np.linspace(0.0, duration_s, max(2, int(duration_s / 0.5) + 1))
    xy = reference.xi_at(t)[0][:, :2]
    return (xy[:, 0].min() - margin_m, xy[:, 1].min() - margin_m, xy[:, 0].max() + margin_m, xy[:, 1].max() + margin_m)


def robot_loop(refs, durs, g, state, steps_run, robot, controller, plant, dt_control_s, threshold, acc, rec,
               sensing: SensingSpec | None = None, substeps: int = 1):
    """The closed loops of simulate_batch the robot's way: per run, every control step the
    tracker's command (aborts off: the run's divergence threshold ends it) for the measured
    state (the plant's own, or the estimator's under ``sensing``), recorded and summed as the
    compiled loop does, then the plant over the control period. ``acc`` (the accumulators) and
    ``rec`` (M, K, Rec.SIZE) or (0, 0, Rec.SIZE) are filled in place; ``state`` (M, State.SIZE)
    ends at each run's last true state."""
    from .tracker import Tracker
    physics = isinstance(plant, MujocoPlant)
    if physics:
        n_sub = dt_control_s / plant.timestep_s
        if abs(n_sub - round(n_sub)) > 1e-9 * n_sub:
            raise MujocoPlantError(f"dt_control_s {dt_control_s:g} s: expected a whole number of physics steps "
                                   f"of {plant.timestep_s:g} s")
    saturate = bool(plant.saturate)
    sensing = None if sensing is None or sensing.ideal else sensing
    trackers = {}
    a = acc
    packed = None if physics else plant.packed(len(g))
    for r in range(len(g)):
        gi = int(g[r])
        if gi not in trackers:
            bumps = physics and plant.terrain.bump_height_m > 0
            trackers[gi] = (Tracker(refs[gi], robot, controller, dt_control_s, 1e12, math.pi),
                            _area(refs[gi], durs[gi]) if bumps else None)
        tracker, area = trackers[gi]
        tracker.reset()
        run = plant.start(r, state[r], area) if physics else ModelRun(plant, packed[r], state[r], substeps)
        est = Estimator(sensing, robot, state[r][:3], r) if sensing is not None else None
        cmd, last = tracker.raw, int(steps_run[r])
        sums = (a["alive"], a["max_err"], a["sq_err"], a["max_kap"], a["n_live"], a["singular"], a["diverged_at"],
                a["clip_count"], rec)
        if physics and est is None:                   # the same loop, a compiled call per control step
            state[r] = run.track(tracker, r, last, threshold, sums, saturate)
            continue
        truth = run.state()
        command, pose_at, advance = tracker.command, tracker.reference_pose, run.advance
        for k in range(last + 1):
            t = k * dt_control_s
            if est is None:
                x, wheels = truth, None
            else:
                enc = run.encoders()
                x, wheels = est.update(t, run.true_pose(), *enc, dt_control_s if k else 0.0), enc[0]
            out = command(t, x, wheels)
            # the record and the error are the true robot's against the reference
            if not account(r, k, t, truth, pose_at(t), cmd, threshold, last, *sums):
                break
            advance(out, cmd, dt_control_s, saturate)
            truth = run.state()
            if not math.isfinite(truth[0] + truth[1] + truth[2] + truth[3] + truth[4] + truth[5] + truth[6]):
                a["diverged_at"][r], a["alive"][r] = t + dt_control_s, False
                break
        state[r] = truth
