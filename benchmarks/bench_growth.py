"""Growth: planning time per leg on a 50 ha field with 10, 25, 50 and 100 waypoints.

The field is generated here: 1,000 x 500 m near Foulum with a notch in one side, crop rows
0.5 m apart (0.15 m bands) North-South, a pond (polygon) and a pylon (point with a radius), a
6 m headland; 100 waypoints in crop gaps drawn with a fixed seed, heading along the rows; the
first N of them are planned in an optimised order (as `fieldplan plan --optimize-order`), with
the default configuration and one worker per core. Prints, for each N, the planning time, the
time per leg, legs planned and the memory peak (this process and its workers), then the ratio of
the per-leg time at 100 waypoints to that at 10 (target <= 1.5) and the 100-waypoint time
(target <= 90 s).
With --square HA: a square field of HA hectares given by its boundary alone (near Foulum),
rows generated 0.75 m apart and N waypoints spread evenly over it (``fieldplan plan
square.geojson --row-spacing 0.75 --waypoints count:N``), planned in the order generated; for
each N the time, the time per leg and per planned kilometre, and the peak memory of the main
process and its workers together measured as unique pages (the sum of Private_Clean and
Private_Dirty over /proc/PID/smaps_rollup, sampled every 0.2 s), against the 2 GB target.
Run: python benchmarks/bench_growth.py [N ...] [--square HA] [--profile]
(--profile writes bench_growth.prof of the largest N's plan_survey, for python -m pstats)
"""

from __future__ import annotations

import cProfile
import dataclasses
import math
import os
import resource
import sys
import threading
import time
import warnings

import numpy as np
import shapely
from pyproj import Transformer

SPACING, WIDTH, HEADLAND = 0.5, 0.15, 6.0


def make_field(n_waypoints=100, seed=3):
    """The 50 ha field as a GeoJSON dict (WGS84, true bearings)."""
    to_utm = Transformer.from_crs(4326, 32632, always_xy=True)
    to_ll = Transformer.from_crs(32632, 4326, always_xy=True)
    e0, n0 = (round(v) for v in to_utm.transform(9.57, 56.49))
    shell = shapely.Polygon([(0, 0), (1000, 0), (1000, 500), (560, 500), (520, 420), (480, 500),
                             (0, 500)])
    pond = shapely.Point(300, 250).buffer(18).simplify(0.5)
    pylon_c, pylon_r = (700.0, 150.0), 2.0
    inner = shell.buffer(-HEADLAND).difference(pond.buffer(HEADLAND)).difference(
        shapely.Point(pylon_c).buffer(pylon_r + HEADLAND))
    xs = np.arange(SPACING / 2, 1000, SPACING)
    rows = []
    for x in xs:
        ln = shapely.LineString([(x, -10), (x, 510)]).intersection(inner)
        rows += [np.asarray(p.coords) for p in shapely.get_parts(ln)
                 if p.geom_type == "LineString" and p.length > 0.5]

    def ll(xy):
        a = np.asarray(xy, dtype=float)
        lon, lat = to_ll.transform(a[:, 0] + e0, a[:, 1] + n0)
        return np.column_stack([lon, lat]).round(10).tolist()

    def true_north_bearing(x, y):
        """True bearing (degrees) of grid North at a local point."""
        lon, lat = to_ll.transform(x + e0, y + n0)
        a, b = to_utm.transform(lon, lat), to_utm.transform(lon, lat + 1e-6)
        return -math.degrees(math.atan2(b[0] - a[0], b[1] - a[1]))

    rng = np.random.default_rng(seed)
    wps = []
    safe = inner.buffer(-4.0)
    while len(wps) < n_waypoints:
        x = float(rng.choice(np.arange(SPACING, 1000, SPACING)))     # a gap between two rows
        y = float(rng.uniform(0, 500))
        if safe.contains(shapely.Point(x, y)) and all(math.hypot(x - a, y - b) > 10 for a, b, _ in wps):
            wps.append((x, y, true_north_bearing(x, y) + (180.0 if rng.random() < 0.5 else 0.0)))
    feats = [{"type": "Feature", "properties": {"role": "boundary", "name": "growth50",
                                                 "headland_m": HEADLAND, "row_width_m": WIDTH},
              "geometry": {"type": "Polygon", "coordinates": [ll(shell.exterior.coords)]}},
             {"type": "Feature", "properties": {"role": "obstacle", "name": "pond"},
              "geometry": {"type": "Polygon", "coordinates": [ll(pond.exterior.coords)]}},
             {"type": "Feature", "properties": {"role": "obstacle", "name": "pylon", "radius": pylon_r},
              "geometry": {"type": "Point", "coordinates": ll([pylon_c])[0]}}]
    feats += [{"type": "Feature", "properties": {"role": "row", "width": WIDTH},
               "geometry": {"type": "LineString", "coordinates": ll(r)}} for r in rows]
    feats += [{"type": "Feature", "properties": {"role": "waypoint", "id": f"S{i:03d}", "heading_deg": h % 360.0},
               "geometry": {"type": "Point", "coordinates": ll([(x, y)])[0]}} for i, (x, y, h) in enumerate(wps)]
    return {"type": "FeatureCollection", "features": feats}, shell.area / 1e4, len(rows)


def peak_mb():
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return own / 1024.0, kids / 1024.0


def _unique_kb(pid: int) -> int:
    """Unique pages of a process, kB (0 when it is gone)."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as fh:
            return sum(int(line.split()[1]) for line in fh
                       if line.startswith(("Private_Clean:", "Private_Dirty:")))
    except (OSError, ValueError, IndexError):
        return 0


def _tree(pid: int) -> list:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for tid in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{tid}/children") as fh:
                    todo += [int(c) for c in fh.read().split()]
        except OSError:
            pass
    return out


class UniquePeak:
    """The largest sum of unique pages of this process and its descendants while it runs, MB."""

    def __init__(self, every_s=0.2):
        self.every_s, self.peak_kb, self._stop = every_s, 0, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.peak_kb = max(self.peak_kb, sum(_unique_kb(p) for p in _tree(os.getpid())))
            self._stop.wait(self.every_s)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    @property
    def mb(self) -> float:
        return self.peak_kb / 1024.0


def square(area_ha: float, n: int, robot):
    """A square field of area_ha given by its boundary, completed with rows 0.75 m apart and n
    waypoints spread evenly (as --row-spacing 0.75 --waypoints count:n)."""
    from fieldplan import fields
    to_utm = Transformer.from_crs(4326, 32632, always_xy=True)
    to_ll = Transformer.from_crs(32632, 4326, always_xy=True)
    e0, n0 = to_utm.transform(9.57, 56.49)
    side = math.sqrt(area_ha * 1e4)
    xy = np.array([(0, 0), (side, 0), (side, side), (0, side), (0, 0)]) + (e0, n0)
    lon, lat = to_ll.transform(xy[:, 0], xy[:, 1])
    bare = fields.load_field({"type": "Polygon", "coordinates": [np.column_stack([lon, lat]).tolist()]})
    return fields.complete_field(bare, robot, row_spacing_m=0.75, waypoints=f"count:{n}").field


def main_square(area_ha, counts, profile=False):
    warnings.simplefilter("ignore")
    from fieldplan import controller
    from fieldplan import planner
    robot = controller.RobotParams.default()
    config = planner.PlanConfig()
    print(f"a {area_ha:g} ha square given by its boundary, rows 0.75 m apart, N waypoints spread evenly; "
          f"{os.cpu_count()} workers")
    print()
    print("| waypoints | legs | planned | planned km | planning time (s) | per leg (s) | per planned km (s) | "
          "peak memory, unique pages (MB, main + workers) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    per_km = {}
    for n in counts:
        f = square(area_ha, n, robot)
        prof = cProfile.Profile() if profile and n == max(counts) else None
        with UniquePeak() as mem:
            t0 = time.perf_counter()
            if prof:
                prof.enable()
            plan = planner.plan_survey(f, robot, config)
            if prof:
                prof.disable()
            dt = time.perf_counter() - t0
        if prof:
            prof.dump_stats("bench_growth.prof")
        km = plan.total_length_m / 1000.0
        per_km[n] = dt / km if km > 0 else float("nan")
        print(f"| {n} | {len(plan.legs)} | {sum(l.success for l in plan.legs)} | {km:.1f} | {dt:.1f} | "
              f"{dt / len(plan.legs):.2f} | {per_km[n]:.1f} | {mem.mb:.0f} |", flush=True)
        del plan
    lo, hi = min(counts), max(counts)
    print()
    print(f"time per planned km, {hi} / {lo} waypoints: {per_km[hi] / per_km[lo]:.2f} (target: flat)")


def main(counts=(10, 25, 50, 100)):
    warnings.simplefilter("ignore")
    from fieldplan import controller
    from fieldplan import fields
    from fieldplan import planner
    data, area, nrows = make_field(max(counts))
    t0 = time.perf_counter()
    f = fields.load_field(data)
    f.band_clearance(np.zeros((1, 2)))                        # build the row index
    t_load = time.perf_counter() - t0
    robot = controller.RobotParams.default()
    config = planner.PlanConfig(optimize_order=True)
    print(f"field: {area:.1f} ha, {nrows} rows, 2 obstacles; loaded and indexed in {t_load:.1f} s")
    print()
    print("| waypoints | legs | planned | planning time (s) | per leg (s) | memory peak (MB, main / largest worker) |")
    print("| --- | --- | --- | --- | --- | --- |")
    per_leg = {}
    total = {}
    for n in counts:
        sub = dataclasses.replace(f, waypoints=f.waypoints[:n], _cache={})   # its indexes built anew
        t0 = time.perf_counter()
        plan = planner.plan_survey(sub, robot, config)
        dt = time.perf_counter() - t0
        legs = len(plan.legs)
        per_leg[n], total[n] = dt / legs, dt
        own, kids = peak_mb()
        print(f"| {n} | {legs} | {sum(l.success for l in plan.legs)} | {dt:.1f} | {dt / legs:.2f} | "
              f"{own:.0f} / {kids:.0f} |", flush=True)
    lo, hi = min(counts), max(counts)
    print()
    print(f"per-leg time {hi} / {lo} waypoints: {per_leg[hi] / per_leg[lo]:.2f} (target <= 1.5); "
          f"{hi} waypoints planned in {total[hi]:.0f} s (target <= 90 s)")


if __name__ == "__main__":
    args = sys.argv[1:]
    prof = "--profile" in args
    args = [a for a in args if a != "--profile"]
    if "--square" in args:
        i = args.index("--square")
        ha = float(args[i + 1])
        del args[i:i + 2]
        main_square(ha, tuple(int(a) for a in args) or (10, 100, 1000), prof)
    else:
        main(tuple(int(a) for a in args) or (10, 25, 50, 100))
