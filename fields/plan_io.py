"""Plans out as GeoJSON in WGS84 that QGIS and GDAL open.

``save_plan(plan, path)`` takes any object with ``field`` (a :class:`Field`) and ``legs``, each
leg with ``index``, ``from_id``, ``to_id``, ``path_xy`` ((K, 2) local metres, or None for a
failed leg), ``length_m``, ``duration_s``, ``max_kappa``, ``min_icr_distance_m``, ``status``
and optionally ``rejected``: a sequence of (path_xy, reasons) pairs. The planner's SurveyPlan
is such an object; fields/ needs nothing else of it.
"""

from __future__ import annotations

import json
import math
import os
import tempfile

import numpy as np

from .field import FieldError


def _num(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None       # JSON has no inf/nan: null


def _line(field, xy):
    ll = field.to_lonlat(np.asarray(xy, dtype=float))
    return {"type": "LineString", "coordinates": np.round(ll, 9).tolist()}


def plan_features(plan, include_rejected: bool = True) -> dict:
    """The plan as a GeoJSON FeatureCollection (dict)."""
    field = plan.field
    feats = []
    for leg in plan.legs:
        if leg.path_xy is not None and len(leg.path_xy) >= 2:
            feats.append({"type": "Feature", "geometry": _line(field, leg.path_xy), "properties": {
                "kind": "leg", "leg": int(leg.index), "from": str(leg.from_id), "to": str(leg.to_id),
                "length_m": _num(leg.length_m), "duration_s": _num(leg.duration_s),
                "max_kappa": _num(leg.max_kappa), "min_icr_distance_m": _num(leg.min_icr_distance_m),
                "status": str(leg.status)}})
        if include_rejected:
            for j, (xy, reasons) in enumerate(getattr(leg, "rejected", ()) or ()):
                if xy is None or len(xy) < 2:
                    continue
                feats.append({"type": "Feature", "geometry": _line(field, xy), "properties": {
                    "kind": "rejected", "leg": int(leg.index), "candidate": j,
                    "reasons": "; ".join(map(str, reasons))}})
    for w in field.waypoints:
        lon, lat = field.to_lonlat(np.array([w.xy]))[0]
        hdg = None if w.heading_rad is None else float(field.bearing_from_heading(w.heading_rad, np.array([w.xy]))[0])
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
                      "properties": {"kind": "waypoint", "id": w.id, "heading_deg": hdg,
                                     "dwell_s": w.dwell_s}})
    return {"type": "FeatureCollection", "name": f"{field.name} plan", "features": feats}


def atomic_write(path, data) -> None:
    """Write text or bytes to path through a temporary file in the same folder and a rename."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=folder)
    except OSError as exc:
        raise FieldError(f"cannot write {path!r}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_plan(plan, path, include_rejected: bool = True) -> None:
    """Write the plan as GeoJSON (WGS84) atomically."""
    atomic_write(path, json.dumps(plan_features(plan, include_rejected), allow_nan=False))
