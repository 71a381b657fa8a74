"""Where kappa starts to hurt: a kappa limit calibrated from closed-loop runs.

A library of short manoeuvres spans max kappa(delta) from about 2 to 1e8 along each of the ways
a path gets ill-conditioned (fieldplan.planner.manoeuvres.ManoeuvreKind): turns whose tightest part brings the ICR to
the line through wheels 1 and 2, from outside and from inside; crab angles towards 90 degrees;
turns whose ICR approaches wheel 4 (kappa stays low, the ICR distance does not); decelerations
towards the engagement speed. Each is run M times on plants drawn from an uncertainty SPEC with
the actuator limits on (:func:`calibrate`). The runs are binned by the manoeuvre's max kappa
(its nominal value at the cruise speed, where the controller is engaged), and per bin the share
tracked (with its Wilson interval) and the 95th percentile of the tracking error are fitted
monotone in kappa (isotonic regression). Two limits follow (:class:`Calibration`):

- kappa_stable, the largest kappa up to which every bin's failure share has a Wilson upper bound
  below 1 % (its point estimate: the fitted failure share below 1 %);
- kappa_precise, the largest kappa up to which every bin's 95th-percentile error stays within an
  error budget (default: the lateral wheel margin in a crop gap), with the distribution-free
  upper confidence bound of that percentile (its point estimate: the fitted percentile itself).

``PlanConfig(kappa_max="calibrated:FILE")`` plans with the smaller of the two.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from fieldplan.controller import ControllerSpec, simulate_batch
from fieldplan import FieldplanError, pool
from fieldplan.checks import number
from fieldplan.outputs import finite_or_none

from .manoeuvres import manoeuvres
from .montecarlo import wilson
from .uncertainty import TRIALS, UncertaintySpec

#: Bins of max kappa: BINS_PER_DECADE a decade from 1 to 10^KAPPA_DECADES.
BINS_PER_DECADE = 2
KAPPA_DECADES = 9
#: A bin's failure share must have a Wilson upper bound below this for kappa_stable.
FAILURE_SHARE = 0.01
#: The percentile of the tracking error held against the error budget.
ERROR_PERCENTILE = 95.0


class CalibrationError(FieldplanError):
    """Bad calibration arguments or a calibration file that cannot be used."""


def error_budget_m(robot, row_spacing_m: float = 0.5, row_width_m: float = 0.15) -> float:
    """The lateral wheel margin in a crop gap: half the gap minus half the wheel width, m.

    Parameters
    ----------
    robot : RobotParams
        The robot (wheel width).
    row_spacing_m, row_width_m : float, optional
        Crop row spacing and band width, m (defaults 0.5 and 0.15: 11.5 cm for the default robot).

    Returns
    -------
    float
        The budget, m.
    """
    return 0.5 * (row_spacing_m - row_width_m) - 0.5 * robot.wheel_width_m


def _isotonic(y, w, increasing):
    from scipy.optimize import isotonic_regression
    return isotonic_regression(np.asarray(y, dtype=float), weights=np.asarray(w, dtype=float),
                               increasing=increasing).x


def _quantile_upper(errors, q=ERROR_PERCENTILE / 100.0, level=0.95):
    """Distribution-free upper confidence bound (at ``level``) of the q-quantile of ``errors``:
    the order statistic X_(k), k the least with P(Binomial(n, q) < k) >= level."""
    from scipy.stats import binom
    x = np.sort(np.asarray(errors, dtype=float))
    n = len(x)
    k = int(binom.ppf(level, n, q)) + 1
    return float(x[k - 1]) if k <= n else math.inf


def _largest_ok(edges_hi, ok):
    """The upper edge of the last bin of the leading run of ``ok`` bins (None: the first fails)."""
    last = None
    for hi, good in zip(edges_hi, ok):
        if not good:
            break
        last = hi
    return last


@dataclass(frozen=True)
class Calibration:
    """A calibrated kappa limit and where it comes from.

    Parameters
    ----------
    bins : list of dict
        Per kappa bin: lo, hi, runs, tracked, wilson95 (tracked share), tracked_fit (isotonic),
        error_p95_m, error_p95_upper_m, error_p95_fit_m.
    kappa_stable, kappa_stable_point : float or None
        The stability limit (Wilson upper bound of the failure share below 1 %) and its point
        estimate (the fitted failure share below 1 %); None when the first bin fails already.
    kappa_precise, kappa_precise_point : float or None
        The precision limit (upper confidence bound of the 95th-percentile error within the
        budget) and its point estimate (the fitted percentile within it).
    error_budget_m : float
        The error budget, m.
    provenance : dict
        Robot, uncertainty, gains, trials, seed, speed and the manoeuvres' summaries.
    """

    bins: list
    kappa_stable: float | None
    kappa_stable_point: float | None
    kappa_precise: float | None
    kappa_precise_point: float | None
    error_budget_m: float
    provenance: dict

    @property
    def limit(self) -> tuple:
        """(the smaller of the two limits, which one: 'kappa_stable' or 'kappa_precise')."""
        cands = [(v, name) for v, name in ((self.kappa_stable, "kappa_stable"),
                                           (self.kappa_precise, "kappa_precise")) if v is not None]
        if not cands:
            return None, None
        return min(cands)

    def summary_lines(self, path: str = "calibration.json") -> list:
        """The calibration for a person: the runs, both limits with their point estimates, the
        one to plan with.

        Parameters
        ----------
        path : str, optional
            Where the calibration file is written (for the --kappa-max hint).

        Returns
        -------
        list of str
        """
        fmt = lambda v: "none (not even the first bin is shown within it: fails, or too few --trials)" \
            if v is None else f"{v:.3g}"
        p = self.provenance
        c = p.get("controller", {})
        gains = ",".join(f"{v[0]:g}" for v in (c.get("kp", [4.0]), c.get("kd", [4.0])))
        value, name = self.limit
        return [f"{sum(b['runs'] for b in self.bins)} runs under {p.get('uncertainty')}, gains {gains}, "
                f"steering pair {p.get('steering_pair', 'paper')}",
                f"kappa_stable  {fmt(self.kappa_stable)} (point estimate {fmt(self.kappa_stable_point)}): "
                f"failure share below {100 * FAILURE_SHARE:g} % (Wilson upper bound)",
                f"kappa_precise {fmt(self.kappa_precise)} (point estimate {fmt(self.kappa_precise_point)}): "
                f"95th-percentile error within {100 * self.error_budget_m:.1f} cm",
                f"limit for planning: {fmt(value)} ({name}); plan with --kappa-max calibrated:{path}"]

    def as_dict(self) -> dict:
        """The calibration as plain values (calibration.json).

        Returns
        -------
        dict
        """
        value, name = self.limit
        return {"kappa_stable": self.kappa_stable, "kappa_stable_point": self.kappa_stable_point,
                "kappa_precise": self.kappa_precise, "kappa_precise_point": self.kappa_precise_point,
                "limit": value, "limit_from": name, "error_budget_m": self.error_budget_m,
                "failure_share": FAILURE_SHARE, "error_percentile": ERROR_PERCENTILE,
                "bins": self.bins, "provenance": self.provenance}


def summarize(kappas, tracked, errors, budget_m, provenance=None) -> Calibration:
    """The binned runs, their monotone fits and the two limits.

    Parameters
    ----------
    kappas : array_like, shape (R,)
        Each run's manoeuvre's max kappa.
    tracked : array_like of bool, shape (R,)
        Whether the run tracked.
    errors : array_like, shape (R,)
        Each run's max position error, m (failed runs count as infinite).
    budget_m : float
        The error budget, m.
    provenance : dict, optional
        What the runs were.

    Returns
    -------
    Calibration
    """
    k = np.asarray(kappas, dtype=float)
    ok = np.asarray(tracked, dtype=bool)
    err = np.where(ok, np.asarray(errors, dtype=float), math.inf)
    lk = np.log10(np.clip(np.where(np.isfinite(k), k, 10.0 ** KAPPA_DECADES), 1.0, 10.0 ** KAPPA_DECADES))
    idx = np.minimum((lk * BINS_PER_DECADE).astype(int), BINS_PER_DECADE * KAPPA_DECADES - 1)
    bins = []
    for b in np.unique(idx):
        m = idx == b
        n, t = int(m.sum()), int(ok[m].sum())
        lo, hi = wilson(t, n)
        e = err[m]
        bins.append({"lo": float(10.0 ** (b / BINS_PER_DECADE)), "hi": float(10.0 ** ((b + 1) / BINS_PER_DECADE)),
                     "runs": n, "tracked": t, "wilson95": [lo, hi],
                     "error_p95_m": float(np.percentile(e, ERROR_PERCENTILE, method="higher")),
                     "error_p95_upper_m": _quantile_upper(e)})
    w = [b["runs"] for b in bins]
    share = _isotonic([b["tracked"] / b["runs"] for b in bins], w, increasing=False)
    big = 1e3                                           # an infinite percentile, fitted as large
    p95 = _isotonic([min(b["error_p95_m"], big) for b in bins], w, increasing=True)
    for b, s_fit, e_fit in zip(bins, share, p95):
        b["tracked_fit"] = float(s_fit)
        b["error_p95_fit_m"] = float(e_fit) if e_fit < big else math.inf
    his = [b["hi"] for b in bins]
    stable = _largest_ok(his, [1.0 - b["wilson95"][0] < FAILURE_SHARE for b in bins])
    stable_pt = _largest_ok(his, [1.0 - b["tracked_fit"] < FAILURE_SHARE for b in bins])
    precise = _largest_ok(his, [b["error_p95_upper_m"] <= budget_m for b in bins])
    precise_pt = _largest_ok(his, [b["error_p95_fit_m"] <= budget_m for b in bins])
    for b in bins:                                      # JSON: no infinities
        for key in ("error_p95_m", "error_p95_upper_m", "error_p95_fit_m"):
            b[key] = b[key] if math.isfinite(b[key]) else None
    return Calibration(bins=bins, kappa_stable=stable, kappa_stable_point=stable_pt,
                       kappa_precise=precise, kappa_precise_point=precise_pt,
                       error_budget_m=float(budget_m), provenance=dict(provenance or {}))


def default_spec(robot) -> UncertaintySpec:
    """The calibration's default plants: the paper's case (eta=0.1, steer=0.02) with steering
    servo lags up to the robot's ``steering_lag_s``.

    Parameters
    ----------
    robot : RobotParams
        The robot.

    Returns
    -------
    UncertaintySpec
    """
    return UncertaintySpec(eta=0.1, steer=0.02, lag=float(robot.steering_lag_s))


#: How many parts the manoeuvre library is run in (for progress).
PROGRESS_PARTS = 20


def calibrate(robot, uncertainty: UncertaintySpec | str | None = None, trials: int = 200,
              controller: ControllerSpec | None = None, error_budget: float | None = None, seed: int = 0,
              speed_m_s: float = 0.8, per_kind: int = 24, progress=None, terrain=None,
              sensing=None, workers: int | None = None) -> Calibration:
    """Run the manoeuvre library in closed loop and calibrate the kappa limits.

    Parameters
    ----------
    robot : RobotParams
        The robot (nominal parameters of the controller; its actuator limits are on).
    uncertainty : UncertaintySpec or str, optional
        The plants each run's is drawn from (default :func:`default_spec`: the paper's case with
        the robot's steering lag).
    trials : int, optional
        Runs per manoeuvre (default 200).
    controller : ControllerSpec, optional
        The controller calibrated (default ``ControllerSpec()``); the manoeuvres' kappa is its.
    error_budget : float, optional
        Error budget of kappa_precise, m (default :func:`error_budget_m` of the robot).
    seed : int, optional
        Seeds the plant draws (default 0).
    speed_m_s : float, optional
        Cruise speed of the manoeuvres, m/s (default 0.8).
    per_kind : int, optional
        Manoeuvres of each kind (default 24).
    progress : callable, optional
        progress(done, total) as the manoeuvres are run (PROGRESS_PARTS times; the runs are the
        same as in one batch).
    terrain : TerrainSpec, optional
        Run on the physics plant (fieldplan.controller.MujocoPlant) on this ground (default: the
        model plants); the uncertainty then draws its masses, rolling resistance and lag.
    sensing : SensingSpec, optional
        What the controller measures (default the plant's own state).
    workers : int, optional
        Worker processes the parts of the library are run in (default: one per core);
        the result does not depend on it.

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        If ``trials`` or ``workers`` is not a positive integer or the budget not a positive
        number.
    UncertaintyError
        If the physics plant is asked for with errors it has no place for (eta, steer, f).

    Examples
    --------
    A small library (3 manoeuvres of each kind, 2 runs each): too few runs to show a limit, but
    the bins of kappa are there.

    >>> from fieldplan import planner
    >>> from fieldplan.controller import RobotParams
    >>> cal = planner.calibrate(RobotParams.default(), trials=2, per_kind=3)
    >>> len(cal.bins) > 3, cal.bins[0]["lo"]
    (True, 1.0)
    """
    number("trials", trials, TRIALS, error=CalibrationError)
    spec = default_spec(robot) if uncertainty is None else \
        uncertainty if isinstance(uncertainty, UncertaintySpec) else UncertaintySpec.parse(uncertainty)
    if terrain is not None:
        spec.check_physics()
    budget = error_budget_m(robot) if error_budget is None else float(error_budget)
    if not (math.isfinite(budget) and budget > 0):
        raise CalibrationError(f"error budget: expected a positive number of metres, got {error_budget!r}")
    lib = manoeuvres(robot, speed_m_s, per_kind)
    spec_c = ControllerSpec() if controller is None else controller
    nominal = [m.max_kappa(robot, spec_c) for m in lib]
    ctl = spec_c.controller(robot)
    rng = np.random.default_rng(seed)
    groups = np.repeat(np.arange(len(lib)), trials)
    draws = spec.draw(rng, len(groups))
    if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
        raise CalibrationError(f"workers: expected a positive whole number, got {workers!r}")
    parts = np.array_split(np.arange(len(lib)), min(PROGRESS_PARTS, len(lib)))
    # groups run apart give the numbers of one batch, so the parts may run anywhere
    items = [(part, {k: v[np.isin(groups, part)] for k, v in draws.items()}, groups[np.isin(groups, part)] - part[0])
             for part in parts]
    shared = (lib, robot, ctl, spec, terrain, sensing)
    n = workers or os.cpu_count() or 1
    results = ((i, _run_part(shared, it)) for i, it in enumerate(items)) if n == 1 else \
        pool.run(_run_part, shared, items, n, ordered=True)
    status, max_err = [], []
    if progress is not None:
        progress(0, len(lib))
    for i, (st, err) in results:
        status.append(st)
        max_err.append(err)
        if progress is not None:
            progress(int(parts[i][-1]) + 1, len(lib))
    tracked = np.concatenate(status) == "tracked"
    kap = np.array([nominal[g][0] for g in groups])
    per = [{"kind": str(m.kind), "value": m.value, "max_kappa": finite_or_none(nominal[i][0]), "min_icr_distance_m": finite_or_none(nominal[i][1]),
            "runs": trials, "tracked": int(tracked[groups == i].sum())} for i, m in enumerate(lib)]
    prov = {"robot": robot.as_dict(), "uncertainty": str(spec), "controller": spec_c.as_dict(),
            "trials": trials, "seed": seed, "speed_m_s": speed_m_s, "steering_pair": spec_c.steering_pair,
            "plant": "model" if terrain is None else f"mujoco, terrain {terrain}",
            "sensing": "ideal sensing" if sensing is None else str(sensing),
            "manoeuvres": per}
    return summarize(kap, tracked, np.concatenate(max_err), budget, prov)


def _run_part(shared, item):
    """A part of the library in one batch: (statuses, max position errors) of its runs."""
    lib, robot, ctl, spec, terrain, sensing = shared
    part, draws, groups = item
    plant = spec.physics_plant(robot, draws, terrain) if terrain is not None else spec.plant(robot, draws)
    res = simulate_batch([lib[i] for i in part], robot, ctl, plant, groups=groups,
                         dt_control_s=sensing.dt_control_s if sensing is not None else 0.01, sensing=sensing)
    return res.status, res.max_position_error


def load_limit(path, steering_pair: str = "paper") -> tuple:
    """The limit a calibration file gives.

    Parameters
    ----------
    path : str or os.PathLike
        A calibration.json written by :func:`calibrate` (``fieldplan calibrate``).
    steering_pair : {"paper", "best"}, optional
        The controller the limit is for; the file must calibrate that one (default "paper").

    Returns
    -------
    limit : float
        The smaller of kappa_stable and kappa_precise.
    source : str
        Which one, and the file.

    Raises
    ------
    CalibrationError
        If the file cannot be read, gives no limit or calibrates another controller.
    """
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise CalibrationError(f"calibration file {str(path)!r}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise CalibrationError(f"calibration file {str(path)!r} is not JSON: {exc}") from None
    value, name = (data.get("limit"), data.get("limit_from")) if isinstance(data, dict) else (None, None)
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not (math.isfinite(value) and value >= 1):
        raise CalibrationError(f"calibration file {str(path)!r} gives no kappa limit (its runs found "
                               "none: every bin failed already)")
    prov = data.get("provenance") if isinstance(data.get("provenance"), dict) else {}
    calibrated = prov.get("steering_pair", "paper")
    if calibrated != steering_pair:
        raise CalibrationError(f"calibration file {str(path)!r} calibrates the controller with steering pair "
                               f"{calibrated!r}, not {steering_pair!r} (run 'fieldplan calibrate "
                               f"--steering-pair {steering_pair}')")
    return float(value), f"{name} of {path}"
