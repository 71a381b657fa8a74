"""Where one robot fits on one field: the footprint queries bound to a robot
(:class:`Clearance`, from :meth:`fieldplan.fields.Field.clearance`).

A robot is anything with ``wheel_xy`` (4, 2), ``wheel_width_m``, ``body_length_m`` and
``body_width_m`` (:class:`fieldplan.controller.RobotParams` fits; fields/ itself knows no
robot model). Poses are (N, 3) = (x, y, theta), local metres and rad. The wheels' contact
patches keep the field's clearance margin from the crop bands, the body (covered by discs)
the margin from the edge of free ground. The queries run the compiled kernels of
:mod:`fieldplan.fields.footprint` with the field's indexes and the robot's footprint packed
once, here.
"""

from __future__ import annotations

import numpy as np

from fieldplan.jit import bound_kernel

from . import footprint
from .field import FieldError
from .indexes import NO_SEGS, NO_TABLE, kernel_params

#: Rows of a motion checker's queue of intervals (:meth:`Clearance.motion_checker`): a motion of
#: up to this many poses less one is checked coarse to fine (64 KiB).
MOTION_QUEUE_ROWS = 4096
#: Empty inputs of the compiled queries: no wheels or no body discs to check.
_NO_WHEELS = np.zeros((0, 2))
_NO_DISCS = np.zeros(0)


def body_disc_offsets(robot):
    """Offsets (D,) m along the body axis of discs covering the body rectangle, and their
    radius: D = ceil(length / width) discs of equal length.

    Parameters
    ----------
    robot : RobotParams
        The body's size.

    Returns
    -------
    offsets : numpy.ndarray, shape (D,)
        m from the reference point.
    radius : float
        m.
    """
    n = max(1, int(np.ceil(robot.body_length_m / robot.body_width_m)))
    seg = robot.body_length_m / n
    offs = (np.arange(n) + 0.5) * seg - robot.body_length_m / 2.0
    return offs, float(np.hypot(seg / 2.0, robot.body_width_m / 2.0))


def footprint_key(robot) -> tuple:
    """What of a robot its clearance depends on (its body, wheel width and wheel positions).

    Parameters
    ----------
    robot : RobotParams
        The robot.

    Returns
    -------
    tuple
    """
    return (robot.body_length_m, robot.body_width_m, robot.wheel_width_m, robot.wheel_xy.tobytes())


class Clearance:
    """The footprint queries of one robot on one field.

    Parameters
    ----------
    field : Field
        The field (its row index and free-ground raster are built on first use).
    robot : RobotParams
        The footprint.

    Examples
    --------
    >>> from fieldplan import RobotParams, example_path, load_field
    >>> field = load_field(example_path("small"))
    >>> cl = field.clearance(RobotParams.default())
    >>> w = field.waypoints[0]
    >>> bool(cl.pose_clear([[w.xy[0], w.xy[1], w.heading_rad]])[0])
    True
    >>> bool(cl.clear_at(w.xy[0], w.xy[1], w.heading_rad + 0.5))     # across the rows
    False
    """

    def __init__(self, field, robot):
        offsets, radius = body_disc_offsets(robot)
        rows, raster = field.row_index, field.free_ground_raster
        table, segs = (rows.table, rows.segs) if rows is not None else (NO_TABLE, NO_SEGS)
        self.margin_m = field.clearance_m
        self.half_wheel_m = robot.wheel_width_m / 2.0
        self.wheel_xy = np.ascontiguousarray(robot.wheel_xy, dtype=float)
        #: The compiled queries' inputs after their own arguments: wheel positions, body disc
        #: offsets, the row index (table, segments), the raster, packed scalars, and the
        #: wheel-centre and body margins.
        self.inputs = (self.wheel_xy, offsets, table, segs, raster.values, kernel_params(rows, raster, radius),
                       self.margin_m + self.half_wheel_m, self.margin_m)
        self._checkers = {}                          # the bound queries, made on first use

    def wheel_points(self, poses) -> np.ndarray:
        """Wheel centres of poses.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).

        Returns
        -------
        numpy.ndarray, shape (N, 4, 2)
            Local metres.
        """
        q = _poses(poses)
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        wx, wy = self.wheel_xy[:, 0], self.wheel_xy[:, 1]
        return np.stack([q[:, 0:1] + c[:, None] * wx - s[:, None] * wy,
                         q[:, 1:2] + s[:, None] * wx + c[:, None] * wy], -1)

    def footprint(self, poses, wheels: bool = True, body: bool = True):
        """Wheel and body clearances of poses, in one compiled pass.

        The wheel clearance is the least distance between a wheel's contact patch (a disc of
        the wheel width around its centre, since wheels steer) and a crop band (negative on a
        band; inf without rows); the body clearance the distance from the body to the edge of
        free ground (boundary, holes, obstacles; negative when it sticks out), conservative:
        the body is covered by discs and the signed-distance raster is lowered by its cell
        diagonal.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).
        wheels, body : bool, optional
            Which parts to compute (a part not asked for is inf).

        Returns
        -------
        wheel, body : numpy.ndarray, shape (N,)
            Clearances in m.
        """
        q = np.ascontiguousarray(_poses(poses))
        wheel_xy, offsets, table, segs, sdf, prm, _, _ = self.inputs
        out = np.empty((q.shape[0], 2))
        footprint.pose_clearance(q, wheel_xy if wheels else _NO_WHEELS, offsets if body else _NO_DISCS,
                                 table, segs, sdf, prm, out)
        return out[:, 0] - self.half_wheel_m, out[:, 1]

    def wheel_clearance(self, poses) -> np.ndarray:
        """Least distance between a wheel's contact patch and a crop band, negative on a band
        (see :meth:`footprint`).

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).

        Returns
        -------
        numpy.ndarray, shape (N,)
            Distance in m.
        """
        return self.footprint(poses, body=False)[0]

    def body_clearance(self, poses) -> np.ndarray:
        """Distance from the body to the edge of free ground, negative when it sticks out
        (see :meth:`footprint`).

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).

        Returns
        -------
        numpy.ndarray, shape (N,)
            Distance in m.
        """
        return self.footprint(poses, wheels=False)[1]

    def pose_clear(self, poses) -> np.ndarray:
        """Whether the robot can stand at the poses: no wheel's contact patch within the margin
        of a crop band, the body within free ground by the margin.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
        """
        wheel, body = self.footprint(poses)
        return (wheel >= self.margin_m) & (body >= self.margin_m)

    def all_clear(self, poses) -> bool:
        """Whether :meth:`pose_clear` holds for every pose; stops at the first that is not.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            x, y (m), theta (rad).

        Returns
        -------
        bool
        """
        return footprint.all_clear(np.ascontiguousarray(_poses(poses)), *self.inputs)

    def clear_at(self, x: float, y: float, theta: float) -> bool:
        """:meth:`pose_clear` of one pose given as three numbers, without the array checks.

        Parameters
        ----------
        x, y : float
            Local metres.
        theta : float
            Heading, rad.

        Returns
        -------
        bool
        """
        return footprint.pose_clear(float(x), float(y), float(theta), *self.inputs)

    def motion_clear(self, start, end, n: int) -> bool:
        """Whether the n poses start + f (end - start), f = 0 .. 1 evenly, are all clear;
        stops at the first pose that is not, checking coarse to fine.

        Parameters
        ----------
        start, end : array_like, shape (3,)
            Poses x, y (m), theta (rad).
        n : int
            Number of poses.

        Returns
        -------
        bool
        """
        return footprint.motion_clear(np.asarray(start, dtype=float), np.asarray(end, dtype=float),
                                      int(n), *self.inputs)

    def bind(self, query):
        """A compiled query of fieldplan.fields.footprint's form, ``query(a, b, c, *inputs)``,
        with this clearance's inputs bound once after its own three arguments: for a sampling
        planner's validity callback, called hundreds of thousands of times.

        Parameters
        ----------
        query : callable
            The compiled query (:func:`fieldplan.fields.footprint.pose_clear`,
            :func:`~fieldplan.fields.footprint.motion_clear`, or a compiled query elsewhere
            that calls them).

        Returns
        -------
        callable
            ``check(a, b, c)``: ``query(a, b, c, *inputs)``.
        """
        w, o, t, sg, sdf, prm, wm, bm = self.inputs

        def check(a, b, c):
            return query(a, b, c, w, o, t, sg, sdf, prm, wm, bm)
        return check

    def pose_checker(self):
        """A fast :meth:`clear_at`: ``check(x, y, theta) -> bool`` (numbers), the compiled query
        with this clearance's inputs bound (:func:`fieldplan.jit.bound_kernel`: no Python call
        between, and no search by the arguments' types); bound once for this clearance (each
        search of a leg asks for it).

        Returns
        -------
        callable
        """
        return self._bound("pose", footprint.pose_clear_given, (0.0, 0.0, 0.0))

    def motion_checker(self):
        """A fast :meth:`motion_clear`: ``check(start, end, n) -> bool`` with start, end poses
        (tuples of 3 numbers) and n an int (bound as :meth:`pose_checker`, with a queue of
        MOTION_QUEUE_ROWS intervals of its own: a longer motion is checked pose after pose; the
        queue is scratch space, so one checker serves every caller in turn).

        Returns
        -------
        callable
        """
        pose = (0.0, 0.0, 0.0)
        return self._bound("motion", footprint.motion_clear_given, (pose, pose, 2), queue=True)

    def edge_checker(self, resolution_m: float):
        """A search's edge check in one compiled call: ``check(x0, y0, t0, x1, y1, t1) -> int``,
        the edge from pose 0 to pose 1 as OMPL's SE2 space interpolates it (the heading the
        shorter way round) checked every ``resolution_m`` (n poses, at least 2): n when it is
        clear, -n when not (:func:`fieldplan.fields.footprint.edge_clear_given`; bound as
        :meth:`motion_checker`, with a queue of its own). A sampling search calls it for every
        edge it tries: the heading's wrap and the count of poses are computed in the call.

        Parameters
        ----------
        resolution_m : float
            Largest distance between the poses checked, m.

        Returns
        -------
        callable

        Examples
        --------
        >>> from fieldplan import fields
        >>> from fieldplan.controller import RobotParams
        >>> f = fields.load_field(fields.example_path("small"))
        >>> check = f.clearance(RobotParams.default()).edge_checker(0.05)
        >>> x, y = f.waypoints[0].xy
        >>> h = f.waypoints[0].heading_rad
        >>> check(x, y, h, x + 0.52 * np.cos(h), y + 0.52 * np.sin(h), h)     # along its gap: 12 poses
        12
        """
        r = float(resolution_m)
        return self._bound(("edge", r), footprint.edge_clear_given, (0.0,) * 6, r, queue=True)

    def _bound(self, key, kernel, sample, *extra, queue=False):
        """``kernel`` with this clearance's inputs bound (then, with ``queue``, a queue of
        MOTION_QUEUE_ROWS intervals of its own, then ``extra``; :func:`fieldplan.jit.bound_kernel`
        for free arguments like ``sample``), made once for each ``key``."""
        if key not in self._checkers:
            own = (np.empty((MOTION_QUEUE_ROWS, 2), dtype=np.int64),) if queue else ()
            self._checkers[key] = bound_kernel(kernel, (*self.inputs, *own, *extra), sample)
        return self._checkers[key]


def _poses(poses) -> np.ndarray:
    a = np.asarray(poses, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 3 or not np.all(np.isfinite(a)):
        raise FieldError(f"poses: expected finite shape (N, 3) (x, y, theta), got {np.shape(poses)}")
    return a
