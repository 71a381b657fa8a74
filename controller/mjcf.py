"""The robot as a MuJoCo model (MJCF), made from its robot file, and the ground it drives on.

Bodies: the frame (``base_link``, a free joint; its mass m_f, its mass centre where (7)'s
mu_s, mu_c put it, at axle height, and a yaw inertia such that the whole robot's is (7)'s
I_f + m_w sum l_i^2), and per wheel, at the project's wheel positions (1 rear-left,
2 front-left, 3 front-right, 4 rear-right), a steering hinge about the vertical (the robot
file's steering joint name, a stop at max_steering_angle_rad when it has one) carrying the wheel
on its drive hinge (the drive joint name): a cylinder of the wheel's radius, width and mass with
spin inertia I_w. Actuators: per steering hinge a servo of the integrated rate (MuJoCo's
intvelocity: its command the steering rate within max_steering_rate_rad_s, integrated into the
angle it holds the hinge at, with a first-order lag of the robot's steering_lag_s, or
STEER_SERVO_S when that is 0), per wheel a torque motor (within max_drive_torque_nm).

Contact: the tyres touch the ground only (the frame is not a collider), each at one point under
its centre (a sphere of the wheel's radius collides; the cylinder is drawn): the thin wheel of
the paper's kinematics, without the scrub of a rigid cylinder's two rims in a turn. The tyre's
friction is the robot's tyre_friction against sliding and tyre_friction * w / 40 against
turning on the spot (a tenth of the bore torque of a patch half the tyre's width across at
standstill: a rolling tyre's patch is renewed as it rolls, and its turn-slip moment is a small
part of that); the tyres' coefficients are the contact's (priority over the ground's). An
elliptic friction cone with impratio 10 keeps the rolling wheel from creeping under moderate
torque, so that it slides only where friction is exceeded. Rolling resistance is a friction
torque on each drive axle, rolling_resistance * N * r at the wheel's share N of the robot's
weight (MuJoCo's own rolling friction makes a loaded sphere hop at this time step).

Ground (:class:`TerrainSpec`): flat by default; a uniform slope is gravity tilted in the field
frame (exact for a plane of any extent); bumps are a height field of seeded random heights on a
grid of the bump wavelength, smoothed by cubic interpolation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from fieldplan import FieldplanError
from fieldplan.checks import Range, setting, validate, word_values

from .params import RobotParams

#: Gravity, m/s^2.
GRAVITY_M_S2 = 9.81
#: The physics time step, s: four per control period of 10 ms. A run at half of it agrees within
#: 1 mm on every Foulum leg, turns on the spot included (0.65 mm at most; at 5 ms, 1.21 mm in a
#: turn on the spot): tests/controller/test_mujoco.py, benchmarks/bench_mujoco.py.
TIMESTEP_S = 0.0025
#: The steering servo's lag when the robot file gives none, s. A servo of lag tau is critically
#: damped against the steered wheel's inertia I about its steering axis: kv = 4 I / tau,
#: kp = kv / tau, a double pole at -2 / tau (the lag its mean delay), which TIMESTEP_S resolves
#: (0.25 of it at 20 ms: a stiffer servo's fast pole is not, and its steering chatters at rest).
STEER_SERVO_S = 0.02
#: Height of the frame's box, m (drawing only: the frame touches nothing).
FRAME_HEIGHT_M = 0.3


class TerrainError(FieldplanError):
    """A bad terrain spec."""


@dataclass(frozen=True)
class TerrainSpec:
    """The ground the physics plant drives on.

    Parameters
    ----------
    slope_deg : float, optional
        Inclination of the ground, degrees (default 0: flat).
    uphill_deg : float, optional
        Direction of steepest ascent in the field frame, degrees anticlockwise from x (East);
        default 90 (the ground rises to the North).
    bump_height_m : float, optional
        Height of the random bumps, m (default 0: none).
    bump_wavelength_m : float, optional
        Spacing of the bumps, m (default 2).
    friction : float or None, optional
        Tyre-ground friction coefficient of this ground (default None: the robot file's).
    seed : int, optional
        Seed of the bumps (default 0).

    Examples
    --------
    >>> TerrainSpec.parse("slope=5,uphill=0,bumps=0.03,wavelength=1.5,friction=0.5,seed=2")
    TerrainSpec(slope_deg=5.0, uphill_deg=0.0, bump_height_m=0.03, bump_wavelength_m=1.5, friction=0.5, seed=2)
    """

    slope_deg: float = setting(0.0, rng=Range(0.0, 45.0, unit="deg"), help="inclination of the ground")
    uphill_deg: float = setting(90.0, rng=Range(-360.0, 360.0, unit="deg"),
                                help="direction of steepest ascent, anticlockwise from East")
    bump_height_m: float = setting(0.0, rng=Range(0.0, 0.5, unit="m"), help="height of the random bumps")
    bump_wavelength_m: float = setting(2.0, rng=Range(0.2, 50.0, unit="m"), help="spacing of the bumps")
    friction: float | None = setting(None, rng=Range(0.0, 3.0, lo_open=True), help="tyre-ground friction of this ground")
    seed: int = setting(0, rng=Range(0, 2 ** 32 - 1), help="seed of the bumps")

    def __post_init__(self):
        skip = ("seed",) + (("friction",) if self.friction is None else ())
        validate(self, what="terrain ", error=TerrainError, skip=skip)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or not 0 <= self.seed < 2 ** 32:
            raise TerrainError(f"terrain seed = {self.seed!r}: expected an integer in [0, 2^32)")
        object.__setattr__(self, "seed", int(self.seed))

    #: The words of a spec (``--terrain``) and the fields they set.
    WORDS = {"slope": "slope_deg", "uphill": "uphill_deg", "bumps": "bump_height_m",
             "wavelength": "bump_wavelength_m", "friction": "friction", "seed": "seed"}

    @classmethod
    def parse(cls, text: str) -> "TerrainSpec":
        """A spec from its text.

        Parameters
        ----------
        text : str
            ``word=value`` pairs separated by commas (words: slope, uphill, bumps, wavelength,
            friction, seed); ``flat`` or an empty text is the default flat ground.

        Returns
        -------
        TerrainSpec

        Raises
        ------
        TerrainError
            If a word is unknown or a value is not a number in its range.
        """
        text = text.strip()
        if text in ("", "flat"):
            return cls()
        kw = word_values(text, cls.WORDS, what="terrain", error=TerrainError)
        return cls(**kw)

    def __str__(self):
        default = {f.name: f.default for f in dataclasses.fields(self)}
        words = {name: word for word, name in self.WORDS.items()}
        given = [f"{words[name]}={getattr(self, name):g}" for name in self.WORDS.values()
                 if getattr(self, name) != default[name]]
        return ",".join(given) or "flat"

    @property
    def gravity(self) -> np.ndarray:
        """Gravity in the field frame (3,), m/s^2: tilted downhill by the slope."""
        s, u = math.radians(self.slope_deg), math.radians(self.uphill_deg)
        return GRAVITY_M_S2 * np.array([-math.sin(s) * math.cos(u), -math.sin(s) * math.sin(u), -math.cos(s)])

    def heights(self, area) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bumps over an area: grid x (nx,), y (ny,) and heights (ny, nx), m (a grid of
        seeded uniform heights in [0, bump_height_m] every wavelength, cubic-interpolated to an
        eighth of it, clipped to [0, bump_height_m]).

        Parameters
        ----------
        area : tuple of 4 floats
            xmin, ymin, xmax, ymax, m.

        Returns
        -------
        x : numpy.ndarray, shape (nx,)
        y : numpy.ndarray, shape (ny,)
        heights : numpy.ndarray, shape (ny, nx)
            m.
        """
        from scipy.interpolate import RectBivariateSpline
        x0, y0, x1, y1 = area
        lam = self.bump_wavelength_m
        gx = np.arange(x0 - 2 * lam, x1 + 2 * lam + lam / 2, lam)
        gy = np.arange(y0 - 2 * lam, y1 + 2 * lam + lam / 2, lam)
        rng = np.random.default_rng(self.seed)
        coarse = rng.uniform(0.0, self.bump_height_m, size=(len(gy), len(gx)))
        fx = np.arange(x0, x1 + lam / 16, lam / 8)
        fy = np.arange(y0, y1 + lam / 16, lam / 8)
        h = RectBivariateSpline(gy, gx, coarse, kx=3, ky=3)(fy, fx)
        return fx, fy, np.clip(h, 0.0, self.bump_height_m)


def _f(v) -> str:
    return " ".join(f"{float(a):.9g}" for a in np.atleast_1d(v))


def robot_mjcf(robot: RobotParams, terrain: TerrainSpec | None = None, area=None,
               timestep_s: float = TIMESTEP_S) -> str:
    """The MJCF text of the robot on its ground.

    Parameters
    ----------
    robot : RobotParams
        The robot (its geometry, masses, limits, tyre parameters and joint names).
    terrain : TerrainSpec, optional
        The ground (default flat).
    area : tuple of 4 floats, optional
        xmin, ymin, xmax, ymax (m) the bumps must cover (default 20 m around the origin; only
        with bumps).
    timestep_s : float, optional
        The physics time step, s (default TIMESTEP_S).

    Returns
    -------
    str
        A MuJoCo model (``mujoco.MjModel.from_xml_string`` loads it).

    Raises
    ------
    TerrainError
        If the robot's frame inertia is below its wheels' own yaw inertia.

    Examples
    --------
    >>> import mujoco
    >>> from fieldplan.controller import RobotParams
    >>> m = mujoco.MjModel.from_xml_string(robot_mjcf(RobotParams.default()))
    >>> m.nu, m.joint(RobotParams.default().steering_joints[0]).name
    (8, 'rear_left_steering_joint')
    """
    terrain = TerrainSpec() if terrain is None else terrain
    r, w, mw = robot.wheel_radius_m, robot.wheel_width_m, robot.wheel_mass_kg
    mu = robot.tyre_friction if terrain.friction is None else terrain.friction
    friction = _f([mu, mu * w / 40.0, 0.0])
    # the rolling resistance Crr N r of each wheel at its share of the robot's weight
    rolling = robot.rolling_resistance * (robot.total_mass_kg + 4 * 0.01) * GRAVITY_M_S2 / 4.0 * r
    wheel_across = mw * (3.0 * r * r + w * w) / 12.0        # a cylinder's inertia about a diameter
    hub_mass, hub_inertia = 0.01, 1e-5                      # the steering body between frame and wheel
    izz = robot.frame_inertia_kgm2 - 4.0 * (wheel_across + hub_inertia)
    if izz <= 0.0:
        raise TerrainError(f"robot: frame_inertia_kgm2 {robot.frame_inertia_kgm2:g} kg m^2 is below its wheels' own "
                           f"yaw inertia ({4 * wheel_across:g} kg m^2); the model cannot be made")
    mf, h = robot.frame_mass_kg, FRAME_HEIGHT_M
    com = np.array([robot.mu_c / mf, -robot.mu_s / mf, 0.0])        # M of (7): mu_s = -m_f y_c, mu_c = m_f x_c
    izz_c = izz - mf * (com[0] ** 2 + com[1] ** 2)
    ixx = mf * (robot.body_width_m ** 2 + h * h) / 12.0
    iyy = mf * (robot.body_length_m ** 2 + h * h) / 12.0
    stop = "" if robot.max_steering_angle_rad is None else \
        f' limited="true" range="{-robot.max_steering_angle_rad:.9g} {robot.max_steering_angle_rad:.9g}"'
    ground = '<geom name="ground" type="plane" size="0 0 1" rgba="0.45 0.35 0.25 1"/>'
    asset = ""
    if terrain.bump_height_m > 0.0:
        x0, y0, x1, y1 = area if area is not None else (-20.0, -20.0, 20.0, 20.0)
        fx, fy, hh = terrain.heights((x0, y0, x1, y1))
        top = max(float(hh.max()), 1e-6)
        cx, cy = 0.5 * (fx[0] + fx[-1]), 0.5 * (fy[0] + fy[-1])
        asset = (f'<asset><hfield name="bumps" nrow="{len(fy)}" ncol="{len(fx)}" '
                 f'size="{0.5 * (fx[-1] - fx[0]):.9g} {0.5 * (fy[-1] - fy[0]):.9g} {top:.9g} 0.1" '
                 f'elevation="{_f((hh / top).ravel())}"/></asset>')
        ground = (f'<geom name="ground" type="hfield" hfield="bumps" pos="{cx:.9g} {cy:.9g} 0" '
                  f'rgba="0.45 0.35 0.25 1"/>')
    wheels = []
    for k, ((x, y), steer, drive) in enumerate(zip(robot.wheel_xy, robot.steering_joints, robot.drive_joints)):
        wheels.append(f"""
      <body name="steering_{k + 1}" pos="{x:.9g} {y:.9g} 0">
        <joint name="{steer}" type="hinge" axis="0 0 1"{stop}/>
        <inertial pos="0 0 0" mass="{hub_mass}" diaginertia="{hub_inertia} {hub_inertia} {hub_inertia}"/>
        <body name="wheel_{k + 1}">
          <joint name="{drive}" type="hinge" axis="0 1 0" frictionloss="{rolling:.9g}"/>
          <inertial pos="0 0 0" mass="{mw:.9g}" diaginertia="{wheel_across:.9g} {robot.wheel_inertia_kgm2:.9g} {wheel_across:.9g}"/>
          <geom name="tyre_{k + 1}" type="sphere" size="{r:.9g}" mass="0" condim="4" priority="1" friction="{friction}"
                rgba="0 0 0 0"/>
          <geom name="rim_{k + 1}" type="cylinder" size="{r:.9g} {w / 2:.9g}" zaxis="0 1 0" mass="0"
                contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
        </body>
      </body>""")
    tau = robot.steering_lag_s or STEER_SERVO_S
    kv = 4.0 * (wheel_across + hub_inertia) / tau
    kp = kv / tau
    held = "" if robot.max_steering_angle_rad is None else \
        f' actrange="{-robot.max_steering_angle_rad:.9g} {robot.max_steering_angle_rad:.9g}"'
    actuators = [f'    <intvelocity name="steer_{k + 1}" joint="{j}" kp="{kp:.9g}" kv="{kv:.9g}"{held} ctrlrange="'
                 f'{-robot.max_steering_rate_rad_s:.9g} {robot.max_steering_rate_rad_s:.9g}"/>'
                 for k, j in enumerate(robot.steering_joints)]
    actuators += [f'    <motor name="drive_{k + 1}" joint="{j}" ctrlrange="'
                  f'{-robot.max_drive_torque_nm:.9g} {robot.max_drive_torque_nm:.9g}"/>'
                  for k, j in enumerate(robot.drive_joints)]
    return f"""<mujoco model="fieldplan robot">
  <!-- made by fieldplan from a robot file: wheels 1 rear-left, 2 front-left, 3 front-right, 4 rear-right -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep_s:.9g}" integrator="implicitfast" cone="elliptic" impratio="10" gravity="{_f(terrain.gravity)}"/>
  {asset}
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    {ground}
    <body name="base_link" pos="0 0 {r + 0.01:.9g}">
      <freejoint name="base"/>
      <inertial pos="{_f(com)}" mass="{mf:.9g}" diaginertia="{ixx:.9g} {iyy:.9g} {izz_c:.9g}"/>
      <geom name="frame" type="box" size="{robot.body_length_m / 2:.9g} {robot.body_width_m / 2:.9g} {h / 2:.9g}"
            pos="0 0 {h / 2 + 0.05:.9g}" contype="0" conaffinity="0" mass="0" rgba="0.2 0.5 0.3 0.6"/>{"".join(wheels)}
    </body>
  </worldbody>
  <actuator>
{chr(10).join(actuators)}
  </actuator>
</mujoco>
"""
