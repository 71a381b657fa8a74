"""Plans out for GIS: GeoJSON (WGS84), a GeoPackage with one layer per kind, and KML for
Google Earth with the legs coloured by their max kappa. QGIS, GDAL (ogr2ogr) and Google Earth
open all three.

The writers take any object with ``field`` (a :class:`Field`) and ``legs``, each leg with
``index``, ``from_id``, ``to_id``, ``path_xy`` ((K, 2) local metres, or None for a failed
leg), ``length_m``, ``duration_s``, ``max_kappa``, ``min_icr_distance_m``, ``status`` and
optionally ``rejected``: a sequence of (path_xy, reasons) pairs. The planner's SurveyPlan is
such an object; fields/ needs nothing else of it.

Attribute names are plain identifiers of at most 10 characters that are not SQL keywords
(``from_id``, ``to_id``; a Shapefile keeps them unchanged), every feature has a ``name`` (KML
and GPX show it), coordinates are rounded alike (1e-9 degrees, about 0.1 mm), and the field
itself (boundary, keep-out zones) is written too.

=========  ==========================================================================
legs       name, kind, leg, from_id, to_id, length_m, duration_s, max_kappa, min_icr_m
           (least ICR-to-wheel distance, m), status
rejected   name, kind, leg, candidate, reasons
waypoints  name, kind (start or waypoint), id, hdg_deg (true bearing), dwell_s
field      name, kind (boundary or obstacle), area_ha, headland_m
=========  ==========================================================================
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET

import numpy as np
import shapely

from fieldplan.outputs import atomic_write, dumps_json, finite_or_none

from .field import FieldError

#: Decimal places of written degrees (1e-9 degrees is about 0.1 mm).
DEGREE_DECIMALS = 9
#: GeoPackage layers, in order: one per kind of feature.
LAYERS = ("legs", "rejected", "waypoints", "field")


def layer_name(name: str) -> str:
    """A layer or folder name without spaces or punctuation.

    Parameters
    ----------
    name : str
        Any name.

    Returns
    -------
    str
        Letters, digits, '_' and '-' only.
    """
    s = re.sub(r"[^0-9A-Za-z_-]+", "_", str(name)).strip("_")
    return s or "field"


def _lonlat(field, xy):
    return np.round(field.to_lonlat(np.asarray(xy, dtype=float).reshape(-1, 2)), DEGREE_DECIMALS)


def _polygon_lonlat(field, poly):
    """A shapely (Multi)Polygon in local metres as one in lon/lat."""
    return shapely.transform(poly, lambda a: _lonlat(field, a))


def plan_records(plan, include_rejected: bool = True) -> dict:
    """The plan's features by layer: the one source of every plan format.

    Parameters
    ----------
    plan : fieldplan.planner.SurveyPlan
        The plan.
    include_rejected : bool, optional
        Also the rejected candidates' paths (default True).

    Returns
    -------
    dict
        ``{layer: [(shapely geometry in lon/lat, properties dict), ...]}`` for each of ``LAYERS``.
    """
    field = plan.field
    out = {k: [] for k in LAYERS}
    for leg in plan.legs:
        if leg.path_xy is not None and len(leg.path_xy) >= 2:
            out["legs"].append((shapely.LineString(_lonlat(field, leg.path_xy)), {
                "name": f"leg {int(leg.index)}: {leg.from_id} to {leg.to_id}", "kind": "leg",
                "leg": int(leg.index), "from_id": str(leg.from_id), "to_id": str(leg.to_id),
                "length_m": finite_or_none(leg.length_m), "duration_s": finite_or_none(leg.duration_s),
                "max_kappa": finite_or_none(leg.max_kappa), "min_icr_m": finite_or_none(leg.min_icr_distance_m),
                "status": str(leg.status)}))
        if include_rejected:
            for j, (xy, reasons) in enumerate(getattr(leg, "rejected", ()) or ()):
                if xy is None or len(xy) < 2:
                    continue
                out["rejected"].append((shapely.LineString(_lonlat(field, xy)), {
                    "name": f"leg {int(leg.index)} rejected {j}", "kind": "rejected",
                    "leg": int(leg.index), "candidate": j, "reasons": "; ".join(map(str, reasons))}))
    points = list(field.waypoints)
    if getattr(field, "start", None) is not None:
        points.insert(0, field.start)
    for k, w in enumerate(points):
        hdg = None if w.heading_rad is None else \
            round(float(field.bearing_from_heading(w.heading_rad, np.array([w.xy]))[0]), 6)
        role = "start" if k == 0 and w is getattr(field, "start", None) else "waypoint"
        out["waypoints"].append((shapely.Point(_lonlat(field, [w.xy])[0]), {
            "name": str(w.id), "kind": role, "id": str(w.id), "hdg_deg": hdg,
            "dwell_s": float(w.dwell_s)}))
    out["field"].append((_polygon_lonlat(field, field.boundary), {
        "name": str(field.name), "kind": "boundary", "area_ha": round(field.area_ha, 4),
        "headland_m": float(field.headland_m)}))
    for k, ob in enumerate(field.obstacles):
        out["field"].append((_polygon_lonlat(field, ob), {"name": f"obstacle {k + 1}", "kind": "obstacle",
                                                          "area_ha": round(float(ob.area) / 1e4, 6),
                                                          "headland_m": None}))
    return out


def plan_features(plan, include_rejected: bool = True) -> dict:
    """The plan as a GeoJSON FeatureCollection: legs, rejected candidates, waypoints, then the field.

    Parameters
    ----------
    plan : fieldplan.planner.SurveyPlan
        The plan.
    include_rejected : bool, optional
        Also the rejected candidates' paths (default True).

    Returns
    -------
    dict
        The FeatureCollection, WGS84 lon/lat.
    """
    recs = plan_records(plan, include_rejected)
    feats = [{"type": "Feature", "geometry": shapely.geometry.mapping(g), "properties": p}
             for k in LAYERS for g, p in recs[k]]
    return {"type": "FeatureCollection", "name": f"{layer_name(plan.field.name)}_plan", "features": feats}


def plan_gpkg(plan, include_rejected: bool = True) -> bytes:
    """The plan as a GeoPackage, one layer per kind (``LAYERS``; empty kinds left out).

    WGS84 (EPSG:4326): ``ogr2ogr`` turns each layer into a Shapefile or GPX unchanged.

    Parameters
    ----------
    plan : fieldplan.planner.SurveyPlan
        The plan.
    include_rejected : bool, optional
        Also the rejected candidates' paths (default True).

    Returns
    -------
    bytes
        The GeoPackage file.
    """
    import pyogrio.raw
    recs = plan_records(plan, include_rejected)
    with tempfile.TemporaryDirectory(prefix="fieldplan-gpkg-") as tmp:
        path = os.path.join(tmp, "plan.gpkg")
        for layer in LAYERS:
            rows = recs[layer]
            if not rows:
                continue
            names = list(rows[0][1])
            data = [_column([p[n] for _, p in rows]) for n in names]
            kinds = {g.geom_type for g, _ in rows}
            gtype = kinds.pop() if len(kinds) == 1 else "Unknown"
            if layer == "field":
                gtype = "MultiPolygon"
                geoms = [g if g.geom_type == "MultiPolygon" else shapely.MultiPolygon([g]) for g, _ in rows]
            else:
                geoms = [g for g, _ in rows]
            pyogrio.raw.write(path, np.array(shapely.to_wkb(geoms), dtype=object), field_data=data,
                              fields=names, layer=layer, driver="GPKG", crs="EPSG:4326",
                              geometry_type=gtype, append=os.path.exists(path))
        with open(path, "rb") as fh:
            return fh.read()


def _column(values):
    """A typed column for GDAL: float with NaN for missing numbers, int, else text."""
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=np.int64)
    if all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values):
        return np.asarray([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    return np.asarray(["" if v is None else str(v) for v in values], dtype=object)


def kappa_colour(kappa, limit) -> str:
    """KML colour of a leg's max kappa: green at 1, through yellow, to red at the limit (log scale).

    Parameters
    ----------
    kappa : float or None
        The leg's max kappa.
    limit : float or None
        The kappa limit the plan used.

    Returns
    -------
    str
        ``aabbggrr`` hex; grey when kappa or the limit is unknown.
    """
    if kappa is None or not math.isfinite(kappa) or not (limit and limit > 1):
        return "ff888888"
    f = min(max(math.log(max(kappa, 1.0)) / math.log(limit), 0.0), 1.0)
    r, g = (int(255 * min(1.0, 2 * f)), int(255 * min(1.0, 2 * (1 - f))))
    return f"ff00{g:02x}{r:02x}"


def plan_kml(plan, kappa_limit: float | None = None) -> str:
    """The plan as KML 2.2 for Google Earth.

    Legs coloured by max kappa (green to red at ``kappa_limit``), waypoints, the boundary and
    obstacles; each feature's attributes in ExtendedData.

    Parameters
    ----------
    plan : fieldplan.planner.SurveyPlan
        The plan.
    kappa_limit : float, optional
        The limit that colours red (default: the plan's).

    Returns
    -------
    str
        The KML document.
    """
    recs = plan_records(plan, include_rejected=False)
    ns = "http://www.opengis.net/kml/2.2"
    kml = ET.Element("kml", xmlns=ns)
    doc = ET.SubElement(kml, "Document")
    ET.SubElement(doc, "name").text = f"{plan.field.name} plan"
    if kappa_limit:
        ET.SubElement(doc, "description").text = (
            f"Legs coloured by their max kappa(delta): green 1, yellow sqrt(limit), red the limit "
            f"{kappa_limit:.1f}")
    styles = {}

    def style(colour, width, fill=None):
        key = (colour, width, fill)
        if key not in styles:
            sid = f"s{len(styles)}"
            st = ET.SubElement(doc, "Style", id=sid)
            ls = ET.SubElement(st, "LineStyle")
            ET.SubElement(ls, "color").text = colour
            ET.SubElement(ls, "width").text = f"{width:g}"
            ps = ET.SubElement(st, "PolyStyle")
            ET.SubElement(ps, "fill").text = "0" if fill is None else "1"
            if fill is not None:
                ET.SubElement(ps, "color").text = fill
            styles[key] = sid
        return "#" + styles[key]

    for layer in ("field", "legs", "waypoints"):
        folder = ET.SubElement(doc, "Folder")
        ET.SubElement(folder, "name").text = layer
        for g, p in recs[layer]:
            pm = ET.SubElement(folder, "Placemark")
            ET.SubElement(pm, "name").text = p["name"]
            if layer == "legs":
                ET.SubElement(pm, "styleUrl").text = style(kappa_colour(p["max_kappa"], kappa_limit), 3)
            elif layer == "field":
                ET.SubElement(pm, "styleUrl").text = style("ff00ffff" if p["kind"] == "boundary" else "ff0000ff",
                                                           2, None if p["kind"] == "boundary" else "440000ff")
            ext = ET.SubElement(pm, "ExtendedData")
            for k, v in p.items():
                if k == "name" or v is None:
                    continue
                d = ET.SubElement(ext, "Data", name=k)
                ET.SubElement(d, "value").text = str(v)
            _kml_geometry(pm, g)
    ET.indent(kml)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(kml, encoding="unicode") + "\n"


def _coords(a):
    return " ".join(f"{x:.{DEGREE_DECIMALS}f},{y:.{DEGREE_DECIMALS}f}" for x, y in np.asarray(a)[:, :2])


def _kml_geometry(parent, g):
    kind = g.geom_type
    if kind == "Point":
        ET.SubElement(ET.SubElement(parent, "Point"), "coordinates").text = _coords(g.coords)
    elif kind == "LineString":
        ls = ET.SubElement(parent, "LineString")
        ET.SubElement(ls, "tessellate").text = "1"
        ET.SubElement(ls, "coordinates").text = _coords(g.coords)
    elif kind == "Polygon":
        pg = ET.SubElement(parent, "Polygon")
        ring = ET.SubElement(ET.SubElement(pg, "outerBoundaryIs"), "LinearRing")
        ET.SubElement(ring, "coordinates").text = _coords(g.exterior.coords)
        for hole in g.interiors:
            ring = ET.SubElement(ET.SubElement(pg, "innerBoundaryIs"), "LinearRing")
            ET.SubElement(ring, "coordinates").text = _coords(hole.coords)
    elif kind == "MultiPolygon":
        mg = ET.SubElement(parent, "MultiGeometry")
        for part in g.geoms:
            _kml_geometry(mg, part)
    else:
        raise FieldError(f"KML: cannot write a {kind}")


def save_plan(plan, path, include_rejected: bool = True) -> None:
    """Write the plan as GeoJSON (WGS84), atomically.

    Parameters
    ----------
    plan : fieldplan.planner.SurveyPlan
        The plan.
    path : str or os.PathLike
        The file.
    include_rejected : bool, optional
        Also the rejected candidates' paths (default True).

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10), workers=1)
    >>> out = pathlib.Path(tempfile.mkdtemp(), "plan.geojson")
    >>> fields.save_plan(plan, out)
    >>> sorted({f["properties"]["kind"] for f in json.loads(out.read_text())["features"]})
    ['boundary', 'leg', 'rejected', 'waypoint']
    """
    atomic_write(path, dumps_json(plan_features(plan, include_rejected)))
