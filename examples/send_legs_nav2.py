"""Send each planned leg of a fieldplan ROS 2 bag to Nav2 as a FollowPath goal, one after
another.

    fieldplan plan FIELD --ros -o out          # writes out/ros2_bag
    python examples/send_legs_nav2.py out/ros2_bag              # print the legs (no ROS needed)
    python examples/send_legs_nav2.py out/ros2_bag --send       # needs a sourced ROS 2 + Nav2

The bag's paths are in the local frame ``utm<zone><N|S>_local`` (x East, y North, REP-103),
placed in the UTM zone by the static transform on /tf_static. Nav2's controller server needs
that frame in its TF tree: publish the transform from the bag (``ros2 bag play`` does, or
``ros2 run tf2_ros static_transform_publisher``), or, when the robot's ``map`` frame is that
local frame already, pass ``--frame map``. ``--controller`` names the controller plugin
(``controller_id`` of the goal; Nav2's default is "FollowPath").
"""

import argparse
import json
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


def read_legs(bag):
    """(frame note dict, [Path messages as rosbags dataclasses]) of a fieldplan bag."""
    note, paths = {}, []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/fieldplan/map_frame":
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


def send(paths, frame, controller):
    import rclpy
    from nav2_msgs.action import FollowPath
    from rclpy.action import ActionClient
    rclpy.init()
    node = rclpy.create_node("fieldplan_legs")
    client = ActionClient(node, FollowPath, "follow_path")
    if not client.wait_for_server(timeout_sec=10.0):
        sys.exit("no FollowPath action server (is Nav2's controller server running?)")
    for k, path in enumerate(paths):
        goal = FollowPath.Goal(path=to_rclpy_path(path, frame), controller_id=controller)
        handle = client.send_goal_async(goal)
        rclpy.spin_until_future_complete(node, handle)
        if not handle.result().accepted:
            sys.exit(f"leg {k}: goal rejected")
        result = handle.result().get_result_async()
        rclpy.spin_until_future_complete(node, result)
        print(f"leg {k}: done (status {result.result().status})")
    node.destroy_node()
    rclpy.shutdown()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="a bag folder written by fieldplan (plan --ros, or export-ros)")
    ap.add_argument("--send", action="store_true", help="send the legs to Nav2 (needs rclpy and nav2_msgs)")
    ap.add_argument("--frame", help="frame id to put on the paths instead of the bag's")
    ap.add_argument("--controller", default="FollowPath", help="Nav2 controller plugin id (default FollowPath)")
    args = ap.parse_args()
    note, paths = read_legs(args.bag)
    print(f"{len(paths)} legs in frame {note.get('local_frame')} (EPSG:{note.get('epsg')}, "
          f"origin E {note.get('origin_utm_m', [0, 0])[0]:.0f} N {note.get('origin_utm_m', [0, 0])[1]:.0f})")
    for k, p in enumerate(paths):
        a, b = p.poses[0].pose.position, p.poses[-1].pose.position
        t = p.poses[-1].header.stamp.sec - p.poses[0].header.stamp.sec
        print(f"  leg {k}: {len(p.poses)} poses, ({a.x:.1f}, {a.y:.1f}) -> ({b.x:.1f}, {b.y:.1f}) m, about {t} s")
    if args.send:
        send(paths, args.frame, args.controller)


if __name__ == "__main__":
    main()
