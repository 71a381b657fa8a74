"""A survey plan on disk, data only: ``plan.npz``, a NumPy archive of arrays (the paths'
spline coefficients, the timings' speed profiles, the field's geometry as WKB) and one JSON
document (everything else), with a schema name and version. Reading it runs no code of the
file's: ``numpy.load(allow_pickle=False)``, ``json.loads`` and ``shapely.from_wkb`` only, and
a file of an unknown schema or version is refused with a line saying so. What was read back is
the plan that was written, bit for bit: every number of a trajectory is the same.

The numbers of the paths and timings are stored packed, exactly
(:mod:`fieldplan.planner.plan_numbers`: XOR of neighbours in byte planes since version 2, a
smoothing spline by its values and second derivatives since version 3). Versions 1 (the
numbers as they are) and 2 are read too.

``evaluate``, ``simulate`` and ``export-ros`` read plans in this format.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile

import numpy as np
import shapely
from pyproj import Transformer

from fieldplan import __version__
from fieldplan.controller import RobotParams
from fieldplan.errors import FieldplanError
from fieldplan.fields import Field, Row, Waypoint
from fieldplan.outputs import atomic_write

from .config import PlanConfig
from .path import PiecewisePath, SmoothPath
from .plan_numbers import PART_AXES, coefficients, packed, spline_parts, unpacked
from .rails import Rail
from .spline import Spline
from .results import Candidate, LegPlan, SurveyPlan
from .scoring import Score
from .timed_score import TimedScore
from .trajectory import ChainTrajectory, Trajectory
from .verdicts import LegStatus, Reason, ReasonKind, Verdict

#: The schema of the JSON document, the version this fieldplan writes and the versions it reads.
SCHEMA = "fieldplan-plan"
VERSION = 3
READS = (1, 2, 3)
#: The name of the JSON document among the archive's arrays.
DOCUMENT = "plan.json"


class PlanFileError(FieldplanError):
    """A plan file that cannot be read: not one, damaged, or of a version this fieldplan does
    not know; the message says which."""


def _num(v):
    """A float for JSON: finite as it is, else its name ('inf', '-inf', 'nan')."""
    v = float(v)
    return v if math.isfinite(v) else repr(v)


def _float(v) -> float:
    return float(v)


def _opt(v, fn=_num):
    return None if v is None else fn(v)


class _Arrays:
    """The archive being written: each array goes into it as it is added (as
    ``numpy.savez_compressed`` writes them), so that a plan's arrays are never all in memory."""

    def __init__(self, archive: zipfile.ZipFile):
        self.archive, self.count = archive, 0

    def add(self, a) -> str:
        name = f"a{self.count}"
        self.count += 1
        self.put(name, a)
        return name

    def put(self, name: str, a) -> None:
        with self.archive.open(name + ".npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array(fh, np.ascontiguousarray(a), allow_pickle=False)


class _Stored:
    """The arrays of a plan file being read, by name; :meth:`floats` gives the paths' and
    timings' numbers unpacked (versions 2 and 3) or as they are stored (version 1)."""

    def __init__(self, npz, version: int):
        self.npz, self.packed = npz, version >= 2

    def __getitem__(self, name):
        return self.npz[name]

    def floats(self, name, axis: int) -> np.ndarray:
        return unpacked(self.npz[name], axis) if self.packed else self.npz[name]


def _geometry_out(arrays, geoms) -> str:
    """WKB of geometries, concatenated, with their offsets: one array each."""
    blobs = [shapely.to_wkb(g) for g in geoms]
    offsets = np.cumsum([0] + [len(b) for b in blobs]).astype(np.int64)
    data = np.frombuffer(b"".join(blobs), dtype=np.uint8) if blobs else np.zeros(0, np.uint8)
    return [arrays.add(data), arrays.add(offsets)]


def _geometry_in(npz, ref) -> list:
    data, offsets = npz[ref[0]].tobytes(), npz[ref[1]]
    return [shapely.from_wkb(data[offsets[i]:offsets[i + 1]]) for i in range(len(offsets) - 1)]


def _waypoint_out(w):
    return None if w is None else {"id": w.id, "xy": [_num(w.xy[0]), _num(w.xy[1])],
                                   "heading_rad": _opt(w.heading_rad), "dwell_s": _num(w.dwell_s),
                                   "feature_index": int(w.feature_index), "either_way": bool(w.either_way)}


def _waypoint_in(d):
    return None if d is None else Waypoint(id=str(d["id"]), xy=(float(d["xy"][0]), float(d["xy"][1])),
                                           heading_rad=_opt(d["heading_rad"], _float),
                                           dwell_s=float(d["dwell_s"]), feature_index=int(d["feature_index"]),
                                           either_way=bool(d.get("either_way", False)))


def _field_out(arrays, f: Field) -> dict:
    return {"name": f.name, "epsg": int(f.epsg), "origin_utm": [_num(f.origin_utm[0]), _num(f.origin_utm[1])],
            "boundary": _geometry_out(arrays, [f.boundary]), "obstacles": _geometry_out(arrays, f.obstacles),
            "rows": _geometry_out(arrays, [r.line for r in f.rows]),
            "row_widths_m": arrays.add(np.array([r.width_m for r in f.rows], dtype=float)),
            "row_features": arrays.add(np.array([r.feature_index for r in f.rows], dtype=np.int64)),
            "waypoints": [_waypoint_out(w) for w in f.waypoints], "start": _waypoint_out(f.start),
            "row_width_m": _num(f.row_width_m), "headland_m": _num(f.headland_m),
            "clearance_m": _num(f.clearance_m), "notes": list(f.notes),
            "guidance": _geometry_out(arrays, f.guidance)}


def _field_in(npz, d) -> Field:
    epsg = int(d["epsg"])
    rows = [Row(line=g, width_m=float(w), feature_index=int(i)) for g, w, i in
            zip(_geometry_in(npz, d["rows"]), npz[d["row_widths_m"]], npz[d["row_features"]])]
    return Field(name=str(d["name"]), epsg=epsg, origin_utm=(float(d["origin_utm"][0]), float(d["origin_utm"][1])),
                 boundary=_geometry_in(npz, d["boundary"])[0], obstacles=tuple(_geometry_in(npz, d["obstacles"])),
                 rows=tuple(rows), waypoints=tuple(_waypoint_in(w) for w in d["waypoints"]),
                 row_width_m=float(d["row_width_m"]), headland_m=float(d["headland_m"]),
                 clearance_m=float(d["clearance_m"]), notes=tuple(d["notes"]),
                 guidance=tuple(_geometry_in(npz, d["guidance"])), start=_waypoint_in(d["start"]),
                 _to_utm=Transformer.from_crs(4326, epsg, always_xy=True),
                 _to_lonlat=Transformer.from_crs(epsg, 4326, always_xy=True))


def _path_out(arrays, path):
    if path is None:
        return None
    pieces = path.pieces if isinstance(path, PiecewisePath) else [path]
    out = [dict(_spline_out(arrays, p.spline), x=arrays.add(packed(p.spline.x, 0)), length_m=_num(p.length_m))
           for p in pieces]
    return {"pieces": out, "chain": isinstance(path, PiecewisePath)}


def _spline_out(arrays, sp) -> dict:
    return {name: arrays.add(a) for name, a in spline_parts(sp).items()}


def _path_in(npz, d):
    if d is None:
        return None
    pieces = [SmoothPath(Spline(_spline_in(npz, p), npz.floats(p["x"], 0)), float(p["length_m"]))
              for p in d["pieces"]]
    return PiecewisePath(pieces) if d["chain"] else pieces[0]


def _spline_in(npz, p) -> np.ndarray:
    parts = {name: npz.floats(p[name], axis) for name, axis in PART_AXES.items() if name in p}
    return coefficients(parts, npz.floats(p["x"], 0))


def _trajectory_out(arrays, traj):
    if traj is None:
        return None
    trajs = traj.trajs if isinstance(traj, ChainTrajectory) else [traj]
    return [{"grid": arrays.add(packed(t.grid, 0)), "sd": arrays.add(packed(t.sd, 0))} for t in trajs]


def _trajectory_in(npz, d, path, robot, controller):
    if d is None:
        return None
    pieces = path.pieces if isinstance(path, PiecewisePath) else [path]
    trajs = [Trajectory(p, npz.floats(t["grid"], 0), npz.floats(t["sd"], 0), robot, controller)
             for p, t in zip(pieces, d)]
    return ChainTrajectory(path, trajs) if isinstance(path, PiecewisePath) else trajs[0]


def _reason_out(r: Reason) -> dict:
    return {"kind": r.kind.value, "message": r.message, "s_m": _opt(r.s_m),
            "xy": None if r.xy is None else [_num(r.xy[0]), _num(r.xy[1])]}


def _reason_in(d) -> Reason:
    return Reason(ReasonKind(d["kind"]), str(d["message"]), _opt(d["s_m"], _float),
                  None if d["xy"] is None else (float(d["xy"][0]), float(d["xy"][1])))


_SCORE_NUMBERS = ("length_m", "max_kappa", "max_kappa_at_m", "min_icr_distance_m", "min_icr_at_m",
                  "min_wheel_clearance_m", "min_body_clearance_m")


def _score_out(s: Score):
    if s is None:
        return None
    out = {k: _num(getattr(s, k)) for k in _SCORE_NUMBERS}
    out.update(max_kappa_xy=[_num(v) for v in s.max_kappa_xy], min_icr_xy=[_num(v) for v in s.min_icr_xy],
               verdict=s.verdict.value, reasons=[_reason_out(r) for r in s.reasons])
    return out


def _score_in(d):
    if d is None:
        return None
    return Score(**{k: float(d[k]) for k in _SCORE_NUMBERS},
                 max_kappa_xy=tuple(float(v) for v in d["max_kappa_xy"]),
                 min_icr_xy=tuple(float(v) for v in d["min_icr_xy"]), verdict=Verdict(d["verdict"]),
                 reasons=tuple(_reason_in(r) for r in d["reasons"]))


def _timed_out(ts: TimedScore):
    if ts is None:
        return None
    r = ts.reverse_from
    return {"max_kappa": _num(ts.max_kappa), "t_s": _num(ts.t_s), "s_m": _num(ts.s_m),
            "xy": None if ts.xy is None else [_num(v) for v in ts.xy], "speed_m_s": _num(ts.speed_m_s),
            "distance_m": _num(ts.distance_m), "reverse_m": _num(ts.reverse_m),
            "reverse_from": None if r is None else [_num(r[0]), _num(r[1]), [_num(v) for v in r[2]]]}


def _timed_in(d):
    if d is None:
        return None
    r = d["reverse_from"]
    return TimedScore(max_kappa=_opt(d["max_kappa"], _float), t_s=_opt(d["t_s"], _float),
                      s_m=_opt(d["s_m"], _float),
                      xy=None if d["xy"] is None else (float(d["xy"][0]), float(d["xy"][1])),
                      speed_m_s=_opt(d["speed_m_s"], _float), distance_m=float(d["distance_m"]),
                      reverse_m=float(d["reverse_m"]),
                      reverse_from=None if r is None else (float(r[0]), float(r[1]), (float(r[2][0]), float(r[2][1]))))


def _rails_out(rails):
    return [[{"pose": [_num(v) for v in r.pose], "direction": _num(r.direction), "steps": int(r.steps)}
             for r in side] for side in rails]


def _rails_in(d):
    return tuple(tuple(Rail(pose=tuple(float(v) for v in r["pose"]), direction=float(r["direction"]),
                            steps=int(r["steps"])) for r in side) for side in d)


def _leg_out(arrays, leg: LegPlan) -> dict:
    chosen = next((j for j, c in enumerate(leg.candidates) if c is leg.chosen), None)
    return {"index": int(leg.index), "from_id": leg.from_id, "to_id": leg.to_id,
            "start": [_num(v) for v in leg.start], "goal": [_num(v) for v in leg.goal],
            "status": leg.status.value, "reason": leg.reason, "chosen": chosen,
            "planning_time_s": _num(leg.planning_time_s),
            "timings_s": {k: _num(v) for k, v in leg.timings_s.items()},
            "sampling_cut_by_clock": bool(leg.sampling_cut_by_clock), "raw_candidates": int(leg.raw_candidates),
            "rails": _rails_out(leg.rails),
            "candidates": [_candidate_out(arrays, c.in_full()) for c in leg.candidates]}


def _candidate_out(arrays, c: Candidate) -> dict:
    return {"family": c.family, "route": int(c.route), "verdict": c.verdict.value,
            "reasons": [_reason_out(r) for r in c.reasons], "score": _score_out(c.score),
            "path": _path_out(arrays, c.path), "trajectory": _trajectory_out(arrays, c.trajectory),
            "timed": _timed_out(c.timed)}


def _leg_in(npz, d, robot, config) -> LegPlan:
    cands = []
    for c in d["candidates"]:
        path = _path_in(npz, c["path"])
        cands.append(Candidate(family=str(c["family"]), route=int(c["route"]), path=path,
                               score=_score_in(c["score"]), verdict=Verdict(c["verdict"]),
                               reasons=tuple(_reason_in(r) for r in c["reasons"]),
                               trajectory=_trajectory_in(npz, c["trajectory"], path, robot, config.controller),
                               timed=_timed_in(c.get("timed"))))
    chosen = None if d["chosen"] is None else cands[int(d["chosen"])]
    return LegPlan(index=int(d["index"]), from_id=str(d["from_id"]), to_id=str(d["to_id"]),
                   start=tuple(float(v) for v in d["start"]), goal=tuple(float(v) for v in d["goal"]),
                   status=LegStatus(d["status"]), reason=str(d["reason"]),
                   trajectory=None if chosen is None else chosen.trajectory, chosen=chosen,
                   candidates=tuple(cands), planning_time_s=float(d["planning_time_s"]),
                   timings_s={k: float(v) for k, v in d["timings_s"].items()},
                   sampling_cut_by_clock=bool(d["sampling_cut_by_clock"]),
                   raw_candidates=int(d["raw_candidates"]), rails=_rails_in(d["rails"]))


def plan_into(plan: SurveyPlan, fh) -> None:
    """Write the plan file into an open binary file, an array at a time (the candidates kept
    on disk read back one at a time: the memory it takes is one candidate's).

    Parameters
    ----------
    plan : SurveyPlan
        The plan.
    fh : file object
        Open for writing bytes.
    """
    # deflate at level 1: 1.6 times as fast as the default level, the file 1 % larger (Foulum)
    with zipfile.ZipFile(fh, mode="w", compression=zipfile.ZIP_DEFLATED, compresslevel=1,
                         allowZip64=True) as archive:
        arrays = _Arrays(archive)
        doc = {"schema": SCHEMA, "version": VERSION, "fieldplan": __version__,
               "provenance": dict(plan.provenance), "field": _field_out(arrays, plan.field),
               "robot": plan.robot.as_dict(), "config": plan.config.as_dict(), "order": list(plan.order),
               "planning_time_s": _num(plan.planning_time_s), "turned": list(plan.turned),
               "legs": [_leg_out(arrays, leg) for leg in plan.legs]}
        text = json.dumps(doc, allow_nan=False).encode("utf-8")
        arrays.put(DOCUMENT, np.frombuffer(text, dtype=np.uint8))


def plan_bytes(plan: SurveyPlan) -> bytes:
    """The plan file's bytes (:func:`write_plan` writes them).

    Parameters
    ----------
    plan : SurveyPlan
        The plan.

    Returns
    -------
    bytes
        A NumPy archive (.npz).
    """
    buf = io.BytesIO()
    plan_into(plan, buf)
    return buf.getvalue()


def write_plan(plan: SurveyPlan, path) -> None:
    """Write the plan as a data-only file (``plan.npz``), whole or not at all.

    Parameters
    ----------
    plan : SurveyPlan
        The plan.
    path : str or os.PathLike
        The file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10))
    >>> path = pathlib.Path(tempfile.mkdtemp(), "plan.npz")
    >>> planner.write_plan(plan, path)
    >>> again = planner.read_plan(path)
    >>> t = [0.0, 5.0, plan.legs[1].duration_s]
    >>> bool((again.legs[1].trajectory.sample(t)["pose"] == plan.legs[1].trajectory.sample(t)["pose"]).all())
    True
    """
    atomic_write(path, lambda fh: plan_into(plan, fh))


def read_plan(path) -> SurveyPlan:
    """A plan written by :func:`write_plan`, read without running anything of the file's.

    Parameters
    ----------
    path : str or os.PathLike
        The file (``plan.npz``), or a folder written by ``fieldplan plan`` that holds one.

    Returns
    -------
    SurveyPlan
        The plan, the same as the one written.

    Raises
    ------
    PlanFileError
        If the file is missing, not a fieldplan plan, damaged, or of another schema or version.

    Reading back a written plan is shown under :func:`write_plan`; a folder without one is
    refused in one line:

    >>> import tempfile
    >>> read_plan(tempfile.mkdtemp())                  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    fieldplan.planner.plan_file.PlanFileError: '/tmp/.../plan.npz' not found: give a plan.npz written by 'fieldplan plan' (or its folder)
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, "plan.npz")
    if not os.path.isfile(path):
        raise PlanFileError(f"{path!r} not found: give a plan.npz written by 'fieldplan plan' (or its folder)")
    try:
        npz = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise PlanFileError(f"{path!r} is not a fieldplan plan file ({exc})") from None
    with npz:
        try:
            doc = json.loads(npz[DOCUMENT].tobytes().decode("utf-8"))
        except KeyError:
            raise PlanFileError(f"{path!r} is not a fieldplan plan file (it has no {DOCUMENT})") from None
        except (ValueError, UnicodeDecodeError) as exc:
            raise PlanFileError(f"{path!r}: its {DOCUMENT} is damaged ({exc})") from None
        if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
            raise PlanFileError(f"{path!r} is not a fieldplan plan file (schema {doc.get('schema')!r})"
                                if isinstance(doc, dict) else f"{path!r} is not a fieldplan plan file")
        version = doc.get("version")
        if version not in READS:
            raise PlanFileError(f"{path!r} is a plan file of version {version!r}; this fieldplan ({__version__}) "
                                f"reads versions {', '.join(map(str, READS))}: plan the field again with it")
        stored = _Stored(npz, version)
        try:
            robot = RobotParams.from_dict(doc["robot"], f"{path}, robot")
            config = PlanConfig.from_dict(doc["config"], f"{path}, config")
            legs = tuple(_leg_in(stored, d, robot, config) for d in doc["legs"])
            return SurveyPlan(field=_field_in(stored, doc["field"]), robot=robot, config=config,
                              order=tuple(doc["order"]), legs=legs, planning_time_s=float(doc["planning_time_s"]),
                              provenance=dict(doc.get("provenance") or {}),
                              turned=tuple(str(x) for x in doc.get("turned", ())))
        except FieldplanError as exc:
            raise PlanFileError(f"{path!r}: {exc}") from None
        except (KeyError, TypeError, ValueError, IndexError, shapely.errors.GEOSException) as exc:
            raise PlanFileError(f"{path!r}: damaged plan file ({type(exc).__name__}: {exc})") from None
