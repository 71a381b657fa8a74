"""Signals end everything a command started: its worker processes and temporary folders.

Each command runs in a session of its own with TMPDIR pointing at the test's folder, so what
it leaves behind is visible: a process still in its process group, a fieldplan-* folder."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fieldplan import fields

from ..processes import wait_for

ROOT = Path(__file__).resolve().parents[2]


def default_sigint():
    """In the child before exec: Ctrl-C acts, whoever started the tests (a job started with &
    by a script inherits SIGINT ignored, and Python keeps an ignored SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(args, tmp):
    env = dict(os.environ, TMPDIR=str(tmp))
    return subprocess.Popen([sys.executable, str(ROOT / "cli.py"), *map(str, args)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=default_sigint)


def group_alive(pgid) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture(scope="module")
def foulum(tmp_path_factory):
    out = tmp_path_factory.mktemp("foulum")
    dst = out / "foulum.geojson"
    dst.write_bytes(fields.example_path("foulum").read_bytes())
    return dst


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_a_signal_ends_the_plan_its_worker_and_its_folder(foulum, tmp_path, signum):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    p = start(["plan", foulum, "-o", out, "--time-budget", "60"], tmp)
    # a planning worker is running once it has claimed a leg in its folder
    assert wait_for(lambda: any(tmp.glob("fieldplan-*/claim*")), 60), "no worker ever started"
    time.sleep(1.0)
    os.killpg(p.pid, 0)
    p.send_signal(signum)
    _, err = p.communicate(timeout=60)
    if signum == signal.SIGKILL:
        assert p.returncode == -signal.SIGKILL
    else:
        assert p.returncode == 128 + signum, err
        assert "interrupted" in err and len(err.strip().splitlines()) == 1
    # nothing left: no process of the command, no temporary folder, no output
    assert wait_for(lambda: not group_alive(p.pid), 15), "a worker outlived the command"
    assert wait_for(lambda: not list(tmp.iterdir()), 15), list(tmp.iterdir())
    assert not out.exists() or not any(out.iterdir())
