"""Run fieldplan's tracking controller on a ROS 2 robot: the plan's legs followed one after
another by the law its kappa bound is for, re-planned from rest after an abort.

    fieldplan plan FIELD -o out                                  # writes out/plan.npz
    python examples/track_plan_ros2.py out/plan.npz --dry-run    # what it would do (no ROS needed)
    python examples/track_plan_ros2.py out/plan.npz              # needs a sourced ROS 2

The node subscribes to odometry (nav_msgs/Odometry on --odom, default /odometry/filtered, as
robot_localization publishes it: the pose in the plan's ``map`` frame, the field's local metres
with x East and y North; the twist in the base frame, as the message defines it) and to the
wheels' joint states (sensor_msgs/JointState on --joints, default /joint_states: the steering
joints' positions and velocities, by the robot file's joint names). Every control period
(--rate-hz, default 100) it steps fieldplan.planner.SurveyRunner and publishes the four drive
torques (N m) on --drive-topic and the four steering rates (rad/s) on --steer-topic, as
std_msgs/Float64MultiArray in the robot file's joint order: what ros2_control's
forward_command_controller takes, one on the drive joints' effort interfaces, one on the steering
joints' velocity interfaces.

Nothing is published before both an odometry and a joint state have arrived; when either is older
than --stale-s the node publishes zero torques and zero steering rates. After an abort the robot
brakes; at rest the re-plan runs in a thread of its own while the brake is held; the node logs
every event of the run and ends when the survey is done or the run has failed. Its logic is the
library's (SurveyRunner, fieldplan.controller.measured_state); this file is the ROS shell.
"""

import argparse
import math
import sys
import threading

import numpy as np

from fieldplan import planner
from fieldplan.controller import Out, measured_state


def yaw_of(q) -> float:
    """The heading (rad) of a quaternion (x, y, z, w) about z."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def describe(plan, args) -> list:
    """What the node would do, in lines."""
    run = planner.SurveyRunner(plan)
    r = plan.robot
    lines = [f"{len(run.legs)} legs, {run.reference.duration_s:.1f} s with the dwells; control at {args.rate_hz:g} Hz",
             f"odometry from {args.odom}, joint states from {args.joints}",
             f"drive torques to {args.drive_topic}: {', '.join(r.drive_joints)}",
             f"steering rates to {args.steer_topic}: {', '.join(r.steering_joints)}"]
    for k, leg in enumerate(run.legs):
        after = f"then dwell {run.dwells_s[k]:g} s" if k + 1 < len(run.legs) else "then the survey's end"
        lines.append(f"  leg {k}: {leg.from_id} -> {leg.to_id}, {leg.trajectory.duration_s:.1f} s, {after}")
    return lines


def spin(plan, args):
    """The node: returns 0 when the survey is done, 1 when the run failed."""
    try:
        import rclpy
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
    except ImportError as exc:
        sys.exit(f"track_plan_ros2: needs ROS 2 sourced (rclpy, nav_msgs, sensor_msgs, std_msgs): {exc.name} is missing")
    robot = plan.robot
    run = planner.SurveyRunner(plan, dt_control_s=1.0 / args.rate_hz)
    steer_index = {name: k for k, name in enumerate(robot.steering_joints)}
    rclpy.init()
    node = rclpy.create_node("fieldplan_tracker")
    drive_pub = node.create_publisher(Float64MultiArray, args.drive_topic, 10)
    steer_pub = node.create_publisher(Float64MultiArray, args.steer_topic, 10)
    seen = {"odom": None, "joints": None}
    pose, twist = np.zeros(3), np.zeros(3)
    wheels, rates = np.full(4, np.nan), np.zeros(4)
    replanning = threading.Event()
    logged = [0]

    def now():
        return node.get_clock().now().nanoseconds * 1e-9

    def on_odom(msg):
        p, o, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        pose[:] = p.x, p.y, yaw_of((o.x, o.y, o.z, o.w))
        twist[:] = t.linear.x, t.linear.y, t.angular.z
        seen["odom"] = now()

    def on_joints(msg):
        for k, name in enumerate(msg.name):
            i = steer_index.get(name)
            if i is not None:
                wheels[i] = msg.position[k]
                rates[i] = msg.velocity[k] if len(msg.velocity) > k else 0.0
        if np.all(np.isfinite(wheels)):
            seen["joints"] = now()

    def publish(torques, steering):
        drive_pub.publish(Float64MultiArray(data=[float(v) for v in torques]))
        steer_pub.publish(Float64MultiArray(data=[float(v) for v in steering]))

    def replan(state):
        try:
            run.replan(state)
        finally:
            replanning.clear()

    def tick():
        t = now()
        if seen["odom"] is None or seen["joints"] is None:
            return
        if t - min(seen["odom"], seen["joints"]) > args.stale_s:
            node.get_logger().warn(f"measurements older than {args.stale_s:g} s: zero commands", throttle_duration_sec=1.0)
            publish(np.zeros(4), np.zeros(4))
            return
        state = measured_state(pose, twist, wheels, robot, rates)
        out = run.step(t, state, wheels)
        publish(out[Out.TORQUES:Out.TORQUES + 4], out[Out.RATES:Out.RATES + 4])
        if run.state is planner.RunState.REPLAN and not replanning.is_set():
            replanning.set()
            threading.Thread(target=replan, args=(state.copy(),), daemon=True).start()
        for e in run.events[logged[0]:]:
            node.get_logger().info(f"leg {e.leg}: {e.what}")
        logged[0] = len(run.events)

    node.create_subscription(Odometry, args.odom, on_odom, 10)
    node.create_subscription(JointState, args.joints, on_joints, 10)
    node.create_timer(1.0 / args.rate_hz, tick)
    try:
        while rclpy.ok() and run.state not in (planner.RunState.DONE, planner.RunState.FAILED):
            rclpy.spin_once(node, timeout_sec=0.1)
        publish(np.zeros(4), np.zeros(4))
    finally:
        node.destroy_node()
        rclpy.shutdown()
    return 0 if run.state is planner.RunState.DONE else 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plan", help="a plan.npz written by fieldplan plan (or the folder that holds it)")
    ap.add_argument("--dry-run", action="store_true", help="print what the node would do and stop (no ROS needed)")
    ap.add_argument("--rate-hz", type=float, default=100.0, help="control rate, Hz (default 100)")
    ap.add_argument("--odom", default="/odometry/filtered", help="odometry topic (default /odometry/filtered)")
    ap.add_argument("--joints", default="/joint_states", help="joint state topic (default /joint_states)")
    ap.add_argument("--drive-topic", default="/drive_controller/commands",
                    help="drive torques, Float64MultiArray (default /drive_controller/commands)")
    ap.add_argument("--steer-topic", default="/steering_controller/commands",
                    help="steering rates, Float64MultiArray (default /steering_controller/commands)")
    ap.add_argument("--stale-s", type=float, default=0.2,
                    help="measurements older than this (s) give zero commands (default 0.2)")
    args = ap.parse_args()
    if not (0.0 < args.rate_hz <= 1000.0) or not (args.stale_s > 0.0):
        ap.error("--rate-hz: expected (0, 1000] Hz; --stale-s: expected > 0 s")
    try:
        plan = planner.read_plan(args.plan)
        lines = describe(plan, args)
    except (planner.PlanFileError, planner.PlanError) as exc:
        ap.exit(2, f"track_plan_ros2: {exc}\n")
    for line in lines:
        print(line)
    if not args.dry_run:
        sys.exit(spin(plan, args))


if __name__ == "__main__":
    main()
