"""The warm server (fieldplan.server, ``fieldplan serve``): a command sent to it makes what the
same command makes cold, answers as that command would (exit code, one line on stderr), and
ends with everything it started when its client is stopped or dies, or the server is stopped.

Each server runs in a session of its own with TMPDIR pointing at the test's folder, so what a
command leaves behind is visible: a process still in the server's process group, a
fieldplan-* folder."""

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fieldplan import fields

from .processes import on_a_terminal, wait_for

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, str(ROOT / "cli.py")]


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_server(sock, tmp):
    """``fieldplan serve SOCK`` in a session of its own, once it says it is ready."""
    env = dict(os.environ, TMPDIR=str(tmp))
    p = subprocess.Popen([*CLI, "serve", str(sock)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True, preexec_fn=_default_sigint)
    ready, _, _ = select.select([p.stdout], [], [], 120)
    line = p.stdout.readline() if ready else ""
    assert "serving at" in line, (line, p.poll())
    return p


def group(pgid) -> list:
    """The processes of a process group."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat[stat.rfind(")") + 2:].split()[2]) == pgid:
                out.append(int(d.name))
    return out


def client(args, cwd, **kw):
    return subprocess.Popen([*CLI, *map(str, args)], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=_default_sigint, **kw)


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """(socket, server process, its TMPDIR, a folder with the small and Foulum fields)."""
    base = tmp_path_factory.mktemp("served")
    tmp = base / "tmp"
    tmp.mkdir()
    work = base / "work"
    work.mkdir()
    for name in ("small", "foulum"):
        (work / f"{name}.geojson").write_bytes(fields.example_path(name).read_bytes())
    sock = base / "fp.sock"
    p = start_server(sock, tmp)
    yield sock, p, tmp, work
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert not sock.exists()
    assert "leaked" not in err, err


def _without_times(report: dict) -> dict:
    report = json.loads(json.dumps(report))
    report.pop("provenance")
    report["totals"].pop("planning_time_s")
    for leg in report["legs"]:
        leg.pop("planning_time_s")
        leg.pop("planning_time_breakdown_s")
    return report


def test_a_served_plan_is_the_plan_made_cold_in_the_clients_folder(served):
    sock, _, _, work = served
    cold = subprocess.run([*CLI, "plan", "small.geojson", "-o", "cold", "-q"], cwd=work, capture_output=True,
                          text=True, timeout=120)
    warm = client(["-q", f"--server={sock}", "plan", "small.geojson", "-o", "warm"], work)
    out, err = warm.communicate(timeout=120)
    assert (cold.returncode, warm.returncode) == (0, 0), (cold.stderr, err)
    assert err == cold.stderr == ""
    # the table printed to the client's own output, the same but for the planning time
    assert out.splitlines()[:-1] == cold.stdout.splitlines()[:-1] and "2/2 legs" in out.splitlines()[-1]
    a, b = work / "cold", work / "warm"
    for name in ("trajectory.csv", "map.png", "kappa.png"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    ra, rb = (json.loads((d / "report.json").read_text()) for d in (a, b))
    assert _without_times(ra) == _without_times(rb)
    # what the report says was run is the command as sent (relative to the client's folder)
    assert rb["provenance"]["command"] == ["fieldplan", "-q", "plan", "small.geojson", "-o", "warm"]
    assert rb["provenance"]["input"]["path"] == str(work / "small.geojson")


def test_a_served_command_writes_to_the_senders_terminal(served, tmp_path):
    sock, _, _, work = served
    code, text = on_a_terminal([*CLI, "--server", str(sock), "plan", "small.geojson", "-o", str(tmp_path / "out")],
                               120, cwd=work)
    assert code == 0
    # the steps and the bar a command shows on a terminal, not piped: the sender's stderr is one
    for word in ("reading ", "completing small", "checking 3 waypoints", " elapsed"):
        assert word in text, (word, text)
    assert "\r[" + "#" * 28 + "]" in text


@pytest.mark.parametrize("args, says", [
    (["plan", "missing.geojson"], "missing.geojson"),
    (["plan", "small.geojson", "--no-such-option"], "unrecognized arguments: --no-such-option"),
    (["serve", "other.sock"], "'serve' cannot be sent to a server"),
    (["plan", "small.geojson", "--server", "other.sock"], "unrecognized arguments: --server other.sock"),
])
def test_bad_input_sent_to_the_server_is_exit_2_and_one_line(served, args, says):
    sock, _, _, work = served
    p = client(["--server", sock, *args], work)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2, err
    assert len(err.strip().splitlines()) == 1 and says in err, err


def test_verbose_through_the_server_ends_as_it_ends_here(served):
    # -v logs what a fresh command logs and raises bad input again for its traceback
    sock, _, _, work = served
    for args in (["-v", "check", "small.geojson"], ["-v", "plan", "missing.geojson"]):
        here = subprocess.run([*CLI, *args], cwd=work, capture_output=True, text=True, timeout=120)
        p = client(["--server", sock, *args], work)
        out, err = p.communicate(timeout=120)
        assert p.returncode == here.returncode and out == here.stdout, (err, here.stderr)
        assert err.splitlines()[-1:] == here.stderr.splitlines()[-1:]      # the error, or nothing
    assert here.returncode == 1 and err.startswith("Traceback") and "does not exist" in err


def test_no_server_at_the_socket_is_exit_2_and_one_line(tmp_path):
    p = client(["--server", tmp_path / "none.sock", "check", "field.geojson"], tmp_path)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2
    assert err.strip() == (f"fieldplan: error: --server {tmp_path / 'none.sock'}: no fieldplan server is "
                           "listening there (No such file or directory)")
    p = client(["--server"], tmp_path)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2 and len(err.strip().splitlines()) == 1 and "--server" in err


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_a_signal_to_the_client_ends_its_command_its_workers_and_its_folder(served, tmp_path, signum):
    sock, server, tmp, work = served
    out = tmp_path / "out"
    p = client(["--server", sock, "plan", "foulum.geojson", "-o", out, "--time-budget", "60"], work)
    assert wait_for(lambda: any(tmp.glob("fieldplan-*/claim*")), 60), "no worker ever started"
    time.sleep(1.0)
    assert len(group(server.pid)) >= 3               # the server, the command, its workers
    p.send_signal(signum)
    _, err = p.communicate(timeout=60)
    if signum == signal.SIGKILL:                     # the client gone: its command ends as on SIGHUP
        assert p.returncode == -signal.SIGKILL
    else:
        assert p.returncode == 128 + signum, err
        assert f"interrupted ({signal.Signals(signum).name})" in err and len(err.strip().splitlines()) == 1
    # nothing left but the server: no process of the command, no temporary folder, no output
    assert wait_for(lambda: group(server.pid) == [server.pid], 15), "a process outlived the command"
    assert wait_for(lambda: not list(tmp.iterdir()), 15), list(tmp.iterdir())
    assert not out.exists() or not any(out.iterdir())
    assert server.poll() is None


def test_a_stopped_server_ends_its_commands_and_removes_its_socket(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    sock = tmp_path / "fp.sock"
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)      # left by a server that is gone
    stale.bind(str(sock))
    stale.close()
    (tmp_path / "foulum.geojson").write_bytes(fields.example_path("foulum").read_bytes())
    server = start_server(sock, tmp)
    # a live server's socket and a file that is not a socket are refused, in one line
    for path, says in ((sock, "a server is already listening there"), (tmp_path / "foulum.geojson",
                                                                        "it exists and is not a socket")):
        p = subprocess.run([*CLI, "serve", str(path)], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and p.stderr.strip() == f"fieldplan: error: cannot serve at {path}: {says}"
    p = client(["--server", sock, "plan", "foulum.geojson", "-o", "out"], tmp_path)
    assert wait_for(lambda: any(tmp.glob("fieldplan-*/claim*")), 60), "no worker ever started"
    server.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGTERM and "interrupted (SIGTERM)" in err, err
    server.communicate(timeout=60)
    assert server.returncode == 128 + signal.SIGTERM
    assert not sock.exists()
    assert wait_for(lambda: group(server.pid) == [], 15), "a process outlived the server"
    assert not list(tmp.iterdir())



def test_a_signal_sent_before_the_server_is_warm_ends_the_command_as_soon_as_it_is_taken(tmp_path):
    # the server binds its socket first and warms up then (a second or more): a command sent
    # meanwhile waits, and its sender's Ctrl-C waits with it
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    (tmp_path / "foulum.geojson").write_bytes(fields.example_path("foulum").read_bytes())
    sock = tmp_path / "fp.sock"
    server = subprocess.Popen([*CLI, "serve", str(sock)], env=dict(os.environ, TMPDIR=str(tmp)),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                              preexec_fn=_default_sigint)
    try:
        assert wait_for(sock.exists, 60), "the server never bound its socket"
        p = client(["--server", sock, "plan", "foulum.geojson", "-o", "out"], tmp_path)
        time.sleep(0.5)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
        assert p.returncode == 130, err
        assert err.strip() == "fieldplan: interrupted (SIGINT); nothing half-written was left"
        assert not (tmp_path / "out").exists()
        assert wait_for(lambda: group(server.pid) == [server.pid], 15)
    finally:
        server.send_signal(signal.SIGTERM)
        server.communicate(timeout=60)


def test_a_server_killed_hard_ends_its_commands_as_sighup_would(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    (tmp_path / "foulum.geojson").write_bytes(fields.example_path("foulum").read_bytes())
    sock = tmp_path / "fp.sock"
    server = start_server(sock, tmp)
    p = client(["--server", sock, "plan", "foulum.geojson", "-o", "out"], tmp_path)
    assert wait_for(lambda: any(tmp.glob("fieldplan-*/claim*")), 60), "no worker ever started"
    server.kill()
    server.communicate(timeout=60)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGHUP, err
    assert err.strip() == "fieldplan: interrupted (SIGHUP); nothing half-written was left"
    assert wait_for(lambda: group(server.pid) == [], 15), "a process outlived the server"
    assert wait_for(lambda: not list(tmp.iterdir()), 15), list(tmp.iterdir())
    assert not (tmp_path / "out").exists()
