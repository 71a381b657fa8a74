"""ISO 11783-10 task data (ISOXML, versions 3 and 4) in: partfields as GeoJSON feature
collections in WGS84 lon/lat with fieldplan's roles.

Read with the standard library's ElementTree: fieldplan needs six elements of the standard
(PFD partfield, PLN polygon, LSG line string, PNT point, GGP/GPN guidance group and pattern,
XFR external file reference), and reads them leniently, as farm software writes them (the
schema-bound ``isoxml`` package refuses files that break the schema in ways that do not
matter here, and would bring its own dependency tree).

Element mapping (attribute letters as in the standard); every other kind of element, type
and attribute met is listed with why it is not used (:data:`PLN_TYPES`, :data:`LSG_TYPES`,
:data:`PNT_TYPES`, :data:`ELEMENTS`), in the field's ``read`` lines that ``fieldplan check``
prints:

==============================  =========================================================
PFD A id, C name, D area        one field each; D (m^2) is reported beside the computed area
PLN A = 1                       boundary (several are parts of one MultiPolygon)
PLN A = 3, 4, 5, 6, 11, 12      keep-out: water, building, road, obstacle, buffer zone, windbreak
PLN A = 10                      headland: its mean width becomes the field's ``headland_m``
LSG A = 1 / 2 in a PLN          exterior / interior ring
LSG A = 7, 9 in the PFD         keep-out lines (fence, obstacle), buffered by their width C (mm)
                                or the default line width
PNT A = 1 (flag)                a waypoint (B designator as its id)
PNT A = 3 (field access)        the survey's start (the first, when there are several)
PNT A = 5 (obstacle)            a keep-out disc of the default radius
GPN in GGP (version 4)          guidance: C = 1 AB line (PNT A = 6, 7), C = 2 A+ (G heading)
LSG A = 5 in the PFD (v3)       guidance: an AB line
PNT C / D                       latitude / longitude, degrees (WGS84)
==============================  =========================================================
"""

from __future__ import annotations

import io
import math
import os
import zipfile
import xml.etree.ElementTree as ET

from .field import FieldError

#: PLN types of ISO 11783-10: (what the standard calls it, fieldplan's role or None, what is
#: done with it).
PLN_TYPES = {1: ("partfield boundary", "boundary", "the boundary"),
             2: ("treatment zone", None, "ignored: where a product is applied, not ground to keep off"),
             3: ("water surface", "obstacle", "a keep-out zone"), 4: ("building", "obstacle", "a keep-out zone"),
             5: ("road", "obstacle", "a keep-out zone"), 6: ("obstacle", "obstacle", "a keep-out zone"),
             7: ("flag", None, "ignored: a comment for the operator where the machine is inside it"),
             8: ("other", None, "ignored: the standard gives it no meaning"),
             9: ("mainfield", None, "ignored: the field the partfield is part of (its own boundary is planned)"),
             10: ("headland", "headland", "its mean width is the field's headland"),
             11: ("buffer zone", "obstacle", "a keep-out zone"), 12: ("windbreak", "obstacle", "a keep-out zone")}
BOUNDARY_TYPE, HEADLAND_TYPE = 1, 10
#: LSG types (a line string directly in the partfield; types 1 and 2 are rings of a PLN).
LSG_TYPES = {1: ("polygon exterior", None, "ignored: a ring outside a polygon"),
             2: ("polygon interior", None, "ignored: a ring outside a polygon"),
             3: ("tram line", None, "ignored: the wheel tracks of a machine, not ground to keep off"),
             4: ("sampling route", None, "ignored: a route of its own; fieldplan plans between the waypoints"),
             5: ("guidance pattern", "guidance", "the direction of generated rows"),
             6: ("drainage", None, "ignored: underground, the robot may cross it"),
             7: ("fence", "obstacle", "a keep-out line"),
             8: ("flag", None, "ignored: a comment for the operator along it"),
             9: ("obstacle", "obstacle", "a keep-out line")}
#: PNT types (a point directly in the partfield).
PNT_TYPES = {1: ("flag", "waypoint", "a waypoint"),
             2: ("other", None, "ignored: the standard gives it no meaning"),
             3: ("field access", "start", "the start of the survey"),
             4: ("storage", None, "ignored: a storage place, not a point to survey"),
             5: ("obstacle", "obstacle", "a keep-out disc"),
             6: ("guidance reference A", None, "ignored outside a guidance pattern"),
             7: ("guidance reference B", None, "ignored outside a guidance pattern"),
             8: ("guidance reference centre", None, "ignored: a pivot's centre"),
             9: ("guidance point", None, "ignored outside a guidance pattern"),
             10: ("partfield reference point", None, "ignored: a reference for the farm software"),
             11: ("home base", None, "ignored: the farm's home base, not a point to survey")}
#: Other elements, by their tag: what the standard calls them (none of them is field geometry).
ELEMENTS = {"CTR": "customer", "FRM": "farm", "TSK": "task", "PDT": "product", "PGP": "product group",
            "DVC": "device", "WKR": "worker", "CTP": "crop type", "CPC": "cultural practice",
            "OTQ": "operation technique", "VPN": "value presentation", "CLD": "colour legend",
            "BSN": "base station", "TCC": "task controller capabilities", "AFE": "attached file",
            "LGP": "logistic group", "XFC": "external file contents", "CCG": "coded comment group",
            "CCT": "coded comment", "TZN": "treatment zone"}
#: What the attributes of the elements fieldplan reads are, by letter (ISO 11783-10).
ATTRIBUTE_NAMES = {
    "PFD": {"B": "code", "E": "customer", "F": "farm", "G": "crop type", "H": "crop variety", "I": "field"},
    "PLN": {"C": "area", "D": "colour", "E": "id"},
    "LSG": {"C": "width", "D": "length", "E": "colour", "F": "id"},
    "PNT": {"E": "height", "F": "colour", "G": "position status", "H": "PDOP", "I": "HDOP", "J": "satellites",
            "K": "GPS time", "L": "GPS date", "M": "binary file", "N": "binary file length"},
    "GPN": {"D": "options", "E": "propagation direction", "F": "extension", "H": "radius", "I": "GNSS method",
            "J": "horizontal accuracy", "K": "vertical accuracy", "L": "base station", "M": "original SRID",
            "N": "swaths left", "O": "swaths right"},
    "GGP": {"C": "boundary polygon"}}
#: The attributes read of each element (every other one met is listed as ignored).
READ_ATTRIBUTES = {"PFD": "ACD", "PLN": "AB", "LSG": "ABC", "PNT": "ABCD", "GPN": "ABCG", "GGP": "AB"}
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
    led = _Ledger()
    pfds = list(root.iter("PFD"))
    for xfr in root.findall("XFR"):                    # version 4: elements in external files
        name = xfr.get("A") or ""
        if name.upper().startswith("PFD"):
            sub = files.parse(name + ".XML")
            pfds.extend(sub.iter("PFD"))
            led.add("XFR of partfields", "read (its partfields are fields)")
        else:
            kind = ELEMENTS.get(name[:3].upper(), name[:3] or "unnamed")
            led.add(f"XFR of {kind} elements ({name[:3]})", "ignored: not field geometry")
    for child in root:
        if child.tag not in ("PFD", "XFR"):
            led.add(f"element {child.tag}" + (f" ({ELEMENTS[child.tag]})" if child.tag in ELEMENTS else ""),
                    "ignored: not field geometry")
    if not pfds:
        raise FieldError(f"{files._where(files.main)}: no partfield (PFD element) in this task data")
    software = root.get("ManagementSoftwareManufacturer") or root.get("TaskControllerManufacturer") or ""
    return [_partfield(pfd, i, version, software, led.lines()) for i, pfd in enumerate(pfds)]


class _Ledger:
    """What was done with each kind of thing met: (kind, outcome) -> count."""

    def __init__(self):
        self.counts = {}

    def add(self, kind, outcome, n=1):
        self.counts[(kind, outcome)] = self.counts.get((kind, outcome), 0) + n

    def attributes(self, el):
        """The element's attributes that are not read, each noted as ignored."""
        for k in el.attrib:
            if k not in READ_ATTRIBUTES.get(el.tag, ""):
                what = ATTRIBUTE_NAMES.get(el.tag, {}).get(k)
                self.add(f"{el.tag} attribute {k}" + (f" ({what})" if what else ""), "ignored: not used by fieldplan")

    def lines(self) -> list:
        return [f"{kind} x{n}: {outcome}" for (kind, outcome), n in self.counts.items()]


def _partfield(pfd, i, version, software, ledger=None):
    pid = pfd.get("A", f"#{i}")
    name = (pfd.get("C") or pfd.get("B") or pid).strip() or pid
    where = f"partfield {pid} ({name})"
    led = _Ledger()
    led.add("element PFD (partfield)", "a field")
    led.attributes(pfd)
    feats, boundary, headlands = [], [], []
    for j, pln in enumerate(pfd.findall("PLN")):
        kind = _int(pln, "A", f"{where}, polygon {j}")
        what, role, outcome = PLN_TYPES.get(kind, (f"type {kind}", None, "ignored: not a type of the standard"))
        label = f"PLN type {kind} ({what})"
        led.attributes(pln)
        rings = _polygon(pln, f"{where}, polygon {j}", led)
        if rings is None:
            led.add(label, "ignored: it has no exterior ring")
            continue
        led.add(label, outcome)
        if role == "boundary":
            boundary.append(rings)
        elif role == "obstacle":
            feats.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": rings},
                          "properties": {"role": "obstacle", "name": (pln.get("B") or what).strip()}})
        elif role == "headland":
            headlands.append(rings)
    if not boundary:
        return {"type": "FeatureCollection", "name": name, "features": [],
                "fieldplan_source": {"format": f"ISOXML v{version}", "id": pid, "read": led.lines(),
                                     "stated_area_m2": _float_or_none(pfd.get("D")),
                                     "problem": f"{where}: no boundary polygon (PLN of type 1)"}}
    geom = ({"type": "Polygon", "coordinates": boundary[0]} if len(boundary) == 1 else
            {"type": "MultiPolygon", "coordinates": boundary})
    feats.insert(0, {"type": "Feature", "geometry": geom, "properties": {"role": "boundary", "name": name}})
    for rings in headlands[:1]:                         # its width is found once projected
        feats.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": rings},
                      "properties": {"role": "headland", "name": "headland"}})
    if len(headlands) > 1:
        led.add("PLN type 10 (headland)", "ignored: a further headland (the first sets the width)", len(headlands) - 1)
    feats += _points(pfd, where, led) + _lines(pfd, where, led)
    guid = _guidance(pfd, where, led)
    feats += guid
    for child in pfd:
        if child.tag not in ("PLN", "PNT", "LSG", "GGP"):
            led.add(f"element {child.tag}" + (f" ({ELEMENTS[child.tag]})" if child.tag in ELEMENTS else ""),
                    "ignored: not field geometry")
    return {"type": "FeatureCollection", "name": name, "features": feats,
            "fieldplan_source": {"format": f"ISOXML v{version}" + (f" from {software}" if software else ""),
                                 "id": pid, "read": (ledger or []) + led.lines(),
                                 "stated_area_m2": _float_or_none(pfd.get("D"))}}


def _points(pfd, where, led) -> list:
    """The partfield's own points: waypoints (flags), the start (field access), keep-out discs."""
    feats, starts = [], 0
    for k, p in enumerate(pfd.findall("PNT")):
        kind = _int(p, "A", f"{where}, point {k}")
        what, role, outcome = PNT_TYPES.get(kind, (f"type {kind}", None, "ignored: not a type of the standard"))
        label = f"PNT type {kind} ({what})"
        led.attributes(p)
        if role == "start":
            starts += 1
            if starts > 1:
                led.add(label, "ignored: a further field access point (the first starts the survey)")
                continue
        led.add(label, outcome)
        if role is None:
            continue
        lon, lat = _lonlat(p, f"{where}, point {k}")
        props = {"role": role}
        if role == "waypoint":
            props["id"] = (p.get("B") or f"flag{k + 1}").strip()
        elif role == "start":
            props["id"] = (p.get("B") or "field access").strip()
        else:
            props["name"] = (p.get("B") or what).strip()
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]}, "properties": props})
    return feats


def _lines(pfd, where, led) -> list:
    """The partfield's own keep-out lines (fence, obstacle), each with its width when the file
    gives it (LSG C, mm)."""
    feats = []
    for k, lsg in enumerate(pfd.findall("LSG")):
        kind = _int(lsg, "A", f"{where}, line {k}")
        what, role, outcome = LSG_TYPES.get(kind, (f"type {kind}", None, "ignored: not a type of the standard"))
        led.attributes(lsg)
        if role == "guidance":
            continue                                    # counted with the guidance
        label = f"LSG type {kind} ({what})"
        pts = _vertices(lsg, f"{where}, line {k}", led)
        if role == "obstacle" and len(pts) < 2:
            led.add(label, "ignored: fewer than 2 points")
            continue
        led.add(label, outcome)
        if role != "obstacle":
            continue
        props = {"role": "obstacle", "name": (lsg.get("B") or what).strip()}
        width = _float_or_none(lsg.get("C"))
        if width is not None:
            props["width_m"] = width / 1000.0
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": pts}, "properties": props})
    return feats


def _guidance(pfd, where, led):
    """Guidance lines of a partfield: GPN patterns (v4) and bare LSG type 5 lines (v3)."""
    out = []
    for ggp in pfd.findall("GGP"):
        led.add("element GGP (guidance group)", "read: its patterns")
        led.attributes(ggp)
        for child in ggp:
            if child.tag != "GPN":
                led.add(f"element {child.tag} in GGP", "ignored: not a guidance pattern")
    for gpn in pfd.iter("GPN"):
        led.attributes(gpn)
        kind = gpn.get("C", "1")
        name = (gpn.get("B") or gpn.get("A") or "guidance").strip()
        lsg = next((l for l in gpn.findall("LSG") if l.get("A") == "5"), None)
        for other in gpn:
            if other is not lsg:
                led.add(f"element {other.tag} type {other.get('A')} in a GPN",
                        "ignored: a pattern's line is its LSG of type 5")
        if lsg is not None:
            led.add("LSG type 5 (guidance pattern) in a GPN", "the line of its pattern")
            led.attributes(lsg)
        pts = [] if lsg is None else _vertices(lsg, f"{where}, guidance {name}", led)
        label = f"GPN type {kind} ({GUIDANCE_TYPES.get(kind, 'a type of no meaning')})"
        if kind == "2" and pts and gpn.get("G") is not None:          # A+: a point and a heading
            heading = _float(gpn, "G", f"{where}, guidance {name}")
            out.append(_guidance_feature(name, pts[:1], heading))
            led.add(label, "the direction of generated rows")
        elif kind in ("1", "3") and len(pts) >= 2:                     # AB line, curve
            out.append(_guidance_feature(name, pts, None))
            led.add(label, "the direction of generated rows")
        else:
            led.add(label, "ignored: fieldplan reads AB lines, A+ lines and curves (as their end points)")
    for lsg in pfd.findall("LSG"):
        if lsg.get("A") == "5":
            name = (lsg.get("B") or "AB line").strip()
            pts = _vertices(lsg, f"{where}, guidance {name}", led)
            if len(pts) >= 2:
                out.append(_guidance_feature(name, pts, None))
                led.add("LSG type 5 (guidance pattern)", "the direction of generated rows")
            else:
                led.add("LSG type 5 (guidance pattern)", "ignored: fewer than 2 points")
    return out


#: GPN types of ISO 11783-10.
GUIDANCE_TYPES = {"1": "AB", "2": "A+", "3": "curve", "4": "pivot", "5": "spiral"}


def _guidance_feature(name, pts, heading_deg):
    props = {"role": "guidance", "name": name}
    if heading_deg is not None:
        props["heading_deg"] = heading_deg
        geom = {"type": "Point", "coordinates": pts[0]}
    else:
        geom = {"type": "LineString", "coordinates": pts}
    return {"type": "Feature", "geometry": geom, "properties": props}


def _polygon(pln, where, led):
    """GeoJSON rings (exterior first) of a PLN, or None when it has no exterior ring."""
    ext, holes = [], []
    for k, lsg in enumerate(pln.findall("LSG")):
        kind = lsg.get("A")
        led.attributes(lsg)
        if kind not in ("1", "2"):
            led.add(f"LSG type {kind} in a PLN", "ignored: a polygon's rings are of types 1 and 2")
        if kind in ("1", "2"):
            led.add(f"LSG type {kind} ({LSG_TYPES[int(kind)][0]}) in a PLN", "a ring of its polygon")
        ring = _vertices(lsg, f"{where}, ring {k}", led)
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


def _vertices(lsg, where, led) -> list:
    """The [lon, lat] of an LSG's points, each noted as a vertex (with its type)."""
    out = []
    for child in lsg:
        if child.tag != "PNT":
            led.add(f"element {child.tag} in an LSG", "ignored: a line string is made of points")
            continue
        kind = child.get("A")
        what = PNT_TYPES.get(int(kind) if kind and kind.isdigit() else None, (f"of no type {kind!r}",))[0]
        led.add(f"PNT type {kind} ({what}) in an LSG", "a vertex of its line string")
        led.attributes(child)
        out.append(_lonlat(child, where))
    return out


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
