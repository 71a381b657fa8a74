"""Uncertainty specifications for closed-loop runs: what to draw for each simulated plant.

A SPEC is a comma-separated list of ``name=value``: ``eta`` (relative bound on the
multiplier g1 of (18), default 0.10), ``steer`` (bound on g2, g3, default 0.02), ``f`` (bound on
Delta_f in 1/s, default 0), ``lag`` (largest steering-servo time constant in s, default 0),
``mass`` (relative mass and inertia mismatch: runs the full-dynamics plant, default 0),
``friction`` (largest rolling-resistance coefficient of that plant, default 0). The paper's case
is ``eta=0.1,steer=0.02``; ``nominal`` means all zero.

:meth:`UncertaintySpec.plant` is the one way from a SPEC to a plant, used by ``plan`` (whose
certified kappa limit guards against the SPEC's non-scalar bound), ``simulate`` and
``evaluate`` alike: the actuator errors (eta, steer, f, lag) make the kinematic plant with
actuator errors (fieldplan.controller.UncertainPlant), the physical ones (mass, friction) the
full-dynamics plant (fieldplan.controller.FullDynamicsPlant); a SPEC naming both kinds is refused, since
no plant has both.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from fieldplan import FieldplanError
from fieldplan.checks import Range, setting, validate

#: Runs of one candidate (or manoeuvre, for the calibration): the plants drawn.
TRIALS = Range(1, 10 ** 7, integer=True)

#: The uncertainty of the physics plant's runs when none is given: every mass and inertia
#: within 20 %, rolling resistance up to 0.05 (firm to tilled soil).
PHYSICS_UNCERTAINTY = "mass=0.2,friction=0.05"


class UncertaintyError(FieldplanError):
    """A malformed uncertainty specification."""


@dataclass(frozen=True)
class UncertaintySpec:
    """A box of plant uncertainty, from which each closed-loop run's plant is drawn uniformly.

    The actuator errors (eta, steer, f, lag) give an UncertainPlant, the physical ones (mass,
    friction) a FullDynamicsPlant; one spec gives one kind.

    Parameters
    ----------
    eta : float, optional
        Relative error of the eta (speed) input, the multiplier g1 in [1 - eta, 1 + eta]
        (default 0.1).
    steer : float, optional
        Relative error of the steering rates, g2, g3 (default 0.02).
    f : float, optional
        Bound of Delta_f, 1/s.
    lag : float, optional
        Largest steering-servo time constant, s.
    mass : float, optional
        Relative error of all masses and inertias (full-dynamics plant).
    friction : float, optional
        Largest rolling-resistance coefficient (full-dynamics plant).

    Raises
    ------
    UncertaintyError
        If a bound is out of range, or actuator and physical errors are mixed.

    Examples
    --------
    >>> from fieldplan.planner import UncertaintySpec
    >>> spec = UncertaintySpec.parse("eta=0.1,steer=0.02")
    >>> round(spec.nonscalar_bound, 6), spec.full_dynamics
    (0.06, False)
    """
    eta: float = setting(0.10, rng=Range(0.0, 0.9), help="relative error of the speed input eta (g1 of (18))")
    steer: float = setting(0.02, rng=Range(0.0, 0.9), help="relative error of the steering rates (g2, g3)")
    f: float = setting(0.0, rng=Range(0.0, 10.0, unit="1/s"), help="bound of Delta_f")
    lag: float = setting(0.0, rng=Range(0.0, 2.0, unit="s"), help="largest steering servo lag")
    mass: float = setting(0.0, rng=Range(0.0, 0.9), help="relative error of all masses and inertias")
    friction: float = setting(0.0, rng=Range(0.0, 0.5), help="largest rolling-resistance coefficient")

    def __post_init__(self):
        validate(self, what="uncertainty ", error=UncertaintyError)
        actuator = [n for n in ("eta", "steer", "f", "lag") if getattr(self, n)]
        physical = [n for n in ("mass", "friction") if getattr(self, n)]
        if actuator and physical:
            raise UncertaintyError(f"uncertainty {', '.join(actuator + physical)}: {', '.join(physical)} "
                                   f"run(s) the full-dynamics plant, which has no {', '.join(actuator)} "
                                   "error; give the actuator errors (eta, steer, f, lag) and the physical "
                                   "ones (mass, friction) in separate runs")

    @classmethod
    def parse(cls, text: str) -> "UncertaintySpec":
        """An uncertainty spec from its SPEC text.

        Parameters
        ----------
        text : str
            ``name=value`` pairs such as ``eta=0.1,steer=0.02``; ``paper`` (or empty) for the
            paper's case, ``nominal`` for none.

        Returns
        -------
        UncertaintySpec
            The spec.

        Raises
        ------
        UncertaintyError
            If a pair is malformed or names an unknown bound.
        """
        text = (text or "").strip()
        if text in ("", "paper"):
            return cls()
        if text == "nominal":
            return cls(eta=0.0, steer=0.0)
        known = {fl.name for fl in fields(cls)}
        values = {}
        for part in text.split(","):
            if "=" not in part:
                raise UncertaintyError(f"uncertainty {text!r}: expected name=value pairs such as "
                                       f"'eta=0.1,steer=0.02', got {part.strip()!r}")
            k, v = (x.strip() for x in part.split("=", 1))
            if k not in known:
                raise UncertaintyError(f"uncertainty {text!r}: unknown name {k!r}; known: {', '.join(sorted(known))}")
            try:
                values[k] = float(v)
            except ValueError:
                raise UncertaintyError(f"uncertainty {text!r}: {k} = {v!r} is not a number") from None
        base = {fl.name: 0.0 for fl in fields(cls)}
        base.update(values)
        return cls(**base)

    def __str__(self):
        return ",".join(f"{fl.name}={getattr(self, fl.name):g}" for fl in fields(self))

    @property
    def nonscalar_bound(self) -> float:
        """Worst non-scalar part of Delta_g - I over the box: (eta + steer) / 2."""
        return 0.5 * (self.eta + self.steer)

    @property
    def full_dynamics(self) -> bool:
        """Whether the SPEC runs the full-dynamics plant (mass or friction given)."""
        return self.mass > 0 or self.friction > 0

    def plant(self, robot, draws: dict):
        """The plant of M runs drawn by :meth:`draw`.

        Parameters
        ----------
        robot : RobotParams
            The nominal robot.
        draws : dict
            From :meth:`draw`.

        Returns
        -------
        UncertainPlant or FullDynamicsPlant
            An UncertainPlant with per-run delta_g, delta_f and servo lag, or a FullDynamicsPlant
            whose masses and inertias are all scaled per run and whose rolling resistance is drawn
            per run.
        """
        from fieldplan import controller
        if self.full_dynamics:
            return controller.FullDynamicsPlant(robot, robot, rolling_resistance=draws["rolling_resistance"],
                                                mass_scale=draws["mass_scale"])
        return controller.UncertainPlant(robot, delta_g=draws["delta_g"], delta_f=draws["delta_f"],
                                         steering_lag_s=draws["steering_lag_s"])

    def check_physics(self) -> None:
        """Refuse the errors the physics plant has no place for.

        Raises
        ------
        UncertaintyError
            If the spec gives eta, steer or f (multipliers of the kinematic plant (18)).
        """
        kinematic = [n for n in ("eta", "steer", "f") if getattr(self, n)]
        if kinematic:
            raise UncertaintyError(f"uncertainty {', '.join(kinematic)}: multipliers of the kinematic plant, which "
                                   "the physics plant has no place for; give mass, friction or lag (or 'nominal')")

    def physics_plant(self, robot, draws: dict, terrain=None):
        """The physics plant (fieldplan.controller.MujocoPlant) of M runs drawn by :meth:`draw`:
        each run's robot with its masses and inertias scaled (mass), its rolling resistance
        (friction) and steering lag (lag) drawn, where the spec gives them (else the robot
        file's).

        Parameters
        ----------
        robot : RobotParams
            The nominal robot.
        draws : dict
            From :meth:`draw`.
        terrain : TerrainSpec, optional
            The ground (default flat).

        Returns
        -------
        MujocoPlant

        Raises
        ------
        UncertaintyError
            If the spec gives an error the physics has no place for (eta, steer, f: multipliers
            of the kinematic plant (18)).
        """
        from fieldplan import controller
        self.check_physics()
        m = len(draws["mass_scale"])
        robots = []
        for k in range(m):
            sc = float(draws["mass_scale"][k])
            robots.append(robot.replace(
                frame_mass_kg=robot.frame_mass_kg * sc, wheel_mass_kg=robot.wheel_mass_kg * sc,
                frame_inertia_kgm2=robot.frame_inertia_kgm2 * sc, wheel_inertia_kgm2=robot.wheel_inertia_kgm2 * sc,
                rolling_resistance=float(draws["rolling_resistance"][k]) if self.friction else robot.rolling_resistance,
                steering_lag_s=float(draws["steering_lag_s"][k]) if self.lag else robot.steering_lag_s))
        return controller.MujocoPlant(tuple(robots), terrain=terrain or controller.TerrainSpec())

    def draw(self, rng: np.random.Generator, m: int) -> dict:
        """Parameters of m plants, uniform in the box.

        Parameters
        ----------
        rng : numpy.random.Generator
            The random source.
        m : int
            Number of plants.

        Returns
        -------
        dict
            Arrays keyed delta_g (m, 3), delta_f, steering_lag_s, mass_scale,
            rolling_resistance (m,).
        """
        g1 = 1.0 + rng.uniform(-self.eta, self.eta, m)
        g23 = 1.0 + rng.uniform(-self.steer, self.steer, (m, 2))
        return {"delta_g": np.column_stack([g1, g23]),
                "delta_f": rng.uniform(-self.f, self.f, m),
                "steering_lag_s": rng.uniform(0.0, self.lag, m),
                "mass_scale": 1.0 + rng.uniform(-self.mass, self.mass, m),
                "rolling_resistance": rng.uniform(0.0, self.friction, m)}
