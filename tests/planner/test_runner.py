"""Running a survey on a robot: the runner is the tracker along the survey (the same commands,
to the last bit, when nothing goes wrong), and when the robot is pushed off its trajectory it
brakes to rest within its limits, re-plans from where it stopped and still ends the survey at
the last waypoint."""

import math

import numpy as np
import pytest

from fieldplan import controller as C
from fieldplan import planner
from fieldplan.controller.dynamics import pack_robot
from fieldplan.controller.loop_kernels import plant_step

DT = 0.01


def run_loop(run, plant, x0, t_end, push=None):
    """The robot's loop at 100 Hz: measure, step the runner (re-planning when it waits for a
    plan), let the plant move a control period. push(t, x) may move the robot."""
    lim, integ, pp = pack_robot(plant.robot), pack_robot(plant.integrated_robot), plant.packed(1)[0]
    x, nxt = np.array(x0, dtype=float), np.empty(len(x0))
    xs, outs, states = [], [], []
    for k in range(int(round(t_end / DT)) + 1):
        if push is not None:
            push(k * DT, x)
        out = run.step(k * DT, x)
        cmd = run.tracker.raw.copy()                 # what the robot was sent (the law's full command)
        xs.append(x.copy())
        outs.append(out.copy())
        states.append(run.state)
        if run.state is planner.RunState.REPLAN:
            run.replan(x)
        elif run.state in (planner.RunState.DONE, planner.RunState.FAILED) and k * DT > t_end - 1.0:
            break
        plant_step(int(plant.kind), x, cmd, lim, bool(plant.saturate), pp, integ, DT, 1, nxt)
        x, nxt = nxt, x
    return np.array(xs), np.array(outs), states


def test_undisturbed_the_runner_is_the_tracker_along_the_survey(small_plan):
    robot = small_plan.robot
    plant = C.UncertainPlant(robot, delta_g=(1.1, 0.98, 0.98))
    ref = planner.survey_trajectory(small_plan)
    x0 = C.initial_state(ref, robot)
    run = planner.SurveyRunner(small_plan)
    xs, outs, states = run_loop(run, plant, x0, ref.duration_s + 2.0)
    tracker = C.Tracker(ref, robot, small_plan.config.controller)
    same = np.array([tracker.command(k * DT, x).copy() for k, x in enumerate(xs)])
    assert np.array_equal(np.nan_to_num(outs, nan=-1.0), np.nan_to_num(same, nan=-1.0))
    assert states[-1] is planner.RunState.DONE and [e.state for e in run.events] == [planner.RunState.DONE]
    goal = small_plan.legs[-1].goal
    # (the paper's 10 % gain error leaves the stop centimetres off: below the engagement speed
    # the law steers the wheels but no longer corrects the position)
    assert math.hypot(xs[-1][0] - goal[0], xs[-1][1] - goal[1]) < 0.1
    # the leg it is on follows the survey's clock (leg 1 starts after leg 0 and its dwell)
    assert run.leg == len(run.legs) - 1


def test_pushed_off_its_trajectory_it_brakes_replans_from_rest_and_ends_the_survey(small_plan):
    robot = small_plan.robot
    plant = C.UncertainPlant(robot)
    ref = planner.survey_trajectory(small_plan)
    run = planner.SurveyRunner(small_plan)
    pushed = []

    def push(t, x):                                  # 0.7 m ahead along its heading, 10 s in
        if not pushed and t >= 10.0:
            x[0] += 0.7 * math.cos(x[2])
            x[1] += 0.7 * math.sin(x[2])
            pushed.append(t)

    xs, outs, states = run_loop(run, plant, C.initial_state(ref, robot), ref.duration_s + 40.0, push)
    S = planner.RunState
    assert [e.state for e in run.events] == [S.STOPPING, S.REPLAN, S.DRIVING, S.DONE], run.events
    assert run.events[0].leg == 0 and run.events[0].t_s == pytest.approx(10.0)
    # braking: the torques within the robot's limit, the steering held, the speed falling to rest
    k0, k1 = states.index(S.STOPPING), states.index(S.REPLAN)
    tq = outs[k0:k1 + 1, 0:4]
    assert np.abs(tq).max() <= robot.max_drive_torque_nm + 1e-9 and np.all(outs[k0:k1 + 1, 4:8] == 0.0)
    speed = np.abs(xs[k0:k1 + 1, 3])
    assert np.all(np.diff(speed) <= 1e-9) and speed[-1] < 0.01
    # the re-planned leg starts where the robot stopped (after turning its wheels on the spot)
    rest = xs[k1]
    assert np.hypot(*(run.reference.sample(np.array([0.0]))["pose"][0][:2] - rest[:2])) < 1e-3
    hold = run.reference.parts[0]
    assert isinstance(hold, planner.Dwell)
    # and the survey still ends at the last waypoint, facing its heading
    goal = small_plan.legs[-1].goal
    assert states[-1] is S.DONE
    assert math.hypot(xs[-1][0] - goal[0], xs[-1][1] - goal[1]) < 0.05
    assert abs(math.remainder(xs[-1][2] - goal[2], 2 * math.pi)) < 0.02
    with pytest.raises(planner.PlanError, match="not waiting"):
        run.replan(xs[-1])
