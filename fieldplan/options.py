"""The command line's parser: a subcommand each, its options made from the declarations of
the settings they set (fieldplan.planner.PlanConfig, fieldplan.controller.ControllerSpec,
fieldplan.fields.ReadSettings), so defaults, ranges and help are stated there once."""

from __future__ import annotations

import argparse
import dataclasses

from fieldplan import __version__
from fieldplan.checks import Range, converter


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


def _physics(sp):
    sp.add_argument("--plant", choices=("model", "mujoco"), default="model",
                    help="'model': the plants written from the model's equations (the kinematic plant (18) "
                         "with the uncertainty's multipliers, or the full dynamics); 'mujoco': the robot in the "
                         "MuJoCo physics engine, made from the robot file (default model)")
    sp.add_argument("--terrain", metavar="SPEC", default="flat",
                    help="the ground of --plant mujoco: word=value pairs among slope (deg), uphill (deg "
                         "anticlockwise from East), bumps (height, m), wavelength (m), friction (tyre-ground), "
                         "seed; default flat")
    sp.add_argument("--sensing", metavar="SPEC", default="ideal",
                    help="what the controller measures: 'ideal' (the plant's state, default) or word=value pairs "
                         "among gnss (position noise, m), heading (deg), rate (GNSS fixes, Hz), delay (s), control "
                         "(control rate, Hz), seed, e.g. gnss=0.02,heading=0.3,rate=20,delay=0.08,control=50: "
                         "wheel odometry corrected by each late fix")


def _seed(sp, what="random seed: same seed, same result"):
    from fieldplan.planner import PlanConfig
    _setting(sp, PlanConfig, "seed", help=what)


def _trials(sp, what):
    from fieldplan.planner.uncertainty import TRIALS
    sp.add_argument("--trials", type=converter("trials", TRIALS), default=200,
                    metavar="M", help=f"closed-loop runs per {what} (default 200)")


def _workers(sp):
    sp.add_argument("--workers", type=converter("workers", Range(1, 1024, integer=True)), default=None,
                    metavar="N", help="local worker processes (default: one per core); the result does not "
                                      "depend on it")


def _ros_frames(sp):
    """The bag's frame ids, defaults from fieldplan.planner.RosFrames."""
    from fieldplan.planner import RosFrames
    for f in dataclasses.fields(RosFrames):
        sp.add_argument(f"--{f.name.replace('_', '-')}", dest=f.name, default=f.default, metavar="ID",
                        help=f"the bag's {f.name.split('_')[0]} frame id (default {f.default})")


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
    for name in ("direction", "waypoint_direction"):
        f = next(f for f in dataclasses.fields(PlanConfig) if f.name == name)
        _setting(sp, PlanConfig, name, choices=f.metadata["choices"])
    _steering_pair(sp)
    sp.add_argument("--optimize-order", action="store_true", default=None,
                    help="reorder waypoints to shorten the survey (default: the file's order; generated "
                         "waypoints are always ordered)")
    _workers(sp)


def command_word(argv):
    """The command of a command line: its first argument that is not an option (the options
    before the command take no value, ``--server SOCKET`` taken out first), or None.

    >>> command_word(["-q", "plan", "field.geojson"]), command_word(["--version"])
    ('plan', None)
    """
    return next((a for a in argv if not a.startswith("-")), None)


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
    p.add_argument("--server", metavar="SOCKET",
                   help="run the command in the warm server listening at SOCKET (see 'fieldplan serve'), as if "
                        "it ran here: this folder, these streams, its exit code")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def command(name, **kw):
        sp = sub.add_parser(name, **kw)
        verbosity(sp, argparse.SUPPRESS)          # after the command too; before it wins otherwise
        return sp

    def plan_command(sp, choose=True):
        sp.add_argument("-o", "--outdir", help="output folder (default: ./<field name>-plan in the working directory)")
        _field_options(sp, choose)
        sp.add_argument("--ros", action="store_true",
                        help="also write the legs as a ROS 2 bag (MCAP: base and wheel trajectories, paths, "
                             "/tf_static) into OUTDIR/ros2_bag")
        _ros_frames(sp)
        _plan_settings(sp)

    sp = command("plan", help="plan a survey over a field file",
                 description="Plan every leg between consecutive waypoints and write plan.html, plan.geojson, plan.gpkg, "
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
                 description="Write each planned leg of OUTDIR into a ROS 2 bag (MCAP) in OUTDIR/ros2_bag: a "
                             "trajectory_msgs/MultiDOFJointTrajectory of the base and a JointTrajectory of the "
                             "eight wheel joints (every 0.1 s with time_from_start), a nav_msgs/Path, the "
                             "schedule of legs and dwells, and /tf_static from the UTM frame to the map frame "
                             "(transient-local, REP-105). No ROS installation is needed.")
    sp.add_argument("outdir", metavar="OUTDIR", help="a folder written by 'fieldplan plan' (its plan.npz), or a plan.npz")
    sp.add_argument("-o", "--output", metavar="BAG", help="bag folder to write (default OUTDIR/ros2_bag)")
    _ros_frames(sp)

    sp = command("simulate", help="run a planned survey in closed loop",
                 description="Track each planned leg with the feedback-linearizing controller the plan is for "
                             "on an uncertain plant; writes tracking.png and tracking.csv.")
    sp.add_argument("outdir", metavar="OUTDIR", help="a folder written by 'fieldplan plan'")
    _uncertainty(sp, "the plant is drawn once from these bounds (with --plant mujoco: mass, friction, lag; "
                     "default there nominal, the robot file's)", default=None)
    _physics(sp)
    _seed(sp, "random seed of the drawn plant")

    sp = command("evaluate", help="Monte Carlo closed loop: planned against rejected candidates",
                 description="Time every candidate of every leg (accepted and rejected) and track each M times "
                             "on plants drawn from SPEC; writes evaluation.csv, evaluation.json and "
                             "evaluation.png. A field file is planned first, as 'plan' plans it.")
    sp.add_argument("source", metavar="FIELD|OUTDIR", help="a field file to plan first, or a folder written by "
                    "'fieldplan plan'")
    _trials(sp, "candidate")
    _uncertainty(sp, "each run's plant is drawn from these bounds (and a field planned first guards against them; "
                     "with --plant mujoco: mass, friction, lag, default mass=0.2,friction=0.05)", default=None)
    _physics(sp)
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
    _uncertainty(sp, "each run's plant is drawn from these bounds (with --plant mujoco: mass, friction, lag, "
                     "default mass=0.2,friction=0.05)", default=None)
    _physics(sp)
    _trials(sp, "manoeuvre")
    sp.add_argument("--gains", type=_gains, default=(4.0, 4.0), metavar="KP,KD",
                    help="the controller's gains, 1/s^2 and 1/s (default 4,4)")
    sp.add_argument("--error-budget", type=converter("error-budget", _POSITIVE_M), default=None, metavar="M",
                    help="largest 95th-percentile tracking error for kappa_precise, m (default: half the crop "
                         "gap of 0.5 m rows with 0.15 m bands minus half the wheel width, 0.115 for the "
                         "default robot)")
    _seed(sp, "random seed of the plant draws")
    _steering_pair(sp, "the controller calibrated")
    _workers(sp)
    sp.add_argument("-o", "--outdir", default="calibration", help="output folder (default ./calibration)")

    sp = command("serve", help="keep a warm fieldplan that runs the commands sent to it",
                 description="Import and load what the commands need (the shipped small example is planned once), "
                             "then run each command sent with 'fieldplan --server SOCKET COMMAND ...' in a process "
                             "forked from this one: it starts warm (a small plan in less than half its cold "
                             "time), in the sender's folder with its streams, in this server's environment. Runs "
                             "until Ctrl-C, SIGTERM or SIGHUP, which also end the commands running.")
    sp.add_argument("socket", metavar="SOCKET", help="the Unix socket to create (mode 0600), e.g. "
                    "$XDG_RUNTIME_DIR/fieldplan.sock; one left by a server that is gone is replaced")

    sp = command("robot", help="write the default robot parameters to edit, or a robot's MuJoCo model",
                 description="Write the default robot parameters (robot.toml) to edit and pass with --robot; "
                             "with --mjcf, write the robot (--robot, default the default robot) as a MuJoCo "
                             "model on its ground (--terrain) to open in MuJoCo's viewer.")
    sp.add_argument("-o", "--output", default=None, metavar="ROBOT.toml",
                    help="parameter file to write (default robot.toml, none with --mjcf)")
    sp.add_argument("--robot", metavar="ROBOT.toml", help="the robot of --mjcf (default the default robot)")
    sp.add_argument("--mjcf", metavar="ROBOT.xml", help="write the robot's MuJoCo model (MJCF) to this file")
    sp.add_argument("--terrain", metavar="SPEC", default="flat",
                    help="the ground of --mjcf (see 'fieldplan simulate --help'); default flat")
    return p
