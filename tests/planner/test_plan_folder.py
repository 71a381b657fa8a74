"""The plan's folder: every output made only when it is written, and what is written reads back;
pictures drawn by a helper process are the pictures drawn here."""

import json
import os
import signal

import pytest

from fieldplan import helper, planner
from fieldplan.outputs import write_files
from fieldplan.planner import plots


def test_the_outputs_are_made_when_written_and_read_back(small_plan, tmp_path, monkeypatch):
    drawn = []
    real = plots.draw_map
    monkeypatch.setattr(plots, "draw_map", lambda d: drawn.append(d["name"]) or real(d))
    files = planner.plan_files(small_plan)
    assert drawn == []                                   # nothing drawn yet
    write_files(tmp_path, files)
    assert drawn == [small_plan.field.name]              # drawn once, as it was written
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)
    back = planner.read_plan(tmp_path / "plan.npz")
    assert [leg.duration_s for leg in back.legs] == [leg.duration_s for leg in small_plan.legs]
    assert len(json.loads((tmp_path / "report.json").read_text())["legs"]) == len(small_plan.legs)
    for name in ("map.png", "kappa.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "trajectory.csv").read_text().count("\n") > 100


PICTURES = ("map.png", "kappa.png")


def pictures(files, folder):
    """The pictures of a plan's outputs ``files`` as written into ``folder``, name -> bytes."""
    folder.mkdir()
    write_files(folder, {name: files[name] for name in PICTURES})
    return {name: (folder / name).read_bytes() for name in PICTURES}


@pytest.mark.skipif(not hasattr(os, "fork"), reason="a helper process is forked")
def test_pictures_drawn_by_a_helper_are_the_pictures_drawn_here(small_plan, tmp_path):
    here = pictures(planner.plan_files(small_plan), tmp_path / "here")
    with helper.Helper(plots.warm_up) as h:
        assert pictures(planner.plan_files(small_plan, helper=h), tmp_path / "helper") == here


@pytest.mark.skipif(not hasattr(os, "fork"), reason="a helper process is forked")
def test_a_helper_that_dies_leaves_its_pictures_drawn_here(small_plan, tmp_path):
    here = pictures(planner.plan_files(small_plan), tmp_path / "here")
    with helper.Helper(lambda: os.kill(os.getpid(), signal.SIGKILL)) as h:
        assert pictures(planner.plan_files(small_plan, helper=h), tmp_path / "fallback") == here
