"""Candidates kept on disk: a survey holds in memory the scores and reasons of the candidates
it did not choose and none of their arrays, nor the splines of the paths it chose; it reads
them back whole, and writes the same outputs and the same evaluation as a plan that holds every
candidate in memory."""

import dataclasses
import io
import multiprocessing
import pickle

import numpy as np
import pytest

from fieldplan import fields, planner
from fieldplan.outputs import dumps_json
from fieldplan.planner import montecarlo, page, report
from fieldplan.planner.plan_file import plan_bytes
from fieldplan.planner.spool import Carried, Carrier, Kept, Spool
from fieldplan.planner.uncertainty import UncertaintySpec


def _array_bytes(obj, seen=None) -> int:
    """The bytes of every distinct numpy array reachable from obj (the memory it holds), not
    counting what a spool keeps in memory of what it read back (a few objects, shared)."""
    seen = set() if seen is None else seen
    if id(obj) in seen or isinstance(obj, Spool):
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        base = obj
        while isinstance(base.base, np.ndarray):
            base = base.base
        if id(base) in seen and base is not obj:
            return 0
        seen.add(id(base))
        return base.nbytes
    if isinstance(obj, (str, bytes, int, float, bool, type(None))):
        return 0
    if isinstance(obj, dict):
        return sum(_array_bytes(v, seen) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(_array_bytes(v, seen) for v in obj)
    out = _array_bytes(getattr(obj, "__dict__", {}), seen)
    for s in getattr(type(obj), "__slots__", ()):
        out += _array_bytes(getattr(obj, s, None), seen) if hasattr(obj, s) else 0
    return out


def _in_full(plan):
    """The plan with every candidate in memory (the chosen ones are the same objects)."""
    legs = tuple(dataclasses.replace(leg, candidates=tuple(c.in_full() for c in leg.candidates))
                 for leg in plan.legs)
    return dataclasses.replace(plan, legs=legs)


@pytest.fixture(scope="module")
def plan(small_plan):
    return small_plan


def test_a_survey_keeps_of_the_candidates_not_chosen_what_the_outputs_need(plan, small_field):
    light_bytes = full_bytes = 0
    for leg in plan.legs:
        alone = planner.plan_leg(small_field, plan.robot, leg.start, leg.goal, plan.config, index=leg.index)
        assert [c.family for c in alone.candidates] == [c.family for c in leg.candidates]
        for c, ref in zip(leg.candidates, alone.candidates):
            if c is leg.chosen or not c.smoothed:
                assert c.light is None
                continue
            assert c.path is None and c.trajectory is None and c.light is not None
            # pickled in the worker, kept in this process's spool as they came (not in memory)
            assert isinstance(c.light.kept, Kept) and isinstance(c.light.outline, Kept)
            whole = c.in_full()
            # what was kept is the candidate the leg planned alone in this process has
            assert np.array_equal(whole.path(np.linspace(0, ref.path.length_m, 501), 0),
                                  ref.path(np.linspace(0, ref.path.length_m, 501), 0))
            assert np.array_equal(c.path_xy, ref.path_xy)
            assert c.duration_s == (ref.trajectory.duration_s if ref.trajectory is not None else None)
            assert (c.score, c.reasons, c.timed, c.verdict) == (ref.score, ref.reasons, ref.timed, ref.verdict)
            light_bytes += _array_bytes(c)
            full_bytes += _array_bytes(whole)
        # the chosen path is the one planned alone, its splines on disk
        s = np.linspace(0, leg.chosen.path.length_m, 701)
        for order in range(3):
            assert np.array_equal(leg.chosen.path(s, order), alone.chosen.path(s, order))
        t = np.linspace(0, leg.duration_s, 301)
        assert np.array_equal(leg.trajectory.sample(t)["pose"], alone.trajectory.sample(t)["pose"])
        assert _array_bytes(leg.chosen.path) == 0 < _array_bytes(alone.chosen.path)
        assert all(isinstance(p._kept, Kept) for p in getattr(leg.chosen.path, "pieces", (leg.chosen.path,)))
    assert light_bytes == 0 < full_bytes              # nothing of theirs in memory but scalars


def test_the_outputs_and_the_evaluation_of_a_light_plan_are_those_of_the_plan_in_full(plan):
    full = _in_full(plan)
    assert dumps_json(fields.plan_features(plan)) == dumps_json(fields.plan_features(full))
    assert fields.plan_kml(plan, kappa_limit=14.4) == fields.plan_kml(full, kappa_limit=14.4)
    assert report.survey_report(plan) == report.survey_report(full)
    assert page.plan_html(plan) == page.plan_html(full)
    a, b = (np.load(io.BytesIO(plan_bytes(p)), allow_pickle=False) for p in (plan, full))
    assert sorted(a.files) == sorted(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)
    spec = UncertaintySpec.parse("eta=0.1")
    ta = montecarlo.build_tasks(plan, 3, spec, 0)
    tb = montecarlo.build_tasks(full, 3, spec, 0)
    assert len(ta) == len(tb) > len(plan.legs)
    for x, y in zip(ta, tb):
        (tx, wx), (ty, wy) = montecarlo.prepare(x), montecarlo.prepare(y)
        t = np.linspace(0.0, ty.duration_s, 300)
        assert wx == wy
        assert np.array_equal(tx.sample(t)["pose"], ty.sample(t)["pose"])


def _load_in_child(kept, queue):
    queue.put(kept.load())


def test_kept_objects_read_back_anywhere_and_travel_whole_when_pickled():
    spool = Spool()
    kept = [spool.keep({"n": k, "a": np.arange(k * 1000.0)}) for k in range(1, 6)]
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_load_in_child, args=(kept[3], queue))
    child.start()
    got = queue.get(timeout=60)
    child.join(60)
    assert got["n"] == 4 and np.array_equal(got["a"], np.arange(4000.0))
    # reads at positions: the child moved nothing of the parent's file
    assert [k.load()["n"] for k in kept] == [1, 2, 3, 4, 5]
    again = pickle.loads(pickle.dumps(kept[1]))
    assert isinstance(again, Carried) and np.array_equal(again.load()["a"], np.arange(2000.0))


def test_objects_read_back_shared_are_the_last_few_and_no_more():
    spool = Spool()
    kept = [spool.keep(np.full(1000, float(k))) for k in range(3 * Spool.SHARED)]
    first = [k.shared() for k in kept]
    assert all(np.array_equal(a, np.full(1000, float(k))) for k, a in enumerate(first))
    # the last SHARED read are the same objects when read again, the earlier ones read anew
    again = [k.shared() for k in kept[-Spool.SHARED:]]
    assert all(a is b for a, b in zip(again, first[-Spool.SHARED:]))
    assert kept[0].shared() is not first[0] and np.array_equal(kept[0].shared(), first[0])
    # a shared object made from the kept one (a spline's derivatives) is kept apart from it
    negated = kept[-1].shared(np.negative)
    assert np.array_equal(negated, -first[-1]) and kept[-1].shared(np.negative) is negated


def test_objects_kept_by_a_worker_go_into_the_spool_as_their_bytes():
    """What a worker's Carrier keeps travels pickled as its bytes and goes into the caller's
    spool as they are: the spool holds exactly pickle's bytes of the object (written once, in
    the worker), and reads back an equal object; a handle of the spool is taken as it is."""
    obj = {"n": 3, "a": np.arange(5000.0), "t": (1.5, "x")}
    carried = pickle.loads(pickle.dumps(Carrier().keep(obj)))   # as a worker's result arrives
    spool = Spool()
    spool.keep("something before it")
    at = spool.size_bytes
    kept = spool.adopt(carried)
    assert isinstance(kept, Kept) and spool.size_bytes - at == len(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))
    assert spool.read(at, spool.size_bytes - at) == pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    back = kept.load()
    assert back["n"] == 3 and back["t"] == (1.5, "x") and np.array_equal(back["a"], obj["a"])
    assert spool.adopt(kept) is kept and spool.size_bytes - at == len(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))
