"""fieldplan: plan a survey over a field file, check fields, simulate and evaluate plans,
calibrate the kappa limit, export plans to ROS 2.

Field files: GeoJSON, ISOXML task data (TASKDATA.XML, a folder or a zip), KML/KMZ, Shapefile
(.shp or a .zip of one), GeoPackage. A bare boundary is enough: --row-spacing generates rows
and --waypoints sampling points.

Exit codes: 0 all legs planned, 1 some legs failed (the plan is still written; a leg that ran
out of memory is one, with its reason), 2 bad input or usage or out of memory, 3 an internal
error of fieldplan, 128 + N stopped by signal N (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP; nothing
half-written, every worker process ended). Errors are one line on stderr;
-v adds the traceback and debug logging.

The options of the plan settings and of the controller are made from their declarations
(fieldplan.planner.PlanConfig, fieldplan.controller.ControllerSpec): defaults, ranges and help
are stated there once.
"""

from __future__ import annotations

import dataclasses
import gc
import logging
import os
import signal
import sys
import time
import warnings

from fieldplan import __version__, serving
from fieldplan.errors import FieldplanError
from fieldplan.exits import run
from fieldplan.progress import Meter

log = logging.getLogger("fieldplan")


class UsageError(FieldplanError):
    """A bad command-line value."""


# -- helpers ----------------------------------------------------------------------------------

def _robot(path):
    from fieldplan import controller
    return controller.RobotParams.from_toml(path) if path else controller.RobotParams.default()


def _physics_settings(args, model_default, physics_default=None):
    """(terrain or None, sensing or None, uncertainty spec) of --plant, --terrain, --sensing and
    --uncertainty: the physics plant's spec defaults to physics_default (PHYSICS_UNCERTAINTY if
    None) and refuses the kinematic plant's multipliers; a terrain is for the physics plant only."""
    from fieldplan import controller
    from fieldplan.planner import UncertaintySpec
    from fieldplan.planner.uncertainty import PHYSICS_UNCERTAINTY
    physics = args.plant == "mujoco"
    if not physics and args.terrain.strip() not in ("", "flat"):
        raise UsageError("--terrain: the ground of --plant mujoco (the model plants drive on no ground)")
    spec = UncertaintySpec.parse(args.uncertainty or ((physics_default or PHYSICS_UNCERTAINTY) if physics
                                                      else model_default))
    if physics:
        spec.check_physics()
    sensing = controller.SensingSpec.parse(args.sensing)
    return (controller.TerrainSpec.parse(args.terrain) if physics else None,
            None if sensing.ideal else sensing, spec)


def _sources(path):
    if not os.path.exists(path):                  # before the heavy imports: a quick answer
        raise UsageError(f"field file {path!r} does not exist")
    from fieldplan import fields
    return fields.read_fields(path)


def _prepared(args, src, robot):
    """(Completion, notes) of one field of a file: loaded, then completed with the row,
    waypoint and start options."""
    from fieldplan import fields
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = src.load(fields.ReadSettings(obstacle_radius_m=args.obstacle_radius_m,
                                         obstacle_width_m=args.obstacle_width_m,
                                         heading_tolerance_deg=args.heading_tolerance_deg))
        zones = None
        spec = fields.WaypointSpec.parse(args.waypoints) if args.waypoints else None
        if spec is not None and spec.kind is fields.WaypointKind.ZONES and len(f.waypoints) < 2:
            zones = fields.read_zones(spec.path, f)
        comp = fields.complete_field(f, robot, row_spacing_m=args.row_spacing, row_width_m=args.row_width,
                                     row_angle_deg=args.row_angle, waypoints=spec, zones=zones,
                                     start=args.start, heading_tolerance_deg=args.heading_tolerance_deg)
    notes = list(src.read) + [str(w.message) for w in caught] + list(comp.notes)
    return comp, notes


def _config(args, comp):
    from fieldplan import controller, planner
    order = args.optimize_order if args.optimize_order is not None else comp.waypoints_generated > 0
    return planner.PlanConfig(candidates_per_leg=args.candidates_per_leg, seed=args.seed,
                              kappa_max=args.kappa_max, uncertainty=args.uncertainty,
                              time_budget_s=args.time_budget_s, cruise_speed_m_s=args.cruise_speed_m_s,
                              optimize_order=order, return_to_start=args.return_to_start,
                              direction=args.direction, waypoint_direction=args.waypoint_direction,
                              controller=controller.ControllerSpec(steering_pair=args.steering_pair))


def _now() -> str:
    """The time now, ISO 8601 with the UTC offset."""
    import datetime
    return datetime.datetime.now(datetime.timezone.utc).astimezone().isoformat(timespec="seconds")


def _folder_name(name) -> str:
    from fieldplan import fields
    return fields.layer_name(name)


def _leg_meter(quiet):
    """The bar of a survey's legs (fieldplan.planner.plan_survey's progress)."""
    meter = Meter("legs", quiet=quiet)

    def show(done, total, leg):
        meter(done, total, "" if leg is None else f"{leg.from_id}->{leg.to_id} {leg.status}")
    return meter, show


def _write_outputs(outdir, files: dict):
    """The outputs written, each atomically: the plan file in a thread from the start, the
    others made meanwhile (fieldplan.outputs.Deferred), all before any of them is written
    (fieldplan.outputs.write_files)."""
    from fieldplan.outputs import write_files
    os.makedirs(outdir, exist_ok=True)
    write_files(outdir, files)


def _write_plan(outdir, plan, args) -> list[str]:
    from fieldplan.planner import plan_files
    files = plan_files(plan, args.helper)
    _write_outputs(outdir, files)
    names = list(files)
    if args.ros:
        names.append(_write_bag(plan, os.path.join(outdir, "ros2_bag"), args, replace=True)["path"])
    return names


def _provenance(field_path, src, notes, started) -> dict:
    """Where a plan comes from: fieldplan's version, the command line, the input file (path,
    SHA-256, format, which field) with what was noted reading it, the start and end times."""
    from fieldplan.outputs import sha256_of
    return {"fieldplan": __version__, "command": ["fieldplan", *sys.argv[1:]],
            "input": {"path": os.path.abspath(field_path), "sha256": sha256_of(field_path),
                      "format": src.format, "field": src.name, "index": src.index, "read": list(notes)},
            "started": started, "finished": _now()}


def _planned(args, field_path, sources, robot, say):
    """The plan of the field chosen of a file, made as 'plan' makes it (completed, checked),
    with its default output folder (./<field>-plan in the working directory)."""
    from fieldplan import fields, planner
    src = fields.pick_field(sources, getattr(args, "field_choice", None))
    meter, show = _leg_meter(args.quiet)
    meter.step(f"completing {src.name} (rows, waypoints, start) and building its indexes")
    comp, notes = _prepared(args, src, robot)
    field, config = comp.field, _config(args, comp)
    n_points = len(planner.survey_waypoints(field, config))
    legs = n_points - 1 + config.return_to_start
    for n in notes:
        say(f"note: {n}")
    say(f"planning {legs} legs of {field.name} ({field.area_ha:.1f} ha), kappa limit {config.kappa_limit:.1f} "
        f"({config.kappa_source}), up to {config.time_budget_s:g} s per leg")
    meter.step(f"checking {'and ordering ' if config.optimize_order else ''}{n_points} waypoints")
    started = _now()
    plan = planner.plan_survey(field, robot, config, progress=show, workers=args.workers)
    plan = dataclasses.replace(plan, provenance=_provenance(field_path, src, notes, started))
    return plan, os.path.abspath(f"{_folder_name(field.name)}-plan")


# -- commands ---------------------------------------------------------------------------------

def cmd_plan(args, field_path) -> int:
    Meter("", quiet=args.quiet).step(f"reading {field_path}")
    sources = _sources(field_path)
    robot = _robot(args.robot)
    if getattr(args, "all_fields", False):
        return _plan_all(args, sources, robot)
    if getattr(args, "scheduler", None):
        raise UsageError("--scheduler plans several fields: give it with --all-fields")
    say = (lambda text: None) if args.quiet else print
    plan, default_outdir = _planned(args, field_path, sources, robot, say)
    from fieldplan.planner import report
    outdir = args.outdir or default_outdir
    names = _write_plan(outdir, plan, args)
    print(report.plan_table(plan))
    say(f"wrote {', '.join(os.path.basename(n) for n in names)} to {outdir}")
    return 0 if plan.success else 1


def _plan_all(args, sources, robot) -> int:
    """Plan every field of a file into its own subfolder of -o DIR; a summary table at the end
    (and summary.json). Fields that cannot be planned are listed with why."""
    from fieldplan import planner
    from fieldplan.outputs import dumps_json
    from fieldplan.planner import report
    if not args.outdir:
        raise UsageError("--all-fields needs -o DIR (each field is planned into a subfolder of it)")
    if getattr(args, "field_choice", None) is not None:
        raise UsageError("--all-fields and --field exclude each other")
    tasks, skipped, folders, origin = [], [], {}, {}
    for src in sources:
        try:
            comp, notes = _prepared(args, src, robot)
            config = _config(args, comp)
            planner.survey_waypoints(comp.field, config)
            name = f"{src.index}:{src.name}"
            tasks.append((name, comp.field, config))
            origin[name] = (src, notes)
            folders[name] = os.path.join(args.outdir, f"{src.index:03d}_{_folder_name(src.name)}")
        except FieldplanError as exc:
            skipped.append((src.index, src.name, " ".join(str(exc).split())))
    if not args.quiet:
        print(f"planning {len(tasks)} of {len(sources)} fields" + (f" on {args.scheduler}" if args.scheduler else ""))

    def progress(done, total, name):
        if not args.quiet:
            print(f"  {done}/{total} {name} planned", file=sys.stderr)
    rows, started = {}, _now()
    for name, plan in planner.plan_fields(tasks, robot, workers=args.workers, scheduler=args.scheduler,
                                          progress=progress):
        plan = dataclasses.replace(plan, provenance=_provenance(args.field, *origin[name], started))
        _write_plan(folders[name], plan, args)
        rows[name] = plan
    text, summary = report.farm_table([(name, f, rows[name], folders[name]) for name, f, _ in tasks], skipped)
    _write_outputs(args.outdir, {"summary.json": dumps_json(summary, indent=1)})
    print(text)
    return 0 if not skipped and all(p.success for p in rows.values()) else 1


def cmd_example(args) -> int:
    from fieldplan import fields
    from fieldplan.outputs import atomic_write
    outdir = args.outdir or os.path.abspath(f"{args.field}-example")
    os.makedirs(outdir, exist_ok=True)
    dst = os.path.join(outdir, f"{args.field}.geojson")
    atomic_write(dst, fields.example_path(args.field).read_bytes())
    if not args.quiet:
        print(f"wrote the example field {dst}")
    args.outdir = outdir
    return cmd_plan(args, dst)


def cmd_check(args) -> int:
    from fieldplan import fields
    from fieldplan.planner import report
    sources = _sources(args.field)
    if len(sources) > 1 and args.field_choice is None:
        return _check_listing(sources)
    src = fields.pick_field(sources, args.field_choice)
    robot = _robot(args.robot)
    comp, notes = _prepared(args, src, robot)
    lines, problems = report.field_check(src, comp, notes, robot)
    print("\n".join(lines))
    return 1 if problems else 0


def _check_listing(sources) -> int:
    """The fields of a file: index, name, area, what is wrong; exit 0 when every one loads."""
    print(f"{len(sources)} fields ({sources[0].format}); plan one with --field NAME|INDEX or all with "
          "--all-fields -o DIR")
    print(f"{'index':>5s}  {'name':30s} {'area ha':>8s} {'waypoints':>9s} {'rows':>6s}  notes")
    bad = 0
    for s in sources:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                f = s.load()
            print(f"{s.index:5d}  {s.name[:30]:30s} {f.area_ha:8.2f} {len(f.waypoints):9d} {len(f.rows):6d}"
                  + (f"  the file states {s.stated_area_m2 / 1e4:.2f} ha" if s.stated_area_m2 else ""))
        except FieldplanError as exc:
            bad += 1
            print(f"{s.index:5d}  {s.name[:30]:30s} {'-':>8s} {'-':>9s} {'-':>6s}  {' '.join(str(exc).split())}")
    return 1 if bad else 0


def _write_bag(plan, bag, args, replace=False) -> dict:
    from fieldplan import planner
    replace = replace and os.path.isdir(bag) and os.path.exists(os.path.join(bag, "metadata.yaml"))
    frames = planner.RosFrames(map_frame=args.map_frame, utm_frame=args.utm_frame, base_frame=args.base_frame)
    return planner.write_bag(plan, bag, replace=replace, frames=frames)


def cmd_export_ros(args) -> int:
    from fieldplan import planner
    folder = args.outdir if os.path.isdir(args.outdir) else os.path.dirname(args.outdir)
    out = _write_bag(planner.read_plan(args.outdir), args.output or os.path.join(folder, "ros2_bag"), args)
    if not args.quiet:
        print(f"wrote {out['counts']['/fieldplan/base_trajectory']} legs (base and wheel trajectories, paths) in "
              f"frame {out['map_frame']} (origin on /tf_static from {out['utm_frame']}) to {out['path']}")
    return 0


def cmd_robot(args) -> int:
    from fieldplan import controller
    from fieldplan.outputs import atomic_write
    if args.mjcf:
        robot = _robot(args.robot)
        text = controller.robot_mjcf(robot, controller.TerrainSpec.parse(args.terrain))
        atomic_write(args.mjcf, text)
        if not args.quiet:
            print(f"wrote the MuJoCo model of {'the default robot' if not args.robot else args.robot} to {args.mjcf}")
    if args.output or not args.mjcf:
        output = args.output or "robot.toml"
        controller.RobotParams.default().to_toml(output)
        if not args.quiet:
            print(f"wrote the default robot parameters to {output}")
    return 0


def cmd_simulate(args) -> int:
    import numpy as np

    from fieldplan import controller
    from fieldplan.planner import plots, read_plan, report
    terrain, sensing, spec = _physics_settings(args, "paper", "nominal")       # the robot file's own, by default
    plan = read_plan(args.outdir)
    legs = [leg for leg in plan.legs if leg.trajectory is not None]
    if not legs:
        raise UsageError(f"{args.outdir!r} holds no planned leg")
    robot = plan.robot
    draws = spec.draw(np.random.default_rng(args.seed), 1)
    plant = spec.physics_plant(robot, draws, terrain) if terrain is not None else spec.plant(robot, draws)
    dt = sensing.dt_control_s if sensing is not None else 0.01
    ctl = plan.config.controller.controller(robot)
    runs = []
    for leg in legs:
        res = controller.simulate(leg.trajectory, robot, ctl, plant, dt_control_s=dt, sensing=sensing)
        runs.append((leg.index, res))
        if not args.quiet:
            print(f"leg {leg.index}: {res.status}, max error {res.max_position_error:.3f} m, "
                  f"max kappa {res.max_kappa:.1f}")
    _write_outputs(args.outdir, {"tracking.csv": report.tracking_csv(runs), "tracking.png": plots.tracking_png(runs)})
    tracked = sum(res.status == "tracked" for _, res in runs)
    where = (f"in MuJoCo on {terrain} ground, " if terrain is not None else "") + \
        (f"with {sensing}, " if sensing is not None else "")
    print(f"{tracked}/{len(runs)} legs tracked {where}under {spec}, max position error "
          f"{max(res.max_position_error for _, res in runs):.3f} m")
    return 0 if tracked == len(runs) else 1


def cmd_evaluate(args) -> int:
    from fieldplan.outputs import dumps_json
    from fieldplan.planner import plots
    from fieldplan.planner.montecarlo import evaluate, runs_csv, summary_lines
    terrain, sensing, spec = _physics_settings(args, "eta=0.1,steer=0.02")
    if terrain is not None or not args.uncertainty:
        args.uncertainty = "eta=0.1,steer=0.02"     # what a field planned first guards against: the paper's case
    say = (lambda text: None) if args.quiet else print
    src = args.source
    if os.path.isdir(src) or src.endswith(".npz"):
        from fieldplan.planner import read_plan
        plan = read_plan(src)
        outdir = args.outdir or (src if os.path.isdir(src) else os.path.dirname(os.path.abspath(src)))
    else:
        Meter("", quiet=args.quiet).step(f"reading {src}")
        plan, default_outdir = _planned(args, src, _sources(src), _robot(args.robot), say)
        outdir = args.outdir or default_outdir
    n_cand = sum(1 for leg in plan.legs for c in leg.candidates if c.smoothed)
    say(f"evaluating {n_cand} candidates x {args.trials} runs under {spec}" +
        (f" in MuJoCo on {terrain} ground" if terrain is not None else "") + (f", {sensing}" if sensing else ""))
    t0 = time.perf_counter()
    try:
        ev = evaluate(plan, trials=args.trials, uncertainty=spec, seed=args.seed, workers=args.workers,
                      scheduler=args.scheduler, progress=Meter("candidates", quiet=args.quiet), terrain=terrain,
                      sensing=sensing)
    except KeyboardInterrupt as exc:
        done = f" after {exc.finished} of {exc.total} candidates" if hasattr(exc, "finished") else ""
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"fieldplan: evaluation interrupted ({signal.Signals(signum).name}){done}; nothing was written",
              file=sys.stderr)
        return 128 + signum
    summary = ev.summary()
    summary["wall_time_s"] = round(time.perf_counter() - t0, 1)
    _write_outputs(outdir, {"evaluation.csv": runs_csv(ev), "evaluation.json": dumps_json(summary, indent=1),
                            "evaluation.png": plots.evaluation_png(ev)})
    print("\n".join(summary_lines(summary)))
    say(f"wrote evaluation.csv, evaluation.json, evaluation.png to {outdir} ({summary['wall_time_s']} s)")
    return 0


def cmd_calibrate(args) -> int:
    from fieldplan.controller import ControllerSpec
    from fieldplan.outputs import dumps_json
    from fieldplan.planner import calibrate, plots
    robot = _robot(args.robot)
    kp, kd = args.gains
    given = args.uncertainty
    terrain, sensing, spec = _physics_settings(args, "paper")
    t0 = time.perf_counter()
    cal = calibrate(robot, uncertainty=spec if (given or terrain is not None) else None, trials=args.trials,
                    controller=ControllerSpec(kp=kp, kd=kd, steering_pair=args.steering_pair),
                    error_budget=args.error_budget, seed=args.seed, progress=Meter("manoeuvres", quiet=args.quiet),
                    terrain=terrain, sensing=sensing, workers=args.workers)
    data = cal.as_dict()
    data["wall_time_s"] = round(time.perf_counter() - t0, 1)
    _write_outputs(args.outdir, {"calibration.json": dumps_json(data, indent=1),
                                 "calibration.png": plots.calibration_png(cal)})
    print("\n".join(cal.summary_lines(os.path.join(args.outdir, "calibration.json"))))
    if not args.quiet:
        print(f"wrote calibration.json, calibration.png to {args.outdir} ({data['wall_time_s']} s)")
    return 0


def cmd_serve(args) -> int:
    from fieldplan import server
    t0 = time.perf_counter()

    def ready(path):
        print(f"fieldplan: serving at {path} (warm in {time.perf_counter() - t0:.1f} s): send a command with "
              f"'fieldplan --server {path} COMMAND ...'; stop with Ctrl-C or SIGTERM", flush=True)
    server.serve(args.socket, lambda argv: serving.run_sent(argv, main), warm=serving.warm_up, ready=ready)
    return 0


COMMANDS = {"plan": lambda a: cmd_plan(a, a.field), "example": cmd_example, "check": cmd_check,
            "simulate": cmd_simulate, "robot": cmd_robot, "evaluate": cmd_evaluate,
            "export-ros": cmd_export_ros, "calibrate": cmd_calibrate, "serve": cmd_serve}


def main(argv=None) -> int:
    """Run the command line (in the server of ``--server SOCKET`` when it is given).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: the process's).

    Returns
    -------
    int
        The exit code (module docstring).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    socket_path, argv = serving.server_option(argv)
    if socket_path is not None:
        return serving.submitted(socket_path, argv)
    from fieldplan.options import build_parser      # (numpy with it) before the helper is forked: it starts with them
    helper = _picture_helper(argv)
    try:
        return _run(build_parser().parse_args(argv), helper)
    finally:
        if helper is not None:
            helper.close()


#: The commands that draw a plan's pictures.
PICTURE_COMMANDS = ("plan", "example")


def _picture_helper(argv):
    """For a command that draws a plan's pictures, a helper process forked before anything else
    is imported, which gets ready to draw them while the command reads the field and plans
    (fieldplan.planner.plots.picture_helper); None for the other commands. The command is the
    first argument that is not an option (fieldplan.options.command_word)."""
    from fieldplan.options import command_word
    if command_word(argv) not in PICTURE_COMMANDS or {"-h", "--help"} & set(argv):
        return None
    from fieldplan.planner.plots import picture_helper
    return picture_helper()


def _run(args, helper) -> int:
    args.helper = helper
    verbose = args.verbose
    logging.basicConfig(level=logging.DEBUG if verbose else (logging.WARNING if args.quiet else logging.INFO),
                        format="%(message)s")
    logging.getLogger("pyogrio").setLevel(logging.DEBUG if verbose else logging.WARNING)
    if not verbose:
        warnings.simplefilter("ignore")
    return run(lambda: COMMANDS[args.command](args), args.command, verbose)


def console() -> None:
    """The ``fieldplan`` command: :func:`main` on the process's arguments, then exit with its
    code. What the command leaves in memory is frozen first (``gc.freeze``), so that the
    interpreter's last collections at exit do not walk it object by object (a third of a second
    of a plan's exit); nothing else is left to run by then."""
    code = main()
    if "ompl" not in sys.modules:   # OMPL's module objects must go in the last collections (nanobind
        gc.freeze()                 # reports a frozen one as leaked): a server plans in its own process
    sys.exit(code)


if __name__ == "__main__":
    console()
