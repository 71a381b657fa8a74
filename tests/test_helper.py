"""The helper process (fieldplan.helper): its calls run in another process after its preparation,
in order; their errors come back; it ends with its caller however that ends."""

import functools
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

import pytest

from fieldplan import helper

from .processes import wait_for


def ended(pid) -> bool:
    """Whether process ``pid`` is gone (or a zombie nobody reaps: it runs no more)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_calls_run_in_the_helper_after_its_preparation_in_order():
    os.environ.pop("FIELDPLAN_TEST_PREPARED", None)
    prepare = functools.partial(os.environ.__setitem__, "FIELDPLAN_TEST_PREPARED", "yes")
    with helper.Helper(prepare) as h:
        calls = [h.submit(math.pow, 2.0, k) for k in range(5)]
        pid = h.submit(os.getpid)
        prepared = h.submit(os.getenv, "FIELDPLAN_TEST_PREPARED")
        # asked in another order than given: each its own result
        assert prepared.result() == "yes"
        assert [c.result() for c in reversed(calls)] == [16.0, 8.0, 4.0, 2.0, 1.0]
        assert pid.result() == h.pid != os.getpid()
        folder = h.folder
    assert "FIELDPLAN_TEST_PREPARED" not in os.environ          # prepared there, not here
    assert ended(pid.result()) and not os.path.exists(folder)


def _meet(mine, other, timeout_s=10.0):
    """Create file ``mine``, then wait for file ``other``: whether it came in time (two calls
    that meet so finish only when both run at once)."""
    open(mine, "w").close()
    return wait_for(lambda: os.path.exists(other), timeout_s, every=0.005)


def test_two_lanes_run_two_calls_at_once_in_two_processes_of_the_helper(tmp_path):
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    with helper.Helper(lanes=2) as h:
        met = [h.submit(_meet, a, b), h.submit(_meet, b, a)]
        pids = [h.submit(os.getpid), h.submit(os.getpid)]        # lanes 0 and 1 again
        parents = [h.submit(os.getppid), h.submit(os.getppid)]
        assert [m.result() for m in met] == [True, True]
        assert pids[0].result() == h.pid and pids[1].result() not in (h.pid, os.getpid())
        assert [p.result() for p in parents] == [os.getpid(), h.pid]     # lane 1 forked of the helper
        lane1 = pids[1].result()
    assert not os.path.exists(f"/proc/{lane1}"), "a lane outlived its closed helper (or was left unreaped)"
    with helper.Helper() as h:                                   # one lane: the second waits for the first
        assert h.submit(_meet, str(tmp_path / "c"), str(tmp_path / "d"), 0.3).result() is False


def test_a_lane_s_preparation_is_the_helper_s_and_a_lane_that_dies_is_named():
    os.environ.pop("FIELDPLAN_TEST_PREPARED", None)
    prepare = functools.partial(os.environ.__setitem__, "FIELDPLAN_TEST_PREPARED", "yes")
    with helper.Helper(prepare, lanes=2) as h:
        assert [h.submit(os.getenv, "FIELDPLAN_TEST_PREPARED").result() for _ in range(2)] == ["yes", "yes"]
        assert h.submit(abs, -1).result() == 1                   # call 2, lane 0
        with pytest.raises(helper.HelperError, match="its lane 1 ended"):
            h.submit(os._exit, 0).result()                       # call 3, lane 1: ends without a word
        assert h.submit(abs, -5).result() == 5                   # call 4, lane 0 goes on


def test_a_helper_with_no_lane_is_refused():
    with pytest.raises(ValueError, match="at least 1 lane, got 0"):
        helper.Helper(lanes=0)


def test_a_call_s_error_is_raised_in_the_caller_and_the_helper_goes_on():
    with helper.Helper() as h:
        bad = h.submit(int, "twelve")
        unpicklable = h.submit(_raise_unpicklable)
        good = h.submit(abs, -3)
        with pytest.raises(ValueError, match="twelve"):
            bad.result()
        with pytest.raises(RuntimeError, match="cannot pickle me"):
            unpicklable.result()
        assert good.result() == 3


class _Unpicklable(Exception):
    def __reduce__(self):
        raise TypeError("no")


def _raise_unpicklable():
    raise _Unpicklable("cannot pickle me")


def test_a_helper_that_dies_is_named_with_its_exit_and_its_last_error_line():
    with helper.Helper() as h:
        with pytest.raises(helper.HelperError, match="exit 7"):
            h.submit(os._exit, 7).result()
    with helper.Helper(_fail_preparing) as h:
        with pytest.raises(helper.HelperError, match="OSError: no fonts here"):
            h.submit(abs, 1).result()


def _fail_preparing():
    raise OSError("no fonts here")


def test_calls_given_to_a_helper_gone_or_closed_raise_when_their_result_is_asked():
    with helper.Helper() as h:
        assert h.submit(abs, -1).result() == 1
        os.kill(h.pid, signal.SIGKILL)
        assert wait_for(lambda: ended(h.pid), 5.0)
        late, later = h.submit(abs, -2), h.submit(abs, -3)       # the pipe is broken: no error yet
        for call in (late, later):
            with pytest.raises(helper.HelperError, match="could not be given call .*: Broken pipe"):
                call.result()
    with helper.Helper() as h:
        pass
    with pytest.raises(helper.HelperError, match="it was closed"):
        h.submit(abs, -4).result()


def _open_fds():
    return sorted(os.listdir("/proc/self/fd"))


def test_no_helper_and_nothing_left_behind_where_no_folder_or_process_can_be_had(monkeypatch, tmp_path):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "gone"))
    assert helper.start() is None                                # no temporary folder
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))

    def no_process(run):
        raise BlockingIOError(11, "Resource temporarily unavailable")
    monkeypatch.setattr(helper, "fork", no_process)
    before = _open_fds()
    assert helper.start() is None                                # no process
    assert _open_fds() == before and list(tmp_path.iterdir()) == []


def test_closing_ends_a_busy_helper_at_once_and_removes_its_folder():
    h = helper.Helper()
    h.submit(time.sleep, 60)
    pid, folder = h.pid, h.folder
    t0 = time.monotonic()
    h.close()
    assert time.monotonic() - t0 < 2.0
    assert ended(pid) and not os.path.exists(folder)
    h = helper.Helper(lanes=2)                                   # both lanes busy
    lane1 = [h.submit(os.getpid) for _ in range(2)][1].result()
    h.submit(time.sleep, 60)
    h.submit(time.sleep, 60)
    t0 = time.monotonic()
    h.close()
    assert time.monotonic() - t0 < 2.0
    assert not os.path.exists(f"/proc/{lane1}"), "a busy lane outlived its closed helper (or was left unreaped)"


def test_ctrl_c_is_the_caller_s_to_handle():
    with helper.Helper() as h:
        assert h.submit(abs, 1).result() == 1              # its handlers in place
        os.kill(h.pid, signal.SIGINT)
        assert h.submit(abs, -2).result() == 2


def _caller_killed_hard(tmp_path, code, settle_s=0.0):
    """(helper pid, its folder) of a caller running ``code`` (which prints them) killed hard
    ``settle_s`` after it printed them."""
    env = dict(os.environ, TMPDIR=str(tmp_path))
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env)
    pid, folder = p.stdout.readline().split()
    assert os.path.isdir(folder)
    time.sleep(settle_s)
    p.kill()
    p.wait()
    return int(pid), folder


def test_a_caller_killed_hard_ends_its_helper_and_its_folder(tmp_path):
    pid, folder = _caller_killed_hard(tmp_path, "import time; from fieldplan import helper; h = helper.start(); "
                                      "print(h.pid, h.folder, flush=True); h.submit(time.sleep, 60); time.sleep(60)")
    assert wait_for(lambda: ended(pid), 10), "the helper outlived its caller"
    assert wait_for(lambda: not os.path.exists(folder), 10)


def test_a_caller_killed_hard_ends_every_lane_of_its_helper(tmp_path):
    pid, folder = _caller_killed_hard(tmp_path, "import os, time; from fieldplan import helper; "
                                      "h = helper.Helper(lanes=2); lane1 = [h.submit(os.getpid) for _ in range(2)][1]; "
                                      "print(lane1.result(), h.folder, flush=True); h.submit(time.sleep, 60); "
                                      "h.submit(time.sleep, 60); time.sleep(60)")
    assert wait_for(lambda: not os.path.exists(f"/proc/{pid}"), 10), "the helper's second lane outlived its caller"
    assert wait_for(lambda: not os.path.exists(folder), 10)


def test_a_caller_whose_pipe_closes_before_it_dies_still_leaves_no_folder(tmp_path):
    # a caller killed hard closes its files before the kernel signals its death: the helper
    # sees the end of its pipe first, and must not leave the folder behind for that
    pid, folder = _caller_killed_hard(tmp_path, "import os, time; from fieldplan import helper; h = helper.start(); "
                                      "print(h.pid, h.folder, flush=True); os.close(h._jobs[0]); time.sleep(60)",
                                      settle_s=0.5)     # the helper has read the end of its pipe
    assert wait_for(lambda: ended(pid), 10), "the helper outlived its caller"
    assert wait_for(lambda: not os.path.exists(folder), 10), "the helper left its folder"


def test_no_helper_where_another_thread_runs():
    alone = threading.active_count() == 1            # (a test run may hold threads of its own)
    go = threading.Event()
    t = threading.Thread(target=go.wait)
    t.start()
    try:
        assert helper.start() is None
    finally:
        go.set()
        t.join()
    if alone:
        with helper.start() as h:
            assert h.submit(os.getppid).result() == os.getpid()
