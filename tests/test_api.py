"""The public API as a whole: every exported name exists, every error of the library is a
FieldplanError (a ValueError), so a caller catches bad input with one except clause."""

import inspect

import pytest

from fieldplan import controller
import fieldplan
from fieldplan import fields
from fieldplan import planner
PACKAGES = (controller, fields, planner)


@pytest.mark.parametrize("pkg", PACKAGES, ids=lambda p: p.__name__)
def test_every_exported_name_exists(pkg):
    missing = [n for n in pkg.__all__ if not hasattr(pkg, n)]
    assert not missing


@pytest.mark.parametrize("pkg", PACKAGES, ids=lambda p: p.__name__)
def test_every_exported_error_is_a_fieldplan_error(pkg):
    errors = [getattr(pkg, n) for n in pkg.__all__
              if inspect.isclass(getattr(pkg, n)) and issubclass(getattr(pkg, n), Exception)
              and not issubclass(getattr(pkg, n), Warning)]
    assert errors
    for e in errors:
        assert issubclass(e, fieldplan.FieldplanError) and issubclass(e, ValueError), e
    assert pkg.FieldplanError is fieldplan.FieldplanError


def test_errors_raised_for_bad_input_are_caught_as_one():
    with pytest.raises(fieldplan.FieldplanError):
        fields.load_field({"type": "FeatureCollection", "features": []})
    with pytest.raises(fieldplan.FieldplanError):
        planner.PlanConfig(candidates_per_leg=0)
    with pytest.raises(fieldplan.FieldplanError):
        controller.RobotParams.default().replace(track_m=-1.0)


# --- numpydoc on the public API (as python-control checks its own) -------------------------

import enum
import re
import textwrap


OWN = ("controller", "planner", "fields", "fieldplan")


def _public_objects():
    """Every exported function and class, and the public methods of the exported classes, once."""
    seen, out = set(), []
    for pkg in PACKAGES + (fieldplan,):
        for name in getattr(pkg, "__all__", []):
            obj = getattr(pkg, name)
            if id(obj) in seen or not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            seen.add(id(obj))
            out.append((f"{obj.__module__}.{obj.__qualname__}", obj))
            if inspect.isclass(obj) and not issubclass(obj, (BaseException, enum.Enum)):
                for m, f in inspect.getmembers(obj, lambda v: inspect.isfunction(v) or inspect.ismethod(v)):
                    f = getattr(f, "__func__", f)
                    own = f.__module__.split(".")[0] in OWN
                    if not m.startswith("_") and own and id(f) not in seen:
                        seen.add(id(f))
                        out.append((f"{obj.__module__}.{obj.__qualname__}.{m}", f))
    return out


def _sections(doc):
    """numpydoc sections of a docstring: {title: body lines}."""
    lines = textwrap.dedent(doc).splitlines()
    out, title = {}, None
    for i, line in enumerate(lines):
        if i + 1 < len(lines) and re.fullmatch(r"-{3,}", lines[i + 1].strip()) and line.strip():
            title = line.strip()
            out[title] = []
        elif title and not re.fullmatch(r"-{3,}", line.strip()):
            out[title].append(line)
    return out


def _documented(body):
    names = set()
    for line in body:
        m = re.match(r"^(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::|$)", line)
        if m and not line.startswith(" "):
            names.update(n.strip().lstrip("*") for n in m.group(1).split(","))
    return names


def _parameters(obj):
    fn = obj.__init__ if inspect.isclass(obj) else obj
    try:
        sig = inspect.signature(obj if inspect.isclass(obj) else fn)
    except (TypeError, ValueError):
        return []
    return [p for p in sig.parameters if p not in ("self", "cls") and not p.startswith("_")]


PUBLIC = _public_objects()


@pytest.mark.parametrize("name,obj", PUBLIC, ids=[n for n, _ in PUBLIC])
def test_numpydoc(name, obj):
    """Each public function, class and method has a summary line, a Parameters section naming
    every parameter, a Returns (or Yields) section where it returns something, and a Raises
    section where its own code raises."""
    doc = inspect.getdoc(obj)
    assert doc and doc.strip().splitlines()[0].strip(), f"{name}: no summary line"
    sec = _sections(doc)
    is_class = inspect.isclass(obj)
    if is_class and issubclass(obj, (BaseException, enum.Enum)):
        return
    params = [p for p in _parameters(obj)]
    if params:
        assert "Parameters" in sec, f"{name}: no Parameters section for {params}"
        missing = set(params) - _documented(sec["Parameters"])
        assert not missing, f"{name}: parameters not documented: {sorted(missing)}"
    if not is_class:
        src = inspect.getsource(obj)
        ret = inspect.signature(obj).return_annotation
        returns = re.search(r"^\s+(return|yield) \S", src, re.M) and ret not in (None, "None")
        if returns:
            assert "Returns" in sec or "Yields" in sec, f"{name}: no Returns section"
        if re.search(r"^\s+raise \w", src, re.M):
            assert "Raises" in sec, f"{name}: raises but has no Raises section"
