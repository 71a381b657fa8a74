"""The package's shared base (fieldplan.checks, .outputs, .pool, .jit): each against what it
promises, checked from outside."""

import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from fieldplan import checks, outputs, pool
from fieldplan.errors import FieldplanError


# -- checks -----------------------------------------------------------------------------------

@pytest.mark.parametrize("value,rng,ok", [
    (0.5, checks.Range(0.0, 1.0), True), (0.0, checks.Range(0.0, 1.0, lo_open=True), False),
    (1.0, checks.Range(0.0, 1.0, hi_open=True), False), (True, checks.Range(), False),
    (math.nan, checks.Range(), False), (math.inf, checks.Range(), False), (3, checks.Range(integer=True), True),
    (3.0, checks.Range(integer=True), False), (np.float64(2.5), checks.Range(0, 3), True), ("1", checks.Range(), False),
])
def test_a_number_is_in_its_range_or_named(value, rng, ok):
    if ok:
        assert checks.number("x_m", value, rng) == value
    else:
        with pytest.raises(FieldplanError, match=r"^'x_m' = .*: expected (a number|an integer) in "):
            checks.number("x_m", value, rng)


def test_numbers_per_run_and_their_shapes():
    rng = checks.Range(0.0, lo_open=True)
    assert checks.numbers("g", [[1, 2, 3], [4, 5, 6]], rng, width=3).shape == (2, 3)
    with pytest.raises(FieldplanError, match="shape"):
        checks.numbers("g", [1, 2], rng, width=3)
    with pytest.raises(FieldplanError, match=r"'g' = -1.0"):
        checks.numbers("g", [1.0, -1.0], rng)


# -- outputs ----------------------------------------------------------------------------------

def test_atomic_write_replaces_whole_or_not_at_all(tmp_path):
    p = tmp_path / "a.txt"
    outputs.atomic_write(p, "first")

    with pytest.raises(TypeError):
        outputs.atomic_write(p, 12345)                 # neither text nor bytes: nothing written
    assert p.read_text() == "first" and sorted(os.listdir(tmp_path)) == ["a.txt"]
    with pytest.raises(outputs.OutputError, match="cannot write"):
        outputs.atomic_write(tmp_path / "missing" / "b.txt", "x")


def _slow_writer(chunks, seen):
    """A writer of ``chunks`` 1 kB chunks, 5 ms apart, noting the thread it runs in."""
    import time

    def write(fh):
        seen.append(threading.current_thread())
        for _ in range(chunks):
            fh.write(b"x" * 1024)
            time.sleep(0.005)
    return write


def test_write_files_writes_the_writer_beside_the_others(tmp_path):
    seen = []
    outputs.write_files(tmp_path, {"plan.bin": _slow_writer(20, seen), "a.txt": "a\n", "b.bin": b"b"})
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.bin", "plan.bin"]
    assert (tmp_path / "plan.bin").stat().st_size == 20 * 1024 and (tmp_path / "a.txt").read_text() == "a\n"
    assert seen and seen[0] is not threading.main_thread()             # in a thread of its own


@pytest.mark.parametrize("failure", [KeyboardInterrupt, RuntimeError])
def test_write_files_stops_the_writer_when_another_fails(tmp_path, failure):
    """An interrupt or an error while the others are written stops the writer at its next write
    (long before its 10 s): no file of it, no temporary file, the failure raised."""
    import time

    def fail(fh):
        time.sleep(0.05)
        raise failure("stop")
    t0 = time.perf_counter()
    with pytest.raises(failure):
        outputs.write_files(tmp_path, {"plan.bin": _slow_writer(2000, []), "a.txt": "a", "bad.bin": fail})
    assert time.perf_counter() - t0 < 2.0
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_deferred_contents_are_made_while_the_writer_runs_and_before_any_other_is_written(tmp_path):
    """The writer cannot finish until the deferred content is made (it waits for it): made
    after the writer, the call would time out. The content made sees no other file written."""
    made, seen = threading.Event(), []

    def writer(fh):
        assert made.wait(timeout=10), "the deferred content was not made beside the writer"
        fh.write(b"plan")

    def make():
        seen.append(sorted(p for p in os.listdir(tmp_path) if not p.startswith(".tmp-")))
        made.set()
        return "b\n"
    outputs.write_files(tmp_path, {"plan.bin": writer, "a.txt": "a\n", "b.txt": outputs.Deferred(make)})
    assert seen == [[]]                                  # nothing written before it was made
    assert (tmp_path / "b.txt").read_text() == "b\n" and (tmp_path / "plan.bin").read_bytes() == b"plan"
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.txt", "plan.bin"]
    assert sys.getswitchinterval() == pytest.approx(0.005)    # the interpreter's default, back


@pytest.mark.parametrize("with_writer", [True, False])
def test_a_deferred_content_that_fails_leaves_no_file_at_all(tmp_path, with_writer):
    def make():
        raise RuntimeError("the picture failed")
    files = {"a.txt": "a", "b.png": outputs.Deferred(make)}
    if with_writer:
        files = {"plan.bin": _slow_writer(2000, []), **files}
    with pytest.raises(RuntimeError, match="the picture failed"):
        outputs.write_files(tmp_path, files)
    assert os.listdir(tmp_path) == []


_SIGNALLED_WRITER = """
import signal, sys, time
from fieldplan import outputs
from fieldplan.exits import on_signal
signal.signal(signal.SIGTERM, on_signal)                 # the command line's handlers
signal.signal(signal.SIGINT, signal.default_int_handler)
def slow(fh):
    for _ in range(600):
        time.sleep(0.05)
        fh.write(b"x" * 1024)
try:
    outputs.write_files(sys.argv[1], {"plan.bin": slow, "a.txt": "a"})
except KeyboardInterrupt:
    sys.exit(130)
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_plan_file_is_written_last_leaves_no_part_of_it(tmp_path, signum):
    """A real signal to a process waiting for the plan file's thread (every other file
    written): it ends within a second, with the other file whole and no temporary file of the
    plan file (a signal raised inside Thread.join could mark the thread done while it ran)."""
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", _SIGNALLED_WRITER, str(out)])
    deadline = time.monotonic() + 30
    while not (out / "a.txt").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)                                     # now waiting for the writer
    t0 = time.monotonic()
    proc.send_signal(signum)
    assert proc.wait(timeout=10) == 130 and time.monotonic() - t0 < 1.0
    assert sorted(os.listdir(out)) == ["a.txt"]


def test_write_files_raises_the_writer_s_error_and_writes_no_more(tmp_path):
    def broken(fh):
        raise OSError(28, "No space left on device")
    with pytest.raises(outputs.OutputError, match="No space left"):
        outputs.write_files(tmp_path, {"plan.bin": broken, "a.txt": "a"})
    assert [p for p in os.listdir(tmp_path) if p.startswith(".tmp-")] == []


def test_new_folder_appears_whole_or_not_at_all(tmp_path):
    target = tmp_path / "bag"
    with pytest.raises(RuntimeError):
        with outputs.new_folder(target) as d:
            os.mkdir(d)
            open(os.path.join(d, "part"), "w").close()
            raise RuntimeError("interrupted")
    assert os.listdir(tmp_path) == []
    with outputs.new_folder(target) as d:
        os.mkdir(d)
        open(os.path.join(d, "one"), "w").close()
    assert os.listdir(target) == ["one"]
    with pytest.raises(outputs.OutputError, match="exists"):
        with outputs.new_folder(target):
            pass
    with outputs.new_folder(target, replace=True) as d:
        os.mkdir(d)
        open(os.path.join(d, "two"), "w").close()
    assert os.listdir(target) == ["two"] and os.listdir(tmp_path) == ["bag"]


def test_csv_cells_and_json_numbers():
    cols = [outputs.Column("t_s", ".3f"), outputs.Column("leg", "d"), outputs.Column("k"), outputs.Column("s", "s")]
    text = outputs.csv_text(cols, [[1.23456, 2.0, math.inf, "ok"], [0.0, 3.0, 1e-7, "x"]])
    assert text == "t_s,leg,k,s\n1.235,2,,ok\n0.000,3,1e-07,x\n"
    assert [outputs.finite_or_none(v) for v in (1, math.nan, -math.inf, None)] == [1.0, None, None, None]
    with pytest.raises(ValueError):
        outputs.dumps_json({"a": math.nan})


def test_a_column_at_once_is_written_as_value_by_value():
    rng = np.random.default_rng(5)
    v = np.concatenate([rng.normal(0, 3, 2000), -rng.uniform(0, 2e-3, 500), rng.uniform(-1, 1, 500) * 1e-9,
                        [0.0, -0.0, -0.0005, -0.00049999, 0.0005, -1e300, np.nan, np.inf, -np.inf, 7.0, -7.0]])
    for col in (outputs.Column("x_m", ".3f"), outputs.Column("lon", ".9f"), outputs.Column("k"),
                outputs.Column("n", "d"), outputs.Column("way", "d", {1: "forward", -1: "reverse", 0: "rest"})):
        with np.errstate(invalid="ignore"):                         # inf % 3 is nan: an empty cell
            vals = np.round(v) % 3 - 1 if col.labels else (np.trunc(v) if col.fmt == "d" else v)
        want = [col.cell(x) for x in vals]
        assert col.cells(vals) == want
        assert not any(t.startswith("-") and not t.strip("-0.") for t in want)        # no "-0.000"
    table = np.column_stack([v, np.trunc(v)])
    text = outputs.csv_text([outputs.Column("x_m", ".3f"), outputs.Column("n", "d")], table)
    rows = text.splitlines()
    assert rows[0] == "x_m,n" and len(rows) == len(v) + 1
    assert rows[1:] == [f"{outputs.Column('x_m', '.3f').cell(a)},{outputs.Column('n', 'd').cell(b)}"
                        for a, b in table]


# -- pool -------------------------------------------------------------------------------------

def _square_plus(shared, item):
    if item == "boom":
        raise RuntimeError("the item broke here")
    if item == "killed":                          # as the out-of-memory killer ends a process
        os.kill(os.getpid(), signal.SIGKILL)
    return item * item + shared


def _children():
    out = set()
    for task in os.listdir("/proc/self/task"):
        with open(f"/proc/self/task/{task}/children") as fh:
            out |= set(fh.read().split())
    return out


@pytest.mark.parametrize("fresh", [False, True], ids=["forked", "fresh"])
def test_pool_results_in_order_and_failures_named(fresh):
    """The results are fn(shared, item) in the items' order (or all of them, as they come),
    forked or in fresh interpreters (forced by a thread running beside); a failing item ends the
    run with its error, its traceback in the details, and no worker is left."""
    stop = threading.Event()
    helper = threading.Thread(target=stop.wait) if fresh else None
    if helper:
        helper.start()
    try:
        before = _children()
        assert [r for _, r in pool.run(_square_plus, 1, [1, 2, 3, 4, 5], workers=2)] == [2, 5, 10, 17, 26]
        got = dict(pool.run(_square_plus, 0, [3, 4, 5], workers=3, ordered=False))
        assert got == {0: 9, 1: 16, 2: 25}
        with pytest.raises(pool.PoolError, match="RuntimeError: the item broke here") as err:
            list(pool.run(_square_plus, 0, [1, "boom", 2], workers=2))
        assert "Traceback" in err.value.details and "_square_plus" in err.value.details
        with pytest.raises(pool.PoolError, match=r"killed \(SIGKILL\), most often by the system's out-of-memory"):
            list(pool.run(_square_plus, 0, [1, "killed", 2], workers=2))
        assert _children() == before
    finally:
        stop.set()
        if helper:
            helper.join()


# -- jit --------------------------------------------------------------------------------------

def test_every_cached_kernel_is_keyed_by_what_it_compiles_in():
    """A cached kernel that calls or inlines a compiled function of another module has that
    module's source in its cache key (else a change there would load a stale kernel)."""
    import importlib
    import pkgutil
    from numba.core.registry import CPUDispatcher

    names = []
    for room in ("fieldplan.controller", "fieldplan.fields", "fieldplan.planner"):
        pkg = importlib.import_module(room)
        names += [f"{room}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)]
    checked = 0
    for name in names:
        mod = importlib.import_module(name)
        for obj in vars(mod).values():
            if not isinstance(obj, CPUDispatcher) or obj.py_func.__module__ != name or obj._cache is None:
                continue
            glb = obj.py_func.__globals__
            foreign = [g for g in obj.py_func.__code__.co_names
                       if isinstance(glb.get(g), CPUDispatcher) and glb[g].py_func.__module__ != name]
            if foreign and type(obj._cache).__name__ != "NullCache":
                assert getattr(obj._cache._index_key, "_fieldplan_keyed", False), (name, obj.__name__, foreign)
                checked += 1
    assert checked >= 10


def test_a_bound_kernel_computes_what_the_kernel_does_and_refuses_what_it_cannot_check():
    """fieldplan.jit.bound_kernel against the kernel called through numba's dispatcher: the same
    numbers for floats, ints and numpy scalars in its free arguments (converted as numba
    converts them); a free argument of the wrong kind raises at the call (a tuple of another
    size, None, a list, an array), never crashes; an array is refused as a free argument when
    bound, since a compiled version would take one of another kind unchecked."""
    from numba import njit

    from fieldplan.jit import bound_kernel

    @njit
    def query(table, scale, pose, n):
        return table[n % table.shape[0]] * scale + pose[0] - 2.0 * pose[1] + pose[2] / 3.0

    table = np.arange(5.0) ** 2
    f = bound_kernel(query, (table, 1.5), ((0.0, 0.0, 0.0), 2))
    rng = np.random.default_rng(4)
    for _ in range(200):
        pose = tuple(rng.normal(0.0, 10.0, 3))
        n = int(rng.integers(0, 50))
        assert f(pose, n) == query(table, 1.5, pose, n)
    assert f((1, 2, 3), np.int64(7)) == query(table, 1.5, (1.0, 2.0, 3.0), 7)
    assert f((np.float64(0.5), 0.0, 0.0), 3.9) == query(table, 1.5, (0.5, 0.0, 0.0), 3)   # toward zero
    assert math.isnan(f((math.nan, 0.0, 0.0), 1))
    for bad in (((0.0, 0.0), 1), ((0.0, 0.0, 0.0, 0.0), 1), (None, 1), ([0.0, 0.0, 0.0], 1),
                (np.zeros(3), 1), ((0.0, "a", 0.0), 1), ((0.0, 0.0, 0.0), None)):
        with pytest.raises((TypeError, ValueError)):
            f(*bad)
    with pytest.raises(FieldplanError, match="free argument must be a number or a tuple of numbers, got ndarray"):
        bound_kernel(query, (table, 1.5), (np.zeros(3), 2))
