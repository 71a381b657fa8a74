"""Planned legs out to ROS 2: a bag (MCAP storage) that ROS tools take as it is, written with the
pure-Python ``rosbags`` package (no ROS installation needed).

Frames (REP-105, and robot_localization's ``utm``): the plan's local frame is East-North-Up
metres around the field's local origin, yaw counter-clockwise from East (REP-103): it is the
``map`` frame, placed in the UTM zone's frame ``utm`` (EPSG 326xx / 327xx) by a static transform
on ``/tf_static`` whose translation is the local origin's easting and northing; the robot's body
is ``base_link`` (x forward, y left). The three names are options (:class:`RosFrames`).
``/tf_static`` is offered with the QoS tf2's static listener asks for (reliable,
transient-local, keep last 1), so ``ros2 bag play`` republishes it as tf2 expects.

Topics (one message per planned leg, in driving order, each at the leg's planned start on the
survey's clock, which starts at 0; a leg's points run on its own clock, every ``dt_s`` from 0
and its end, as ``time_from_start``):

=============================  ===============================================================
``/fieldplan/base_trajectory``  ``trajectory_msgs/msg/MultiDOFJointTrajectory``: the joint
                                ``base_link``; a point every ``dt_s`` with the pose in ``map``
                                (transform), the body twist in ``base_link`` (velocities: vx, vy,
                                omega) and its time derivative (accelerations), and
                                time_from_start from the leg's start
``/fieldplan/wheel_trajectory`` ``trajectory_msgs/msg/JointTrajectory`` of the eight wheel
                                joints (the robot's ``steering_joints`` then ``drive_joints``):
                                steering angles (rad) and rates (rad/s); drive positions (the
                                wheel's turn since the leg's start, rad) and spin rates (rad/s),
                                as ros2_control's joint_trajectory_controller executes them
``/fieldplan/legs``             ``nav_msgs/msg/Path``: the poses, each stamped with its planned
                                time on the survey's clock (not wall time: a follower that needs
                                times takes the trajectories' time_from_start)
``/fieldplan/schedule``         ``std_msgs/msg/String``, JSON: the frames, EPSG code and origin,
                                and per leg its start, duration, waypoints and the dwell after it
``/fieldplan/map_frame``        ``std_msgs/msg/String``, JSON: the frames, EPSG code and origin
=============================  ===============================================================

The header stamps of the trajectories are zero ("start when received", as joint_trajectory_controller
reads it).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from fieldplan import FieldplanError
from fieldplan.outputs import new_folder

from .report import leg_starts

BASE_TOPIC = "/fieldplan/base_trajectory"
WHEEL_TOPIC = "/fieldplan/wheel_trajectory"
LEGS_TOPIC = "/fieldplan/legs"
SCHEDULE_TOPIC = "/fieldplan/schedule"
FRAME_TOPIC = "/fieldplan/map_frame"
TF_TOPIC = "/tf_static"
#: Time between trajectory points, s (the trajectory.csv clock).
DT_S = 0.1


class RosExportError(FieldplanError):
    """A plan cannot be written as a ROS 2 bag; the message says why."""


@dataclass(frozen=True)
class RosFrames:
    """The frame ids of the bag (REP-105 and robot_localization names by default).

    Parameters
    ----------
    map_frame : str, optional
        The plan's local ENU frame at the field's origin (default ``map``).
    utm_frame : str, optional
        The UTM zone's frame (default ``utm``).
    base_frame : str, optional
        The robot's body (default ``base_link``).
    """

    map_frame: str = "map"
    utm_frame: str = "utm"
    base_frame: str = "base_link"

    def __post_init__(self):
        for name in ("map_frame", "utm_frame", "base_frame"):
            v = getattr(self, name)
            if not (isinstance(v, str) and v and v.strip() == v and "/" not in v.strip("/") and " " not in v):
                raise RosExportError(f"{name}: expected a frame id (letters, digits, '_'), got {v!r}")
        if len({self.map_frame, self.utm_frame, self.base_frame}) < 3:
            raise RosExportError(f"the frames must differ, got {self.map_frame!r}, {self.utm_frame!r}, "
                                 f"{self.base_frame!r}")


def utm_zone(epsg: int) -> str:
    """The UTM zone of a WGS84 / UTM EPSG code: 32632 -> '32N'.

    Parameters
    ----------
    epsg : int
        The EPSG code.

    Returns
    -------
    str

    Raises
    ------
    RosExportError
        If the code is not a WGS84 / UTM zone.

    Examples
    --------
    >>> utm_zone(32632), utm_zone(32755)
    ('32N', '55S')
    """
    if not (32601 <= epsg <= 32660 or 32701 <= epsg <= 32760):
        raise RosExportError(f"EPSG:{epsg} is not a WGS84 / UTM zone")
    return f"{epsg % 100}{'N' if epsg < 32700 else 'S'}"


#: What /tf_static is offered with: reliable, transient-local, keep last 1, no deadline.
def _static_qos():
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    never = QosTime(sec=2147483647, nsec=4294967295)
    return Qos(history=QosHistory.KEEP_LAST, depth=1, reliability=QosReliability.RELIABLE,
               durability=QosDurability.TRANSIENT_LOCAL, deadline=never, lifespan=never,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=never,
               avoid_ros_namespace_conventions=False)


def _time(T, t_s, kind="builtin_interfaces/msg/Time"):
    sec = int(math.floor(t_s))
    nsec = int(round((t_s - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return T[kind](sec=sec, nanosec=nsec)


def _quaternion(T, yaw):
    return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def _vector(T, x, y, z=0.0):
    return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _twist(T, v):
    return T["geometry_msgs/msg/Twist"](linear=_vector(T, v[0], v[1]), angular=_vector(T, 0.0, 0.0, v[2]))


def _wheel_turn(t, wheel_speed):
    """Each wheel's turn since the first sample (rad): the spin rate integrated (trapezoids)."""
    dt = np.diff(t)[:, None]
    return np.vstack([np.zeros((1, 4)), np.cumsum(0.5 * dt * (wheel_speed[1:] + wheel_speed[:-1]), axis=0)])


def write_bag(plan, path, replace: bool = False, frames: RosFrames = RosFrames(), dt_s: float = DT_S) -> dict:
    """Write a plan's legs as a ROS 2 bag folder (MCAP): per leg a MultiDOFJointTrajectory of the
    base, a JointTrajectory of the wheels and a Path, with /tf_static (utm -> map, the origin),
    the schedule (legs, dwells) and the frame note. The bag is written beside ``path`` and
    renamed into place, so an interrupted export leaves nothing.

    Parameters
    ----------
    plan : SurveyPlan
        The plan.
    path : str or os.PathLike
        The bag folder, which must not exist unless ``replace``.
    replace : bool, optional
        Replace a bag there (it stays until the new one is written whole).
    frames : RosFrames, optional
        The frame ids.
    dt_s : float, optional
        Time between the trajectories' points, s.

    Returns
    -------
    dict
        A summary: path, topics and message counts, frame ids.

    Raises
    ------
    RosExportError
        If ``path`` exists, the plan has no planned leg or the EPSG code is not a UTM zone.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    path = os.fspath(path)
    if os.path.exists(path) and not replace:
        raise RosExportError(f"{path!r} exists; a bag is written into a new folder")
    field, robot = plan.field, plan.robot
    zone = utm_zone(int(field.epsg))
    if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
        raise RosExportError(f"dt_s: expected a positive number of seconds, got {dt_s!r}")
    legs = []
    for leg, start in leg_starts(plan):
        d = leg.trajectory.duration_s
        tl = np.arange(0.0, d, dt_s)
        tl = np.append(tl[tl < d - 1e-9], d)
        legs.append((leg, start, tl, leg.trajectory.sample(tl, rates=True)))
    if not legs:
        raise RosExportError("the plan has no planned leg to export")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    joints = list(robot.steering_joints) + list(robot.drive_joints)
    dwell = {w.id: w.dwell_s for w in field.waypoints}
    note = {"map_frame": frames.map_frame, "utm_frame": frames.utm_frame, "base_frame": frames.base_frame,
            "utm_zone": zone, "epsg": int(field.epsg),
            "origin_utm_m": [float(field.origin_utm[0]), float(field.origin_utm[1])],
            "axes": "x East, y North, z up (REP-103); yaw counter-clockwise from East"}
    schedule = dict(note, dt_s=dt_s, legs=[
        {"leg": int(leg.index), "from": str(leg.from_id), "to": str(leg.to_id), "start_s": float(start),
         "duration_s": float(leg.trajectory.duration_s), "dwell_after_s": float(dwell.get(leg.to_id, 0.0))}
        for leg, start, _, _ in legs], joints=joints)
    counts = {TF_TOPIC: 1, FRAME_TOPIC: 1, SCHEDULE_TOPIC: 1, BASE_TOPIC: 0, WHEEL_TOPIC: 0, LEGS_TOPIC: 0}
    zero = _time(T, 0.0)
    with new_folder(path, replace=replace) as bag:
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            c_tf = w.add_connection(TF_TOPIC, "tf2_msgs/msg/TFMessage", typestore=ts,
                                    offered_qos_profiles=[_static_qos()])
            c_frame = w.add_connection(FRAME_TOPIC, "std_msgs/msg/String", typestore=ts)
            c_sched = w.add_connection(SCHEDULE_TOPIC, "std_msgs/msg/String", typestore=ts)
            c_base = w.add_connection(BASE_TOPIC, "trajectory_msgs/msg/MultiDOFJointTrajectory", typestore=ts)
            c_wheel = w.add_connection(WHEEL_TOPIC, "trajectory_msgs/msg/JointTrajectory", typestore=ts)
            c_legs = w.add_connection(LEGS_TOPIC, "nav_msgs/msg/Path", typestore=ts)
            tf = T["geometry_msgs/msg/TransformStamped"](
                header=T["std_msgs/msg/Header"](stamp=zero, frame_id=frames.utm_frame),
                child_frame_id=frames.map_frame,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=_vector(T, field.origin_utm[0], field.origin_utm[1]), rotation=_quaternion(T, 0.0)))
            w.write(c_tf, 0, ts.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=[tf]), "tf2_msgs/msg/TFMessage"))
            w.write(c_frame, 0, ts.serialize_cdr(T["std_msgs/msg/String"](data=json.dumps(note)), "std_msgs/msg/String"))
            w.write(c_sched, 0, ts.serialize_cdr(T["std_msgs/msg/String"](data=json.dumps(schedule)),
                                                 "std_msgs/msg/String"))
            for leg, start, tl, smp in legs:
                stamp_ns = int(round(start * 1e9))
                t = start + tl
                pose, tw, twr = smp["pose"], smp["twist"], smp["twist_rate"]
                beta, beta_rate, spin = smp["beta"], smp["beta_rate"], smp["wheel_speed"]
                turn = _wheel_turn(tl, spin)
                base_pts, wheel_pts, poses = [], [], []
                for i in range(len(t)):
                    since = _time(T, float(tl[i]), "builtin_interfaces/msg/Duration")
                    base_pts.append(T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
                        transforms=[T["geometry_msgs/msg/Transform"](
                            translation=_vector(T, pose[i, 0], pose[i, 1]), rotation=_quaternion(T, pose[i, 2]))],
                        velocities=[_twist(T, tw[i])], accelerations=[_twist(T, twr[i])], time_from_start=since))
                    wheel_pts.append(T["trajectory_msgs/msg/JointTrajectoryPoint"](
                        positions=np.r_[beta[i], turn[i]], velocities=np.r_[beta_rate[i], spin[i]],
                        accelerations=np.empty(0), effort=np.empty(0), time_from_start=since))
                    poses.append(T["geometry_msgs/msg/PoseStamped"](
                        header=T["std_msgs/msg/Header"](stamp=_time(T, float(t[i])), frame_id=frames.map_frame),
                        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](
                            x=float(pose[i, 0]), y=float(pose[i, 1]), z=0.0), orientation=_quaternion(T, pose[i, 2]))))
                base = T["trajectory_msgs/msg/MultiDOFJointTrajectory"](
                    header=T["std_msgs/msg/Header"](stamp=zero, frame_id=frames.map_frame),
                    joint_names=[frames.base_frame], points=base_pts)
                wheel = T["trajectory_msgs/msg/JointTrajectory"](
                    header=T["std_msgs/msg/Header"](stamp=zero, frame_id=frames.base_frame),
                    joint_names=joints, points=wheel_pts)
                msg = T["nav_msgs/msg/Path"](
                    header=T["std_msgs/msg/Header"](stamp=_time(T, start), frame_id=frames.map_frame), poses=poses)
                w.write(c_base, stamp_ns, ts.serialize_cdr(base, "trajectory_msgs/msg/MultiDOFJointTrajectory"))
                w.write(c_wheel, stamp_ns, ts.serialize_cdr(wheel, "trajectory_msgs/msg/JointTrajectory"))
                w.write(c_legs, stamp_ns, ts.serialize_cdr(msg, "nav_msgs/msg/Path"))
                counts[BASE_TOPIC] += 1
                counts[WHEEL_TOPIC] += 1
                counts[LEGS_TOPIC] += 1
    return {"path": path, "counts": counts, "map_frame": frames.map_frame, "utm_frame": frames.utm_frame}
