"""The data-only plan file: what is read back is the plan written, the paths' numbers are stored
as its format says (read here by a decoder of its own), a file of the version before is read, a
file of another version or of another kind is refused in one line, and a crafted file cannot run
code."""

import io
import json
import os
import struct

import numpy as np
import pytest

from fieldplan.planner.plan_file import DOCUMENT, PlanFileError, plan_bytes, read_plan, write_plan


@pytest.fixture(scope="module")
def plan(small_plan):
    return small_plan


def test_what_is_read_is_what_was_written(plan, tmp_path):
    write_plan(plan, tmp_path / "plan.npz")
    again = read_plan(tmp_path)                                  # the folder finds its plan.npz
    assert again.config == plan.config and again.robot == plan.robot and again.order == plan.order
    assert again.field.boundary.equals_exact(plan.field.boundary, 0.0)
    assert [r.line.coords[:] for r in again.field.rows] == [r.line.coords[:] for r in plan.field.rows]
    assert again.field.waypoints == plan.field.waypoints
    timed = 0
    for a, b in zip(plan.legs, again.legs):
        assert (a.status, a.reason, a.rails, a.timings_s) == (b.status, b.reason, b.rails, b.timings_s)
        assert (b.chosen is None) == (a.chosen is None) and (b.trajectory is b.chosen.trajectory)
        for ca, cb in zip((c.in_full() for c in a.candidates), b.candidates):   # kept on disk, read back
            assert (ca.family, ca.verdict, ca.reasons, ca.score) == (cb.family, cb.verdict, cb.reasons, cb.score)
            if ca.trajectory is not None:
                t = np.linspace(0.0, ca.trajectory.duration_s, 700)
                sa, sb = ca.trajectory.sample(t), cb.trajectory.sample(t)
                assert all(np.array_equal(sa[k], sb[k], equal_nan=True) for k in sa)
                timed += 1
    assert timed >= 2


def reference_unpack(planes, axis):
    """The format's packed numbers read with the struct module, word by word: byte j of word i
    is planes[j] at i (the words along ``axis`` last), each word XOR the previous (after
    unpacking) along that axis, as a little-endian double."""
    planes = np.asarray(planes)
    inner = planes.shape[1:]
    flat = [bytes(planes[j].ravel().tolist()) for j in range(8)]
    n = inner[-1]
    out = []
    for start in range(0, len(flat[0]), n):
        prev = 0
        for i in range(start, start + n):
            word = int.from_bytes(bytes(flat[j][i] for j in range(8)), "little") ^ prev
            out.append(struct.unpack("<d", word.to_bytes(8, "little"))[0])
            prev = word
    return np.moveaxis(np.array(out).reshape(inner), -1, axis)


def test_the_paths_numbers_are_stored_as_the_format_says(plan):
    npz = np.load(io.BytesIO(plan_bytes(plan)), allow_pickle=False)
    doc = json.loads(npz[DOCUMENT].tobytes())
    assert doc["version"] == 2
    leg = next(leg for leg in plan.legs if leg.chosen is not None)
    piece = (leg.chosen.path.pieces if hasattr(leg.chosen.path, "pieces") else [leg.chosen.path])[0]
    stored = doc["legs"][leg.index]["candidates"][doc["legs"][leg.index]["chosen"]]
    c, x = npz[stored["path"]["pieces"][0]["c"]], npz[stored["path"]["pieces"][0]["x"]]
    assert c.dtype == np.uint8 and c.shape == (8, 4, 3, piece.spline.x.size - 1)
    assert reference_unpack(c, 1).tobytes() == piece.spline.c.tobytes()          # bit for bit
    assert reference_unpack(x, 0).tobytes() == piece.spline.x.tobytes()
    # neighbours share their high bytes: the sign and exponent planes are mostly zeros
    assert np.mean(c[7] == 0) > 0.5 and np.mean(x[7] == 0) > 0.9


def test_a_plan_file_of_version_1_is_read(plan, tmp_path):
    """Version 1 stored the paths' numbers as they are: the file of the version before, made
    from this one's with the reference decoder."""
    npz = np.load(io.BytesIO(plan_bytes(plan)), allow_pickle=False)
    doc = json.loads(npz[DOCUMENT].tobytes())
    arrays = {k: npz[k] for k in npz.files if k != DOCUMENT}
    for leg in doc["legs"]:
        for cand in leg["candidates"]:
            for piece in (cand["path"] or {"pieces": []})["pieces"]:
                arrays[piece["c"]] = reference_unpack(arrays[piece["c"]], 1)
                arrays[piece["x"]] = reference_unpack(arrays[piece["x"]], 0)
            for t in cand["trajectory"] or []:
                arrays[t["grid"]] = reference_unpack(arrays[t["grid"]], 0)
                arrays[t["sd"]] = reference_unpack(arrays[t["sd"]], 0)
    doc["version"] = 1
    (tmp_path / "v1.npz").write_bytes(_archive(doc, **arrays))
    again = read_plan(tmp_path / "v1.npz")
    for a, b in zip(plan.legs, again.legs):
        if a.trajectory is not None:
            t = np.linspace(0.0, a.trajectory.duration_s, 500)
            sa, sb = a.trajectory.sample(t), b.trajectory.sample(t)
            assert all(np.array_equal(sa[k], sb[k], equal_nan=True) for k in sa)


def test_a_path_s_numbers_not_packed_in_a_file_of_version_2_are_refused(plan, tmp_path):
    npz = np.load(io.BytesIO(plan_bytes(plan)), allow_pickle=False)
    doc = json.loads(npz[DOCUMENT].tobytes())
    arrays = {k: npz[k] for k in npz.files if k != DOCUMENT}
    piece = doc["legs"][0]["candidates"][0]["path"]["pieces"][0]
    arrays[piece["c"]] = reference_unpack(arrays[piece["c"]], 1)             # as version 1 stored them
    (tmp_path / "p.npz").write_bytes(_archive(doc, **arrays))
    with pytest.raises(PlanFileError, match="damaged plan file .*expected 8 byte planes of uint8, got float64"):
        read_plan(tmp_path / "p.npz")


def test_packed_numbers_keep_every_bit_of_awkward_values():
    from fieldplan.planner.plan_file import packed, unpacked
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 50, 3)) * 10.0 ** rng.integers(-300, 300, size=(4, 50, 3))
    a[0, :5, 0] = [np.nan, -np.nan, np.inf, -np.inf, -0.0]
    a[1, :3, 1] = [5e-324, -5e-324, np.finfo(float).max]
    a[2, 7, 2] = np.frombuffer(struct.pack("<Q", 0x7FF8_0000_DEAD_BEEF), "<f8")[0]      # a nan with a payload
    for axis in (0, 1, 2):
        p = packed(a, axis)
        assert unpacked(p, axis).tobytes() == a.tobytes()
        assert reference_unpack(p, axis).tobytes() == a.tobytes()


def _archive(doc, **arrays):
    buf = io.BytesIO()
    np.savez(buf, **{DOCUMENT: np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)}, **arrays)
    return buf.getvalue()


class Payload:
    """Unpickling this creates a file: what a crafted plan would do if it were unpickled."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_a_crafted_file_runs_nothing_and_is_refused(plan, tmp_path):
    marker = tmp_path / "ran"
    doc = json.loads(np.load(io.BytesIO(plan_bytes(plan)), allow_pickle=False)[DOCUMENT].tobytes())
    ref = doc["legs"][0]["candidates"][0]["path"]["pieces"][0]["c"]
    evil = np.empty(1, dtype=object)
    evil[0] = Payload(str(marker))
    as_document = io.BytesIO()
    np.savez(as_document, **{DOCUMENT: evil})                # a pickled object where the JSON belongs
    for name, data in (("in the document's place", as_document.getvalue()),
                       ("behind a path", _archive(doc, **{ref: evil}))):
        path = tmp_path / "evil.npz"
        path.write_bytes(data)
        with pytest.raises(PlanFileError, match="evil.npz"):
            read_plan(path)
        assert not marker.exists(), name


@pytest.mark.parametrize("change,match", [
    (lambda d: d.update(version=3), "version 3; this fieldplan .* reads versions 1, 2"),
    (lambda d: d.update(schema="something else"), "not a fieldplan plan file"),
    (lambda d: d["legs"][0].update(status="maybe"), "damaged plan file"),
    (lambda d: d["config"].update(seed=-1), "seed"),
])
def test_another_version_or_a_damaged_file_is_refused(plan, tmp_path, change, match):
    npz = np.load(io.BytesIO(plan_bytes(plan)), allow_pickle=False)
    doc = json.loads(npz[DOCUMENT].tobytes())
    change(doc)
    arrays = {k: npz[k] for k in npz.files if k != DOCUMENT}
    (tmp_path / "p.npz").write_bytes(_archive(doc, **arrays))
    with pytest.raises(PlanFileError, match=match):
        read_plan(tmp_path / "p.npz")


def test_not_a_plan_file_is_refused(tmp_path):
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    with pytest.raises(PlanFileError, match="not a fieldplan plan file"):
        read_plan(tmp_path / "x.npz")
    with pytest.raises(PlanFileError, match="not found"):
        read_plan(tmp_path / "missing")
    np.savez(tmp_path / "y.npz", a=np.zeros(3))
    with pytest.raises(PlanFileError, match="no plan.json"):
        read_plan(tmp_path / "y.npz")
    assert sorted(os.listdir(tmp_path)) == ["x.npz", "y.npz"]
