"""Robot parameters of the 4WD4WS robot: one frozen, validated dataclass.

Wheel layout (docs/model.md, section 2): wheel 1 rear-left (-L/2, +W/2), wheel 2 front-left (+L/2, +W/2),
wheel 3 front-right (+L/2, -W/2), wheel 4 rear-right (-L/2, -W/2), in the vehicle frame
(x forward, y left) with the origin at the reference point (centre of the wheel rectangle).
So d12 = L (wheelbase) and d14 = W (track) in equations (1)-(2) of the paper.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tomllib
from dataclasses import dataclass, field, fields

import numpy as np

from fieldplan import FieldplanError
from fieldplan.checks import Range, from_table, setting, validate
from fieldplan.outputs import atomic_write


class RobotParamsError(FieldplanError):
    """A robot parameter is missing, of the wrong type or outside its allowed range."""


@dataclass(frozen=True)
class RobotParams:
    """Geometry, inertia and actuator limits of the 4WD4WS robot.

    All values SI. Construction validates every field; a bad value raises
    :class:`RobotParamsError` naming the field and its allowed range. Wheel layout:
    docs/model.md, section 2.

    Parameters
    ----------
    wheelbase_m, track_m : float
        L (wheels 1 to 2) and W (wheels 1 to 4), m.
    wheel_radius_m, wheel_width_m : float
        Wheel radius r and tyre width, m.
    body_length_m, body_width_m : float
        The body's footprint, m (centred on the wheel rectangle).
    frame_mass_kg, wheel_mass_kg : float
        m_f and m_w of (7), kg.
    frame_inertia_kgm2 : float
        I_f, the frame's yaw inertia, kg m^2.
    wheel_inertia_kgm2 : float
        I_w, a wheel's spin inertia (J_phi = I_w I), kg m^2.
    mu_s, mu_c : float
        The mass-centre offsets of (7), kg m.
    max_wheel_speed_rad_s : float
        Wheel spin-rate limit, rad/s.
    max_steering_angle_rad : float or None
        Steering stop, rad; None for wheels that steer without a stop.
    max_steering_rate_rad_s : float
        Steering-rate limit, rad/s.
    max_drive_torque_nm : float
        Drive-torque limit per wheel, N m.
    max_speed_m_s, max_accel_m_s2 : float
        Body speed and acceleration limits the planner times with, m/s and m/s^2.
    steering_lag_s : float, optional
        Time constant of the steering servos (a first-order lag), s; 0 (the default) for none.
        ``fieldplan calibrate`` draws its plants' lags up to it.
    tyre_friction : float, optional
        Coefficient of friction between tyre and ground (default 0.8, a tyre on dry firm soil;
        about 0.5 on wet soil), for the physics plant (fieldplan.controller.MujocoPlant).
    rolling_resistance : float, optional
        Rolling-resistance coefficient, the resisting force over the wheel's load (default 0.02,
        a tyre on firm soil; 0.05-0.1 on tilled or soft ground), for the physics plant.
    steering_joints, drive_joints : tuple of 4 str, optional
        The robot's joint names (its URDF's) of the steering hinges and drive axles of wheels 1
        to 4, for the ROS 2 wheel trajectories (default ``rear_left_steering_joint``, ...,
        ``rear_left_wheel_joint``, ...).

    Raises
    ------
    RobotParamsError
        If a value is missing, not a number or out of its range.

    Examples
    --------
    >>> from fieldplan.controller import RobotParams
    >>> robot = RobotParams.default()
    >>> robot.wheel_xy.tolist()                     # 1 rear-left, 2 front-left, 3 front-right, 4 rear-right
    [[-0.6, 0.5], [0.6, 0.5], [0.6, -0.5], [-0.6, -0.5]]
    >>> robot.replace(track_m=-1.0)
    Traceback (most recent call last):
    ...
    fieldplan.controller.params.RobotParamsError: robot parameter 'track_m' = -1.0: expected a number in (0, 20] m
    """

    wheelbase_m: float = setting(rng=Range(0.0, 20.0, lo_open=True, unit="m"),
                                 help="distance between front and rear axles (d12 = L)")
    track_m: float = setting(rng=Range(0.0, 20.0, lo_open=True, unit="m"),
                             help="distance between left and right wheels (d14 = W)")
    wheel_radius_m: float = setting(rng=Range(0.0, 5.0, lo_open=True, unit="m"), help="wheel radius r")
    wheel_width_m: float = setting(rng=Range(0.0, 2.0, lo_open=True, unit="m"),
                                   help="width of a wheel's contact patch")
    body_length_m: float = setting(rng=Range(0.0, 30.0, lo_open=True, unit="m"),
                                   help="length of the body rectangle (footprint)")
    body_width_m: float = setting(rng=Range(0.0, 30.0, lo_open=True, unit="m"),
                                  help="width of the body rectangle (footprint)")
    frame_mass_kg: float = setting(rng=Range(0.0, 1e5, lo_open=True, unit="kg"), help="mass of the frame m_f")
    wheel_mass_kg: float = setting(rng=Range(0.0, 1e4, lo_open=True, unit="kg"), help="mass of one wheel m_w")
    frame_inertia_kgm2: float = setting(rng=Range(0.0, 1e6, lo_open=True, unit="kg m^2"),
                                        help="frame yaw inertia I_f about the reference point")
    wheel_inertia_kgm2: float = setting(rng=Range(0.0, 1e4, lo_open=True, unit="kg m^2"),
                                        help="wheel spin inertia I_w")
    mu_s: float = setting(rng=Range(-1e5, 1e5, unit="kg m"), help="mass-centre offset term mu_s of (7)")
    mu_c: float = setting(rng=Range(-1e5, 1e5, unit="kg m"), help="mass-centre offset term mu_c of (7)")
    max_wheel_speed_rad_s: float = setting(rng=Range(0.0, 1e4, lo_open=True, unit="rad/s"),
                                           help="largest wheel spin rate")
    max_steering_angle_rad: float | None = setting(rng=Range(0.0, math.pi, lo_open=True, unit="rad"),
                                                   help="largest |beta_i| (omit for unlimited)")
    max_steering_rate_rad_s: float = setting(rng=Range(0.0, 1e3, lo_open=True, unit="rad/s"),
                                             help="largest |d beta_i / dt|")
    max_drive_torque_nm: float = setting(rng=Range(0.0, 1e5, lo_open=True, unit="N m"),
                                         help="largest drive torque of one wheel")
    max_speed_m_s: float = setting(rng=Range(0.0, 100.0, lo_open=True, unit="m/s"), help="largest body speed")
    max_accel_m_s2: float = setting(rng=Range(0.0, 100.0, lo_open=True, unit="m/s^2"),
                                    help="largest body acceleration along the path")
    steering_lag_s: float = setting(0.0, rng=Range(0.0, 2.0, unit="s"),
                                    help="time constant of the steering servos, first order (0: none)")
    tyre_friction: float = setting(0.8, rng=Range(0.0, 3.0, lo_open=True),
                                   help="tyre-ground friction coefficient (physics plant)")
    rolling_resistance: float = setting(0.02, rng=Range(0.0, 0.5),
                                        help="rolling-resistance coefficient, force over load (physics plant)")
    steering_joints: tuple = setting(("rear_left_steering_joint", "front_left_steering_joint",
                                      "front_right_steering_joint", "rear_right_steering_joint"),
                                     help="joint names of the steering hinges of wheels 1-4 (ROS, URDF)")
    drive_joints: tuple = setting(("rear_left_wheel_joint", "front_left_wheel_joint",
                                   "front_right_wheel_joint", "rear_right_wheel_joint"),
                                  help="joint names of the wheels' drive axles, wheels 1-4 (ROS, URDF)")
    # derived, not part of the parameter set
    wheel_xy: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        skip = ("max_steering_angle_rad",) if self.max_steering_angle_rad is None else ()
        validate(self, what="robot parameter ", error=RobotParamsError, skip=skip)
        for name in ("steering_joints", "drive_joints"):
            v = getattr(self, name)
            if isinstance(v, str) or not isinstance(v, (list, tuple)) or len(v) != 4 or not all(
                    isinstance(j, str) and j and not any(c.isspace() for c in j) for j in v):
                raise RobotParamsError(f"robot parameter {name!r} = {v!r}: expected 4 joint names (wheels 1-4), "
                                       "each a word without spaces")
            object.__setattr__(self, name, tuple(v))
        if len(set(self.steering_joints + self.drive_joints)) < 8:
            raise RobotParamsError("robot parameters 'steering_joints' and 'drive_joints': the 8 joint names "
                                   f"must differ, got {self.steering_joints + self.drive_joints}")
        if self.body_length_m < self.wheelbase_m or self.body_width_m < self.track_m:
            raise RobotParamsError(
                "robot parameters 'body_length_m' and 'body_width_m' must be at least "
                f"'wheelbase_m' and 'track_m' (the wheels lie under the body); got body "
                f"{self.body_length_m:g} x {self.body_width_m:g} m for wheels at "
                f"{self.wheelbase_m:g} x {self.track_m:g} m")
        half_l, half_w = self.wheelbase_m / 2.0, self.track_m / 2.0
        xy = np.array([[-half_l, half_w], [half_l, half_w], [half_l, -half_w], [-half_l, -half_w]])
        xy.setflags(write=False)
        object.__setattr__(self, "wheel_xy", xy)

    # -- derived geometry --------------------------------------------------------------------
    @property
    def gamma(self) -> np.ndarray:
        """Angles gamma_i of the wheel positions from the x_v axis, (4,) rad."""
        return np.arctan2(self.wheel_xy[:, 1], self.wheel_xy[:, 0])

    @property
    def ell(self) -> np.ndarray:
        """Distances l_i of the wheels from the reference point, (4,) m."""
        return np.hypot(self.wheel_xy[:, 0], self.wheel_xy[:, 1])

    @property
    def rho_m(self) -> float:
        """rho, the wheel centres' distance from the reference point (the half wheel diagonal),
        m: the length that turns a yaw rate into the wheels' speed (a turn on the spot at yaw
        rate w moves every wheel at rho w), so it weighs rotation against translation in the
        path length and in the twist's norm."""
        return 0.5 * math.hypot(self.wheelbase_m, self.track_m)

    @property
    def total_mass_kg(self) -> float:
        """m = m_f + 4 m_w of (7)."""
        return self.frame_mass_kg + 4.0 * self.wheel_mass_kg

    # -- construction and files ---------------------------------------------------------------
    @classmethod
    def default(cls) -> "RobotParams":
        """A plausible survey robot for 0.5 m row crops.

        Wheelbase L = 1.2 m and track W = 1.0 m (two row spacings, so both wheel tracks run between
        rows). Assumed, not measured: wheel radius 0.25 m, wheel width 0.12 m, body 1.6 x 1.2 m,
        frame 150 kg, wheels 10 kg each, frame yaw inertia m_f (L^2 + W^2) / 12 plus equipment
        (40 kg m^2), wheel spin inertia m_w r^2 / 2 = 0.3125 kg m^2, no mass-centre offsets, wheel
        speed up to 12 rad/s (3 m/s), steering rate up to 2 rad/s, 60 N m drive torque per wheel,
        body speed up to 1.5 m/s and acceleration up to 0.5 m/s^2, no steering stop.

        Returns
        -------
        RobotParams
            The default robot.
        """
        return cls(
            wheelbase_m=1.2, track_m=1.0, wheel_radius_m=0.25, wheel_width_m=0.12,
            body_length_m=1.6, body_width_m=1.2, frame_mass_kg=150.0, wheel_mass_kg=10.0,
            frame_inertia_kgm2=40.0, wheel_inertia_kgm2=0.3125, mu_s=0.0, mu_c=0.0,
            max_wheel_speed_rad_s=12.0, max_steering_angle_rad=None,
            max_steering_rate_rad_s=2.0, max_drive_torque_nm=60.0, max_speed_m_s=1.5,
            max_accel_m_s2=0.5,
        )

    def replace(self, **changes) -> "RobotParams":
        """A copy with some fields changed, validated again.

        Parameters
        ----------
        **changes
            Field names and their new values.

        Returns
        -------
        RobotParams
            The new robot.

        Raises
        ------
        RobotParamsError
            If a changed value is out of its range.
        """
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float | None]:
        """The parameters as a mapping of field name to value.

        Returns
        -------
        dict
            ``{name: value}`` of every parameter (not the derived wheel positions).
        """
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "wheel_xy"}

    @classmethod
    def from_dict(cls, data: dict, source: str = "robot parameters") -> "RobotParams":
        """Build from a mapping; keys missing take the default robot's values.

        Parameters
        ----------
        data : dict
            ``{name: value}``.
        source : str, optional
            What the mapping came from, for the error message.

        Returns
        -------
        RobotParams
            The robot.

        Raises
        ------
        RobotParamsError
            If ``data`` is not a mapping, names an unknown parameter or a value is out of range.
        """
        return from_table(cls, data, source=source, what="parameter(s)", error=RobotParamsError,
                          base=cls.default().as_dict())

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> "RobotParams":
        """Load from a TOML file of ``name = value`` lines (optionally under ``[robot]``).

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        RobotParams
            The robot; parameters the file does not give take the default robot's values.

        Raises
        ------
        RobotParamsError
            If the file cannot be read, is not TOML or holds a bad value.
        """
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except OSError as exc:
            raise RobotParamsError(f"robot file {os.fspath(path)!r}: {exc.strerror or exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise RobotParamsError(f"robot file {os.fspath(path)!r} is not valid TOML: {exc}") from None
        if set(data) == {"robot"}:
            data = data["robot"]
        return cls.from_dict(data, source=f"robot file {os.fspath(path)!r}")

    def to_toml(self, path: str | os.PathLike) -> None:
        """Write a commented TOML file, atomically (a temporary file, then rename).

        Parameters
        ----------
        path : str or os.PathLike
            The file to write.
        """
        lines = ["# fieldplan robot parameters (SI units). Edit and pass with --robot.",
                 "# Wheel layout: 1 rear-left, 2 front-left, 3 front-right, 4 rear-right.", ""]
        for name, value in self.as_dict().items():
            meta = PARAMETERS[name].metadata
            if isinstance(value, tuple):
                lines += [f"# {meta['help']}", f"{name} = {json.dumps(list(value))}"]
                continue
            unit = meta['range'].unit
            lines.append(f"# {meta['help']}" + (f" [{unit}]" if unit else ""))
            if value is None:
                lines.append(f"# {name} = {math.pi / 2!r}   (absent: no steering stop)")
            else:
                lines.append(f"{name} = {value!r}")
        text = "\n".join(lines) + "\n"
        atomic_write(path, text)


#: The parameters of a robot file, by name (the fields of RobotParams with their ranges, units
#: and descriptions).
PARAMETERS = {f.name: f for f in fields(RobotParams) if f.init}
