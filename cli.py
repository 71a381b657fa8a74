"""fieldplan: plan a survey over a field file, check fields, simulate and evaluate plans,
export plans to ROS 2.

Field files: GeoJSON, ISOXML task data (TASKDATA.XML, a folder or a zip), KML/KMZ, Shapefile
(.shp or a .zip of one), GeoPackage. A bare boundary is enough: --row-spacing generates rows
and --waypoints sampling points.

Exit codes: 0 all legs planned, 1 some legs failed (the plan is still written), 2 bad input or
usage, 3 an internal error of fieldplan, 128 + N stopped by signal N (130 Ctrl-C, 143 SIGTERM,
129 SIGHUP; nothing half-written, every worker process ended). Errors are one line on stderr;
-v adds the traceback and debug logging.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import pickle
import signal
import sys
import time
import warnings

from fieldplan import FieldplanError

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


def _positive(kind, name):
    def conv(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a {'whole ' if kind is int else ''}number, got {text!r}")
        if not (math.isfinite(v) and v > 0) if kind is float else v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be positive, got {text!r}")
        return v
    return conv


def _kappa_max(text):
    if text.strip().startswith("calibrated:"):
        return text.strip()
    return _positive(float, "kappa-max")(text)


def _gains(text):
    parts = text.split(",")
    try:
        kp, kd = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"gains must be KP,KD (two numbers, 1/s^2 and 1/s), got {text!r}")
    if not all(math.isfinite(v) and v > 0 for v in (kp, kd)):
        raise argparse.ArgumentTypeError(f"gains must be positive, got {text!r}")
    return kp, kd


def _row_angle(text):
    if text.strip().lower() == "auto":
        return "auto"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"row-angle must be 'auto' or a bearing in degrees, got {text!r}")
    if not (math.isfinite(v) and -360 <= v <= 360):
        raise argparse.ArgumentTypeError(f"row-angle must be in [-360, 360] degrees, got {text!r}")
    return v


def _nonneg_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be a whole number, got {text!r}")
    if v < 0:
        raise argparse.ArgumentTypeError(f"seed must be >= 0, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fieldplan", description="Plan trajectories for a 4WD4WS field robot that keep its "
                "feedback-linearization controller well-conditioned (kappa(delta) bounded).")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def common(sp):
        g = sp.add_mutually_exclusive_group()
        g.add_argument("-q", "--quiet", action="store_true", help="print only the final table")
        g.add_argument("-v", "--verbose", action="store_true", help="debug logging and tracebacks")

    def spec_option(sp, how):
        sp.add_argument("--uncertainty", default="eta=0.1,steer=0.02", metavar="SPEC",
                        help=f"plant uncertainty, {how}: name=value bounds among eta (relative, speed "
                             "multiplier), steer (relative, steering rates), f (1/s), lag (servo time "
                             "constant, s), mass (relative, full-dynamics plant), friction (rolling "
                             "coefficient); 'nominal' for none; default eta=0.1,steer=0.02 (the paper's case)")

    def field_options(sp, choose=True):
        if choose:
            sp.add_argument("--field", metavar="NAME|INDEX", dest="field_choice",
                            help="which field of a file that holds several (see 'fieldplan check FILE')")
        sp.add_argument("--row-spacing", type=_positive(float, "row-spacing"), metavar="M",
                        help="generate crop rows this far apart (m) when the file has none")
        sp.add_argument("--row-width", type=_positive(float, "row-width"), metavar="M",
                        help="width of the generated crop bands, m (default: the field's, 0.15)")
        sp.add_argument("--row-angle", type=_row_angle, default="auto", metavar="auto|DEG",
                        help="direction of generated rows: a true bearing in degrees, or auto (the "
                             "file's guidance (AB) line, else the boundary's long axis; default)")
        sp.add_argument("--waypoints", metavar="SPEC",
                        help="generate sampling points when the file has fewer than 2: grid:1ha, "
                             "grid:2.5ac (a cell area in ha, ac or m2), count:N (spread evenly), "
                             "zones:ZONES.geojson (one per zone polygon) or w:N (a W-shaped walk)")
        sp.add_argument("--start", metavar="LON,LAT[,HEADING_DEG]",
                        help="the robot's start pose (gate or depot; heading a true bearing): the "
                             "first leg starts there (default: a point with role 'start', if any)")

    def plan_options(sp, choose=True):
        sp.add_argument("-o", "--outdir", help="output folder (default: <field name>-plan beside the field)")
        field_options(sp, choose)
        sp.add_argument("--return", dest="return_to_start", action="store_true",
                        help="add a last leg back to the start")
        sp.add_argument("--ros", action="store_true",
                        help="also write the legs as a ROS 2 bag (nav_msgs/Path, MCAP) into OUTDIR/ros2_bag")
        sp.add_argument("--robot", metavar="ROBOT.toml", help="robot parameters (see 'fieldplan robot')")
        sp.add_argument("--seed", type=_nonneg_int, default=0, help="random seed (default 0): same seed, same plan")
        sp.add_argument("--candidates", type=_positive(int, "candidates"), default=8, metavar="K",
                        help="distinct candidate paths sought per leg (default 8)")
        g = sp.add_mutually_exclusive_group()
        g.add_argument("--kappa-max", type=_kappa_max, metavar="X|calibrated:FILE",
                       help="largest accepted condition number kappa(delta): a number, or "
                            "calibrated:DIR/calibration.json (the smaller limit of 'fieldplan "
                            "calibrate'); default: the certified limit")
        g.add_argument("--uncertainty", default="eta=0.1,steer=0.02", metavar="SPEC",
                       help="plant uncertainty the certified kappa limit guards against, as for simulate "
                            "and evaluate (default eta=0.1,steer=0.02, the paper's case: its non-scalar "
                            "part is at most 0.06)")
        sp.add_argument("--time-budget", type=_positive(float, "time-budget"), default=60.0, metavar="S",
                        help="upper bound on the candidate search of one leg in seconds (default 60; "
                             "spent as a count of validity checks, so the plan is the same on any "
                             "machine; most legs stop early, when they have their K candidates)")
        sp.add_argument("--cruise-speed", type=_positive(float, "cruise-speed"), default=0.8, metavar="V",
                        help="speed at which legs are scored and driven, m/s (default 0.8)")
        sp.add_argument("--steering-pair", choices=("paper", "best"), default="paper",
                        help="the tracking controller the plan is for: 'paper' writes its law in "
                             "the angles of wheels 1 and 2 (default), 'best' in those of the pair "
                             "whose decoupling matrix is best conditioned at each moment, which "
                             "also tracks a sideways crab; paths are scored with its kappa")
        sp.add_argument("--optimize-order", action="store_true", default=None,
                        help="reorder waypoints to shorten the survey (default: the file's order; "
                             "generated waypoints are always ordered)")
        common(sp)

    sp = sub.add_parser("plan", help="plan a survey over a field file",
                        description="Plan every leg between consecutive waypoints and write plan.geojson, "
                                    "plan.gpkg, plan.kml, trajectory.csv, report.json, map.png and kappa.png.")
    sp.add_argument("field", metavar="FIELD", help="a field file: GeoJSON, ISOXML (TASKDATA.XML, its "
                    "folder or a zip), KML/KMZ, Shapefile (.shp or .zip) or GeoPackage")
    plan_options(sp)
    sp.add_argument("--all-fields", action="store_true",
                    help="plan every field of the file, each into its own subfolder of -o DIR, with a "
                         "summary table at the end")
    sp.add_argument("--scheduler", metavar="ADDRESS",
                    help="with --all-fields: plan the fields on a Dask cluster, e.g. tcp://host:8786")

    sp = sub.add_parser("example", help="write the shipped example field and plan it")
    sp.add_argument("--field", choices=("small", "foulum"), default="small",
                    help="which example: small, a 40 x 30 m plot planned in a few seconds (default), or "
                         "foulum, 7.6 ha and 19 legs (about 20 s)")
    plan_options(sp, choose=False)

    sp = sub.add_parser("check", help="validate a field file and print what was understood",
                        description="Print the fields of a file, what was read by which rule, and what "
                                    "would be generated with the options given; exit 0 when the field "
                                    "can be planned so.")
    sp.add_argument("field", metavar="FIELD", help="a field file (any format 'plan' reads)")
    sp.add_argument("--robot", metavar="ROBOT.toml", help="robot whose footprint must fit at every waypoint "
                    "(default: the default robot)")
    field_options(sp)
    common(sp)

    sp = sub.add_parser("export-ros", help="write a planned survey as a ROS 2 bag",
                        description="Write each planned leg of OUTDIR as a nav_msgs/msg/Path (poses every "
                                    "0.1 s, REP-103 local ENU frame) into a ROS 2 bag (MCAP) in "
                                    "OUTDIR/ros2_bag, with the frame's UTM origin on /tf_static and "
                                    "/fieldplan/map_frame. No ROS installation is needed.")
    sp.add_argument("outdir", metavar="OUTDIR", help="a folder written by 'fieldplan plan'")
    sp.add_argument("-o", "--output", metavar="BAG", help="bag folder to write (default OUTDIR/ros2_bag)")
    common(sp)

    sp = sub.add_parser("simulate", help="run a planned survey in closed loop",
                        description="Track each planned leg with the feedback-linearizing controller "
                                    "on an uncertain plant; writes tracking.png and tracking.csv.")
    sp.add_argument("outdir", metavar="OUTDIR", help="a folder written by 'fieldplan plan'")
    spec_option(sp, "the plant is drawn once from these bounds")
    sp.add_argument("--seed", type=_nonneg_int, default=0, help="random seed of the drawn plant (default 0)")
    common(sp)

    sp = sub.add_parser("evaluate", help="Monte Carlo closed loop: planned against rejected candidates",
                        description="Time every candidate of every leg (accepted and rejected) and track "
                                    "each M times on plants drawn from SPEC; writes evaluation.csv, "
                                    "evaluation.json and evaluation.png.")
    sp.add_argument("source", metavar="FIELD.geojson|OUTDIR", help="a field to plan first, or a folder "
                    "written by 'fieldplan plan'")
    sp.add_argument("--trials", type=_positive(int, "trials"), default=200, metavar="M",
                    help="closed-loop runs per candidate (default 200)")
    spec_option(sp, "each run's plant is drawn from these bounds")
    sp.add_argument("--seed", type=_nonneg_int, default=0, help="random seed (default 0)")
    sp.add_argument("--workers", type=_positive(int, "workers"), default=None, metavar="N",
                    help="local worker processes (default: all cores)")
    sp.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://host:8786")
    sp.add_argument("-o", "--outdir", help="output folder (default: the plan's folder)")
    sp.add_argument("--time-budget", type=_positive(float, "time-budget"), default=60.0, metavar="S",
                    help="upper bound on the candidate search of one leg in seconds when planning a "
                         "field first (default 60)")
    common(sp)

    sp = sub.add_parser("calibrate", help="calibrate the kappa limit from closed-loop runs",
                        description="Run a library of short manoeuvres spanning max kappa from about 2 to "
                                    "1e9 (turns onto the line through wheels 1 and 2, crab towards 90 "
                                    "degrees, the ICR onto wheel 4, decelerations) M times each on plants "
                                    "drawn from SPEC, and find kappa_stable and kappa_precise; writes "
                                    "calibration.json and calibration.png. Plan with it by "
                                    "--kappa-max calibrated:DIR/calibration.json.")
    sp.add_argument("--robot", metavar="ROBOT.toml", help="robot parameters (see 'fieldplan robot')")
    sp.add_argument("--uncertainty", default=None, metavar="SPEC",
                    help="plant uncertainty each run's plant is drawn from, as for evaluate (default: "
                         "the paper's case eta=0.1,steer=0.02 with steering lags up to the robot's "
                         "steering_lag_s)")
    sp.add_argument("--trials", type=_positive(int, "trials"), default=200, metavar="M",
                    help="closed-loop runs per manoeuvre (default 200)")
    sp.add_argument("--gains", type=_gains, default=(4.0, 4.0), metavar="KP,KD",
                    help="the controller's gains, 1/s^2 and 1/s (default 4,4)")
    sp.add_argument("--error-budget", type=_positive(float, "error-budget"), default=None, metavar="M",
                    help="largest 95th-percentile tracking error for kappa_precise, m (default: half "
                         "the crop gap of 0.5 m rows with 0.15 m bands minus half the wheel width, "
                         "0.115 for the default robot)")
    sp.add_argument("--seed", type=_nonneg_int, default=0, help="random seed of the plant draws (default 0)")
    sp.add_argument("--steering-pair", choices=("paper", "best"), default="paper",
                    help="the controller calibrated: 'paper' (the law in the angles of wheels 1 "
                         "and 2, default) or 'best' (the best-conditioned steering pair)")
    sp.add_argument("-o", "--outdir", default="calibration", help="output folder (default ./calibration)")
    common(sp)

    sp = sub.add_parser("robot", help="write the default robot parameters to edit")
    sp.add_argument("-o", "--output", default="robot.toml", metavar="ROBOT.toml",
                    help="file to write (default robot.toml)")
    common(sp)
    return p


# -- helpers ----------------------------------------------------------------------------------

def _robot(path):
    from fieldplan import controller
    return controller.RobotParams.from_toml(path) if path else controller.RobotParams.default()


def _load_field(path, quiet=True):
    """The only field of a file (evaluate), with the notes of reading it."""
    from fieldplan import fields
    if not os.path.exists(path):
        raise UsageError(f"field file {path!r} does not exist")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = fields.load_field(path)
    return f, [str(w.message) for w in caught]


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
        f = src.load()
        zones = None
        spec = fields.WaypointSpec.parse(args.waypoints) if args.waypoints else None
        if spec is not None and spec.kind is fields.WaypointKind.ZONES and len(f.waypoints) < 2:
            zones = fields.read_zones(spec.path, f)
        comp = fields.complete_field(f, robot, row_spacing_m=args.row_spacing, row_width_m=args.row_width,
                                     row_angle_deg=args.row_angle, waypoints=spec, zones=zones,
                                     start=args.start)
    notes = list(src.read) + [str(w.message) for w in caught] + list(comp.notes)
    return comp, notes


def _config(args, comp):
    from fieldplan import planner
    order = args.optimize_order if args.optimize_order is not None else comp.waypoints_generated > 0
    from fieldplan import controller
    return planner.PlanConfig(candidates_per_leg=args.candidates, seed=args.seed,
                              kappa_max=args.kappa_max, uncertainty=args.uncertainty,
                              time_budget_s=args.time_budget, cruise_speed_m_s=args.cruise_speed,
                              optimize_order=order, return_to_start=args.return_to_start,
                              controller=controller.ControllerSpec(steering_pair=args.steering_pair))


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


def _table(plan) -> str:
    lines = [f"{'leg':>3s}  {'from':>6s} {'to':>6s}  {'status':8s} {'length m':>9s} {'time s':>7s} "
             f"{'max kappa':>9s} {'ICR m':>6s}  {'cands':>5s}"]
    for leg in plan.legs:
        c = leg.counts()
        n = sum(c.values())
        ln = f"{leg.length_m:9.1f}" if leg.length_m else f"{'-':>9s}"
        du = f"{leg.duration_s:7.1f}" if leg.duration_s else f"{'-':>7s}"
        mk = f"{leg.max_kappa:9.2f}" if leg.max_kappa else f"{'-':>9s}"
        ic = f"{min(leg.min_icr_distance_m, 999):6.2f}" if leg.min_icr_distance_m else f"{'-':>6s}"
        lines.append(f"{leg.index:3d}  {leg.from_id:>6s} {leg.to_id:>6s}  {leg.status:8s} {ln} {du} {mk} {ic}  "
                     f"{c['accepted']:>2d}/{n:<2d}")
        if not leg.success:
            lines.append(f"     {leg.reason}")
    cut = [str(leg.index) for leg in plan.legs if leg.sampling_cut_by_clock]
    if cut:
        lines.append(f"sampling of leg {', '.join(cut)} was cut by the {plan.config.time_budget_s:g} s budget: "
                     "another run may plan it differently (raise --time-budget for a reproducible plan)")
    lines.append(f"total: {sum(l.success for l in plan.legs)}/{len(plan.legs)} legs, "
                 f"{plan.total_length_m:.0f} m, {plan.total_duration_s / 60:.1f} min driving, "
                 f"kappa limit {plan.config.kappa_limit:.1f}, planned in {plan.planning_time_s:.1f} s")
    return "\n".join(lines)


def _write_outputs(outdir, files: dict):
    """All outputs are rendered before any is written; each is written atomically."""
    from fieldplan import fields
    os.makedirs(outdir, exist_ok=True)
    for name, data in files.items():
        fields.atomic_write(os.path.join(outdir, name), data)


# -- commands ---------------------------------------------------------------------------------

def _plan_files(plan) -> dict:
    """Every output of a plan, rendered (nothing written yet)."""
    from fieldplan import fields
    from fieldplan.planner import plots, report
    rep = report.survey_report(plan)
    files = {
        "plan.geojson": json.dumps(fields.plan_features(plan), allow_nan=False),
        "plan.gpkg": fields.plan_gpkg(plan),
        "plan.kml": fields.plan_kml(plan, kappa_limit=plan.config.kappa_limit),
        "trajectory.csv": report.table_csv(report.trajectory_table(plan)),
        "report.json": json.dumps(rep, indent=1, allow_nan=False),
        "map.png": plots.map_png(plan),
        "kappa.png": plots.kappa_png(plan),
        "plan.pickle": pickle.dumps(plan, protocol=pickle.HIGHEST_PROTOCOL),
    }
    return files


def _write_plan(outdir, plan, ros: bool) -> list[str]:
    files = _plan_files(plan)
    _write_outputs(outdir, files)
    names = list(files)
    if ros:
        names.append(_export_ros(outdir, None, replace=True)["path"])
    return names


def cmd_plan(args, field_path) -> int:
    sources = _sources(field_path)
    robot = _robot(args.robot)
    from fieldplan import planner
    if getattr(args, "all_fields", False):
        return _plan_all(args, field_path, sources, robot)
    if getattr(args, "scheduler", None):
        raise UsageError("--scheduler plans several fields: give it with --all-fields")
    from fieldplan import fields
    src = fields.pick_field(sources, getattr(args, "field_choice", None))
    comp, notes = _prepared(args, src, robot)
    field = comp.field
    config = _config(args, comp)
    if len(field.waypoints) + (field.start is not None) < 2:
        raise UsageError(f"field {field.name!r} has {len(field.waypoints)} waypoint(s), nothing to plan: "
                         "generate sampling points with --waypoints grid:1ha, count:N, zones:FILE or w:N")
    if config.return_to_start and field.start is None:
        raise UsageError("--return needs a start: --start LON,LAT[,HEADING_DEG] or a point with role 'start'")
    if not args.quiet:
        for n in notes:
            print(f"note: {n}")
    outdir = args.outdir or os.path.join(os.path.dirname(os.path.abspath(field_path)),
                                         f"{_folder_name(field.name)}-plan")
    if not args.quiet:
        n_legs = len(field.waypoints) - 1 + (field.start is not None) + config.return_to_start
        print(f"planning {n_legs} legs of {field.name} ({field.area_ha:.1f} ha), "
              f"kappa limit {config.kappa_limit:.1f} ({config.kappa_source}), up to {config.time_budget_s:g} s per leg")
    plan = planner.plan_survey(field, robot, config, progress=_progress(args.quiet))
    names = _write_plan(outdir, plan, args.ros)
    print(_table(plan))
    if not args.quiet:
        print(f"wrote {', '.join(os.path.basename(n) for n in names)} to {outdir}")
    return 0 if plan.success else 1


def _plan_all(args, field_path, sources, robot) -> int:
    """Plan every field of a file into its own subfolder of -o DIR; a summary table at the end
    (and summary.json). Fields that cannot be planned are listed with why."""
    from fieldplan import planner
    if not args.outdir:
        raise UsageError("--all-fields needs -o DIR (each field is planned into a subfolder of it)")
    if getattr(args, "field_choice", None) is not None:
        raise UsageError("--all-fields and --field exclude each other")
    tasks, skipped, folders = [], [], {}
    for src in sources:
        try:
            comp, _ = _prepared(args, src, robot)
            if len(comp.field.waypoints) + (comp.field.start is not None) < 2:
                raise UsageError("fewer than 2 waypoints (give --waypoints to generate them)")
            name = f"{src.index}:{src.name}"
            tasks.append((name, comp.field, _config(args, comp)))
            folders[name] = os.path.join(args.outdir, f"{src.index:03d}_{_folder_name(src.name)}")
        except FieldplanError as exc:
            skipped.append((src.index, src.name, " ".join(str(exc).split())))
    if not args.quiet:
        print(f"planning {len(tasks)} of {len(sources)} fields" + (f" on {args.scheduler}" if args.scheduler else ""))

    def progress(done, total, name):
        if not args.quiet:
            print(f"  {done}/{total} {name} planned", file=sys.stderr)
    rows = {}
    for name, plan in planner.plan_fields(tasks, robot, scheduler=args.scheduler, progress=progress):
        _write_plan(folders[name], plan, args.ros)
        rows[name] = plan
    lines = [f"{'field':>5s}  {'name':24s} {'ha':>7s} {'legs':>7s} {'length m':>9s} {'time min':>8s} "
             f"{'max kappa':>9s}  folder"]
    summary = []
    for name, f, _ in tasks:
        plan = rows[name]
        idx, nm = name.split(":", 1)
        ok = sum(l.success for l in plan.legs)
        mk = [l.max_kappa for l in plan.legs if l.max_kappa]
        lines.append(f"{idx:>5s}  {nm[:24]:24s} {f.area_ha:7.2f} {ok:>3d}/{len(plan.legs):<3d} "
                     f"{plan.total_length_m:9.0f} {plan.total_duration_s / 60:8.1f} "
                     f"{max(mk) if mk else float('nan'):9.2f}  {os.path.basename(folders[name])}")
        summary.append({"index": int(idx), "name": nm, "area_ha": round(f.area_ha, 4), "status": plan.status,
                        "legs": len(plan.legs), "planned": ok, "length_m": round(plan.total_length_m, 3),
                        "duration_s": round(plan.total_duration_s, 3), "max_kappa": max(mk) if mk else None,
                        "folder": os.path.basename(folders[name])})
    for idx, nm, why in skipped:
        lines.append(f"{idx:>5d}  {nm[:24]:24s} not planned: {why}")
        summary.append({"index": idx, "name": nm, "status": "skipped", "reason": why})
    _write_outputs(args.outdir, {"summary.json": json.dumps(sorted(summary, key=lambda r: r["index"]),
                                                            indent=1, allow_nan=False)})
    print("\n".join(lines))
    return 0 if not skipped and all(p.success for p in rows.values()) else 1


def cmd_example(args) -> int:
    from fieldplan import fields
    outdir = args.outdir or os.path.abspath(f"{args.field}-example")
    os.makedirs(outdir, exist_ok=True)
    src = fields.example_path(args.field)
    dst = os.path.join(outdir, f"{args.field}.geojson")
    fields.atomic_write(dst, src.read_bytes())
    if not args.quiet:
        print(f"wrote the example field {dst}")
    args.outdir = outdir
    return cmd_plan(args, dst)


def cmd_check(args) -> int:
    from fieldplan import fields
    from fieldplan import planner
    sources = _sources(args.field)
    if len(sources) > 1 and args.field_choice is None:
        return _check_listing(sources)
    src = fields.pick_field(sources, args.field_choice)
    robot = _robot(args.robot)
    comp, notes = _prepared(args, src, robot)
    f = comp.field
    print(f"field {f.name} ({src.format}): {f.area_ha:.2f} ha"
          + (f" (the file states {src.stated_area_m2 / 1e4:.2f} ha)" if src.stated_area_m2 else "")
          + f", UTM EPSG:{f.epsg}, local origin E {f.origin_utm[0]:.0f} N {f.origin_utm[1]:.0f}")
    widths = sorted({r.width_m for r in f.rows})
    print(f"rows: {len(f.rows)}" + (f" (crop band {', '.join(f'{w:g}' for w in widths)} m)" if f.rows else "")
          + (f", generated at {comp.row_angle_deg:.1f} deg from {comp.row_angle_source}" if comp.rows_generated else ""))
    if f.guidance:
        print(f"guidance lines: {len(f.guidance)}")
    print(f"obstacles: {len(f.obstacles)}; headland {f.headland_m:g} m, clearance {f.clearance_m:g} m")
    if f.start is not None:
        print(f"start: {float(f.bearing_from_heading(f.start.heading_rad, [f.start.xy])[0]):.1f} deg at "
              f"x {f.start.xy[0]:.1f}, y {f.start.xy[1]:.1f} m")
    gen = f" generated by {comp.waypoint_spec}" if comp.waypoints_generated else ""
    print(f"waypoints: {len(f.waypoints)}{gen}: " + ", ".join(
        w.id + ("" if w.heading_rad is None else
                f" ({float(f.bearing_from_heading(w.heading_rad, [w.xy])[0]):.1f} deg)")
        for w in f.waypoints))
    for r in comp.rejected:
        print(f"rejected point: {r.message} ({r.reason.value})")
    for n in notes:
        print(f"note: {n}")
    problems = []
    poses = ([("start", f.start)] if f.start is not None else []) + [(w.id, w) for w in f.waypoints]
    for wid, w in poses:
        why = planner.pose_problem(f, robot, planner.waypoint_pose(w))
        if why:
            problems.append(f"waypoint {wid!r}: the robot cannot stand there: {why}")
    if len(poses) < 2:
        problems.append("fewer than 2 waypoints, nothing to plan" +
                        ("" if args.waypoints else " (generate them with --waypoints grid:1ha, count:N, "
                         "zones:FILE or w:N)"))
    for p in problems:
        print(f"problem: {p}")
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
    if replace and os.path.isdir(bag) and os.path.exists(os.path.join(bag, "metadata.yaml")):
        import shutil
        old = bag + ".old"
        shutil.rmtree(old, ignore_errors=True)
        os.replace(bag, old)
        try:
            out = planner.write_bag(np.asarray(table), epsg, origin, bag)
        except BaseException:
            os.replace(old, bag)
            raise
        shutil.rmtree(old, ignore_errors=True)
        return out
    return planner.write_bag(np.asarray(table), epsg, origin, bag)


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
    from fieldplan.planner import plots
    from fieldplan.planner.references import legs_from_table, read_table
    from fieldplan.planner.uncertainty import UncertaintySpec
    spec = UncertaintySpec.parse(args.uncertainty)
    rep, rep_path, csv_path = _plan_folder(args.outdir)
    try:
        robot = controller.RobotParams.from_dict(rep["robot"], source=rep_path)
        spec_c = controller.ControllerSpec.from_dict(rep["config"]["controller"], f"{rep_path}, controller")
    except (KeyError, TypeError) as exc:
        raise UsageError(f"{rep_path!r} is not a fieldplan report ({exc})") from None
    legs = legs_from_table(read_table(csv_path))
    if not legs:
        raise UsageError(f"{csv_path!r} holds no planned leg")
    rng = np.random.default_rng(args.seed)
    draw = spec.draw(rng, 1)
    ctl = spec_c.controller(robot)
    plant = spec.plant(robot, draw)
    rows, lines = [], ["leg,t_s,x_m,y_m,theta_rad,x_ref_m,y_ref_m,theta_ref_rad,error_m,kappa,status"]
    worst = 0.0
    statuses = []
    for i, ref in legs:
        res = controller.simulate(ref, robot, ctl, plant)
        rows.append((i, res))
        statuses.append(res.status)
        worst = max(worst, res.max_position_error)
        e = np.hypot(res.error[:, 0], res.error[:, 1])
        for k in range(0, len(res.t), 10):
            kap = res.kappa[k]
            lines.append(f"{i},{res.t[k]:.2f},{res.pose[k, 0]:.4f},{res.pose[k, 1]:.4f},{res.pose[k, 2]:.5f},"
                         f"{res.reference[k, 0]:.4f},{res.reference[k, 1]:.4f},{res.reference[k, 2]:.5f},"
                         f"{e[k]:.4f},{'' if not np.isfinite(kap) else f'{kap:.4g}'},{res.status}")
        if not args.quiet:
            print(f"leg {i}: {res.status}, max error {res.max_position_error:.3f} m, max kappa {res.max_kappa:.1f}")
    files = {"tracking.csv": "\n".join(lines) + "\n", "tracking.png": plots.tracking_png(rows)}
    _write_outputs(args.outdir, files)
    ok = all(s == "tracked" for s in statuses)
    print(f"{sum(s == 'tracked' for s in statuses)}/{len(statuses)} legs tracked under {spec}, "
          f"max position error {worst:.3f} m")
    return 0 if ok else 1


def cmd_evaluate(args) -> int:
    from fieldplan import planner
    from fieldplan.planner import plots
    from fieldplan.planner.montecarlo import evaluate, runs_csv
    from fieldplan.planner.uncertainty import UncertaintySpec
    spec = UncertaintySpec.parse(args.uncertainty)
    src = args.source
    if os.path.isdir(src):
        pk = os.path.join(src, "plan.pickle")
        if not os.path.exists(pk):
            raise UsageError(f"{src!r} holds no plan.pickle: pass a folder written by 'fieldplan plan' or a field file")
        with open(pk, "rb") as fh:
            plan = pickle.load(fh)
        outdir = args.outdir or src
    else:
        field, _ = _load_field(src)
        outdir = args.outdir or os.path.join(os.path.dirname(os.path.abspath(src)),
                                             f"{_folder_name(field.name)}-plan")
        if not args.quiet:
            print(f"planning {field.name} first ...")
        plan = planner.plan_survey(field, _robot(None), planner.PlanConfig(time_budget_s=args.time_budget, seed=args.seed))
    n_cand = sum(1 for leg in plan.legs for c in leg.candidates if c.path is not None)
    if not args.quiet:
        print(f"evaluating {n_cand} candidates x {args.trials} runs under {spec}")
    progress = None
    if not args.quiet and sys.stderr.isatty():
        def progress(done, total):
            sys.stderr.write(f"\r{done}/{total} candidates")
            if done == total:
                sys.stderr.write("\n")
    t0 = time.perf_counter()
    try:
        ev = evaluate(plan, trials=args.trials, uncertainty=spec, seed=args.seed, workers=args.workers,
                      scheduler=args.scheduler, progress=progress)
    except KeyboardInterrupt as exc:
        done = f" after {exc.finished} of {exc.total} candidates" if hasattr(exc, "finished") else ""
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"fieldplan: evaluation interrupted ({signal.Signals(signum).name}){done}; nothing was written",
              file=sys.stderr)
        return 128 + signum
    summary = ev.summary()
    summary["wall_time_s"] = round(time.perf_counter() - t0, 1)
    files = {"evaluation.csv": runs_csv(ev), "evaluation.json": json.dumps(summary, indent=1, allow_nan=False),
             "evaluation.png": plots.evaluation_png(ev)}
    _write_outputs(outdir, files)
    acc, rej = summary["overall"]["accepted"], summary["overall"]["rejected"]

    def rate(g):
        if not g["runs"]:
            return "no runs"
        lo, hi = g["wilson95"]
        return f"{100 * g['stability_rate']:.1f}% stable (95% CI {100 * lo:.1f}-{100 * hi:.1f}%, {g['runs']} runs)"
    print(f"accepted candidates: {rate(acc)}")
    print(f"rejected candidates: {rate(rej)}")
    emp = summary["empirical_failure_kappa"]
    limit = (f"the plan's kappa limit {summary['kappa_limit']:.3g} ({summary['kappa_limit_source']}), "
             f"steering pair {summary['steering_pair']}")
    print(f"failures appear from max kappa {emp:.3g}; {limit}" if emp is not None else f"no failures; {limit}")
    if not args.quiet:
        print(f"wrote evaluation.csv, evaluation.json, evaluation.png to {outdir} ({summary['wall_time_s']} s)")
    return 0


def cmd_calibrate(args) -> int:
    from fieldplan.planner import plots
    from fieldplan.planner.calibration import calibrate
    robot = _robot(args.robot)
    kp, kd = args.gains
    t0 = time.perf_counter()
    from fieldplan.controller import ControllerSpec
    cal = calibrate(robot, uncertainty=args.uncertainty, trials=args.trials,
                    controller=ControllerSpec(kp=kp, kd=kd, steering_pair=args.steering_pair),
                    error_budget=args.error_budget, seed=args.seed)
    data = cal.as_dict()
    data["wall_time_s"] = round(time.perf_counter() - t0, 1)
    _write_outputs(args.outdir, {"calibration.json": json.dumps(data, indent=1, allow_nan=False),
                                 "calibration.png": plots.calibration_png(cal)})
    runs = sum(b["runs"] for b in cal.bins)
    fmt = lambda v: "none (not even the first bin is shown within it: fails, or too few --trials)" \
        if v is None else f"{v:.3g}"
    print(f"{runs} runs under {data['provenance']['uncertainty']}, gains {kp:g},{kd:g}, "
          f"steering pair {args.steering_pair}")
    print(f"kappa_stable  {fmt(cal.kappa_stable)} (point estimate {fmt(cal.kappa_stable_point)}): "
          f"failure share below {100 * data['failure_share']:g} % (Wilson upper bound)")
    print(f"kappa_precise {fmt(cal.kappa_precise)} (point estimate {fmt(cal.kappa_precise_point)}): "
          f"95th-percentile error within {100 * cal.error_budget_m:.1f} cm")
    value, name = cal.limit
    print(f"limit for planning: {fmt(value)} ({name}); plan with --kappa-max "
          f"calibrated:{os.path.join(args.outdir, 'calibration.json')}")
    if not args.quiet:
        print(f"wrote calibration.json, calibration.png to {args.outdir} ({data['wall_time_s']} s)")
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    verbose = getattr(args, "verbose", False)
    logging.basicConfig(level=logging.DEBUG if verbose else (logging.WARNING if args.quiet else logging.INFO),
                        format="%(message)s")
    logging.getLogger("pyogrio").setLevel(logging.DEBUG if verbose else logging.WARNING)
    if not verbose:
        warnings.simplefilter("ignore")
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _stop)
    try:
        if args.command == "plan":
            return cmd_plan(args, args.field)
        if args.command == "example":
            return cmd_example(args)
        if args.command == "check":
            return cmd_check(args)
        if args.command == "simulate":
            return cmd_simulate(args)
        if args.command == "robot":
            return cmd_robot(args)
        if args.command == "evaluate":
            return cmd_evaluate(args)
        if args.command == "export-ros":
            return cmd_export_ros(args)
        if args.command == "calibrate":
            return cmd_calibrate(args)
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"fieldplan: interrupted ({signal.Signals(signum).name}); nothing half-written was left",
              file=sys.stderr)
        return 128 + signum
    except (FieldplanError, OSError) as exc:             # bad input: one line, exit 2
        if verbose:
            raise
        msg = " ".join(str(exc).split())
        print(f"fieldplan: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:                           # a failure of fieldplan itself
        if verbose:
            raise
        print(f"fieldplan: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(run with -v for the traceback)", file=sys.stderr)
        return 3
    return 2


if __name__ == "__main__":
    sys.exit(main())
