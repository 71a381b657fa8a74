"""A warm fieldplan: one process that has imported and loaded what the commands need and runs
each command it is sent in a process forked from it (``fieldplan serve SOCKET``), and the client
that sends a command there (``fieldplan --server SOCKET COMMAND ...``).

A command started cold spends most of a small plan's time starting: importing numpy, numba,
shapely, OMPL and matplotlib, loading the compiled kernels from numba's cache, readying the
pictures. A command forked from the server starts with all of that done, and its own workers
and picture helper, forked from it in turn, start warm too.

A sent command runs as if started where its client was: in the client's working directory,
with the client's standard input, output and error (passed over the socket, SCM_RIGHTS), so
that what it prints, and whether that is a terminal, is the client's, and with its exit code
returned as the client's. It runs as the server's user (the socket is that user's alone, mode
0600) in the server's environment. SIGINT, SIGTERM and SIGHUP of the client are passed on to
its command, which ends as it would alone (its workers ended, nothing half-written, exit
128 + N); a client that dies ends its command as SIGHUP would. The server ends on SIGINT,
SIGTERM or SIGHUP: it stops taking commands, removes its socket and ends the commands it runs
(SIGTERM; their clients are told so); killed hard, its commands end as on SIGHUP.

The requests are messages on a SOCK_SEQPACKET socket: the client's first is a JSON object
(``argv``, ``cwd``) with its three standard streams attached; its later ones a byte each, a
signal number to pass on. The command's process answers ``exit N`` when it ends.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import socket
import stat
import sys
import time
import traceback
from typing import Callable

from .errors import FieldplanError
from .exits import Stopped, interrupted
from .lifetime import die_with_parent, parent_alive
from .pool import WORKER_SIGNALS, fork

#: The signals a client passes on to its command (and that end the server).
PASSED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: The largest request (bytes): a command line and a working directory.
MAX_REQUEST = 1 << 20
#: How long (s) the server waits for its commands to end once it has told them to, before it
#: kills them.
END_WAIT_S = 30.0


class ServerError(FieldplanError):
    """A socket that cannot be served or reached, or a server that ended a command without an
    answer."""


def _socket() -> socket.socket:
    return socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)


def _path(path) -> str:
    if not sys.platform.startswith("linux"):
        raise ServerError("the server and --server work on Linux (SOCK_SEQPACKET, fork, SIGIO): run the "
                          "command without --server here")
    p = os.fspath(path)
    if not p or "\0" in p:
        raise ServerError(f"socket path: expected a file name, got {path!r}")
    if len(os.fsencode(p)) > 107:                   # sun_path holds 108 bytes with its NUL
        raise ServerError(f"socket path {p!r}: longer than the 107 bytes a socket name may have; "
                          "choose a shorter one")
    return p


def submit(path, argv) -> int:
    """Run the command ``argv`` (without the program name) in the server at ``path`` as if it
    ran here, and return its exit code.

    Parameters
    ----------
    path : str or os.PathLike
        The server's socket.
    argv : sequence of str
        The command line, e.g. ``["plan", "field.geojson", "-q"]``.

    Returns
    -------
    int
        The command's exit code (128 + N when signal N ended it).

    Raises
    ------
    ServerError
        If no server listens at ``path``, or the command ended without an answer (the server
        killed hard).

    Examples
    --------
    >>> submit("/nonexistent/fieldplan.sock", ["check", "field.geojson"])
    Traceback (most recent call last):
    ...
    fieldplan.server.ServerError: --server /nonexistent/fieldplan.sock: no fieldplan server is listening there (No such file or directory)
    """
    p = _path(path)
    request = json.dumps({"argv": [str(a) for a in argv], "cwd": os.getcwd()}).encode()
    if len(request) > MAX_REQUEST:
        raise ServerError(f"the command line is longer than the {MAX_REQUEST} bytes a server takes")
    conn = _socket()
    spare = []                                      # /dev/null for a standard stream that is closed
    try:
        try:
            conn.connect(p)
        except OSError as exc:
            raise ServerError(f"--server {p}: no fieldplan server is listening there "
                              f"({exc.strerror or exc})") from None
        fds = []
        for fd in (0, 1, 2):
            try:
                os.fstat(fd)
            except OSError:
                fd = os.open(os.devnull, os.O_RDWR)
                spare.append(fd)
            fds.append(fd)

        def forward(signum, frame):
            try:
                conn.send(bytes([signum]))
            except OSError:                         # the command has ended: its answer is on the way
                pass
        old = {s: signal.signal(s, forward) for s in PASSED_SIGNALS}
        try:
            socket.send_fds(conn, [request], fds)
            while True:
                msg = conn.recv(64)
                if not msg:
                    raise ServerError(f"--server {p}: the command ended without an exit code "
                                      "(its server process was killed)")
                if msg.startswith(b"exit "):
                    return int(msg[5:])
        finally:
            for s, h in old.items():
                signal.signal(s, h)
    finally:
        conn.close()
        for fd in spare:
            os.close(fd)


def serve(path, run: Callable[[list], int], warm: Callable[[], object] | None = None,
          ready: Callable[[str], object] | None = None) -> None:
    """Serve commands at the socket ``path`` until a signal ends it (SIGINT raises
    KeyboardInterrupt; SIGTERM and SIGHUP are the caller's to turn into one, as
    :func:`fieldplan.exits.run` does): each connection's command ``run(argv)`` in a process
    forked from this one, which returns its exit code.

    Parameters
    ----------
    path : str or os.PathLike
        The socket to create (mode 0600). A socket left there by a server that is gone is
        replaced; a live server's, or a file that is not a socket, is refused.
    run : callable
        ``run(argv) -> int``, called in the command's process with its standard streams and
        working directory in place; ``SystemExit`` is taken as its exit code.
    warm : callable, optional
        Called once the socket is made (a bad path refused first) and before the first
        connection is taken: what the commands should find imported and loaded.
    ready : callable, optional
        Called with the socket's path once ``warm`` is done (connections made meanwhile wait).

    Raises
    ------
    ServerError
        If ``path`` cannot be served.
    KeyboardInterrupt
        On SIGINT (or what the caller's handlers raise): the socket is removed and the commands
        running are ended (SIGTERM, then SIGKILL after :data:`END_WAIT_S`) first.

    Examples
    --------
    >>> serve("/nonexistent/folder/fieldplan.sock", lambda argv: 0)
    Traceback (most recent call last):
    ...
    fieldplan.server.ServerError: cannot serve at /nonexistent/folder/fieldplan.sock: No such file or directory
    """
    p = _path(path)
    listener = _listen(p)
    ident = os.stat(p).st_ino
    children, server = set(), os.getpid()

    def reap(signum=None, frame=None):
        for pid in list(children):
            try:
                done, _ = os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                done = pid
            if done:
                children.discard(pid)
    old = signal.signal(signal.SIGCHLD, reap)
    try:
        if warm is not None:
            warm()
        if ready is not None:
            ready(p)
        while True:
            conn, _ = listener.accept()
            try:
                sys.stdout.flush()
                sys.stderr.flush()
                children.add(fork(lambda: _command(conn, listener, run, server)))
            finally:
                conn.close()
            reap()
    finally:
        signal.signal(signal.SIGCHLD, old)
        listener.close()
        try:
            if os.stat(p).st_ino == ident:           # ours, not a later server's
                os.unlink(p)
        except OSError:
            pass
        _end(children)


def _listen(p: str) -> socket.socket:
    """A listening socket at ``p``, replacing a stale one."""
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ServerError(f"cannot serve at {p}: {exc.strerror}") from None
    if st is not None:
        if not stat.S_ISSOCK(st.st_mode):
            raise ServerError(f"cannot serve at {p}: it exists and is not a socket")
        probe = _socket()
        try:
            probe.connect(p)
        except ConnectionRefusedError:              # left by a server that is gone
            os.unlink(p)
        except OSError as exc:
            raise ServerError(f"cannot serve at {p}: {exc.strerror}") from None
        else:
            raise ServerError(f"cannot serve at {p}: a server is already listening there")
        finally:
            probe.close()
    listener = _socket()
    old = os.umask(0o177)                           # the socket is its user's alone
    try:
        listener.bind(p)
        listener.listen(16)
    except OSError as exc:
        listener.close()
        raise ServerError(f"cannot serve at {p}: {exc.strerror}") from None
    finally:
        os.umask(old)
    return listener


def _end(children: set) -> None:
    """Tell the commands still running to end (SIGTERM), wait for them, kill those that do not."""
    for pid in children:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + END_WAIT_S
    for pid in children:
        while True:
            try:
                done, _ = os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                break
            if done:
                break
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                break
            time.sleep(0.01)


def _command(conn: socket.socket, listener: socket.socket, run, server: int) -> None:
    """The body of a command's process: take the request, put its streams and directory in
    place, pass the client's signals on, run it and answer its exit code. A server killed
    hard ends it as SIGHUP would (the kernel's signal when its parent dies)."""
    listener.close()
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    die_with_parent(signal.SIGHUP)              # held with the others until the command's handlers are in place
    code = 2
    try:
        code = _answer(conn, run, server)
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except OSError:
                pass
        try:
            signal.pthread_sigmask(signal.SIG_BLOCK, PASSED_SIGNALS + (signal.SIGIO,))
            conn.setblocking(True)
            conn.send(b"exit %d" % code)
        except OSError:                             # the client is gone
            pass
        os._exit(code)


def _answer(conn: socket.socket, run, server: int) -> int:
    """The exit code of the request on ``conn``, run in this process as it would end alone: a
    bad request, or a client's folder that is not there, in one line (2); an exception raised
    again for its traceback (``-v``) printed as Python prints one it ends with (1)."""
    try:
        argv, cwd = _request(conn)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"fieldplan: error: a bad request to the server: {exc}", file=sys.stderr)
        return 2
    try:
        os.chdir(cwd)
    except OSError as exc:
        print(f"fieldplan: error: the client's working directory {cwd!r}: {exc.strerror}", file=sys.stderr)
        return 2
    try:
        if not parent_alive(server):
            raise Stopped(signal.SIGHUP)
        _watch(conn)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, WORKER_SIGNALS)
        return run(argv)
    except SystemExit as exc:                       # argparse's usage errors and --help
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except KeyboardInterrupt as exc:                # a signal before the command's own handling
        return interrupted(exc)
    except BaseException:                           # noqa: B902 (what -v raises again for its traceback)
        traceback.print_exc()
        return 1


def _request(conn: socket.socket):
    """(argv, cwd) of the request on ``conn``, its three streams put in place of this
    process's (and ``sys``'s)."""
    msg, fds, _, _ = socket.recv_fds(conn, MAX_REQUEST, 3)
    request = json.loads(msg)
    argv, cwd = list(request["argv"]), request["cwd"]
    if len(fds) != 3 or not all(isinstance(a, str) for a in argv) or not isinstance(cwd, str):
        raise ValueError("a request without its three streams or with a bad command line")
    for target, fd in zip((0, 1, 2), fds):
        os.dup2(fd, target)
        os.close(fd)
    sys.stdin = open(0, closefd=False)
    sys.stdout = open(1, "w", closefd=False)                    # line-buffered on a terminal
    sys.stderr = open(2, "w", buffering=1, errors="backslashreplace", closefd=False)
    return argv, cwd


def _watch(conn: socket.socket) -> None:
    """Have the kernel signal this process (SIGIO) when its client sends a signal number or
    goes away; the handler raises what that signal would (KeyboardInterrupt, or
    :class:`fieldplan.exits.Stopped`), a client gone counting as SIGHUP."""

    def on_client(signum, frame):
        try:
            data = conn.recv(16)
        except (BlockingIOError, InterruptedError):   # woken for something else (room to send)
            return
        except OSError:
            data = b""
        if not data:
            raise Stopped(signal.SIGHUP)
        sig = data[-1]
        if sig == signal.SIGINT:
            raise KeyboardInterrupt
        if sig in (signal.SIGTERM, signal.SIGHUP):
            raise Stopped(sig)

    signal.signal(signal.SIGIO, on_client)
    fd = conn.fileno()
    fcntl.fcntl(fd, fcntl.F_SETOWN, os.getpid())
    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_ASYNC | os.O_NONBLOCK)
    on_client(signal.SIGIO, None)                  # what came before the watch began
