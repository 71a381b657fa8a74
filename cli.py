"""fieldplan: plan a survey over a field file, check fields, simulate and evaluate plans,
calibrate the kappa limit, export plans to ROS 2.

Field files: GeoJSON, ISOXML task data (TASKDATA.XML, a folder or a zip), KML/KMZ, Shapefile
(.shp or a .zip of one), GeoPackage. A bare boundary is enough: --row-spacing generates rows
and --waypoints sampling points.

Exit codes: 0 all legs planned, 1 some legs failed (the plan is still written), 2 bad input or
usage, 3 an internal error of fieldplan, 128 + N stopped by signal N (130 Ctrl-C, 143 SIGTERM,
129 SIGHUP; nothing half-written, every worker process ended). Errors are one line on stderr;
-v adds the traceback and debug logging.

The options of the plan settings and of the controller are made from their declarations
(fieldplan.planner.PlanConfig, fieldplan.controller.ControllerSpec): defaults, ranges and help
are stated there once.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import signal
import sys
import time
import warnings

from fieldplan import __version__
from fieldplan.checks import Range, converter
from fieldplan.errors import FieldplanError
from fieldplan.outputs import sha256_of

log = logging.getLogger("fieldplan")


class UsageError(FieldplanError):
    """A bad command-line value."""


class Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP: unwinds like Ctrl-C, so every worker and temporary folder ends."""

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop(signum, frame):
    raise Stopped(signum)


class _Parser(argparse.ArgumentParser):
    def error(self, message):                       # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _kappa_max(text):
    if text.strip().startswith("calibrated:"):
        return text.strip()
    return converter("kappa-max", Range(1.0, 1e12))(text)


def _gains(text):
    parts = text.split(",")
    try:
        kp, kd = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"gains must be KP,KD (two numbers, 1/s^2 and 1/s), got {text!r}")
    rng = Range(0.0, lo_open=True)
    if not (rng.holds(kp) and rng.holds(kd)):
        raise argparse.ArgumentTypeError(f"gains must be positive, got {text!r}")
    return kp, kd


def _row_angle(text):
    if text.strip().lower() == "auto":
        return "auto"
    return converter("row-angle", Range(-360.0, 360.0, unit="deg"))(text)


#: Options shared by several commands, each defined once: (flags, keyword arguments).
_POSITIVE_M = Range(0.0, lo_open=True, unit="m")


def _setting(sp, cls, name, **over):
    """An option made from the declaration of setting ``name`` of the table ``cls``
    (fieldplan.checks.setting): its flag, range, default and help."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    meta, default = f.metadata, over.pop("default", f.default)
    rng, flag = meta.get("range"), meta["flag"]
    unit = f"{rng.unit}, " if rng is not None and rng.unit else ""
    kw = dict(dest=name, default=default, help=f"{meta['help']} ({unit}default {default:g})" if rng is not None
              else f"{meta['help']} (default {default})")
    if rng is not None:
        kw.update(type=converter(flag.lstrip("-"), rng), metavar=name.split("_")[-1].upper() if not rng.unit else
                  rng.unit.upper().replace("/", "_"))
    kw.update(over)
    sp.add_argument(flag, **kw)


def _steering_pair(sp, what="the tracking controller the plan is for"):
    from fieldplan.controller import ControllerSpec
    from fieldplan.controller.spec import PAIR_CHOICES
    _setting(sp, ControllerSpec, "steering_pair", choices=PAIR_CHOICES,
             help=f"{what}: 'paper' writes its law in the angles of wheels 1 and 2 (default), 'best' in "
                  "those of the pair whose decoupling matrix is best conditioned at each moment, which also "
                  "tracks a sideways crab; paths are scored with its kappa")


def _uncertainty(sp, how, default="eta=0.1,steer=0.02", group=None):
    (group or sp).add_argument(
        "--uncertainty", default=default, metavar="SPEC",
        help=f"plant uncertainty, {how}: name=value bounds among eta (relative, speed multiplier), steer "
             "(relative, steering rates), f (1/s), lag (steering servo lag, s), mass (relative, full-dynamics "
             "plant), friction (rolling coefficient); 'nominal' for none; default "
             f"{default or 'the paper s case with the robot file s steering lag'}")


def _seed(sp, what="random seed: same seed, same result"):
    from fieldplan.planner import PlanConfig
    _setting(sp, PlanConfig, "seed", help=what)


def _trials(sp, what):
    from fieldplan.planner.montecarlo import TRIALS
    sp.add_argument("--trials", type=converter("trials", TRIALS), default=200,
                    metavar="M", help=f"closed-loop runs per {what} (default 200)")


def _workers(sp):
    sp.add_argument("--workers", type=converter("workers", Range(1, 1024, integer=True)), default=None,
                    metavar="N", help="local worker processes (default: one per core); the result does not "
                                      "depend on it")


def _field_options(sp, choose=True):
    if choose:
        sp.add_argument("--field", metavar="NAME|INDEX", dest="field_choice",
                        help="which field of a file that holds several (see 'fieldplan check FILE')")
    sp.add_argument("--row-spacing", type=converter("row-spacing", _POSITIVE_M), metavar="M",
                    help="generate crop rows this far apart (m) when the file has none")
    sp.add_argument("--row-width", type=converter("row-width", _POSITIVE_M), metavar="M",
                    help="width of the generated crop bands, m (default: the field's, 0.15)")
    sp.add_argument("--row-angle", type=_row_angle, default="auto", metavar="auto|DEG",
                    help="direction of generated rows: a true bearing in degrees, or auto (the file's "
                         "guidance (AB) line, else the boundary's long axis; default)")
    sp.add_argument("--waypoints", metavar="SPEC",
                    help="generate sampling points when the file has fewer than 2: grid:1ha, grid:2.5ac (a "
                         "cell area in ha, ac or m2), count:N (spread evenly), zones:ZONES.geojson (one per "
                         "zone polygon) or w:N (a W-shaped walk)")
    sp.add_argument("--start", metavar="LON,LAT[,HEADING_DEG]",
                    help="the robot's start pose (gate or depot; heading a true bearing): the first leg "
                         "starts there (default: a point with role 'start', if any)")
    from fieldplan.fields import ReadSettings
    for name in ("heading_tolerance_deg", "obstacle_radius_m", "obstacle_width_m"):
        _setting(sp, ReadSettings, name)
    sp.add_argument("--robot", metavar="ROBOT.toml", help="robot parameters (see 'fieldplan robot')")


def _plan_settings(sp, own_uncertainty=True):
    """The plan settings of PlanConfig and the controller's steering pair."""
    from fieldplan.planner import PlanConfig
    sp.add_argument("--return", dest="return_to_start", action="store_true", help="add a last leg back to the start")
    _seed(sp)
    _setting(sp, PlanConfig, "candidates_per_leg", metavar="K")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--kappa-max", type=_kappa_max, metavar="X|calibrated:FILE",
                   help="largest accepted condition number kappa(delta): a number, or "
                        "calibrated:DIR/calibration.json (the smaller limit of 'fieldplan calibrate'); default: "
                        "the certified limit")
    if own_uncertainty:
        _uncertainty(sp, "the certified kappa limit guards against (its non-scalar part: at most 0.06 for the "
                         "paper's case), as for simulate and evaluate", group=g)
    _setting(sp, PlanConfig, "time_budget_s", metavar="S")
    _setting(sp, PlanConfig, "cruise_speed_m_s", metavar="V")
    _steering_pair(sp)
    sp.add_argument("--optimize-order", action="store_true", default=None,
                    help="reorder waypoints to shorten the survey (default: the file's order; generated "
                         "waypoints are always ordered)")
    _workers(sp)


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser: a subcommand each, -v/-q before or after it.

    Returns
    -------
    argparse.ArgumentParser
    """
    def verbosity(sp, default):
        g = sp.add_mutually_exclusive_group()
        g.add_argument("-q", "--quiet", action="store_true", default=default,
                       help="print only the final table or summary")
        g.add_argument("-v", "--verbose", action="store_true", default=default,
                       help="debug logging and tracebacks")

    p = _Parser(prog="fieldplan", description="Plan trajectories for a 4WD4WS field robot that keep its "
                "feedback-linearization controller well-conditioned (kappa(delta) bounded).")
    p.add_argument("--version", action="version", version=f"fieldplan {__version__}")
    verbosity(p, False)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def command(name, **kw):
        sp = sub.add_parser(name, **kw)
        verbosity(sp, argparse.SUPPRESS)          # after the command too; before it wins otherwise
        return sp

    def plan_command(sp, choose=True):
        sp.add_argument("-o", "--outdir", help="output folder (default: <field name>-plan beside the field)")
        _field_options(sp, choose)
        sp.add_argument("--ros", action="store_true",
                        help="also write the legs as a ROS 2 bag (nav_msgs/Path, MCAP) into OUTDIR/ros2_bag")
        _plan_settings(sp)

    sp = command("plan", help="plan a survey over a field file",
                 description="Plan every leg between consecutive waypoints and write plan.geojson, plan.gpkg, "
                             "plan.kml, trajectory.csv, report.json, map.png and kappa.png.")
    sp.add_argument("field", metavar="FIELD", help="a field file: GeoJSON, ISOXML (TASKDATA.XML, its folder or "
                    "a zip), KML/KMZ, Shapefile (.shp or .zip) or GeoPackage")
    plan_command(sp)
    sp.add_argument("--all-fields", action="store_true",
                    help="plan every field of the file, each into its own subfolder of -o DIR, with a summary "
                         "table at the end")
    sp.add_argument("--scheduler", metavar="ADDRESS",
                    help="with --all-fields: plan the fields on a Dask cluster, e.g. tcp://host:8786")

    sp = command("example", help="write the shipped example field and plan it")
    sp.add_argument("--field", choices=("small", "foulum"), default="small",
                    help="which example: small, a 40 x 30 m plot planned in a few seconds (default), or foulum, "
                         "7.6 ha and 19 legs (about 20 s)")
    plan_command(sp, choose=False)

    sp = command("check", help="validate a field file and print what was understood",
                 description="Print the fields of a file, what was read by which rule, and what would be "
                             "generated with the options given; exit 0 when the field can be planned so.")
    sp.add_argument("field", metavar="FIELD", help="a field file (any format 'plan' reads)")
    _field_options(sp)

    sp = command("export-ros", help="write a planned survey as a ROS 2 bag",
                 description="Write each planned leg of OUTDIR as a nav_msgs/msg/Path (poses every 0.1 s, "
                             "REP-103 local ENU frame) into a ROS 2 bag (MCAP) in OUTDIR/ros2_bag, with the "
                             "frame's UTM origin on /tf_static and /fieldplan/map_frame. No ROS installation "
                             "is needed.")
    sp.add_argument("outdir", metavar="OUTDIR", help="a folder written by 'fieldplan plan'")
    sp.add_argument("-o", "--output", metavar="BAG", help="bag folder to write (default OUTDIR/ros2_bag)")

    sp = command("simulate", help="run a planned survey in closed loop",
                 description="Track each planned leg with the feedback-linearizing controller the plan is for "
                             "on an uncertain plant; writes tracking.png and tracking.csv.")
    sp.add_argument("outdir", metavar="OUTDIR", help="a folder written by 'fieldplan plan'")
    _uncertainty(sp, "the plant is drawn once from these bounds")
    _seed(sp, "random seed of the drawn plant")

    sp = command("evaluate", help="Monte Carlo closed loop: planned against rejected candidates",
                 description="Time every candidate of every leg (accepted and rejected) and track each M times "
                             "on plants drawn from SPEC; writes evaluation.csv, evaluation.json and "
                             "evaluation.png. A field file is planned first, as 'plan' plans it.")
    sp.add_argument("source", metavar="FIELD|OUTDIR", help="a field file to plan first, or a folder written by "
                    "'fieldplan plan'")
    _trials(sp, "candidate")
    _uncertainty(sp, "each run's plant is drawn from these bounds (and a field planned first guards against them)")
    sp.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://host:8786")
    sp.add_argument("-o", "--outdir", help="output folder (default: the plan's folder)")
    _field_options(sp)
    _plan_settings(sp, own_uncertainty=False)

    sp = command("calibrate", help="calibrate the kappa limit from closed-loop runs",
                 description="Run a library of short manoeuvres spanning max kappa from about 2 to 1e9 (turns "
                             "onto the line through wheels 1 and 2, crab towards 90 degrees, the ICR onto wheel "
                             "4, decelerations) M times each on plants drawn from SPEC, and find kappa_stable and "
                             "kappa_precise; writes calibration.json and calibration.png. Plan with it by "
                             "--kappa-max calibrated:DIR/calibration.json.")
    sp.add_argument("--robot", metavar="ROBOT.toml", help="robot parameters (see 'fieldplan robot')")
    _uncertainty(sp, "each run's plant is drawn from these bounds", default=None)
    _trials(sp, "manoeuvre")
    sp.add_argument("--gains", type=_gains, default=(4.0, 4.0), metavar="KP,KD",
                    help="the controller's gains, 1/s^2 and 1/s (default 4,4)")
    sp.add_argument("--error-budget", type=converter("error-budget", _POSITIVE_M), default=None, metavar="M",
                    help="largest 95th-percentile tracking error for kappa_precise, m (default: half the crop "
                         "gap of 0.5 m rows with 0.15 m bands minus half the wheel width, 0.115 for the "
                         "default robot)")
    _seed(sp, "random seed of the plant draws")
    _steering_pair(sp, "the controller calibrated")
    sp.add_argument("-o", "--outdir", default="calibration", help="output folder (default ./calibration)")

    sp = command("robot", help="write the default robot parameters to edit")
    sp.add_argument("-o", "--output", default="robot.toml", metavar="ROBOT.toml",
                    help="file to write (default robot.toml)")
    return p


# -- helpers ----------------------------------------------------------------------------------

def _robot(path):
    from fieldplan import controller
    return controller.RobotParams.from_toml(path) if path else controller.RobotParams.default()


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
                              controller=controller.ControllerSpec(steering_pair=args.steering_pair))


def _now() -> str:
    """The time now, ISO 8601 with the UTC offset."""
    import datetime
    return datetime.datetime.now(datetime.timezone.utc).astimezone().isoformat(timespec="seconds")


def _folder_name(name) -> str:
    from fieldplan import fields
    return fields.layer_name(name)


def _progress(quiet):
    if quiet or not sys.stderr.isatty():
        return None

    def show(done, total, leg):
        bar = "#" * int(30 * done / total)
        sys.stderr.write(f"\r[{bar:<30s}] {done}/{total} legs, last {leg.from_id}->{leg.to_id} {leg.status}  ")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return show


def _candidates_progress(quiet):
    if quiet or not sys.stderr.isatty():
        return None

    def show(done, total):
        sys.stderr.write(f"\r{done}/{total} candidates")
        if done == total:
            sys.stderr.write("\n")
    return show


def _write_outputs(outdir, files: dict):
    """All outputs are rendered before any is written; each is written atomically."""
    from fieldplan.outputs import atomic_write
    os.makedirs(outdir, exist_ok=True)
    for name, data in files.items():
        atomic_write(os.path.join(outdir, name), data)


def _plan_files(plan) -> dict:
    """Every output of a plan, rendered (nothing written yet)."""
    from fieldplan import fields
    from fieldplan.outputs import dumps_json
    from fieldplan.planner import plots, report
    from fieldplan.planner.plan_file import plan_bytes
    return {
        "plan.geojson": dumps_json(fields.plan_features(plan)),
        "plan.gpkg": fields.plan_gpkg(plan),
        "plan.kml": fields.plan_kml(plan, kappa_limit=plan.config.kappa_limit),
        "trajectory.csv": report.table_csv(report.trajectory_table(plan)),
        "report.json": dumps_json(report.survey_report(plan), indent=1),
        "map.png": plots.map_png(plan),
        "kappa.png": plots.kappa_png(plan),
        "plan.npz": plan_bytes(plan),
    }


def _write_plan(outdir, plan, ros: bool) -> list[str]:
    files = _plan_files(plan)
    _write_outputs(outdir, files)
    names = list(files)
    if ros:
        names.append(_export_ros(outdir, None, replace=True)["path"])
    return names


def _planned(args, field_path, sources, robot, say):
    """The plan of the field chosen of a file, made as 'plan' makes it (completed, checked),
    with its default output folder."""
    from fieldplan import fields, planner
    src = fields.pick_field(sources, getattr(args, "field_choice", None))
    comp, notes = _prepared(args, src, robot)
    field, config = comp.field, _config(args, comp)
    legs = len(planner.survey_waypoints(field, config)) - 1 + config.return_to_start
    for n in notes:
        say(f"note: {n}")
    say(f"planning {legs} legs of {field.name} ({field.area_ha:.1f} ha), kappa limit {config.kappa_limit:.1f} "
        f"({config.kappa_source}), up to {config.time_budget_s:g} s per leg")
    started = _now()
    plan = planner.plan_survey(field, robot, config, progress=_progress(args.quiet), workers=args.workers)
    provenance = {"fieldplan": __version__, "command": ["fieldplan", *sys.argv[1:]],
                  "input": {"path": os.path.abspath(field_path), "sha256": sha256_of(field_path),
                            "format": src.format, "field": src.name, "index": src.index, "read": list(notes)},
                  "started": started, "finished": _now()}
    plan = dataclasses.replace(plan, provenance=provenance)
    return plan, os.path.join(os.path.dirname(os.path.abspath(field_path)), f"{_folder_name(field.name)}-plan")


# -- commands ---------------------------------------------------------------------------------

def cmd_plan(args, field_path) -> int:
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
    names = _write_plan(outdir, plan, args.ros)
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
    tasks, skipped, folders = [], [], {}
    for src in sources:
        try:
            comp, _ = _prepared(args, src, robot)
            config = _config(args, comp)
            planner.survey_waypoints(comp.field, config)
            name = f"{src.index}:{src.name}"
            tasks.append((name, comp.field, config))
            folders[name] = os.path.join(args.outdir, f"{src.index:03d}_{_folder_name(src.name)}")
        except FieldplanError as exc:
            skipped.append((src.index, src.name, " ".join(str(exc).split())))
    if not args.quiet:
        print(f"planning {len(tasks)} of {len(sources)} fields" + (f" on {args.scheduler}" if args.scheduler else ""))

    def progress(done, total, name):
        if not args.quiet:
            print(f"  {done}/{total} {name} planned", file=sys.stderr)
    rows = {}
    for name, plan in planner.plan_fields(tasks, robot, workers=args.workers, scheduler=args.scheduler,
                                          progress=progress):
        _write_plan(folders[name], plan, args.ros)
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


def _plan_folder(outdir):
    """(report dict, report.json path, trajectory.csv path) of a folder written by plan."""
    rep_path = os.path.join(outdir, "report.json")
    csv_path = os.path.join(outdir, "trajectory.csv")
    for p in (rep_path, csv_path):
        if not os.path.exists(p):
            raise UsageError(f"{p!r} not found: OUTDIR must be a folder written by 'fieldplan plan'")
    try:
        with open(rep_path) as fh:
            rep = json.load(fh)
    except json.JSONDecodeError as exc:
        raise UsageError(f"{rep_path!r} is not a fieldplan report ({exc})") from None
    if not isinstance(rep, dict):
        raise UsageError(f"{rep_path!r} is not a fieldplan report")
    return rep, rep_path, csv_path


def _export_ros(outdir, output, replace=False) -> dict:
    import numpy as np

    from fieldplan import planner
    from fieldplan.planner.references import read_table
    rep, rep_path, csv_path = _plan_folder(outdir)
    try:
        epsg, origin = int(rep["epsg"]), rep["origin_utm"]
    except (KeyError, TypeError, ValueError) as exc:
        raise UsageError(f"{rep_path!r} is not a fieldplan report with a UTM origin ({exc})") from None
    table = read_table(csv_path)
    bag = output or os.path.join(outdir, "ros2_bag")
    replace = replace and os.path.isdir(bag) and os.path.exists(os.path.join(bag, "metadata.yaml"))
    return planner.write_bag(np.asarray(table), epsg, origin, bag, replace=replace)


def cmd_export_ros(args) -> int:
    out = _export_ros(args.outdir, args.output)
    if not args.quiet:
        print(f"wrote {out['counts']['/fieldplan/legs']} legs as nav_msgs/msg/Path in frame "
              f"{out['local_frame']} (origin on /tf_static from {out['utm_frame']}) to {out['path']}")
    return 0


def cmd_robot(args) -> int:
    from fieldplan import controller
    controller.RobotParams.default().to_toml(args.output)
    if not args.quiet:
        print(f"wrote the default robot parameters to {args.output}")
    return 0


def cmd_simulate(args) -> int:
    import numpy as np

    from fieldplan import controller
    from fieldplan.planner import UncertaintySpec, plots, read_plan, report
    spec = UncertaintySpec.parse(args.uncertainty)
    plan = read_plan(args.outdir)
    legs = [leg for leg in plan.legs if leg.trajectory is not None]
    if not legs:
        raise UsageError(f"{args.outdir!r} holds no planned leg")
    robot = plan.robot
    plant = spec.plant(robot, spec.draw(np.random.default_rng(args.seed), 1))
    ctl = plan.config.controller.controller(robot)
    runs = []
    for leg in legs:
        res = controller.simulate(leg.trajectory, robot, ctl, plant)
        runs.append((leg.index, res))
        if not args.quiet:
            print(f"leg {leg.index}: {res.status}, max error {res.max_position_error:.3f} m, "
                  f"max kappa {res.max_kappa:.1f}")
    _write_outputs(args.outdir, {"tracking.csv": report.tracking_csv(runs), "tracking.png": plots.tracking_png(runs)})
    tracked = sum(res.status == "tracked" for _, res in runs)
    print(f"{tracked}/{len(runs)} legs tracked under {spec}, max position error "
          f"{max(res.max_position_error for _, res in runs):.3f} m")
    return 0 if tracked == len(runs) else 1


def cmd_evaluate(args) -> int:
    from fieldplan.outputs import dumps_json
    from fieldplan.planner import UncertaintySpec, plots
    from fieldplan.planner.montecarlo import evaluate, runs_csv, summary_lines
    spec = UncertaintySpec.parse(args.uncertainty)
    say = (lambda text: None) if args.quiet else print
    src = args.source
    if os.path.isdir(src) or src.endswith(".npz"):
        from fieldplan.planner import read_plan
        plan = read_plan(src)
        outdir = args.outdir or (src if os.path.isdir(src) else os.path.dirname(os.path.abspath(src)))
    else:
        plan, default_outdir = _planned(args, src, _sources(src), _robot(args.robot), say)
        outdir = args.outdir or default_outdir
    n_cand = sum(1 for leg in plan.legs for c in leg.candidates if c.path is not None)
    say(f"evaluating {n_cand} candidates x {args.trials} runs under {spec}")
    t0 = time.perf_counter()
    try:
        ev = evaluate(plan, trials=args.trials, uncertainty=spec, seed=args.seed, workers=args.workers,
                      scheduler=args.scheduler, progress=_candidates_progress(args.quiet))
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
    t0 = time.perf_counter()
    cal = calibrate(robot, uncertainty=args.uncertainty, trials=args.trials,
                    controller=ControllerSpec(kp=kp, kd=kd, steering_pair=args.steering_pair),
                    error_budget=args.error_budget, seed=args.seed)
    data = cal.as_dict()
    data["wall_time_s"] = round(time.perf_counter() - t0, 1)
    _write_outputs(args.outdir, {"calibration.json": dumps_json(data, indent=1),
                                 "calibration.png": plots.calibration_png(cal)})
    print("\n".join(cal.summary_lines(os.path.join(args.outdir, "calibration.json"))))
    if not args.quiet:
        print(f"wrote calibration.json, calibration.png to {args.outdir} ({data['wall_time_s']} s)")
    return 0


COMMANDS = {"plan": lambda a: cmd_plan(a, a.field), "example": cmd_example, "check": cmd_check,
            "simulate": cmd_simulate, "robot": cmd_robot, "evaluate": cmd_evaluate,
            "export-ros": cmd_export_ros, "calibrate": cmd_calibrate}


def main(argv=None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: the process's).

    Returns
    -------
    int
        The exit code (module docstring).
    """
    args = build_parser().parse_args(argv)
    verbose = args.verbose
    logging.basicConfig(level=logging.DEBUG if verbose else (logging.WARNING if args.quiet else logging.INFO),
                        format="%(message)s")
    logging.getLogger("pyogrio").setLevel(logging.DEBUG if verbose else logging.WARNING)
    if not verbose:
        warnings.simplefilter("ignore")
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _stop)
    try:
        return COMMANDS[args.command](args)
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"fieldplan: interrupted ({signal.Signals(signum).name}); nothing half-written was left",
              file=sys.stderr)
        return 128 + signum
    except (FieldplanError, OSError) as exc:             # bad input: one line, exit 2
        if verbose:
            raise
        print(f"fieldplan: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except Exception as exc:                           # a failure of fieldplan itself
        if verbose:
            details = getattr(exc, "details", "")
            if details:
                print(details, file=sys.stderr, end="" if details.endswith("\n") else "\n")
            raise
        print(f"fieldplan: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(run with -v for the traceback)", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
