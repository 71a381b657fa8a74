"""Planned legs out to ROS 2: a bag (MCAP storage) of ``nav_msgs/msg/Path`` messages, written
with the pure-Python ``rosbags`` package (no ROS installation needed).

Frames (REP-103): the plan's local frame is East-North-Up metres around the field's local
origin, yaw counter-clockwise from East, so it is a ROS ``map``-like frame as it is; it is
named after its UTM zone, ``utm<zone><N|S>_local`` (``utm32N_local``), and placed in the
zone's frame ``utm<zone><N|S>`` (EPSG 326xx / 327xx) by a static transform on ``/tf_static``
whose translation is the local origin's easting and northing. ``/fieldplan/map_frame``
(``std_msgs/msg/String``) says the same as JSON (frame ids, EPSG code, origin).

Topics: ``/fieldplan/legs``, one Path per planned leg in driving order, poses every 0.1 s of
the timed trajectory (the rows of trajectory.csv), each stamped with its planned time from the
start of the survey (the bag's clock starts at 0); the Path's header carries the leg's start
time.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from fieldplan import FieldplanError
from fieldplan.outputs import new_folder
from .report import COLUMNS

LEGS_TOPIC = "/fieldplan/legs"
FRAME_TOPIC = "/fieldplan/map_frame"
TF_TOPIC = "/tf_static"


class RosExportError(FieldplanError):
    """A plan cannot be written as a ROS 2 bag; the message says why."""


def frame_ids(epsg: int) -> tuple[str, str]:
    """The ROS frame ids of a WGS84 / UTM zone: 32632 -> ('utm32N', 'utm32N_local').

    Parameters
    ----------
    epsg : int
        The EPSG code.

    Returns
    -------
    zone, local : str
        The UTM zone frame and the field's local frame (REP-103, x East, y North).

    Raises
    ------
    RosExportError
        If the code is not a WGS84 / UTM zone.
    """
    if not (32601 <= epsg <= 32660 or 32701 <= epsg <= 32760):
        raise RosExportError(f"EPSG:{epsg} is not a WGS84 / UTM zone")
    zone = f"utm{epsg % 100}{'N' if epsg < 32700 else 'S'}"
    return zone, zone + "_local"


def _stamp(ts, t_s):
    sec = int(math.floor(t_s))
    return ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t_s - sec) * 1e9)) % 1_000_000_000)


def write_bag(table: np.ndarray, epsg: int, origin_utm, path, replace: bool = False) -> dict:
    """Write the legs of a trajectory table as a ROS 2 bag folder (MCAP).

    One nav_msgs/Path per leg every 0.1 s, /tf_static from the zone frame to the local frame
    with the origin, and /fieldplan/map_frame. The bag is written beside ``path`` and renamed
    into place, so an interrupted export leaves nothing.

    Parameters
    ----------
    table : numpy.ndarray, shape (K, len(COLUMNS))
        Rows as fieldplan.planner.report.trajectory_table gives them.
    epsg : int
        The field's UTM EPSG code.
    origin_utm : tuple of 2 floats
        The local origin, UTM m.
    path : str or os.PathLike
        The bag folder, which must not exist unless ``replace``.
    replace : bool, optional
        Replace a bag there (it stays until the new one is written whole).

    Returns
    -------
    dict
        A summary: topics, message counts, frame ids.

    Raises
    ------
    RosExportError
        If ``path`` exists or the EPSG code is not a UTM zone.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    path = os.fspath(path)
    if os.path.exists(path) and not replace:
        raise RosExportError(f"{path!r} exists; a bag is written into a new folder")
    table = np.asarray(table, dtype=float)
    if table.ndim != 2 or table.shape[1] != len(COLUMNS) or not len(table):
        raise RosExportError("the plan has no planned leg to export")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    zone_frame, local_frame = frame_ids(int(epsg))
    ti, li, xi, yi, thi = (COLUMNS.index(c) for c in ("t_s", "leg", "x_m", "y_m", "theta_rad"))
    counts = {LEGS_TOPIC: 0, FRAME_TOPIC: 0, TF_TOPIC: 0}
    with new_folder(path, replace=replace) as bag:
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            c_tf = w.add_connection(TF_TOPIC, "tf2_msgs/msg/TFMessage", typestore=ts)
            c_frame = w.add_connection(FRAME_TOPIC, "std_msgs/msg/String", typestore=ts)
            c_legs = w.add_connection(LEGS_TOPIC, "nav_msgs/msg/Path", typestore=ts)
            tf = T["geometry_msgs/msg/TransformStamped"](
                header=T["std_msgs/msg/Header"](stamp=_stamp(ts, 0.0), frame_id=zone_frame),
                child_frame_id=local_frame,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=float(origin_utm[0]), y=float(origin_utm[1]), z=0.0),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
            w.write(c_tf, 0, ts.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=[tf]), "tf2_msgs/msg/TFMessage"))
            note = {"local_frame": local_frame, "utm_frame": zone_frame, "epsg": int(epsg),
                    "origin_utm_m": [float(origin_utm[0]), float(origin_utm[1])],
                    "axes": "x East, y North, z up (REP-103); yaw counter-clockwise from East"}
            w.write(c_frame, 0, ts.serialize_cdr(T["std_msgs/msg/String"](data=json.dumps(note)), "std_msgs/msg/String"))
            counts[TF_TOPIC] = counts[FRAME_TOPIC] = 1
            for leg in np.unique(table[:, li]):
                rows = table[table[:, li] == leg]
                poses = []
                for r in rows:
                    yaw = float(r[thi])
                    poses.append(T["geometry_msgs/msg/PoseStamped"](
                        header=T["std_msgs/msg/Header"](stamp=_stamp(ts, float(r[ti])), frame_id=local_frame),
                        pose=T["geometry_msgs/msg/Pose"](
                            position=T["geometry_msgs/msg/Point"](x=float(r[xi]), y=float(r[yi]), z=0.0),
                            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2.0),
                                                                        w=math.cos(yaw / 2.0)))))
                msg = T["nav_msgs/msg/Path"](
                    header=T["std_msgs/msg/Header"](stamp=_stamp(ts, float(rows[0, ti])), frame_id=local_frame),
                    poses=poses)
                w.write(c_legs, int(round(float(rows[0, ti]) * 1e9)), ts.serialize_cdr(msg, "nav_msgs/msg/Path"))
                counts[LEGS_TOPIC] += 1
    return {"path": path, "counts": counts, "local_frame": local_frame, "utm_frame": zone_frame}
