"""The order of a survey's waypoints: a short tour over rail distances (the cheap cost of a
leg: along one gap to the headland, across, along the other gap).
"""

from __future__ import annotations

import math

import numpy as np

from .rails import rail_length_m, rails


def waypoint_pose(w) -> np.ndarray:
    """The pose of a waypoint; a free heading takes 0 (East).

    Parameters
    ----------
    w : Waypoint
        The waypoint.

    Returns
    -------
    numpy.ndarray, shape (3,)
        x, y (m), theta (rad).
    """
    return np.array([w.xy[0], w.xy[1], 0.0 if w.heading_rad is None else w.heading_rad])



def rail_distance(field, robot, a, b, rails_a=None, rails_b=None) -> float:
    """Cheap leg cost: along A's gap to the headland, across, along B's gap (m); the rails of
    A and B may be given (as fieldplan.planner.rails.rails finds them) when they are known."""
    pa, pb = waypoint_pose(a), waypoint_pose(b)
    ra = rails(field, robot, pa) if rails_a is None else rails_a
    rb = rails(field, robot, pb) if rails_b is None else rails_b
    if not ra or not rb:
        return float(np.hypot(*(pa[:2] - pb[:2])))
    best = math.inf
    for x in ra:
        for y in rb:
            best = min(best, rail_length_m(x) + rail_length_m(y) +
                       float(np.hypot(*(x.end[:2] - y.end[:2]))))
    if abs(pa[0] - pb[0]) < 0.05 and abs(pa[1] - pb[1]) > 0:       # same gap, straight run
        best = min(best, float(np.hypot(*(pa[:2] - pb[:2]))))
    return best


def order_waypoints(field, robot, wps, closed: bool = False):
    """A driving order of waypoints: nearest-neighbour tour from the first, improved by 2-opt, on
    rail distances.

    Parameters
    ----------
    field : Field
        The field.
    robot : RobotParams
        The robot.
    wps : sequence of Waypoint
        The waypoints; the first stays first.
    closed : bool, optional
        The tour ends back at the first (its return leg counts).

    Returns
    -------
    list of Waypoint
        The waypoints in driving order.
    """
    n = len(wps)
    found = [rails(field, robot, waypoint_pose(w)) for w in wps]       # each waypoint's once
    cost = np.array([[0.0 if i == j else rail_distance(field, robot, wps[i], wps[j], found[i], found[j])
                      for j in range(n)] for i in range(n)])
    order = [0]
    left = set(range(1, n))
    while left:
        nxt = min(left, key=lambda j: cost[order[-1], j])
        order.append(nxt)
        left.remove(nxt)
    improved = True
    while improved:
        improved = False
        for i in range(1, n - 1):
            for j in range(i + 1, n):
                a, b = order[i - 1], order[i]
                c = order[j]
                d = order[j + 1] if j + 1 < n else (order[0] if closed else None)
                old = cost[a, b] + (cost[c, d] if d is not None else 0.0)
                new = cost[a, c] + (cost[b, d] if d is not None else 0.0)
                if new < old - 1e-9:
                    order[i:j + 1] = order[i:j + 1][::-1]
                    improved = True
    return [wps[i] for i in order]
