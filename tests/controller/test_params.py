import math

import pytest

from fieldplan.controller import RobotParams, RobotParamsError


def test_default_robot_is_the_brief_layout():
    r = RobotParams.default()
    assert (r.wheelbase_m, r.track_m) == (1.2, 1.0)
    # docs/model.md numbering: 1 rear-left, 2 front-left, 3 front-right, 4 rear-right
    assert r.wheel_xy.tolist() == [[-0.6, 0.5], [0.6, 0.5], [0.6, -0.5], [-0.6, -0.5]]
    assert r.ell.tolist() == pytest.approx([math.hypot(0.6, 0.5)] * 4)


def test_toml_round_trip(tmp_path):
    r = RobotParams.default().replace(wheel_radius_m=0.31, max_steering_angle_rad=1.2)
    path = tmp_path / "robot.toml"
    r.to_toml(path)
    assert RobotParams.from_toml(path) == r
    # the unlimited steering stop survives too
    r2 = RobotParams.default()
    r2.to_toml(path)
    assert RobotParams.from_toml(path).max_steering_angle_rad is None


@pytest.mark.parametrize("field,value", [
    ("wheelbase_m", 0.0), ("wheelbase_m", -1.0), ("track_m", float("nan")),
    ("wheel_radius_m", float("inf")), ("frame_mass_kg", "heavy"), ("max_speed_m_s", True),
    ("max_steering_angle_rad", 4.0),
])
def test_bad_value_names_field_and_range(field, value):
    with pytest.raises(RobotParamsError) as err:
        RobotParams.default().replace(**{field: value})
    assert field in str(err.value)
    assert "range" in str(err.value) or "expected a number" in str(err.value)


def test_body_must_cover_wheels():
    with pytest.raises(RobotParamsError, match="body_length_m"):
        RobotParams.default().replace(body_length_m=1.0)


def test_bad_files(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text("wheelbase_m = [1")
    with pytest.raises(RobotParamsError, match="not valid TOML"):
        RobotParams.from_toml(p)
    p.write_text("wheelbase = 1.0\n")
    with pytest.raises(RobotParamsError, match="unknown parameter.*'wheelbase'"):
        RobotParams.from_toml(p)
    p.write_text("track_m = -2\n")
    with pytest.raises(RobotParamsError, match="track_m"):
        RobotParams.from_toml(p)
    with pytest.raises(RobotParamsError, match="No such file"):
        RobotParams.from_toml(tmp_path / "missing.toml")
    assert issubclass(RobotParamsError, ValueError)
