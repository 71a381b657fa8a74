"""The fieldplan command end to end, in subprocesses, on the small example field."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
CORPUS = ROOT / "tests" / "fields" / "corpus"


def run(*args, cwd=None):
    return subprocess.run([sys.executable, str(ROOT / "cli.py"), *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    out = tmp_path_factory.mktemp("example")
    proc = run("example", "--field", "small", "-o", out, "--time-budget", "15")
    return out, proc


def test_example_plans_and_writes_every_file(example):
    out, proc = example
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""                           # no native-library noise
    for name in ("small.geojson", "plan.geojson", "trajectory.csv", "report.json", "map.png", "kappa.png"):
        assert (out / name).stat().st_size > 0, name
    assert "legs" in proc.stdout and "planned" in proc.stdout
    assert not list(out.glob(".tmp-*"))


def test_plan_geojson_opens_in_gdal(example):
    pyogrio = pytest.importorskip("pyogrio")
    out, _ = example
    info = pyogrio.read_info(out / "plan.geojson")
    assert info["crs"] in ("EPSG:4326", "OGC:CRS84")
    meta, _, geoms, data = pyogrio.raw.read(out / "plan.geojson")
    kinds = list(data[list(meta["fields"]).index("kind")])
    assert kinds.count("leg") == 2 and kinds.count("waypoint") == 3
    import shapely
    leg = shapely.from_wkb(geoms[kinds.index("leg")])
    lon, lat = np.asarray(leg.coords).T
    assert np.all(np.abs(lon - 9.574) < 0.01) and np.all(np.abs(lat - 56.492) < 0.01)


def test_trajectory_csv_columns_units_and_consistency(example):
    out, _ = example
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.DictReader(fh))
    cols = list(rows[0])
    for c in ("t_s", "leg", "x_m", "y_m", "lon_deg", "lat_deg", "theta_rad", "heading_deg", "v_m_s", "direction",
              "omega_rad_s",
              "beta1_rad", "beta4_rad", "phi1_rad_s", "phi4_rad_s", "kappa", "icr_distance_m"):
        assert c in cols
    t = np.array([float(r["t_s"]) for r in rows])
    assert np.all(np.diff(t) >= -1e-9)
    leg0 = [r for r in rows if r["leg"] == "0"]
    x = np.array([float(r["x_m"]) for r in leg0])
    y = np.array([float(r["y_m"]) for r in leg0])
    tt = np.array([float(r["t_s"]) for r in leg0])
    v = np.array([float(r["v_m_s"]) for r in leg0])
    # the speed column is the derivative of the positions (m/s, not km/h or per step)
    fd = np.hypot(np.diff(x), np.diff(y)) / np.diff(tt)
    assert np.abs(fd - 0.5 * np.abs(v[1:] + v[:-1]))[5:-5].max() < 0.05
    # heading_deg is the true bearing: where the robot translates without turning, every wheel
    # points along the motion, so the geodesic azimuth of the motion is the heading turned by the
    # wheel angle (clockwise bearing, anticlockwise beta), one way or the other (reverse)
    from pyproj import Geod
    geod = Geod(ellps="WGS84")
    n_straight = 0
    for leg in sorted({r["leg"] for r in rows}):
        lr = [r for r in rows if r["leg"] == leg]
        lon, lat, hdg, om, vv, b1, x, y = (np.array([float(r[c]) for r in lr]) for c in (
            "lon_deg", "lat_deg", "heading_deg", "omega_rad_s", "v_m_s", "beta1_rad", "x_m", "y_m"))
        az, _, dist = geod.inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
        straight = (np.abs(vv[:-1]) > 0.3) & (np.abs(om[:-1]) < 1e-6) & (np.abs(om[1:]) < 1e-6)
        n_straight += straight.sum()
        motion = hdg[:-1] - np.degrees(b1[:-1])
        diff = np.abs((az[straight] - motion[straight] + 90.0) % 180.0 - 90.0)
        # (a grid bearing would be off by the meridian convergence, 0.48 degrees here)
        if straight.any():
            assert np.median(diff) < 0.01 and diff.max() < 0.2
        # and the metres are ground metres: leg length against the geodesic length, to 0.1 %
        assert np.hypot(np.diff(x), np.diff(y)).sum() == pytest.approx(dist.sum(), rel=1e-3)
    assert n_straight > 20


def test_signed_speed_and_reverse_share_against_the_positions(example):
    """v_m_s is negative where the body's x axis points away from the motion: the sign of the
    finite-difference velocity of the positions along the heading (theta_rad); the report's
    reverse share is the share of the distance so driven."""
    out, _ = example
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.DictReader(fh))
    rep = json.loads((out / "report.json").read_text())
    forward = backward = 0.0
    for leg in sorted({r["leg"] for r in rows}):
        lr = [r for r in rows if r["leg"] == leg]
        x, y, th, v = (np.array([float(r[c]) for r in lr]) for c in ("x_m", "y_m", "theta_rad", "v_m_s"))
        words = [r["direction"] for r in lr]
        dx, dy = np.diff(x), np.diff(y)
        mid = th[:-1] + 0.5 * np.angle(np.exp(1j * np.diff(th)))    # theta is wrapped: halfway the short way
        along = dx * np.cos(mid) + dy * np.sin(mid)
        step = np.hypot(dx, dy)
        moving = step > 0.02                              # at least 0.2 m/s over the 0.1 s step
        vm = 0.5 * (v[1:] + v[:-1])
        assert np.all(np.sign(along[moving]) == np.sign(vm[moving]))
        assert all((w == "reverse") == (s < 0) and (w == "rest") == (s == 0) for w, s in zip(words, v))
        backward += step[along < 0].sum()
        forward += step[along >= 0].sum()
    assert backward > 1.0                                 # the example's second leg backs into its gap
    assert rep["totals"]["reverse_share"] == pytest.approx(backward / (forward + backward), abs=0.02)


def test_report_json(example):
    out, _ = example
    rep = json.loads((out / "report.json").read_text())
    assert rep["totals"]["legs"] == 2
    for leg in rep["legs"]:
        assert leg["status"] == "planned"
        assert leg["max_kappa"] <= rep["kappa_limit"]
        assert set(leg["candidates"]) >= {"accepted", "rejected_kappa", "rejected_icr", "rejected_timing",
                                          "rejected_timed_kappa", "rejected_direction"}
        assert leg["cruise_max_kappa"] < leg["max_kappa"]          # the timed trajectory's, not the cruise score
        assert 0.0 <= leg["reverse_share"] <= 1.0


def test_simulate_and_check_and_robot(example, tmp_path):
    out, _ = example
    proc = run("simulate", out, "--uncertainty", "eta=0.1,steer=0.02", "--seed", "3")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (out / "tracking.png").exists() and (out / "tracking.csv").exists()
    proc = run("check", out / "small.geojson")
    assert proc.returncode == 0 and "EPSG:32632" in proc.stdout and "waypoints: 3" in proc.stdout
    proc = run("robot", "-o", tmp_path / "r.toml")
    assert proc.returncode == 0
    from fieldplan import controller
    assert controller.RobotParams.from_toml(tmp_path / "r.toml") == controller.RobotParams.default()


def test_simulate_in_mujoco_ends_each_leg_at_its_goal_and_the_robot_model_opens(example, tmp_path):
    """--plant mujoco tracks both legs on physics (the tracking error is the rolling resistance
    the law does not model, Crr m g over m kp: centimetres) and each run ends at its leg's goal;
    the robot's MJCF loads in MuJoCo with the robot file's joints and masses; a bad terrain is
    exit 2 with one line and no file."""
    mujoco = pytest.importorskip("mujoco")
    out, _ = example
    proc = run("simulate", out, "--plant", "mujoco", "--terrain", "flat")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "2/2 legs tracked in MuJoCo" in proc.stdout
    rows = list(csv.DictReader(open(out / "tracking.csv")))
    rep = json.loads((out / "report.json").read_text())
    for leg in rep["legs"]:
        mine = [r for r in rows if r["leg"] == str(leg["leg"])]
        end = np.array([float(mine[-1]["x_m"]), float(mine[-1]["y_m"])])
        goal = np.array([float(mine[-1]["x_ref_m"]), float(mine[-1]["y_ref_m"])])
        assert np.hypot(*(end - goal)) < 0.1 and max(float(r["error_m"]) for r in mine) < 0.1
    robot_file = tmp_path / "r.toml"
    text = (tmp_path / "default.toml")
    assert run("robot", "-o", text).returncode == 0
    robot_file.write_text(text.read_text().replace("rear_left_wheel_joint", "rl_drive").replace(
        "frame_mass_kg = 150.0", "frame_mass_kg = 180.0"))
    proc = run("robot", "--robot", robot_file, "--mjcf", tmp_path / "r.xml")
    assert proc.returncode == 0 and not (tmp_path / "robot.toml").exists()
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "r.xml"))
    assert m.joint("rl_drive").name == "rl_drive" and m.nu == 8
    assert m.body_subtreemass[m.body("base_link").id] == pytest.approx(180.0 + 4 * 10.0, abs=0.05)
    proc = run("robot", "--mjcf", tmp_path / "bad.xml", "--terrain", "slope=99")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "slope" in proc.stderr
    assert not (tmp_path / "bad.xml").exists()


def test_help_on_every_command(capsys):
    from fieldplan import cli
    for cmd in ([], ["plan"], ["example"], ["check"], ["simulate"], ["robot"], ["evaluate"], ["export-ros"],
                ["calibrate"]):
        with pytest.raises(SystemExit) as stop:          # argparse's help exits 0
            cli.main([*cmd, "--help"])
        assert stop.value.code == 0 and "usage" in capsys.readouterr().out
    proc = run("plan", "--help")                         # and the command itself, as a user runs it
    assert proc.returncode == 0 and "m/s" in proc.stdout and "seconds" in proc.stdout


def _bad_field_cases():
    names = json.loads((CORPUS / "expected.json").read_text())
    return [("plan", CORPUS / f"{n}.geojson") for n in sorted(names)]


BAD_OPTIONS = [
    ["plan", CORPUS / "good.geojson", "--candidates", "0"],
    ["plan", CORPUS / "good.geojson", "--candidates", "many"],
    ["plan", CORPUS / "good.geojson", "--kappa-max", "-3"],
    ["plan", CORPUS / "good.geojson", "--kappa-max", "5", "--uncertainty", "0.1"],
    ["plan", CORPUS / "good.geojson", "--time-budget", "nan"],
    ["plan", CORPUS / "good.geojson", "--seed", "-1"],
    ["plan", CORPUS / "missing.geojson"],
    ["plan"],
    ["frobnicate"],
    ["plan", CORPUS / "good.geojson", "--quiet", "--verbose"],
    ["simulate", "/nonexistent-folder"],
    ["simulate", CORPUS, "--uncertainty", "eta=lots"],
    ["plan", ROOT / "tests" / "cli" / "wheels_on_band.geojson"],
]


def test_check_names_a_waypoint_whose_wheels_stand_on_a_band():
    # the waypoint itself is in the gap, 0.40 m from the row; its wheels (0.5 m to the sides) are not
    proc = run("check", ROOT / "tests" / "cli" / "wheels_on_band.geojson")
    assert proc.returncode == 1
    assert "problem: waypoint 'B'" in proc.stdout and "wheel 1 on a crop band" in proc.stdout
    assert "A (0.0 deg)" in proc.stdout


@pytest.mark.parametrize("args", [list(a) for a in _bad_field_cases()] + BAD_OPTIONS,
                         ids=lambda a: "-".join(Path(str(x)).stem for x in a)[:60])
def test_bad_input_exit_2_one_line_no_files(args, tmp_path):
    full = [*args]
    if full[0] == "plan" and len(full) > 1:
        full += ["-o", tmp_path / "out"]
    proc = run(*full, cwd=tmp_path)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "out").exists()


def test_installed_command_exits_with_the_commands_code(tmp_path):
    # the entry point the package installs (not cli.py): its exit code is the command's, its
    # error one line
    code = ("import sys; from importlib.metadata import entry_points; "
            "ep = entry_points(group='console_scripts')['fieldplan']; "
            f"sys.argv = ['fieldplan', 'plan', {str(CORPUS / 'missing.geojson')!r}]; ep.load()()")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "missing.geojson" in proc.stderr and "does not exist" in proc.stderr


@pytest.mark.parametrize("content,match", [("wheelbase_m = [", "not valid TOML"),
                                           ("track_m = -1\n", "track_m"),
                                           ("speed = 3\n", "unknown parameter")])
def test_bad_robot_file(content, match, tmp_path):
    robot = tmp_path / "robot.toml"
    robot.write_text(content)
    proc = run("plan", CORPUS / "good.geojson", "--robot", robot, "-o", tmp_path / "out")
    assert proc.returncode == 2 and match in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_field_in_web_mercator_plans_in_ground_metres(tmp_path):
    """EPSG:3857 stretches distances by 1/cos(latitude) (1.81 at Foulum): the plan's lengths
    must still be ground lengths, checked against the geodesic length of its WGS84 output."""
    from pyproj import Geod, Transformer
    data = json.loads(Path(str(__import__("fieldplan.fields").fields.example_path("small"))).read_text())
    tr = Transformer.from_crs(4326, 3857, always_xy=True)

    def conv(c):
        if isinstance(c[0], (int, float)):
            return list(tr.transform(c[0], c[1]))
        return [conv(x) for x in c]
    for feat in data["features"]:
        feat["geometry"]["coordinates"] = conv(feat["geometry"]["coordinates"])
    data["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}}
    src = tmp_path / "mercator.geojson"
    src.write_text(json.dumps(data))
    proc = run("plan", src, "-o", tmp_path / "out", "--time-budget", "15", "-q")
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "out" / "trajectory.csv") as fh:
        rows = list(csv.DictReader(fh))
    geod = Geod(ellps="WGS84")
    for leg in {r["leg"] for r in rows}:
        lr = [r for r in rows if r["leg"] == leg]
        x, y = (np.array([float(r[k]) for r in lr]) for k in ("x_m", "y_m"))
        lon, lat = (np.array([float(r[k]) for r in lr]) for k in ("lon_deg", "lat_deg"))
        local = np.hypot(np.diff(x), np.diff(y)).sum()
        assert local > 10
        assert local == pytest.approx(geod.line_length(lon, lat), rel=1e-3)
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["epsg"] == 32632


def test_calibrate_writes_its_limits_and_plan_uses_them(tmp_path):
    out = tmp_path / "cal"
    r = run("calibrate", "--uncertainty", "nominal", "--trials", "1", "-o", out)
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "calibration.json").read_text())
    assert data["provenance"]["uncertainty"].startswith("eta=0,steer=0")
    assert (out / "calibration.png").read_bytes()[:4] == b"\x89PNG"
    assert "kappa_stable" in r.stdout and "kappa_precise" in r.stdout
    # a file that gives a limit plans with it; the report says where it came from
    (tmp_path / "c.json").write_text(json.dumps({"limit": 12.0, "limit_from": "kappa_stable"}))
    src = ROOT / "fields" / "examples" / "small.geojson"
    r = run("plan", src, "-o", tmp_path / "plan", "--kappa-max", f"calibrated:{tmp_path / 'c.json'}",
            "--time-budget", "10")
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "plan" / "report.json").read_text())
    assert rep["kappa_limit"] == 12.0 and "kappa_stable" in rep["kappa_limit_source"]
    assert all(leg["max_kappa"] <= 12.0 for leg in rep["legs"])
    r = run("plan", src, "-o", tmp_path / "plan2", "--kappa-max", f"calibrated:{tmp_path / 'missing.json'}")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "calibration file" in r.stderr
    assert not (tmp_path / "plan2").exists()
    r = run("calibrate", "--gains", "4,x", "-o", tmp_path / "cal2")
    assert r.returncode == 2 and "gains" in r.stderr


def test_plan_for_the_controller_that_chooses_its_steering_pair(tmp_path):
    src = ROOT / "fields" / "examples" / "small.geojson"
    r = run("plan", src, "-o", tmp_path / "best", "--steering-pair", "best", "--time-budget", "10")
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "best" / "report.json").read_text())
    assert rep["steering_pair"] == "best" and rep["config"]["controller"]["steering_pair"] == "best"
    families = {c["family"] for leg in rep["legs"] for c in leg["candidate_details"]}
    assert "crab" in families                                  # the family only this controller has
    # a calibration of the paper's controller is refused for it, in one line, nothing written
    (tmp_path / "c.json").write_text(json.dumps({"limit": 12.0, "limit_from": "kappa_stable"}))
    r = run("plan", src, "-o", tmp_path / "mixed", "--steering-pair", "best",
            "--kappa-max", f"calibrated:{tmp_path / 'c.json'}")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "steering pair" in r.stderr
    assert not (tmp_path / "mixed").exists()
    r = run("plan", src, "-o", tmp_path / "bad", "--steering-pair", "wheels")
    assert r.returncode == 2 and "steering-pair" in r.stderr


def test_on_a_terminal_progress_shows_the_steps_the_elapsed_time_and_an_estimate(tmp_path):
    from ..processes import on_a_terminal
    code, text = on_a_terminal([sys.executable, str(ROOT / "cli.py"), "example", "--field", "small", "-o",
                                str(tmp_path / "out"), "--time-budget", "15"], 600)
    assert code == 0
    for word in ("reading ", "completing small", "checking 3 waypoints", "legs, ", " elapsed", " left"):
        assert word in text, (word, text)
    assert "\r[" + "#" * 28 + "]" in text            # the bar reaches its end


def test_the_plan_goes_to_the_working_directory_not_beside_the_field_file(tmp_path):
    import hashlib
    import shutil
    from fieldplan import fields
    ref, work = tmp_path / "reference", tmp_path / "work"
    ref.mkdir()
    work.mkdir()
    src = ref / "small.geojson"
    shutil.copy(fields.example_path("small"), src)
    proc = run("plan", src, "--time-budget", "15", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in ref.iterdir()) == ["small.geojson"]
    rep = json.loads((work / "small-plan" / "report.json").read_text())
    prov = rep["provenance"]
    assert prov["input"]["path"] == str(src) and prov["input"]["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    assert prov["command"][:2] == ["fieldplan", "plan"] and prov["fieldplan"] and prov["started"] <= prov["finished"]


def test_version_and_verbosity_before_or_after_the_command():
    from importlib.metadata import version
    proc = run("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"fieldplan {version('fieldplan')}"
    for args in (["-q", "check", CORPUS / "bad_direction.geojson"], ["check", CORPUS / "bad_direction.geojson", "-q"]):
        proc = run(*args)
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_out_of_memory_is_one_line_and_exit_2_with_nothing_written(tmp_path, monkeypatch, capsys):
    import signal

    from fieldplan import cli, fields, planner

    def too_large(*args, **kwargs):
        raise MemoryError()

    monkeypatch.setattr(planner, "plan_survey", too_large)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        code = cli.main(["plan", str(fields.example_path("small")), "-o", str(tmp_path / "out")])
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "out of memory in 'plan'" in lines[0]
    assert not (tmp_path / "out").exists()
