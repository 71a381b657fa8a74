"""Field files of any kind in: the formats fieldplan reads, the fields a file holds, and the
one field to plan.

==========================  ============================================================
GeoJSON (.geojson, .json)   FeatureCollection, bare Feature or (Multi)Polygon (fields.geojson)
ISOXML                      TASKDATA.XML, its folder or a zip, versions 3 and 4 (fields.isoxml)
KML/KMZ, Shapefile (.shp    through GDAL (pyogrio; fields.ogr)
or a .zip), GeoPackage, GPX
==========================  ============================================================

A file may hold several fields (a farm export, an ISOXML with hundreds of partfields):
:func:`read_fields` lists them, :func:`load_field` builds the one chosen by name or index.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from . import geojson, isoxml, ogr
from .field import Field, FieldError


@dataclass(frozen=True)
class FieldSource:
    """One field of a file, before it is projected: its place in the file, its name, its
    features as a GeoJSON FeatureCollection (WGS84 lon/lat, roles set), the format, what was
    read and by which rule, the area the file states (m^2, or None), and why it cannot be
    planned (None when nothing is known to be wrong)."""

    index: int
    name: str
    collection: dict
    format: str
    read: tuple[str, ...] = ()
    stated_area_m2: float | None = None
    problem: str | None = None

    def load(self) -> Field:
        """The field in local metres (:func:`fields.geojson.build_field`)."""
        if self.problem:
            raise FieldError(self.problem)
        return geojson.build_field(self.collection, self.name)


def file_format(path) -> str:
    """'geojson', 'isoxml' or 'gis' (GDAL) for a field file, by its name and first bytes."""
    path = os.fspath(path)
    if isoxml.is_isoxml(path):
        return "isoxml"
    if os.path.isdir(path):
        raise FieldError(f"{path!r} is a folder without a TASKDATA.XML")
    low = path.lower()
    if low.endswith((".geojson", ".json")):
        return "geojson"
    if low.endswith(ogr.SUFFIXES):
        return "gis"
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
    except OSError as exc:
        raise FieldError(f"cannot read field file {path!r}: {exc.strerror or exc}") from None
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if text.startswith((b"{", b"[")):
        return "geojson"
    if text.startswith(b"<") or head.startswith((b"PK", b"SQLite format 3")):
        return "gis"
    raise FieldError(f"field file {path!r}: unknown format; fieldplan reads GeoJSON, ISOXML "
                     "(TASKDATA.XML, a folder or a zip), KML/KMZ, Shapefile (.shp or .zip) and GeoPackage")


def read_fields(source) -> list[FieldSource]:
    """The fields of a file (path) or of a GeoJSON dict, in file order. Raises FieldError
    naming the file, element or feature and what is wrong when the file cannot be read at all;
    a field that cannot be used says so in its ``problem``."""
    if isinstance(source, dict):
        data, stem, fmt = geojson.as_collection(source), "field", "GeoJSON"
        notes = []
    else:
        path = os.fspath(source)
        if not os.path.exists(path):
            raise FieldError(f"field file {path!r} does not exist")
        stem = os.path.splitext(os.path.basename(path.rstrip("/")))[0]
        kind = file_format(path)
        if kind == "isoxml":
            return [FieldSource(index=i, name=c["name"], collection=c,
                                format=c["fieldplan_source"]["format"],
                                read=tuple(c["fieldplan_source"]["read"]),
                                stated_area_m2=c["fieldplan_source"]["stated_area_m2"],
                                problem=c["fieldplan_source"].get("problem"))
                    for i, c in enumerate(isoxml.read_taskdata(path))]
        if kind == "geojson":
            raw, stem = geojson.read_json(path)
            data, fmt, notes = geojson.as_collection(raw), "GeoJSON", []
        else:
            data = ogr.read_gis(path)
            fmt, notes = _gdal_format(path), data.pop("fieldplan_notes")
    out = []
    for i, (name, coll) in enumerate(geojson.split_fields(data, stem)):
        rules = {}
        for f in coll.get("features") or ():
            props = f.get("properties") if isinstance(f, dict) else None
            rule = props.get("fieldplan_rule") if isinstance(props, dict) else None
            if rule:
                rules[rule] = rules.get(rule, 0) + 1
        read = tuple(notes) + tuple(f"{n} feature(s): {r}" for r, n in rules.items())
        out.append(FieldSource(index=i, name=name, collection=coll, format=fmt, read=read))
    return out


def _gdal_format(path):
    low = os.fspath(path).lower()
    for suffix, name in ((".kmz", "KMZ"), (".kml", "KML"), (".shp", "Shapefile"), (".zip", "zipped Shapefile"),
                         (".gpkg", "GeoPackage"), (".gpx", "GPX")):
        if low.endswith(suffix):
            return name
    return "GDAL vector file"


def pick_field(sources: list[FieldSource], field=None) -> FieldSource:
    """The field chosen by name or index (int, or a string of digits when no field has that
    name); the only one when ``field`` is None. FieldError listing the fields otherwise."""
    if not sources:
        raise FieldError("the file holds no field")
    if field is None:
        if len(sources) == 1:
            return sources[0]
        raise FieldError(f"the file holds {len(sources)} fields ({_listing(sources)}); choose one by "
                         "name or index (--field on the command line)")
    names = [s.name for s in sources]
    if isinstance(field, str) and field in names:
        if names.count(field) > 1:
            raise FieldError(f"{names.count(field)} fields are named {field!r}; choose one by index")
        return sources[names.index(field)]
    try:
        k = int(field)
    except (TypeError, ValueError):
        raise FieldError(f"no field named {field!r} in the file ({_listing(sources)})") from None
    if not 0 <= k < len(sources):
        raise FieldError(f"field index {k} is out of range: the file holds {len(sources)} field(s), "
                         f"0 to {len(sources) - 1}")
    return sources[k]


def _listing(sources, n=6):
    items = [f"{s.index} {s.name!r}" for s in sources[:n]]
    if len(sources) > n:
        items.append(f"... {len(sources) - n} more")
    return ", ".join(items)


def load_field(source, field=None) -> Field:
    """Read a field file (path; any format of :func:`read_fields`) or a GeoJSON dict into a
    :class:`Field` in local metres; ``field`` (a name or an index) chooses one of several.

    Projects to the field's UTM zone around a local origin (see
    :func:`fields.geojson.build_field`). Raises FieldError naming the file, the feature or the
    element and what is wrong; repairs and guesses are FieldWarnings.
    """
    return pick_field(read_fields(source), field).load()


def read_zones(path, field: Field) -> list[tuple[str, object]]:
    """Management zones of a file (any format of :func:`read_fields`; every polygon is a zone,
    whatever its role) as (name, polygon in ``field``'s local metres) pairs, in file order."""
    import shapely
    if not os.path.exists(os.fspath(path)):
        raise FieldError(f"zones file {os.fspath(path)!r} does not exist")
    out = []
    for src in read_fields(path):
        for f in src.collection.get("features") or ():
            geom = f.get("geometry") if isinstance(f, dict) else None
            if not isinstance(geom, dict) or geom.get("type") not in ("Polygon", "MultiPolygon"):
                continue
            try:
                g = shapely.geometry.shape(geom)
            except Exception as exc:
                raise FieldError(f"zones file {os.fspath(path)!r}: unreadable polygon ({exc})") from None
            local = shapely.make_valid(shapely.transform(g, lambda a: field.from_lonlat(a)))
            props = f.get("properties") or {}
            name = geojson.field_name(props) or props.get("id") or props.get("zone") or f"zone{len(out) + 1}"
            out.append((str(name), local))
    if not out:
        raise FieldError(f"zones file {os.fspath(path)!r}: no polygon in it")
    return out
