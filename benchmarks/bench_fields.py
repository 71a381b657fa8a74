"""Footprint checks per second on the example field, against a naive per-point shapely loop.

Prints wheel-point checks per second of Clearance.wheel_clearance (target >= 1e6), of a loop of
prepared shapely ``contains`` calls on the same points, their ratio, and body checks per second.
Then the planner's callbacks from Python (Clearance.pose_checker, motion_checker: a pose, and a
motion of 9 poses) per call, bound by fieldplan.jit.bound_kernel against the same kernels
called through numba's dispatcher (functools.partial), their ratio, and that their verdicts agree.
Run: python benchmarks/bench_fields.py [N_POSES]
"""

import functools
import sys
import time
import warnings

import numpy as np
import shapely

from fieldplan import fields
from fieldplan.controller import RobotParams


def main(n: int = 250_000, naive_points: int = 20_000) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(fields.example_path("foulum"))
    robot = RobotParams.default()
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-120, 120, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    f.clearance(robot).wheel_clearance(poses[:10])
    f.clearance(robot).body_clearance(poses[:10])                      # build the indexes first
    t0 = time.perf_counter()
    f.clearance(robot).wheel_clearance(poses)
    t_fast = time.perf_counter() - t0
    rate_fast = 4 * n / t_fast
    keep_out = shapely.union_all([r.line.buffer(r.width_m / 2 + robot.wheel_width_m / 2) for r in f.rows])
    shapely.prepare(keep_out)
    pts = f.clearance(robot).wheel_points(poses[: naive_points // 4]).reshape(-1, 2)
    geoms = [shapely.Point(p) for p in pts]
    t0 = time.perf_counter()
    for g in geoms:
        keep_out.contains(g)
    t_naive = time.perf_counter() - t0
    rate_naive = len(geoms) / t_naive
    t0 = time.perf_counter()
    f.clearance(robot).body_clearance(poses)
    t_body = time.perf_counter() - t0
    print(f"field                        {f.name}: {f.area_ha:.1f} ha, {len(f.rows)} rows")
    print(f"Clearance.wheel_clearance           {rate_fast / 1e6:8.2f} M wheel points/s  (target >= 1)")
    print(f"naive shapely contains loop  {rate_naive / 1e6:8.3f} M points/s")
    print(f"ratio                        {rate_fast / rate_naive:8.1f} x")
    print(f"Field.body_clear             {n / t_body / 1e6:8.2f} M poses/s")
    callbacks(f, robot, rng)


def callbacks(f, robot, rng, n=100_000):
    """The planner's validity callbacks, a call at a time, bound two ways."""
    from fieldplan.fields import footprint
    from fieldplan.fields.clearance import MOTION_QUEUE_ROWS
    cl = f.clearance(robot)
    (x0, y0), (x1, y1) = f.waypoints[0].xy, f.waypoints[1].xy
    starts = [tuple(p) for p in np.column_stack([rng.uniform(min(x0, x1), max(x0, x1), n),
                                                 rng.uniform(min(y0, y1), max(y0, y1), n),
                                                 rng.uniform(-np.pi, np.pi, n)]).tolist()]
    ends = [(x + 0.3, y + 0.2, th + 0.1) for x, y, th in starts]
    queue = np.empty((MOTION_QUEUE_ROWS, 2), dtype=np.int64)
    ways = {"pose": (cl.pose_checker(), functools.partial(footprint.pose_clear_given, *cl.inputs),
                     lambda check: [check(*p) for p in starts]),
            "motion of 9 poses": (cl.motion_checker(),
                                  functools.partial(footprint.motion_clear_given, *cl.inputs, queue),
                                  lambda check: [check(a, b, 9) for a, b in zip(starts, ends)])}
    for name, (bound, dispatched, run) in ways.items():
        run(dispatched)
        times = {}
        for label, check in (("bound", bound), ("dispatched", dispatched)) * 3:
            t0 = time.perf_counter()
            verdicts = run(check)
            times[label] = min(times.get(label, np.inf), (time.perf_counter() - t0) / n)
            times[label + " verdicts"] = verdicts
        agree = times["bound verdicts"] == times["dispatched verdicts"]
        print(f"{name + ' check from Python':36s} bound {times['bound'] * 1e6:5.2f} us, through numba's "
              f"dispatcher {times['dispatched'] * 1e6:5.2f} us a call ({times['bound'] / times['dispatched']:.2f}x; "
              f"{sum(times['bound verdicts'])}/{n} clear, verdicts {'the same' if agree else 'DIFFER'})")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
