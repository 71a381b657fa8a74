"""The data-only plan file: what is read back is the plan written, the paths' numbers are stored
as its format says (read here by a decoder of its own), files of the versions before are read, a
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


def reference_coefficients(npz, stored):
    """A stored spline's coefficients (4, n, 3) by the format's definition: whole ("c"), or
    rebuilt from c[1] and c[3] of every piece and the last piece whole ("c1", "c3", "last"):
    piece i of length h between knots x_i, x_i+1 is the cubic with values g_i = c3_i, g_i+1
    (the next piece's c3) and second derivatives 2 c1_i, 2 c1_i+1 there:
    c0 = (gamma_i+1 - gamma_i) / (6 h), c2 = (g_i+1 - g_i) / h - h (2 gamma_i + gamma_i+1) / 6."""
    if "c" in stored:
        return reference_unpack(npz[stored["c"]], 1)
    c1, c3 = reference_unpack(npz[stored["c1"]], 0), reference_unpack(npz[stored["c3"]], 0)
    last, x = reference_unpack(npz[stored["last"]], 0), reference_unpack(npz[stored["x"]], 0)
    n = len(c3)
    c = np.empty((4, n, 3))
    for i in range(n - 1):
        h = x[i + 1] - x[i]
        for k in range(3):
            g0, g1, y0, y1 = c3[i, k], c3[i + 1, k], 2.0 * c1[i, k], 2.0 * c1[i + 1, k]
            c[:, i, k] = [(y1 - y0) / (6.0 * h), c1[i, k], (g1 - g0) / h - h * (2.0 * y0 + y1) / 6.0, g0]
    c[:, n - 1] = last
    return c


def test_the_paths_numbers_are_stored_as_the_format_says(plan):
    npz = np.load(io.BytesIO(plan_bytes(plan)), allow_pickle=False)
    doc = json.loads(npz[DOCUMENT].tobytes())
    assert doc["version"] == 3
    kinds = set()
    for leg, stored_leg in zip(plan.legs, doc["legs"]):
        for cand, stored in zip((c.in_full() for c in leg.candidates), stored_leg["candidates"]):
            if cand.path is None:
                continue
            pieces = cand.path.pieces if hasattr(cand.path, "pieces") else [cand.path]
            for piece, sp in zip(pieces, stored["path"]["pieces"]):
                kinds.add("c" in sp)
                assert reference_coefficients(npz, sp).tobytes() == piece.spline.c.tobytes()   # bit for bit
                assert reference_unpack(npz[sp["x"]], 0).tobytes() == piece.spline.x.tobytes()
    assert False in kinds                     # smoothing splines kept by their parts
    leg = next(leg for leg in plan.legs if leg.chosen is not None)
    piece = (leg.chosen.path.pieces if hasattr(leg.chosen.path, "pieces") else [leg.chosen.path])[0]
    stored = doc["legs"][leg.index]["candidates"][doc["legs"][leg.index]["chosen"]]["path"]["pieces"][0]
    c1, x = npz[stored["c1"]], npz[stored["x"]]              # the chosen path: a smoothing spline
    assert c1.dtype == np.uint8 and c1.shape == (8, 3, piece.spline.x.size - 1)
    # neighbours share their high bytes: the sign and exponent planes are mostly zeros
    assert np.mean(c1[7] == 0) > 0.5 and np.mean(x[7] == 0) > 0.9


def test_a_spline_the_format_cannot_rebuild_bit_for_bit_is_stored_whole(plan, tmp_path):
    """A path moved by an offset (its values moved, its slopes not: rebuilt from the moved
    values, a slope differs in its last bits) and one with a subnormal second derivative (halved,
    it loses a bit) are kept whole, and read back bit for bit like the others."""
    import dataclasses
    from fieldplan.planner.path import SmoothPath
    from fieldplan.planner.spline import Spline
    leg = next(leg for leg in plan.legs
               if sum(not hasattr(c.in_full().path, "pieces") for c in leg.candidates if c.in_full().path) >= 2)
    cands = [c.in_full() for c in leg.candidates]
    k0, k1 = [k for k, c in enumerate(cands) if c.path is not None and not hasattr(c.path, "pieces")][:2]
    moved = cands[k0].path.shifted([31.7, -12.9, 0.3])
    tiny_c = cands[k1].path.spline.c.copy()
    tiny_c[1, 5, 0] = 3e-310
    tiny = SmoothPath(Spline(tiny_c, cands[k1].path.spline.x), cands[k1].path.length_m)
    cands[k0] = dataclasses.replace(cands[k0], path=moved, trajectory=None)
    cands[k1] = dataclasses.replace(cands[k1], path=tiny, trajectory=None)
    changed = dataclasses.replace(leg, candidates=tuple(cands))
    other = dataclasses.replace(plan, legs=tuple(changed if l is leg else l for l in plan.legs))
    data = plan_bytes(other)
    npz = np.load(io.BytesIO(data), allow_pickle=False)
    doc = json.loads(npz[DOCUMENT].tobytes())
    stored = doc["legs"][leg.index]["candidates"]
    assert "c" in stored[k0]["path"]["pieces"][0] and "c" in stored[k1]["path"]["pieces"][0]
    assert sum("c1" in p for c in stored if c["path"] for p in c["path"]["pieces"]) >= 1   # the others by parts
    (tmp_path / "p.npz").write_bytes(data)
    again = read_plan(tmp_path / "p.npz").legs[leg.index].candidates
    for k, path in ((k0, moved), (k1, tiny)):
        assert again[k].in_full().path.spline.c.tobytes() == path.spline.c.tobytes()


@pytest.mark.parametrize("version", [1, 2])
def test_a_plan_file_of_a_version_before_is_read(plan, tmp_path, version):
    """Version 1 stored the paths' numbers as they are, version 2 packed and every spline
    whole: the files of the versions before, made from this one's with the reference decoder
    (and its packing, the module's tested below)."""
    from fieldplan.planner.plan_numbers import packed
    npz = np.load(io.BytesIO(plan_bytes(plan)), allow_pickle=False)
    doc = json.loads(npz[DOCUMENT].tobytes())
    arrays = {k: npz[k] for k in npz.files if k != DOCUMENT}
    store = (lambda a, axis: a) if version == 1 else packed
    for leg in doc["legs"]:
        for cand in leg["candidates"]:
            for piece in (cand["path"] or {"pieces": []})["pieces"]:
                c = reference_coefficients(arrays, piece)
                for key in ("c1", "c3", "last"):
                    arrays.pop(piece.pop(key, None), None)
                piece["c"] = piece["x"] + "c"
                arrays[piece["c"]] = store(c, 1)
                arrays[piece["x"]] = store(reference_unpack(arrays[piece["x"]], 0), 0)
            for t in cand["trajectory"] or []:
                arrays[t["grid"]] = store(reference_unpack(arrays[t["grid"]], 0), 0)
                arrays[t["sd"]] = store(reference_unpack(arrays[t["sd"]], 0), 0)
    doc["version"] = version
    (tmp_path / "old.npz").write_bytes(_archive(doc, **arrays))
    again = read_plan(tmp_path / "old.npz")
    for a, b in zip(plan.legs, again.legs):
        if a.trajectory is not None:
            t = np.linspace(0.0, a.trajectory.duration_s, 500)
            sa, sb = a.trajectory.sample(t), b.trajectory.sample(t)
            assert all(np.array_equal(sa[k], sb[k], equal_nan=True) for k in sa)


def test_a_path_s_numbers_not_packed_in_a_file_of_version_3_are_refused(plan, tmp_path):
    npz = np.load(io.BytesIO(plan_bytes(plan)), allow_pickle=False)
    doc = json.loads(npz[DOCUMENT].tobytes())
    arrays = {k: npz[k] for k in npz.files if k != DOCUMENT}
    piece = doc["legs"][0]["candidates"][0]["path"]["pieces"][0]
    key = "c" if "c" in piece else "c1"
    arrays[piece[key]] = reference_unpack(arrays[piece[key]], 1 if key == "c" else 0)   # as version 1 stored them
    (tmp_path / "p.npz").write_bytes(_archive(doc, **arrays))
    with pytest.raises(PlanFileError, match="damaged plan file .*expected 8 byte planes of uint8, got float64"):
        read_plan(tmp_path / "p.npz")


def test_packed_numbers_keep_every_bit_of_awkward_values():
    from fieldplan.planner.plan_numbers import packed, unpacked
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
    ref = doc["legs"][0]["candidates"][0]["path"]["pieces"][0]["x"]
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
    (lambda d: d.update(version=4), "version 4; this fieldplan .* reads versions 1, 2, 3"),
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
