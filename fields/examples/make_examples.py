"""Make the shipped example fields (run from the repository root: python fields/examples/make_examples.py).

foulum.geojson: an irregular field of about 7 ha near Foulum, Denmark (56.49 N, 9.57 E) drawn
by hand as a polygon in local metres, a 6 m headland, crop rows every 0.5 m running North-South
(0.15 m crop bands) generated with fieldplan.fields.generate_rows, a pond as a Polygon obstacle and a
pylon as a Point obstacle with a radius, and 20 measurement waypoints between rows, heading
along the rows (true bearings in the file). small.geojson: a 40 x 30 m plot with the same row pattern and 3 waypoints,
for fast tests. Both are written in WGS84 lon/lat through the UTM 32N projection.
"""

import json
import math
import os

import numpy as np
from pyproj import Transformer

HERE = os.path.dirname(os.path.abspath(__file__))
TO_LL = Transformer.from_crs(32632, 4326, always_xy=True)
TO_UTM = Transformer.from_crs(4326, 32632, always_xy=True)


def ll(origin, xy):
    e, n = np.asarray(xy, float).T
    lon, lat = TO_LL.transform(e + origin[0], n + origin[1])
    return np.round(np.stack([lon, lat], -1), 9).tolist()


def make(name, origin_ll, shell, obstacles, waypoints, spacing=0.5, width=0.15, headland=6.0):
    from fieldplan import fields
    e0, n0 = TO_UTM.transform(*origin_ll)
    origin = (round(e0), round(n0))
    ring = ll(origin, list(shell) + [shell[0]])
    feats = [{"type": "Feature", "properties": {"role": "boundary", "name": name,
                                                 "row_width_m": width, "headland_m": headland,
                                                 "clearance_m": 0.02},
              "geometry": {"type": "Polygon", "coordinates": [ring]}}]
    for ob in obstacles:
        if ob[0] == "pond":
            feats.append({"type": "Feature", "properties": {"role": "obstacle", "name": "pond"},
                          "geometry": {"type": "Polygon", "coordinates": [ll(origin, list(ob[1]) + [ob[1][0]])]}})
        else:
            feats.append({"type": "Feature", "properties": {"role": "obstacle", "name": "pylon", "radius": ob[2]},
                          "geometry": {"type": "Point", "coordinates": ll(origin, [ob[1]])[0]}})
    base = fields.load_field({"type": "FeatureCollection", "features": feats})
    # rows along grid North (the true bearing of grid North at the centroid)
    centre = np.asarray(base.boundary.centroid.coords[0])[None]
    grid_north = float(base.bearing_from_heading(math.pi / 2, centre)[0])
    rows = fields.generate_rows(base, spacing=spacing, width=width, angle_deg=grid_north, headland=headland)
    for r in rows.rows:
        xy = np.asarray(r.line.coords) + np.array(base.origin_utm) - np.array(origin)
        feats.append({"type": "Feature", "properties": {"role": "row", "width": width},
                      "geometry": {"type": "LineString", "coordinates": ll(origin, xy)}})
    c = np.asarray(base.boundary.centroid.coords[0]) + np.array(base.origin_utm) - np.array(origin)
    for i, (dx, dy, hdg) in enumerate(waypoints):
        # between rows: rows sit at (k + 1/2) spacing from the centroid, gaps at k spacing
        x = c[0] + round(dx / spacing) * spacing
        # hdg is a grid bearing (along the rows); the file holds true bearings
        local = np.array([[x, c[1] + dy]]) - np.array(base.origin_utm) + np.array(origin)
        true = float(base.bearing_from_heading(math.radians(90.0 - hdg), local)[0])
        feats.append({"type": "Feature", "properties": {"role": "waypoint", "id": f"P{i + 1:02d}",
                                                         "heading_deg": round(true, 9), "dwell_s": 20},
                      "geometry": {"type": "Point", "coordinates": ll(origin, [[x, c[1] + dy]])[0]}})
    with open(os.path.join(HERE, f"{name}.geojson"), "w") as fh:
        json.dump({"type": "FeatureCollection", "name": name, "features": feats}, fh)
    print(name, len(rows.rows), "rows", f"{base.area_ha:.2f} ha")


def main():
    shell = [(0, 0), (95, -12), (210, -5), (265, 40), (250, 150), (275, 240), (180, 290),
             (60, 275), (-20, 210), (-35, 90)]
    pond = [(150 + 14 * math.cos(a), 180 + 9 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)]
    rng = np.random.default_rng(7)
    wps = []
    for i in range(20):
        wps.append((float(rng.uniform(-90, 90)), float(rng.uniform(-100, 100)), 0.0 if i % 2 else 180.0))
    make("foulum", (9.5700, 56.4900), shell, [("pond", pond), ("pylon", (40.0, 60.0), 2.0)], wps)
    small = [(0, 0), (40, 0), (40, 30), (0, 30)]
    make("small", (9.5740, 56.4920), small, [], [(-4.0, -3.0, 0.0), (4.0, 3.0, 180.0), (0.0, 2.0, 0.0)],
         headland=5.0)


if __name__ == "__main__":
    main()
