"""Send each planned leg of a fieldplan ROS 2 bag to Nav2 as a FollowPath goal, one after
another.

    fieldplan plan FIELD --ros -o out          # writes out/ros2_bag
    python examples/send_legs_nav2.py out/ros2_bag              # print the legs (no ROS needed)
    python examples/send_legs_nav2.py out/ros2_bag --send       # needs a sourced ROS 2 + Nav2

The bag's paths are in the field's local frame, ``map`` by default (x East, y North, REP-103 and
REP-105), placed in the UTM frame ``utm`` by the static transform on /tf_static (offered
transient-local, so ``ros2 bag play`` republishes it as tf2's static listener expects);
``--frame`` puts another frame id on the paths. ``--controller`` names the controller plugin
(``controller_id`` of the goal; Nav2's default is "FollowPath").

A leg that Nav2 aborts, cancels or rejects ends the mission there (the next leg starts where
this one should have ended, so driving on would leave the plan); after each leg the robot waits
its waypoint's dwell (the bag's /fieldplan/schedule) before the next. Nav2's controllers are not
the law the plan's kappa bound is for: the plan's own tracking controller is
``fieldplan.controller`` (see the README's section on ROS 2).
"""

import argparse
import json
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


def read_legs(bag):
    """(schedule dict, [Path messages as rosbags dataclasses]) of a fieldplan bag: the schedule
    has the frames, the EPSG code, the origin and per leg its start, duration and dwell after."""
    note, paths = {}, []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/fieldplan/schedule":
                note = json.loads(msg.data)
            elif conn.topic == "/fieldplan/legs":
                paths.append(msg)
    return note, paths


def to_rclpy_path(path, frame):
    """A rosbags nav_msgs/Path as an rclpy one."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    out = Path()
    out.header.frame_id = frame or path.header.frame_id
    for p in path.poses:
        q = PoseStamped()
        q.header.frame_id = out.header.frame_id
        q.pose.position.x, q.pose.position.y = p.pose.position.x, p.pose.position.y
        o = p.pose.orientation
        q.pose.orientation.x, q.pose.orientation.y, q.pose.orientation.z, q.pose.orientation.w = o.x, o.y, o.z, o.w
        out.poses.append(q)
    return out


def send(paths, dwells, frame, controller):
    """Send the legs one after another; stop at the first that does not succeed. Returns the
    number of legs driven."""
    try:
        import rclpy
        from action_msgs.msg import GoalStatus
        from nav2_msgs.action import FollowPath
        from rclpy.action import ActionClient
    except ImportError as exc:
        sys.exit(f"send_legs_nav2: --send needs ROS 2 with Nav2 sourced (rclpy, nav2_msgs): {exc.name} is missing")
    rclpy.init()
    node = rclpy.create_node("fieldplan_legs")
    client = ActionClient(node, FollowPath, "follow_path")
    if not client.wait_for_server(timeout_sec=10.0):
        sys.exit("no FollowPath action server (is Nav2's controller server running?)")
    driven = 0
    try:
        for k, path in enumerate(paths):
            goal = FollowPath.Goal(path=to_rclpy_path(path, frame), controller_id=controller)
            handle = client.send_goal_async(goal)
            rclpy.spin_until_future_complete(node, handle)
            if not handle.result().accepted:
                print(f"leg {k}: goal rejected; stopping the mission here", file=sys.stderr)
                break
            result = handle.result().get_result_async()
            rclpy.spin_until_future_complete(node, result)
            status = result.result().status
            if status != GoalStatus.STATUS_SUCCEEDED:
                print(f"leg {k}: ended with status {status} (not succeeded); stopping the mission here",
                      file=sys.stderr)
                break
            driven += 1
            print(f"leg {k}: done; dwell {dwells[k]:g} s")
            end = node.get_clock().now().nanoseconds + int(dwells[k] * 1e9)
            while rclpy.ok() and node.get_clock().now().nanoseconds < end:
                rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.shutdown()
    return driven


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="a bag folder written by fieldplan (plan --ros, or export-ros)")
    ap.add_argument("--send", action="store_true", help="send the legs to Nav2 (needs rclpy and nav2_msgs)")
    ap.add_argument("--frame", help="frame id to put on the paths instead of the bag's")
    ap.add_argument("--controller", default="FollowPath", help="Nav2 controller plugin id (default FollowPath)")
    args = ap.parse_args()
    note, paths = read_legs(args.bag)
    legs = note.get("legs", [])
    dwells = [leg.get("dwell_after_s", 0.0) for leg in legs] + [0.0] * (len(paths) - len(legs))
    print(f"{len(paths)} legs in frame {note.get('map_frame')} (EPSG:{note.get('epsg')}, "
          f"origin E {note.get('origin_utm_m', [0, 0])[0]:.0f} N {note.get('origin_utm_m', [0, 0])[1]:.0f})")
    for k, p in enumerate(paths):
        a, b = p.poses[0].pose.position, p.poses[-1].pose.position
        t = (p.poses[-1].header.stamp.sec - p.poses[0].header.stamp.sec
             + 1e-9 * (p.poses[-1].header.stamp.nanosec - p.poses[0].header.stamp.nanosec))
        print(f"  leg {k}: {len(p.poses)} poses, ({a.x:.1f}, {a.y:.1f}) -> ({b.x:.1f}, {b.y:.1f}) m, "
              f"{t:.1f} s, then dwell {dwells[k]:g} s")
    if args.send:
        driven = send(paths, dwells, args.frame, args.controller)
        sys.exit(0 if driven == len(paths) else 1)


if __name__ == "__main__":
    main()
