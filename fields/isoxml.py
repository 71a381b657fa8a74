"""ISO 11783-10 task data (ISOXML, versions 3 and 4) in: partfields as GeoJSON feature
collections in WGS84 lon/lat with fieldplan's roles.

Read with the standard library's ElementTree: fieldplan needs six elements of the standard
(PFD partfield, PLN polygon, LSG line string, PNT point, GGP/GPN guidance group and pattern,
XFR external file reference), and reads them leniently, as farm software writes them (the
schema-bound ``isoxml`` package refuses files that break the schema in ways that do not
matter here, and would bring its own dependency tree).

Element mapping (attribute letters as in the standard):

========================  ===============================================================
PFD A id, C name, D area  one field each; D (m^2) is reported beside the computed area
PLN A = 1                 boundary (several are parts of one MultiPolygon)
PLN A = 3, 4, 5, 6        keep-out: water, building, road, obstacle
PLN A = 10                headland: its mean width becomes the field's ``headland_m``
LSG A = 1 / 2             exterior / interior ring of a PLN
PNT A = 1 (flag)          a waypoint (B designator as its id)
GPN in GGP (version 4)    guidance: C = 1 AB line (PNT A = 6, 7), C = 2 A+ (G heading)
LSG A = 5 in PFD (v3)     guidance: an AB line
PNT C / D                 latitude / longitude, degrees (WGS84)
========================  ===============================================================
"""

from __future__ import annotations

import io
import math
import os
import zipfile
import xml.etree.ElementTree as ET

from .field import FieldError

#: PLN types read as keep-out zones, with what the standard calls them.
KEEP_OUT_TYPES = {3: "water", 4: "building", 5: "road", 6: "obstacle"}
BOUNDARY_TYPE = 1
HEADLAND_TYPE = 10
#: PNT type of a flag (a point of interest): a waypoint.
FLAG_TYPE = 1
#: Largest task data file read (bytes): a partfield file of a farm is a few MB.
MAX_BYTES = 200 * 2 ** 20


def is_isoxml(path) -> bool:
    """Whether ``path`` looks like ISOXML task data: a TASKDATA.XML file, a folder or a zip
    holding one (at any depth), or an .xml whose root is ISO11783_TaskData."""
    path = os.fspath(path)
    if os.path.isdir(path):
        return _find_in_folder(path) is not None
    low = path.lower()
    if low.endswith(".zip"):
        try:
            with zipfile.ZipFile(path) as z:
                return _find_in_zip(z) is not None
        except (zipfile.BadZipFile, OSError):
            return False
    if low.endswith(".xml"):
        try:
            with open(path, "rb") as fh:
                head = fh.read(4096)
        except OSError:
            return False
        return b"ISO11783_TaskData" in head
    return False


def _find_in_folder(folder):
    for root, _, files in os.walk(folder):
        for f in files:
            if f.upper() == "TASKDATA.XML":
                return os.path.join(root, f)
    return None


def _find_in_zip(z):
    names = [n for n in z.namelist() if os.path.basename(n).upper() == "TASKDATA.XML"]
    return min(names, key=len) if names else None


class _Files:
    """TASKDATA.XML and the external files (XFR) beside it, in a folder or a zip."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self.zip = None
        if os.path.isdir(self.path):
            main = _find_in_folder(self.path)
            if main is None:
                raise FieldError(f"{self.path!r}: no TASKDATA.XML in this folder")
            self.folder, self.main = os.path.dirname(main), os.path.basename(main)
        elif self.path.lower().endswith(".zip"):
            try:
                self.zip = zipfile.ZipFile(self.path)
            except (zipfile.BadZipFile, OSError) as exc:
                raise FieldError(f"{self.path!r} is not a readable zip file ({exc})") from None
            main = _find_in_zip(self.zip)
            if main is None:
                raise FieldError(f"{self.path!r}: no TASKDATA.XML in this zip")
            self.folder, self.main = os.path.dirname(main), os.path.basename(main)
        else:
            self.folder, self.main = os.path.dirname(self.path), os.path.basename(self.path)

    def read(self, name):
        """Bytes of a file of the task data set, its name matched without case."""
        if self.zip is not None:
            want = (self.folder + "/" if self.folder else "") + name
            for n in self.zip.namelist():
                if n.upper() == want.upper():
                    info = self.zip.getinfo(n)
                    if info.file_size > MAX_BYTES:
                        raise FieldError(f"{self.path!r}: {n} is larger than {MAX_BYTES >> 20} MB")
                    return self.zip.read(n)
            raise FieldError(f"{self.path!r}: {name} is referenced but not in the zip")
        folder = self.folder or "."
        try:
            hits = [f for f in os.listdir(folder) if f.upper() == name.upper()]
        except OSError as exc:
            raise FieldError(f"cannot read the task data folder {folder!r}: {exc.strerror}") from None
        if not hits:
            raise FieldError(f"{os.path.join(folder, name)!r} is referenced by {self.main} but missing")
        full = os.path.join(folder, hits[0])
        if os.path.getsize(full) > MAX_BYTES:
            raise FieldError(f"{full!r} is larger than {MAX_BYTES >> 20} MB")
        with open(full, "rb") as fh:
            return fh.read()

    def parse(self, name):
        data = self.read(name)
        try:
            return ET.parse(io.BytesIO(data)).getroot()
        except ET.ParseError as exc:
            raise FieldError(f"{self._where(name)} is not well-formed XML: {exc}") from None

    def _where(self, name):
        return f"{self.path!r}" if name == self.main and self.zip is None and not os.path.isdir(self.path) \
            else f"{self.path!r} ({name})"


def read_taskdata(path) -> list[dict]:
    """The partfields of an ISOXML task data set (TASKDATA.XML, its folder, or a zip) as
    GeoJSON FeatureCollections (dicts), one per PFD, in file order. Each has ``name`` and
    ``fieldplan_source`` (what was read, for ``fieldplan check``). Raises FieldError naming the
    element and what is wrong."""
    files = _Files(path)
    root = files.parse(files.main)
    if root.tag != "ISO11783_TaskData":
        raise FieldError(f"{files._where(files.main)}: the root element is <{root.tag}>, "
                         "expected <ISO11783_TaskData>")
    version = root.get("VersionMajor", "?")
    pfds = list(root.iter("PFD"))
    for xfr in root.findall("XFR"):                    # version 4: elements in external files
        name = xfr.get("A")
        if name and name.upper().startswith("PFD"):
            sub = files.parse(name + ".XML")
            pfds.extend(sub.iter("PFD"))
    if not pfds:
        raise FieldError(f"{files._where(files.main)}: no partfield (PFD element) in this task data")
    software = root.get("ManagementSoftwareManufacturer") or root.get("TaskControllerManufacturer") or ""
    return [_partfield(pfd, i, version, software) for i, pfd in enumerate(pfds)]


def _partfield(pfd, i, version, software):
    pid = pfd.get("A", f"#{i}")
    name = (pfd.get("C") or pfd.get("B") or pid).strip() or pid
    where = f"partfield {pid} ({name})"
    feats, read = [], []
    boundary, keep_out, headlands = [], [], []
    for j, pln in enumerate(pfd.findall("PLN")):
        kind = _int(pln, "A", f"{where}, polygon {j}")
        rings = _polygon(pln, f"{where}, polygon {j}")
        if rings is None:
            continue
        if kind == BOUNDARY_TYPE:
            boundary.append(rings)
        elif kind in KEEP_OUT_TYPES:
            keep_out.append((rings, KEEP_OUT_TYPES[kind], pln.get("B") or ""))
        elif kind == HEADLAND_TYPE:
            headlands.append(rings)
    if not boundary:
        return {"type": "FeatureCollection", "name": name, "features": [],
                "fieldplan_source": {"format": f"ISOXML v{version}", "id": pid, "read": [],
                                     "stated_area_m2": _float_or_none(pfd.get("D")),
                                     "problem": f"{where}: no boundary polygon (PLN of type 1)"}}
    geom = ({"type": "Polygon", "coordinates": boundary[0]} if len(boundary) == 1 else
            {"type": "MultiPolygon", "coordinates": boundary})
    props = {"role": "boundary", "name": name}
    feats.append({"type": "Feature", "geometry": geom, "properties": props})
    read.append(f"{len(boundary)} boundary polygon(s) (PLN type 1)")
    for rings, what, label in keep_out:
        feats.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": rings},
                      "properties": {"role": "obstacle", "name": label or what}})
    if keep_out:
        read.append(f"{len(keep_out)} keep-out polygon(s) (PLN types 3-6: "
                    f"{', '.join(sorted({w for _, w, _ in keep_out}))})")
    for rings in headlands[:1]:                         # its width is found once projected
        feats.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": rings},
                      "properties": {"role": "headland", "name": "headland"}})
    if headlands:
        read.append(f"{len(headlands)} headland polygon(s) (PLN type 10)")
    flags = [p for p in pfd.findall("PNT") if p.get("A") == str(FLAG_TYPE)]
    for k, p in enumerate(flags):
        lon, lat = _lonlat(p, f"{where}, flag {k}")
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
                      "properties": {"role": "waypoint", "id": (p.get("B") or f"flag{k + 1}").strip()}})
    if flags:
        read.append(f"{len(flags)} flag point(s) as waypoints (PNT type 1)")
    guid = _guidance(pfd, where)
    for g in guid:
        feats.append(g)
    if guid:
        read.append(f"{len(guid)} guidance line(s) ({', '.join(g['properties']['name'] for g in guid)})")
    return {"type": "FeatureCollection", "name": name, "features": feats,
            "fieldplan_source": {"format": f"ISOXML v{version}" + (f" from {software}" if software else ""),
                                 "id": pid, "read": read, "stated_area_m2": _float_or_none(pfd.get("D"))}}


def _guidance(pfd, where):
    """Guidance lines of a partfield: GPN patterns (v4) and bare LSG type 5 lines (v3)."""
    out = []
    for gpn in pfd.iter("GPN"):
        kind = gpn.get("C", "1")
        name = (gpn.get("B") or gpn.get("A") or "guidance").strip()
        lsg = next((l for l in gpn.findall("LSG") if l.get("A") == "5"), None)
        pts = [] if lsg is None else [_lonlat(p, f"{where}, guidance {name}") for p in lsg.findall("PNT")]
        if kind == "2" and pts and gpn.get("G") is not None:          # A+: a point and a heading
            heading = _float(gpn, "G", f"{where}, guidance {name}")
            out.append(_guidance_feature(name, pts[:1], heading))
        elif kind in ("1", "3") and len(pts) >= 2:                     # AB line, curve
            out.append(_guidance_feature(name, pts, None))
    for lsg in pfd.findall("LSG"):
        if lsg.get("A") == "5":
            name = (lsg.get("B") or "AB line").strip()
            pts = [_lonlat(p, f"{where}, guidance {name}") for p in lsg.findall("PNT")]
            if len(pts) >= 2:
                out.append(_guidance_feature(name, pts, None))
    return out


def _guidance_feature(name, pts, heading_deg):
    props = {"role": "guidance", "name": name}
    if heading_deg is not None:
        props["heading_deg"] = heading_deg
        geom = {"type": "Point", "coordinates": pts[0]}
    else:
        geom = {"type": "LineString", "coordinates": pts}
    return {"type": "Feature", "geometry": geom, "properties": props}


def _polygon(pln, where):
    """GeoJSON rings (exterior first) of a PLN, or None when it has no exterior ring."""
    ext, holes = [], []
    for k, lsg in enumerate(pln.findall("LSG")):
        kind = lsg.get("A")
        ring = [_lonlat(p, f"{where}, ring {k}") for p in lsg.findall("PNT")]
        if not ring:
            continue
        if ring[0] != ring[-1]:
            ring.append(ring[0])
        (ext if kind == "1" else holes if kind == "2" else []).append(ring)
    if not ext:
        return None
    if len(ext) > 1:          # several exterior rings in one PLN: the largest is the shell
        ext.sort(key=lambda r: -abs(_ring_area(r)))
    return [ext[0]] + holes


def _ring_area(r):
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(r[:-1], r[1:]))


def _lonlat(pnt, where):
    lat = _float(pnt, "C", where)
    lon = _float(pnt, "D", where)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise FieldError(f"{where}: point C = {lat!r} (latitude), D = {lon!r} (longitude) outside "
                         "the lon/lat range")
    return [lon, lat]


def _float(el, attr, where):
    text = el.get(attr)
    if text is None:
        raise FieldError(f"{where}: <{el.tag}> has no attribute {attr}")
    try:
        v = float(text)
    except ValueError:
        raise FieldError(f"{where}: <{el.tag}> attribute {attr} = {text!r} is not a number") from None
    if not math.isfinite(v):
        raise FieldError(f"{where}: <{el.tag}> attribute {attr} = {text!r} is not a finite number")
    return v


def _float_or_none(text):
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) and v > 0 else None


def _int(el, attr, where):
    text = el.get(attr)
    try:
        return int(text)
    except (TypeError, ValueError):
        raise FieldError(f"{where}: <{el.tag}> attribute {attr} = {text!r}, expected a whole number") from None
