"""Rails: the straight runs along a crop gap from a waypoint to the headland, and the ends of a
pair of rails between which the headland part of a leg is planned.

Between crop rows a robot that straddles them can only drive along its gap, so a leg from a
waypoint between rows runs along the gap to the headland (a *rail*), across the headland and
along the goal's gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fieldplan.angles import wrap_mpi_pi

from .assembly import assemble

#: Step along a rail (m) and the margin driven past the last crop row before turning.
RAIL_STEP_M = 0.1
RAIL_MARGIN_M = 0.6
#: Rail steps checked at once while walking out of the crop.
RAIL_CHUNK = 512
#: A wheel this close (m) to a crop band is still among the rows.
IN_ROWS_M = 0.45


@dataclass(frozen=True)
class Rail:
    """A straight run from a waypoint along its gap to clear ground, the robot keeping its
    heading: ``steps`` steps of RAIL_STEP_M from ``pose`` in the motion direction ``direction``.

    Parameters
    ----------
    pose : tuple of 3 floats
        The waypoint's pose x, y (m), theta (rad).
    direction : float
        The motion direction from the waypoint outwards, rad (the heading or against it).
    steps : int
        Its length in steps of RAIL_STEP_M.
    """

    pose: tuple
    direction: float
    steps: int

    @property
    def length_m(self) -> float:
        """Length (m): its steps of RAIL_STEP_M."""
        return self.steps * RAIL_STEP_M

    @property
    def end(self) -> np.ndarray:
        """Its last pose (3,): where the robot leaves the gap (the last row of :attr:`poses`)."""
        x, y, th = self.pose
        s = self.steps * RAIL_STEP_M
        return np.array([x + s * math.cos(self.direction), y + s * math.sin(self.direction), th])

    @property
    def poses(self) -> np.ndarray:
        """Its poses (steps + 1, 3), every RAIL_STEP_M."""
        x, y, th = self.pose
        s = np.arange(self.steps + 1) * RAIL_STEP_M
        return np.column_stack([x + s * math.cos(self.direction), y + s * math.sin(self.direction),
                                np.full(self.steps + 1, th)])


def rail_length_m(rail: Rail) -> float:
    """Length (m) of a rail: its steps of RAIL_STEP_M."""
    return rail.length_m


def in_crop(field, robot, pose) -> bool:
    """Whether a wheel of the robot at ``pose`` is among the rows."""
    pts = field.clearance(robot).wheel_points(np.asarray([pose]))[0]
    return bool(field.rows) and bool(np.min(field.band_clearance(pts)) < IN_ROWS_M)


def rails(field, robot, pose) -> list[Rail]:
    """The runs from ``pose`` along its heading axis (both ways) out of the crop.

    Empty list: the pose is not between rows (plan from it directly). A way that hits the
    boundary or an obstacle before leaving the crop gives no rail. Each way is walked
    RAIL_CHUNK steps at a time and stops where it leaves the crop or meets an obstacle, so the
    cost grows with the rail, not with the field.
    """
    pose = np.asarray(pose, dtype=float)
    if not in_crop(field, robot, pose):
        return []
    out = []
    diag = math.hypot(*(np.subtract(field.boundary.bounds[2:], field.boundary.bounds[:2])))
    n_max = int(diag / RAIL_STEP_M) + 1
    reach = field.headland_m + 0.5 * robot.body_length_m + 1.0
    margin = int(round(RAIL_MARGIN_M / RAIL_STEP_M))
    for sign in (1.0, -1.0):
        d = pose[2] + (0.0 if sign > 0 else math.pi)
        u = np.array([math.cos(d), math.sin(d)])
        end, first_bad = None, n_max
        for k0 in range(0, n_max, RAIL_CHUNK):
            s = np.arange(k0, min(k0 + RAIL_CHUNK, n_max)) * RAIL_STEP_M
            poses = np.column_stack([pose[0] + s * u[0], pose[1] + s * u[1], np.full(len(s), pose[2])])
            ok = field.clearance(robot).pose_clear(poses)
            pts = field.clearance(robot).wheel_points(poses)
            out_of_rows = field.band_clearance(pts.reshape(-1, 2)).reshape(-1, 4).min(1) >= IN_ROWS_M
            # the headland: out of the rows and near the field's edge (a clearing around an
            # obstacle inside the crop is out of the rows too, but leads nowhere)
            in_headland = out_of_rows & (field.edge_distance(poses[:, :2]) <= reach)
            bad = np.flatnonzero(~ok)
            stop = bad[0] if bad.size else len(s)
            if end is None:
                clear = np.flatnonzero(in_headland[:stop])
                if clear.size:
                    end = k0 + clear[0] + margin
            if bad.size:
                first_bad = k0 + bad[0]
            if bad.size or (end is not None and end < k0 + len(s)):
                break
        if end is None or end >= first_bad:
            continue
        out.append(Rail(pose=(float(pose[0]), float(pose[1]), float(pose[2])), direction=d, steps=int(end)))
    return out


@dataclass(frozen=True)
class RailEnds:
    """Where the headland part of a leg starts and ends: the rails' outer ends (or the start and
    goal poses themselves where a waypoint is not between rows).

    route: index of this pair of rails in the leg; rail_a, rail_b: the rails (None: none);
    pa, pb (3,): the poses where the headland part starts and ends; ma, mb (rad): the motion
    directions there (out of A's gap, into B's gap); off_a, off_b (rad): the robot's heading
    minus its motion direction at each end (0 forwards, pi backwards).
    """

    route: int
    rail_a: Rail | None
    rail_b: Rail | None
    pa: np.ndarray
    pb: np.ndarray
    ma: float
    mb: float
    off_a: float
    off_b: float

    @classmethod
    def between(cls, route, rail_a, rail_b, start, goal) -> "RailEnds":
        pa = rail_a.end if rail_a is not None else np.asarray(start, dtype=float)
        pb = rail_b.end if rail_b is not None else np.asarray(goal, dtype=float)
        ma = rail_a.direction if rail_a is not None else pa[2]
        mb = wrap_mpi_pi(rail_b.direction + math.pi) if rail_b is not None else pb[2]
        return cls(route, rail_a, rail_b, pa, pb, ma, mb, wrap_mpi_pi(pa[2] - ma), wrap_mpi_pi(pb[2] - mb))

    @property
    def reverses(self) -> bool:
        """The robot leaves driving one way round and must arrive the other (a turn on the spot
        is needed somewhere)."""
        return abs(wrap_mpi_pi(self.off_a - self.off_b)) > 1e-6

    @property
    def gap_m(self) -> float:
        """Straight distance (m) between the two ends."""
        return float(np.hypot(*(self.pa[:2] - self.pb[:2])))

    def assemble(self, middle) -> np.ndarray:
        """The whole leg's poses (K, 3): rail A, the headland part ``middle``, rail B driven
        inwards; repeated poses dropped, headings unwrapped (fieldplan.planner.assembly)."""
        none = np.empty((0, 3))
        return assemble(self.rail_a.poses if self.rail_a is not None else none, middle,
                        self.rail_b.poses if self.rail_b is not None else none)


def rail_ends(rails_a, rails_b, start, goal, routes: int = 2, forward: bool = False) -> list[RailEnds]:
    """The ``routes`` pairs of rails of a leg whose ends are closest to each other.

    Parameters
    ----------
    rails_a, rails_b : sequence of Rail
        The rails of the start and of the goal (:func:`rails`; empty: not between rows).
    start, goal : array_like, shape (3,)
        The leg's poses.
    routes : int, optional
        How many pairs (default 2).
    forward : bool, optional
        Only the pairs driven forwards at both ends (the robot leaves along its heading and
        arrives along the goal's), when there are any.

    Returns
    -------
    list of RailEnds
    """
    pairs = [RailEnds.between(0, ra, rb, start, goal) for ra in (rails_a or [None]) for rb in (rails_b or [None])]
    if forward:
        ahead = [e for e in pairs if abs(e.off_a) < 1e-6 and abs(e.off_b) < 1e-6]
        pairs = ahead or pairs
    pairs.sort(key=lambda e: e.gap_m)
    return [RailEnds.between(k, e.rail_a, e.rail_b, start, goal) for k, e in enumerate(pairs[:routes])]
