"""Soak run: N random plausible fields planned and every trajectory verified independently.

Each field is drawn from its own seed: a concave boundary of 0.5-2 ha somewhere on Earth
(latitudes within +-60 degrees, longitudes anywhere, the 180th meridian included), crop rows
0.5 m apart at a random angle, a pond (polygon) and a pylon (point with a radius), 3 waypoints
in crop gaps heading along the rows, written as GeoJSON in WGS84 with true bearings. fieldplan
plans it (library, seed 0). The check uses none of fields/: the GeoJSON as written, projected
with pyproj into the plan's UTM zone, shapely for the geometry, and the trajectory sampled every
2 ms (the legs planned with fieldplan.planner.plan_leg, which plans each leg as plan_survey does):

- wheels: no wheel contact patch (a disc of the wheel width) on a crop band, wheel centres and
  the body rectangle inside the boundary, the body off the obstacles;
- limits: speed, wheel spin, steering rate (differences of the wheel angles), both body
  acceleration components (second differences of the positions);
- ends: each leg starts and ends at its waypoints' positions and true headings;
- kappa: on every accepted timed trajectory (the chosen one and the others) the largest kappa
  above the engagement speed (sampled every 2 ms, and just before each control instant of each
  piece, where a controller that chooses its steering pair may leave one whose kappa is then
  at its largest) is within the limit, and the reported max kappa equals it to 1 %;
- reproducibility: every REPLAN-th field planned twice gives the same trajectories.

With --heading-scatter DEG each waypoint's heading is written off its row by a normal draw of
DEG degrees (clipped at 3 DEG), as a person with a GNSS receiver measures it: fieldplan drives
each along its row (the ends are checked against the row's heading) and notes how far it was off.

Prints the counts and every violation with its field seed; exit 1 if there was one.
Run: python benchmarks/soak_random_fields.py N [--workers W] [--first SEED] [--budget S]
[--heading-scatter DEG] [--steering-pair paper|best] (the controller the plans are for; with "best" the crab family is
searched too, and the legs that use it are counted)
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import shapely
from pyproj import Transformer

#: Tolerances of the checks: limits (relative, over the planner's own 1e-3 re-verification),
#: poses at the ends (m, rad).
LIMIT_TOL = 1.005
END_M, END_RAD = 0.02, 0.01
SPACING, WIDTH, HEADLAND = 0.5, 0.15, 6.0
SAMPLE_DT = 0.002
REPLAN = 10
#: The reported max kappa and the sampled one agree to this (relative).
KAPPA_TOL = 0.01


def engaged_kappa(traj, v_engage):
    """The largest kappa above the engagement speed along a timed trajectory: sampled every
    SAMPLE_DT and 0.1 us before every control instant k CONTROL_PERIOD_S of each of its timed
    pieces (counted from the piece's start, where its pair choice starts); -inf if never
    engaged."""
    from fieldplan.controller import CONTROL_PERIOD_S
    t = [np.arange(0.0, traj.duration_s, SAMPLE_DT)]
    parts, starts = getattr(traj, "parts", [traj]), getattr(traj, "starts", [0.0])
    for part, t0 in zip(parts, starts):
        t.append(t0 + np.arange(1, int(part.duration_s / CONTROL_PERIOD_S) + 1) * CONTROL_PERIOD_S - 1e-7)
    smp = traj.sample(np.concatenate(t))
    engaged = smp["v"] > v_engage
    return float(smp["kappa"][engaged].max()) if engaged.any() else -math.inf


def utm_of(lon, lat):
    lon0 = math.degrees(math.atan2(np.mean(np.sin(np.radians(lon))), np.mean(np.cos(np.radians(lon)))))
    zone = int((lon0 + 180.0) // 6.0) % 60 + 1
    return (32600 if np.mean(lat) >= 0 else 32700) + zone


def grid_north(tr, lon, lat):
    """Grid heading (rad, CCW from grid East) of true North at (lon, lat): a projected step."""
    e0, n0 = tr.transform(lon, lat)
    e1, n1 = tr.transform(lon, lat + 1e-6)
    return math.atan2(n1 - n0, e1 - e0)


def draw_field(seed, scatter_deg=0.0):
    """(GeoJSON dict, facts) of one random field; its waypoints' headings scattered off their
    rows by a normal draw of ``scatter_deg`` degrees (clipped at 3 scatter_deg), drawn apart
    so that the field is the same whatever the scatter."""
    rng = np.random.default_rng(seed)
    scatter = np.random.default_rng([seed, 2])
    lon0, lat0 = float(rng.uniform(-180, 180)), float(rng.uniform(-60, 60))
    epsg = utm_of(np.array([lon0]), np.array([lat0]))
    to_utm = Transformer.from_crs(4326, epsg, always_xy=True)
    to_ll = Transformer.from_crs(epsg, 4326, always_xy=True)
    e0, n0 = to_utm.transform(lon0, lat0)
    n = int(rng.integers(6, 11))
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = rng.uniform(45, 80, n)
    rad[rng.integers(n)] *= 0.55                                  # a notch: concave
    shell = shapely.Polygon(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])).buffer(0)
    pond_c = rng.uniform(-15, 15, 2)
    pond = shapely.Point(pond_c).buffer(float(rng.uniform(3, 6))).simplify(0.3)
    pylon_c = rng.uniform(-25, 25, 2)
    pylon_r = float(rng.uniform(1, 2.5))
    row_bearing = float(rng.uniform(0, 180))                      # true bearing at the centre
    g = grid_north(to_utm, lon0, lat0) - math.radians(row_bearing)
    u = np.array([math.cos(g), math.sin(g)])
    nrm = np.array([-u[1], u[0]])
    inner = shell.buffer(-HEADLAND).difference(pond.buffer(HEADLAND)).difference(
        shapely.Point(pylon_c).buffer(pylon_r + HEADLAND))
    k = np.arange(-180, 181)
    rows = []
    for off in (k + 0.5) * SPACING:
        ln = shapely.LineString([off * nrm - 200 * u, off * nrm + 200 * u]).intersection(inner)
        for part in shapely.get_parts(ln):
            if part.geom_type == "LineString" and part.length > 0.5:
                rows.append(np.asarray(part.coords))
    # waypoints: gap centres (k * spacing from the centre line) well inside the crop
    wps = []
    for _ in range(200):
        if len(wps) == 3:
            break
        p = rng.uniform(-50, 50, 2)
        kk = round(float(p @ nrm) / SPACING)
        q = kk * SPACING * nrm + float(p @ u) * u
        if inner.buffer(-3.0).contains(shapely.Point(q)) and all(np.hypot(*(q - w)) > 8 for w, _ in wps):
            wps.append((q, row_bearing + (180.0 if rng.random() < 0.5 else 0.0)))
    if len(wps) < 2:
        return None, None

    def ll(xy):
        lon, lat = to_ll.transform(np.asarray(xy)[:, 0] + e0, np.asarray(xy)[:, 1] + n0)
        return np.column_stack([lon, lat]).round(10).tolist()

    feats = [{"type": "Feature", "properties": {"role": "boundary", "headland_m": HEADLAND, "row_width_m": WIDTH},
              "geometry": {"type": "Polygon", "coordinates": [ll(np.asarray(shell.exterior.coords))]}},
             {"type": "Feature", "properties": {"role": "obstacle", "name": "pond"},
              "geometry": {"type": "Polygon", "coordinates": [ll(np.asarray(pond.exterior.coords))]}},
             {"type": "Feature", "properties": {"role": "obstacle", "name": "pylon", "radius": pylon_r},
              "geometry": {"type": "Point", "coordinates": ll([pylon_c])[0]}}]
    feats += [{"type": "Feature", "properties": {"role": "row", "width": WIDTH},
               "geometry": {"type": "LineString", "coordinates": ll(r)}} for r in rows]
    along = {}
    for i, (q, bearing) in enumerate(wps):
        lon, lat = ll([q])[0]
        true = bearing % 360.0
        along[f"W{i}"] = true
        off = float(np.clip(scatter.normal(0.0, scatter_deg), -3 * scatter_deg, 3 * scatter_deg)) if scatter_deg else 0.0
        feats.append({"type": "Feature", "properties": {"role": "waypoint", "id": f"W{i}",
                                                        "heading_deg": (true + off) % 360.0},
                      "geometry": {"type": "Point", "coordinates": [lon, lat]}})
    return {"type": "FeatureCollection", "features": feats}, {"seed": seed, "lon": lon0, "lat": lat0,
                                                              "along_deg": along}


def geometry_in(data, epsg, along_deg=None):
    """Boundary, obstacles, crop bands and waypoints of the GeoJSON in EPSG metres (a waypoint's
    heading the one of ``along_deg``, its row's true bearing, when given)."""
    tr = Transformer.from_crs(4326, epsg, always_xy=True)

    def xy(coords):
        a = np.asarray(coords, dtype=float).reshape(-1, 2)
        e, n = tr.transform(a[:, 0], a[:, 1])
        return np.column_stack([e, n])
    boundary, obstacles, bands, wps = None, [], [], {}
    for ft in data["features"]:
        p, g = ft["properties"], ft["geometry"]
        if p["role"] == "boundary":
            boundary = shapely.Polygon(xy(g["coordinates"][0]))
        elif p["role"] == "obstacle":
            obstacles.append(shapely.Point(xy(g["coordinates"])[0]).buffer(p["radius"])
                             if g["type"] == "Point" else shapely.Polygon(xy(g["coordinates"][0])))
        elif p["role"] == "row":
            bands.append(shapely.LineString(xy(g["coordinates"])).buffer(p["width"] / 2, cap_style="flat"))
        elif p["role"] == "waypoint":
            lon, lat = g["coordinates"]
            bearing = p["heading_deg"] if along_deg is None else along_deg[p["id"]]
            head = grid_north(tr, lon, lat) - math.radians(bearing)
            wps[p["id"]] = (xy([g["coordinates"]])[0], head)
    return boundary, shapely.union_all(obstacles), shapely.union_all(bands), wps


def verify(data, plan, robot, along_deg=None):
    """Violations (list of str) of the plan's trajectories against the GeoJSON (the waypoints'
    headings along their rows, ``along_deg``, when given)."""
    epsg = plan.field.epsg
    boundary, obst, bands, wps = geometry_in(data, epsg, along_deg)
    for g in (boundary, obst, bands):
        shapely.prepare(g)
    e0, n0 = plan.field.origin_utm
    out, samples, kappas = [], 0, []
    v_max = min(robot.max_speed_m_s, plan.config.cruise_speed_m_s)
    lim_a = robot.max_accel_m_s2 / math.sqrt(2)
    for leg in plan.legs:
        tag = f"leg {leg.index} {leg.from_id}->{leg.to_id}"
        if leg.trajectory is None:
            continue
        tr = leg.trajectory
        t = np.arange(0.0, tr.duration_s + SAMPLE_DT / 2, SAMPLE_DT)
        smp = tr.sample(t)
        samples += len(t)
        q = smp["pose"].copy()
        q[:, 0] += e0
        q[:, 1] += n0
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        wx, wy = robot.wheel_xy[:, 0], robot.wheel_xy[:, 1]
        px = q[:, :1] + c[:, None] * wx - s[:, None] * wy
        py = q[:, 1:2] + s[:, None] * wx + c[:, None] * wy
        pts = shapely.points(px.ravel(), py.ravel())
        on = shapely.dwithin(bands, pts, robot.wheel_width_m / 2).reshape(-1, 4)
        if on.any():
            i = int(np.argmax(on.any(1)))
            d = shapely.distance(bands, pts[4 * i: 4 * i + 4]).min()
            out.append(f"{tag}: a wheel on a crop band at t = {t[i]:.3f} s ({robot.wheel_width_m / 2 - d:.3f} m in)")
        hl, hw = robot.body_length_m / 2, robot.body_width_m / 2
        corners = np.array([(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)])
        xs = q[:, :1] + c[:, None] * corners[:, 0] - s[:, None] * corners[:, 1]
        ys = q[:, 1:2] + s[:, None] * corners[:, 0] + c[:, None] * corners[:, 1]
        rects = shapely.polygons(np.stack([xs, ys], -1))
        inside = shapely.contains(boundary, rects)
        if not inside.all():
            out.append(f"{tag}: the body leaves the field at t = {t[int(np.argmin(inside))]:.3f} s")
        hit = shapely.intersects(obst, rects)
        if hit.any():
            out.append(f"{tag}: the body on an obstacle at t = {t[int(np.argmax(hit))]:.3f} s")
        xy = q[:, :2]
        v = np.hypot(*np.diff(xy, axis=0).T) / SAMPLE_DT
        if v.max() > v_max * LIMIT_TOL:
            out.append(f"{tag}: speed {v.max():.3f} m/s > {v_max:g}")
        acc = (xy[2:] - 2 * xy[1:-1] + xy[:-2]) / SAMPLE_DT ** 2
        if len(acc) and np.abs(acc).max() > lim_a * LIMIT_TOL:
            out.append(f"{tag}: acceleration component {np.abs(acc).max():.4f} m/s^2 > {lim_a:.4f}")
        spin = np.abs(smp["wheel_speed"]).max()
        if spin > robot.max_wheel_speed_rad_s * LIMIT_TOL:
            out.append(f"{tag}: wheel spin {spin:.3f} rad/s > {robot.max_wheel_speed_rad_s:g}")
        beta = smp["beta"]
        dbeta = np.abs((np.diff(beta, axis=0) + np.pi / 2) % np.pi - np.pi / 2) / SAMPLE_DT
        moving = (smp["v"][1:] > 0.02) | (np.abs(smp["omega"][1:]) > 0.02)
        if moving.any() and dbeta[moving].max() > robot.max_steering_rate_rad_s * LIMIT_TOL:
            out.append(f"{tag}: steering rate {dbeta[moving].max():.3f} rad/s > {robot.max_steering_rate_rad_s:g}")
        for c in (c.in_full() for c in leg.candidates):  # every accepted timed candidate, the chosen one too
            if c.trajectory is None:
                continue
            k_max = engaged_kappa(c.trajectory, plan.config.controller.engagement_speed_m_s)
            if k_max == -math.inf:
                continue
            if not k_max <= plan.config.kappa_limit:
                out.append(f"{tag} {c.family}: kappa {k_max:.3f} above the engagement speed > the limit "
                           f"{plan.config.kappa_limit:.3f}")
            if not abs(c.timed.max_kappa / k_max - 1.0) <= KAPPA_TOL:
                out.append(f"{tag} {c.family}: reported max kappa {c.timed.max_kappa:.4f}, the trajectory's {k_max:.4f}")
            kappas.append((c.timed.max_kappa, k_max))
        for name, k in ((leg.from_id, 0), (leg.to_id, -1)):
            p, head = wps[name]
            dpos = float(np.hypot(*(q[k, :2] - p)))
            dhead = abs(math.remainder(q[k, 2] - head, 2 * math.pi))
            if dpos > END_M or dhead > END_RAD:
                out.append(f"{tag}: {'start' if k == 0 else 'end'} {dpos:.3f} m and {dhead:.4f} rad from waypoint {name}")
    return out, samples, kappas


def plan_in_process(f, robot, cfg):
    """fieldplan.planner.plan_survey's plan, its legs planned by fieldplan.planner.plan_leg in this process (the
    same legs bit for bit, tested; the soak runs fields side by side, so no worker processes)."""
    from fieldplan import planner
    wps = list(f.waypoints)
    for w in wps:
        why = planner.pose_problem(f, robot, planner.waypoint_pose(w))
        if why:
            raise planner.PlanError(f"waypoint {w.id!r}: the robot cannot stand there: {why}")
    t0 = time.perf_counter()
    legs = [planner.plan_leg(f, robot, planner.waypoint_pose(a), planner.waypoint_pose(b), cfg, index=i,
                             from_id=a.id, to_id=b.id) for i, (a, b) in enumerate(zip(wps[:-1], wps[1:]))]
    return planner.SurveyPlan(field=f, robot=robot, config=cfg, order=tuple(w.id for w in wps),
                              legs=tuple(legs), planning_time_s=time.perf_counter() - t0)


def soak_one(seed, budget, replan, steering_pair="paper", scatter_deg=0.0):
    warnings.simplefilter("ignore")
    from fieldplan import controller
    from fieldplan import fields
    from fieldplan import planner
    data, facts = draw_field(seed, scatter_deg)
    if data is None:
        return {"seed": seed, "skipped": "no room for waypoints"}
    robot = controller.RobotParams.default()
    cfg = planner.PlanConfig(time_budget_s=budget, controller=controller.ControllerSpec(steering_pair=steering_pair))
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            f = fields.load_field(data)
        turned = [float(m.group(1)) for m in (re.search(r"is (\d+\.\d) deg off its row", str(w.message))
                                              for w in caught) if m]
        plan = plan_in_process(f, robot, cfg)
    except ValueError as exc:                                    # refused: say what, as a violation
        return {"seed": seed, "legs": 0, "planned": 0, "violations": [f"refused: {exc}"], "samples": 0,
                "time_s": time.perf_counter() - t0}
    viol, samples, kappas = verify(data, plan, robot, facts["along_deg"] if scatter_deg else None)
    if replan:
        again = plan_in_process(f, robot, cfg)
        for a, b in zip(plan.legs, again.legs):
            same = (a.status == b.status and (a.trajectory is None) == (b.trajectory is None) and
                    (a.trajectory is None or np.array_equal(
                        a.trajectory.sample(np.linspace(0, a.trajectory.duration_s, 200))["pose"],
                        b.trajectory.sample(np.linspace(0, b.trajectory.duration_s, 200))["pose"])))
            if not same:
                viol.append(f"leg {a.index}: the same seed planned it differently")
    reasons = [leg.reason for leg in plan.legs if not leg.success]
    return {"seed": seed, "legs": len(plan.legs), "planned": sum(leg.success for leg in plan.legs),
            "violations": viol, "samples": samples, "time_s": time.perf_counter() - t0,
            "failed_reasons": reasons, "lat": facts["lat"], "lon": facts["lon"],
            "families": [leg.chosen.family for leg in plan.legs if leg.chosen is not None],
            "turned_deg": turned, "kappas": kappas, "kappa_limit": cfg.kappa_limit,
            "cut_by_clock": sum(leg.sampling_cut_by_clock for leg in plan.legs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", type=int)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--first", type=int, default=0, help="seed of the first field")
    ap.add_argument("--budget", type=float, default=60.0, help="time_budget_s per leg")
    ap.add_argument("--steering-pair", choices=("paper", "best"), default="paper",
                    help="the controller the plans are for (default paper)")
    ap.add_argument("--heading-scatter", type=float, default=0.0, metavar="DEG",
                    help="scatter of the waypoints' headings off their rows, degrees (default 0)")
    args = ap.parse_args(argv)
    seeds = range(args.first, args.first + args.n)
    t0 = time.perf_counter()
    results = []
    try:
        with ProcessPoolExecutor(args.workers) as pool:
            for r in pool.map(soak_one, seeds, [args.budget] * args.n, [(s % REPLAN) == 0 for s in seeds],
                              [args.steering_pair] * args.n, [args.heading_scatter] * args.n):
                results.append(r)
                for v in r.get("violations", []):
                    print(f"  seed {r['seed']}: {v}", file=sys.stderr, flush=True)
                if len(results) % 50 == 0:
                    bad = sum(len(x.get("violations", [])) for x in results)
                    print(f"  {len(results)} fields, {bad} violations, {time.perf_counter() - t0:.0f} s",
                          file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print(f"interrupted: the figures below are of the first {len(results)} fields")
        seeds = seeds[:len(results)]
    done = [r for r in results if "skipped" not in r]
    viol = [(r["seed"], v) for r in done for v in r["violations"]]
    legs = sum(r["legs"] for r in done)
    planned = sum(r["planned"] for r in done)
    print(f"fields {len(done)} (skipped {len(results) - len(done)}), legs {legs}, planned {planned}, "
          f"failed {legs - planned}, cut by the clock {sum(r.get('cut_by_clock', 0) for r in done)}")
    print(f"samples checked every {SAMPLE_DT * 1e3:g} ms: {sum(r['samples'] for r in done)}; "
          f"replanned for reproducibility: {sum(1 for s in seeds if s % REPLAN == 0)} fields")
    print(f"wall time {time.perf_counter() - t0:.0f} s on {args.workers} workers; "
          f"median per field {np.median([r['time_s'] for r in done]):.1f} s")
    fams = [f for r in done for f in r.get("families", [])]
    print(f"steering pair {args.steering_pair}: chosen legs by family: " +
          ", ".join(f"{f} {fams.count(f)}" for f in sorted(set(fams))))
    offs = [d for r in done for d in r.get("turned_deg", [])]
    if args.heading_scatter:
        print(f"headings scattered by {args.heading_scatter:g} deg: {len(offs)} turned onto their rows "
              f"(noted; off by {min(offs, default=0):.1f}-{max(offs, default=0):.1f} deg, median "
              f"{np.median(offs) if offs else 0:.1f})")
    pairs = np.array([p for r in done for p in r.get("kappas", [])]).reshape(-1, 2)
    if len(pairs):
        ratio = pairs[:, 0] / pairs[:, 1]
        print(f"max kappa above the engagement speed: {len(pairs)} accepted timed trajectories, largest {pairs[:, 1].max():.2f} "
              f"(limit {min(r.get('kappa_limit', math.inf) for r in done):.1f}); reported / sampled (every {SAMPLE_DT * 1e3:g} ms and before each control instant): "
              f"{ratio.min():.4f}-{ratio.max():.4f}")
    print(f"violations: {len(viol)}")
    for seed, v in viol:
        print(f"  seed {seed}: {v}")
    reasons = {}
    for r in done:
        for why in r.get("failed_reasons", []):
            key = why.split(":")[0][:70]
            reasons[key] = reasons.get(key, 0) + 1
    for key, k in sorted(reasons.items(), key=lambda x: -x[1]):
        print(f"  failed legs: {k} x {key}")
    return 1 if viol else 0


if __name__ == "__main__":
    sys.exit(main())
