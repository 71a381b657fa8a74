"""The command line's side of the warm server (:mod:`fieldplan.server`): ``--server SOCKET``
found and the command sent before anything heavy is imported, what ``fieldplan serve`` loads
before it takes commands, and a sent command run in its own process as a fresh one runs it.
"""

from __future__ import annotations

import logging
import sys
import warnings


def server_option(argv):
    """(SOCKET or None, the arguments without it) of ``--server SOCKET`` (or ``--server=SOCKET``)
    among the options before the command; found before anything is imported, so that a command
    sent to a server starts nothing here.

    >>> server_option(["-q", "--server", "s.sock", "plan", "f.geojson"])
    ('s.sock', ['-q', 'plan', 'f.geojson'])
    >>> server_option(["plan", "--server", "s.sock"])          # an option of plan's (refused by it)
    (None, ['plan', '--server', 's.sock'])
    """
    rest = list(argv)
    for i, a in enumerate(rest):
        if a == "--server":
            if i + 1 == len(rest):
                return "", rest[:i]
            return rest[i + 1], rest[:i] + rest[i + 2:]
        if a.startswith("--server="):
            return a.split("=", 1)[1], rest[:i] + rest[i + 1:]
        if not a.startswith("-"):
            break
    return None, rest


def submitted(socket_path, argv) -> int:
    """The command ``argv`` run in the server at ``socket_path`` (:func:`fieldplan.server.submit`):
    its exit code, or 2 and one line when there is no server there.

    >>> submitted("", ["check", "f.geojson"])   # and on stderr: fieldplan: error: --server: expected ...
    2
    """
    from fieldplan import server
    try:
        if not socket_path:
            raise server.ServerError("--server: expected the server's socket (as given to 'fieldplan serve')")
        return server.submit(socket_path, argv)
    except server.ServerError as exc:
        print(f"fieldplan: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2


def warm_up() -> None:
    """What a served command then finds done: the shipped small example planned here once, a
    leg in this process (the planner's compiled kernels loaded from numba's cache) and then the
    whole survey with every output made in a temporary folder (their imports, the pictures'
    matplotlib)."""
    import tempfile
    from fieldplan import controller, fields, planner
    from fieldplan.outputs import write_files
    from fieldplan.planner import plots
    plots.warm_up()                 # once: the commands' picture helpers, forked from here, find it done
    field = fields.load_field(fields.example_path("small"))
    robot, config = controller.RobotParams.default(), planner.PlanConfig()
    w = field.waypoints
    planner.plan_leg(field, robot, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]), config)
    plan = planner.plan_survey(field, robot, config)
    with tempfile.TemporaryDirectory(prefix="fieldplan-warm-") as tmp:
        write_files(tmp, planner.plan_files(plan))


def run_sent(argv, main) -> int:
    """A command sent to the server, run in its own process by ``main`` (the command line's)
    as in a fresh one: its command line in ``sys.argv`` (the plan's provenance), logging and
    warnings as a fresh interpreter starts them (Python's default warning filters); ``serve``
    itself refused in one line (2)."""
    from fieldplan.options import command_word
    if command_word(argv) == "serve":
        print("fieldplan: error: 'serve' cannot be sent to a server", file=sys.stderr)
        return 2
    sys.argv = ["fieldplan", *argv]
    for h in list(logging.root.handlers):
        logging.root.removeHandler(h)
    warnings.resetwarnings()
    for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
        warnings.simplefilter("ignore", category)
    warnings.filterwarnings("default", category=DeprecationWarning, module="__main__")
    return main(argv)
