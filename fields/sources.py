"""Field files of any kind in: the formats fieldplan reads, the fields a file holds, and the
one field to plan.

==========================  ============================================================
GeoJSON (.geojson, .json)   FeatureCollection, bare Feature or (Multi)Polygon (fieldplan.fields.geojson)
ISOXML                      TASKDATA.XML, its folder or a zip, versions 3 and 4 (fieldplan.fields.isoxml)
KML/KMZ, Shapefile (.shp    through GDAL (pyogrio; fieldplan.fields.ogr)
or a .zip), GeoPackage, GPX
==========================  ============================================================

A file may hold several fields (a farm export, an ISOXML with hundreds of partfields):
:func:`read_fields` lists them, :func:`load_field` builds the one chosen by name or index.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from . import build, geojson, isoxml, ogr
from .field import Field, FieldError
from .reading import ReadSettings


@dataclass(frozen=True)
class FieldSource:
    """One field of a file, before it is projected.

    Parameters
    ----------
    index : int
        Its place in the file.
    name : str
        Its name.
    collection : dict
        Its features as a GeoJSON FeatureCollection (WGS84 lon/lat, roles set).
    format : str
        The file's format.
    read : tuple of str, optional
        What was read and by which rule, in words.
    stated_area_m2 : float or None, optional
        The area the file states, m^2.
    problem : str or None, optional
        Why it cannot be planned (None when nothing is known to be wrong).
    """

    index: int
    name: str
    collection: dict
    format: str
    read: tuple[str, ...] = ()
    stated_area_m2: float | None = None
    problem: str | None = None

    def load(self, settings: ReadSettings | None = None) -> Field:
        """The field in local metres (:func:`fieldplan.fields.build.build_field`).

        Parameters
        ----------
        settings : ReadSettings, optional
            What the file leaves open (obstacle sizes, the heading tolerance; default ReadSettings()).

        Returns
        -------
        Field
            The field.

        Raises
        ------
        FieldError
            If the field has a known problem or cannot be built.
        """
        if self.problem:
            raise FieldError(self.problem)
        return build.build_field(self.collection, self.name, settings)


def file_format(path) -> str:
    """The format of a field file, by its name and first bytes.

    Parameters
    ----------
    path : str or os.PathLike
        The file or folder.

    Returns
    -------
    str
        'geojson', 'isoxml' or 'gis' (read by GDAL).

    Raises
    ------
    FieldError
        If the file does not exist or its format is not known.
    """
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
    """The fields of a file or of a GeoJSON dict, in file order.

    A field that cannot be used says so in its ``problem``.

    Parameters
    ----------
    source : str, os.PathLike or dict
        GeoJSON, ISOXML (TASKDATA.XML, its folder or a zip), or a GDAL format (KML/KMZ,
        Shapefile or a zip of one, GeoPackage, GPX); or a GeoJSON dict.

    Returns
    -------
    list of FieldSource
        The fields.

    Raises
    ------
    FieldError
        Naming the file, element or feature and what is wrong, when the file cannot be read at all.

    Examples
    --------
    >>> from fieldplan.fields import example_path, read_fields
    >>> [(s.index, s.name, s.format) for s in read_fields(example_path("foulum"))]
    [(0, 'foulum', 'GeoJSON')]
    """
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
        read = tuple(notes) + tuple(f"{n} feature(s): {r}" for r, n in rules.items()) + \
            property_ledger(coll, () if fmt == "GeoJSON" else GDAL_PROPERTIES)
        out.append(FieldSource(index=i, name=name, collection=coll, format=fmt, read=read))
    return out


#: The properties a feature's role reads (names are matched without case): every other property
#: a file gives is listed as ignored.
USED_PROPERTIES = {"boundary": {"row_width_m", "headland_m", "clearance_m", *geojson.NAME_KEYS},
                   "row": {"width"}, "obstacle": {"radius", "width_m", "name"},
                   "waypoint": {"id", "heading_deg", "dwell_s", "direction"}, "start": {"id", "heading_deg"},
                   "guidance": {"heading_deg", "name"}, "headland": {"name"}}
COMMON_PROPERTIES = {"role", "field", "fieldplan_rule"}
#: What the GDAL formats' reader reads of every feature besides (the words of its role, a point's id).
GDAL_PROPERTIES = ("name", "description", "id")


def property_ledger(collection, also_used=()) -> tuple:
    """Lines naming every property of a field's features that fieldplan does not read, with how
    many features of which role have it.

    Parameters
    ----------
    collection : dict
        A FeatureCollection with roles (or the geometry's default roles).
    also_used : sequence of str, optional
        Properties read of every feature besides (by the reader of the file's format).

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> coll = {"type": "FeatureCollection", "features": [
    ...     {"type": "Feature", "geometry": {"type": "Point", "coordinates": [9, 56]},
    ...      "properties": {"role": "waypoint", "id": "P1", "crop": "beet"}}]}
    >>> property_ledger(coll)
    ("property 'crop' of 1 waypoint feature(s): ignored, not used by fieldplan",)
    """
    counts = {}
    for f in collection.get("features") or ():
        props = f.get("properties") if isinstance(f, dict) else None
        if not isinstance(props, dict):
            continue
        role = geojson.role_of(f)
        used = USED_PROPERTIES.get(role, set()) | COMMON_PROPERTIES | set(also_used)
        for k in props:
            if str(k).lower() not in used:
                counts[(k, role)] = counts.get((k, role), 0) + 1
    return tuple(f"property {k!r} of {n} {role} feature(s): ignored, not used by fieldplan"
                 for (k, role), n in counts.items())


def _gdal_format(path):
    low = os.fspath(path).lower()
    for suffix, name in ((".kmz", "KMZ"), (".kml", "KML"), (".shp", "Shapefile"), (".zip", "zipped Shapefile"),
                         (".gpkg", "GeoPackage"), (".gpx", "GPX")):
        if low.endswith(suffix):
            return name
    return "GDAL vector file"


def pick_field(sources: list[FieldSource], field=None) -> FieldSource:
    """The field chosen by name or index.

    Parameters
    ----------
    sources : list of FieldSource
        The fields of a file.
    field : str or int, optional
        A name, or an index (an int, or a string of digits when no field has that name); None
        for the only one.

    Returns
    -------
    FieldSource
        The field.

    Raises
    ------
    FieldError
        Listing the fields, when none or several match.
    """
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


def load_field(source, field=None, *, settings: ReadSettings | None = None) -> Field:
    """Read a field file or a GeoJSON dict into a :class:`Field` in local metres.

    Projects to the field's UTM zone around a local origin (see
    :func:`fieldplan.fields.build.build_field`); repairs and guesses are FieldWarnings.

    Parameters
    ----------
    source : str, os.PathLike or dict
        A path (any format of :func:`read_fields`) or a GeoJSON dict.
    field : str or int, optional
        A name or an index, to choose one of several fields.
    settings : ReadSettings, optional
        What the file leaves open: the keep-out of an obstacle point or line that states no
        size, how far a heading between rows may be off its row (default ReadSettings()).

    Returns
    -------
    Field
        The field.

    Raises
    ------
    FieldError
        Naming the file, the feature or the element and what is wrong.

    Examples
    --------
    >>> from fieldplan.fields import example_path, load_field
    >>> field = load_field(example_path("small"))
    >>> field.name, field.epsg, len(field.rows), [w.id for w in field.waypoints]
    ('small', 32632, 60, ['P01', 'P02', 'P03'])
    >>> round(field.area_ha, 2)
    0.12
    """
    return pick_field(read_fields(source), field).load(settings)


def read_zones(path, field: Field) -> list[tuple[str, object]]:
    """Management zones of a file: every polygon is a zone, whatever its role.

    Parameters
    ----------
    path : str or os.PathLike
        Any format of :func:`read_fields`.
    field : Field
        The field whose local metres the zones are given in.

    Returns
    -------
    list of (str, shapely.Polygon)
        Names and polygons, in file order.

    Raises
    ------
    FieldError
        If the file holds no polygon.
    """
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
