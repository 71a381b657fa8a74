"""The plan's folder: every output made only when it is written, and what is written reads back."""

import json

from fieldplan import planner
from fieldplan.outputs import write_files
from fieldplan.planner import plots


def test_the_outputs_are_made_when_written_and_read_back(small_plan, tmp_path, monkeypatch):
    drawn = []
    real = plots.map_png
    monkeypatch.setattr(plots, "map_png", lambda plan: drawn.append(plan) or real(plan))
    files = planner.plan_files(small_plan)
    assert drawn == []                                   # nothing drawn yet
    write_files(tmp_path, files)
    assert drawn == [small_plan]                         # drawn once, as it was written
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)
    back = planner.read_plan(tmp_path / "plan.npz")
    assert [leg.duration_s for leg in back.legs] == [leg.duration_s for leg in small_plan.legs]
    assert len(json.loads((tmp_path / "report.json").read_text())["legs"]) == len(small_plan.legs)
    for name in ("map.png", "kappa.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "trajectory.csv").read_text().count("\n") > 100
