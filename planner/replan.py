"""Re-planning from a moving robot, for mission software: :class:`Replanner` keeps what a leg's
planning builds once (the field's clearance indexes, the compiled kernels, loaded on its first
call) in its process and plans from any pose and speed to a goal pose
(:func:`fieldplan.planner.plan_leg` with ``start_speed_m_s``): the trajectory starts at that
pose and speed, on a path that leaves along the robot's motion. Given the trajectory the robot
was following, the rest of its path from where the robot is (it leaves along the motion by
construction) is tried first: re-timed from the robot's speed, scored and judged as every
candidate is, it is the new leg when it passes."""

from __future__ import annotations

import time

import numpy as np

from fieldplan.angles import wrap_mpi_pi

from .config import PlanConfig
from .leg import plan_leg, timed_reasons
from .path import as_pieces, nearest_s
from .results import Candidate, LegPlan, PlanError
from .scoring import score_path
from .timed_score import timed_score
from .timing import time_path
from .trajectory import ChainTrajectory, Trajectory
from .verdicts import LegStatus, Verdict

#: How close (m) the robot must be to the path it was following for its rest to be tried.
ON_PATH_M = 1e-3


class Replanner:
    """A planner that stays warm between calls.

    Parameters
    ----------
    field : Field
        The field.
    robot : RobotParams
        The robot.
    config : PlanConfig, optional
        The settings (default ``PlanConfig()``).

    Examples
    --------
    >>> import numpy as np
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10), workers=1)
    >>> leg = plan.legs[0]
    >>> here = leg.trajectory.sample(np.array([15.0]))                 # the robot 15 s into the leg
    >>> rp = planner.Replanner(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10))
    >>> again = rp.plan_from(here["pose"][0], float(here["v"][0]), leg.goal)
    >>> str(again.status), round(float(again.trajectory.sample(np.array([0.0]))["v"][0]), 3)
    ('planned', 0.8)
    """

    def __init__(self, field, robot, config: PlanConfig | None = None):
        self.field, self.robot = field, robot
        self.config = PlanConfig() if config is None else config
        self.field.clearance(robot)                    # the indexes, built now rather than on the first call
        self.calls = 0

    def plan_from(self, pose, speed_m_s: float, goal_pose, *, along=None, from_id: str = "here",
                  to_id: str = "goal") -> LegPlan:
        """A leg from the robot's pose and speed to a goal pose, the robot at rest there.

        Parameters
        ----------
        pose : array_like, shape (3,)
            The robot's pose now: x, y (m), theta (rad), the field's local metres.
        speed_m_s : float
            Its speed along its body x axis, m/s (negative in reverse).
        goal_pose : array_like, shape (3,)
            Where to stop (a waypoint, or a pose on the planned path).
        along : Trajectory or ChainTrajectory, optional
            The trajectory the robot was following to that goal (a leg's): when the robot is on its path
            (within ON_PATH_M), the rest of the path from there is tried first (family
            ``rest of the path``), and the search runs only when it does not pass.
        from_id, to_id : str, optional
            Names of the ends, for the report.

        Returns
        -------
        LegPlan
            The leg (its trajectory starts at ``pose`` and ``speed_m_s``), or failed with why.

        Raises
        ------
        PlanError
            If a pose is not three finite numbers or the speed is beyond the robot's limit.
        """
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise PlanError(f"pose: expected three finite numbers (x, y, theta), got {pose.tolist()!r}")
        self.calls += 1
        if isinstance(along, (Trajectory, ChainTrajectory)):
            leg = self._rest_of(along, pose, float(speed_m_s), goal_pose, from_id, to_id)
            if leg is not None:
                return leg
        return plan_leg(self.field, self.robot, pose, goal_pose, self.config, index=self.calls,
                        from_id=from_id, to_id=to_id, start_speed_m_s=speed_m_s)

    def _rest_of(self, along, pose, speed, goal_pose, from_id, to_id):
        """The leg along the rest of the path of ``along`` from the robot, or None when the
        robot is not on it or the rest does not pass. On a leg of pieces (a ChainTrajectory)
        the piece the robot is on is cut and re-timed from its speed; the pieces after it keep
        their timing (each starts and ends at rest)."""
        t0 = time.perf_counter()
        path, goal = along.path, np.asarray(goal_pose, dtype=float)
        s0 = nearest_s(path, pose, self.robot.rho_m)
        here, end = path(np.array([s0, path.length_m]), 0)
        if (np.hypot(*(here[:2] - pose[:2])) > ON_PATH_M or abs(wrap_mpi_pi(here[2] - pose[2])) > ON_PATH_M
                or np.hypot(*(end[:2] - goal[:2])) > ON_PATH_M or s0 >= path.length_m - 1e-6):
            return None
        rest = path.after(s0)
        score = score_path(rest, self.field, self.robot, self.config)
        if score.verdict is not Verdict.ACCEPTED:
            return None
        pieces = as_pieces(rest)
        res = time_path(pieces[0], self.robot, self.config, start_speed_m_s=speed)
        if not res.success:
            return None
        traj = res.trajectory
        if len(pieces) > 1:
            traj = ChainTrajectory(rest, [traj] + along.trajs[len(along.trajs) - len(pieces) + 1:])
        ts = timed_score(traj, self.config.controller, self.config.score_step_m / self.config.cruise_speed_m_s)
        if timed_reasons(ts, self.config):
            return None
        c = Candidate("rest of the path", 0, rest, score, Verdict.ACCEPTED, (), traj, ts)
        return LegPlan(self.calls, from_id, to_id, tuple(np.asarray(pose, float)), tuple(goal), LegStatus.PLANNED,
                       f"the rest of the path followed, from s = {s0:.2f} m, re-timed from {speed:+.2f} m/s",
                       traj, c, (c,), time.perf_counter() - t0, {})
