"""The data-only plan file: what is read back is the plan written, a file of another version or
of another kind is refused in one line, and a crafted file cannot run code."""

import io
import json
import os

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
    (lambda d: d.update(version=2), "version 2; this fieldplan .* reads version 1"),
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
