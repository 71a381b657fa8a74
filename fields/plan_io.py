"""Plans out for GIS: GeoJSON (WGS84), a GeoPackage with one layer per kind, and KML for
Google Earth with the legs coloured by their max kappa. QGIS, GDAL (ogr2ogr) and Google Earth
open all three.

The writers take any object with ``field`` (a :class:`Field`) and ``legs``, each leg with
``index``, ``from_id``, ``to_id``, ``path_xy`` ((K, 2) local metres, or None for a failed
leg), ``length_m``, ``duration_s``, ``max_kappa`` (the largest kappa the controller meets on
the timed trajectory), ``min_icr_distance_m``, ``status`` and optionally ``cruise_kappa`` (the
path's score at the cruise speed), ``reverse_share`` (0 to 1) and ``rejected``: a sequence of
(path_xy, reasons) or (path_xy, reasons, worst_xy) tuples, a reason any object with ``str``
and optionally ``kind``; and optionally ``provenance`` (a dict: version, input and its SHA-256,
command line, times), written into every format. The planner's SurveyPlan is such an object;
fields/ needs nothing else of it.

Attribute names are plain identifiers of at most 10 characters that are not SQL keywords
(``from_id``, ``to_id``; a Shapefile keeps them unchanged), every feature has a ``name`` (KML
and GPX show it), coordinates are rounded alike (1e-9 degrees, about 0.1 mm), and the field
itself (boundary, keep-out zones) is written too.

=========  ==========================================================================
legs       name, kind, leg, from_id, to_id, length_m, duration_s, max_kappa (on the timed
           trajectory above the engagement speed), cruise_k (the path's at the cruise
           speed), min_icr_m (least ICR-to-wheel distance, m), rev_pct (share of the leg
           driven in reverse, %), status
rejected   name, kind, leg, candidate, reasons
worst_pts  (layer ``worst_points``) name, kind, leg, candidate, kinds (the reasons' kinds),
           reasons, x_m, y_m (local metres): where each rejected candidate is worst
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
LAYERS = ("legs", "rejected", "worst_points", "waypoints", "field")
#: The GeoJSON ``kind`` of each layer's features.
LAYER_KINDS = {"legs": ("leg",), "rejected": ("rejected",), "worst_points": ("worst_point",),
               "waypoints": ("start", "waypoint"), "field": ("boundary", "obstacle")}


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
                "max_kappa": finite_or_none(leg.max_kappa),
                "cruise_k": finite_or_none(getattr(leg, "cruise_kappa", None)),
                "min_icr_m": finite_or_none(leg.min_icr_distance_m),
                "rev_pct": _percent(getattr(leg, "reverse_share", None)), "status": str(leg.status)}))
        if include_rejected:
            for j, (xy, reasons, *worst) in enumerate(getattr(leg, "rejected", ()) or ()):
                if xy is None or len(xy) < 2:
                    continue
                text = "; ".join(map(str, reasons))
                out["rejected"].append((shapely.LineString(_lonlat(field, xy)), {
                    "name": f"leg {int(leg.index)} rejected {j}", "kind": "rejected",
                    "leg": int(leg.index), "candidate": j, "reasons": text}))
                if worst and worst[0] is not None:
                    w = np.asarray(worst[0], dtype=float)
                    kinds = ", ".join(dict.fromkeys(str(getattr(r, "kind", "reason")) for r in reasons))
                    out["worst_points"].append((shapely.Point(_lonlat(field, [w])[0]), {
                        "name": f"leg {int(leg.index)} rejected {j}: worst", "kind": "worst_point",
                        "leg": int(leg.index), "candidate": j, "kinds": kinds, "reasons": text,
                        "x_m": round(float(w[0]), 3), "y_m": round(float(w[1]), 3)}))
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


def _percent(share):
    v = finite_or_none(share)
    return None if v is None else round(100.0 * v, 1)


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
    return {"type": "FeatureCollection", "name": f"{layer_name(plan.field.name)}_plan",
            "provenance": _provenance(plan), "features": feats}


def _provenance(plan) -> dict:
    """The plan's provenance with its configuration (``config.as_dict()``, if it has one)."""
    out = dict(getattr(plan, "provenance", None) or {})
    config = getattr(plan, "config", None)
    if hasattr(config, "as_dict"):
        out["config"] = config.as_dict()
    return out


def provenance_of(plan) -> dict:
    """The plan's provenance and configuration as flat text values (``input.path``,
    ``config.kappa_limit`` for nested keys), for the metadata of every format.

    Parameters
    ----------
    plan : object
        The plan (its ``provenance`` dict, if any).

    Returns
    -------
    dict
        ``{key: str}``.
    """
    out = {}

    def flat(prefix, v):
        if isinstance(v, dict):
            for k, x in v.items():
                flat(f"{prefix}.{k}" if prefix else str(k), x)
        elif isinstance(v, (list, tuple)):
            out[prefix] = " ".join(map(str, v))
        elif v is not None:
            out[prefix] = str(v)
    flat("", _provenance(plan))
    return out


def plan_gpkg(plan, include_rejected: bool = True) -> bytes:
    """The plan as a GeoPackage, one layer per kind (``LAYERS``; empty kinds left out), the
    provenance in the dataset's metadata (``gdalinfo``/``ogrinfo`` show it).

    WGS84 (EPSG:4326): ``ogr2ogr`` turns each layer into a Shapefile unchanged, and into GPX
    with its attributes given ``-dsco GPX_USE_EXTENSIONS=YES`` (GPX has no fields of its own
    beyond the name: GDAL writes the others as extensions, read back as ``ogr_<name>``).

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
            first = not os.path.exists(path)
            pyogrio.raw.write(path, np.array(shapely.to_wkb(geoms), dtype=object), field_data=data,
                              fields=names, layer=layer, driver="GPKG", crs="EPSG:4326",
                              geometry_type=gtype, append=not first,
                              dataset_metadata=(provenance_of(plan) or None) if first else None)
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


#: KML types of the attribute columns (Schema SimpleField), by the Python type of the values.
_KML_TYPES = {int: "int", float: "double", str: "string"}


def plan_kml(plan, kappa_limit: float | None = None) -> str:
    """The plan as KML 2.2 for Google Earth.

    Legs coloured by max kappa (green to red at ``kappa_limit``), waypoints with their heading
    (the icon turned to it), the boundary and obstacles, and the rejected candidates with their
    worst points in a folder hidden by default; each feature's attributes typed (a Schema per
    layer, SchemaData in each placemark: GDAL reads numbers back as numbers) and the plan's
    provenance in the document's ExtendedData.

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
    recs = plan_records(plan, include_rejected=True)
    ns = "http://www.opengis.net/kml/2.2"
    kml = ET.Element("kml", xmlns=ns)
    doc = ET.SubElement(kml, "Document")
    ET.SubElement(doc, "name").text = f"{plan.field.name} plan"
    if kappa_limit:
        ET.SubElement(doc, "description").text = (
            f"Legs coloured by the largest kappa(delta) the controller meets on their timed trajectory: green 1, "
            f"yellow sqrt(limit), red the limit "
            f"{kappa_limit:.1f}")
    prov = provenance_of(plan)
    if prov:
        ext = ET.SubElement(doc, "ExtendedData")
        for k, v in prov.items():
            ET.SubElement(ET.SubElement(ext, "Data", name=k), "value").text = v
    schemas = {}
    for layer in LAYERS:
        cols = {}
        for _, p in recs[layer]:
            for k, v in p.items():
                if k != "name" and v is not None:
                    t = _KML_TYPES.get(type(v), "string")
                    cols[k] = t if cols.get(k, t) == t else ("double" if {t, cols[k]} == {"int", "double"} else "string")
        if recs[layer]:
            sc = ET.SubElement(doc, "Schema", name=layer, id=f"schema_{layer}")
            for k, t in cols.items():
                ET.SubElement(sc, "SimpleField", name=k, type=t)
            schemas[layer] = cols
    styles = {}

    def style(colour, width, fill=None, heading=None):
        key = (colour, width, fill, heading)
        if key not in styles:
            sid = f"s{len(styles)}"
            st = ET.SubElement(doc, "Style", id=sid)
            if heading is not None:
                ic = ET.SubElement(st, "IconStyle")
                ET.SubElement(ic, "heading").text = f"{heading:.1f}"
                icon = ET.SubElement(ic, "Icon")
                ET.SubElement(icon, "href").text = "http://maps.google.com/mapfiles/kml/shapes/arrow.png"
            ls = ET.SubElement(st, "LineStyle")
            ET.SubElement(ls, "color").text = colour
            ET.SubElement(ls, "width").text = f"{width:g}"
            ps = ET.SubElement(st, "PolyStyle")
            ET.SubElement(ps, "fill").text = "0" if fill is None else "1"
            if fill is not None:
                ET.SubElement(ps, "color").text = fill
            styles[key] = sid
        return "#" + styles[key]

    for folder_name, layers, visible in (("field", ("field",), True), ("legs", ("legs",), True),
                                         ("waypoints", ("waypoints",), True),
                                         ("rejected", ("rejected", "worst_points"), False)):
        if not any(recs[layer] for layer in layers):
            continue
        folder = ET.SubElement(doc, "Folder")
        ET.SubElement(folder, "name").text = folder_name
        if not visible:
            ET.SubElement(folder, "visibility").text = "0"
        for layer in layers:
            for g, p in recs[layer]:
                pm = ET.SubElement(folder, "Placemark")
                ET.SubElement(pm, "name").text = p["name"]
                if not visible:
                    ET.SubElement(pm, "visibility").text = "0"
                if layer == "legs":
                    ET.SubElement(pm, "styleUrl").text = style(kappa_colour(p["max_kappa"], kappa_limit), 3)
                elif layer == "field":
                    ET.SubElement(pm, "styleUrl").text = style("ff00ffff" if p["kind"] == "boundary" else "ff0000ff",
                                                               2, None if p["kind"] == "boundary" else "440000ff")
                elif layer == "waypoints" and p.get("hdg_deg") is not None:
                    ET.SubElement(pm, "styleUrl").text = style("ff1e69d2", 1, heading=p["hdg_deg"])
                elif layer == "rejected":
                    ET.SubElement(pm, "styleUrl").text = style("99888888", 1)
                data = ET.SubElement(ET.SubElement(pm, "ExtendedData"), "SchemaData", schemaUrl=f"#schema_{layer}")
                for k, v in p.items():
                    if k == "name" or v is None:
                        continue
                    ET.SubElement(data, "SimpleData", name=k).text = str(v)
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
    ['boundary', 'leg', 'rejected', 'waypoint', 'worst_point']
    """
    atomic_write(path, dumps_json(plan_features(plan, include_rejected)))
