"""Re-planning from a moving robot, for mission software: :class:`Replanner` keeps what a leg's
planning builds once (the field's clearance indexes, the compiled kernels, loaded on its first
call) in its process and plans from any pose and speed to a goal pose
(:func:`fieldplan.planner.plan_leg` with ``start_speed_m_s``): the trajectory starts at that
pose and speed, on a path that leaves along the robot's motion."""

from __future__ import annotations

import numpy as np

from .config import PlanConfig
from .leg import plan_leg
from .results import LegPlan, PlanError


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

    def plan_from(self, pose, speed_m_s: float, goal_pose, *, from_id: str = "here", to_id: str = "goal") -> LegPlan:
        """A leg from the robot's pose and speed to a goal pose, the robot at rest there.

        Parameters
        ----------
        pose : array_like, shape (3,)
            The robot's pose now: x, y (m), theta (rad), the field's local metres.
        speed_m_s : float
            Its speed along its body x axis, m/s (negative in reverse).
        goal_pose : array_like, shape (3,)
            Where to stop (a waypoint, or a pose on the planned path).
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
        return plan_leg(self.field, self.robot, pose, goal_pose, self.config, index=self.calls,
                        from_id=from_id, to_id=to_id, start_speed_m_s=speed_m_s)
