"""Growth: planning time per leg on a 50 ha field with 10, 25, 50 and 100 waypoints.

The field is generated here: 1,000 x 500 m near Foulum with a notch in one side, crop rows
0.5 m apart (0.15 m bands) North-South, a pond (polygon) and a pylon (point with a radius), a
6 m headland; 100 waypoints in crop gaps drawn with a fixed seed, heading along the rows; the
first N of them are planned in an optimised order (as `fieldplan plan --optimize-order`), with
the default configuration and one worker per core. Prints, for each N, the planning time, the
time per leg, legs planned and the memory peak (this process and its workers), then the ratio of
the per-leg time at 100 waypoints to that at 10 (target <= 1.5) and the 100-waypoint time
(target <= 90 s).
Run: python benchmarks/bench_growth.py [N ...]
"""

from __future__ import annotations

import dataclasses
import math
import resource
import sys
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
    main(tuple(int(a) for a in sys.argv[1:]) or (10, 25, 50, 100))
