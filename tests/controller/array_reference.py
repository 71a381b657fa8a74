"""The tracking law, the plants and the closed loop in numpy array operations: test oracles.

They are written in the paper's chart (eta, beta_1, beta_2) on the public array API
(decoupling_matrix, drift, steering_from_twist, all_steering_rates, computed_torque, h1, phi1,
drive_gain, wheel_speeds, sigma) and numpy.linalg.solve, not on the compiled kernels, and
integrate with an RK4 written out here. A chart-free state (fieldplan.controller.layouts.State) enters
and leaves through conversions written here (:func:`paper_coordinates`, :func:`state_of`):
the compiled law, plants and loop of fieldplan.controller (its kernel modules), which keep the state chart-free
between control periods, and fieldplan.controller.paper_chart and state_from_steering, which run the
kernels' conversions, are held against them. The model's formulas
themselves (Sigma, N, the drive terms, kappa) have oracles of their own in test_kinematics,
test_dynamics and test_decoupling.
"""

from __future__ import annotations

import numpy as np

REST_STEER_M_S = 0.05          # the law's: below this the wheels turn to a stop's angles

from fieldplan import controller as C
from fieldplan.controller.layouts import LOW_SPEED, SINGULAR, TRACKING
from fieldplan.angles import wrap_mpi2_pi2_upper, wrap_mpi_pi_upper


def law(ctl, st, xi_r, xid_r, xidd_r, steer=None):
    """The law of Section 2 in the paper's chart for chart-free states (M, >= 7) and reference
    samples (M, 3): a dict of arrays named as :class:`fieldplan.controller.Command`'s fields."""
    robot = ctl.robot
    kp, kd = np.array(ctl.spec.kp), np.array(ctl.spec.kd)
    eta, beta = paper_coordinates(st, robot)
    th, b1, b2 = st[:, 2], beta[:, 0], beta[:, 1]
    steer = None if steer is None else steer[:, :2]
    delta = C.decoupling_matrix(th, b1, b2, eta, robot)
    xi_dot = delta[:, :, 0] * eta[:, None]
    e = xi_r - st[:, :3]
    e[:, 2] = wrap_mpi_pi_upper(e[:, 2])
    alpha = C.drift(th, b1, b2, eta, robot)
    v = xidd_r + kd * (xid_r - xi_dot) + kp * e + alpha
    kap = C.kappa(b1, b2, eta, robot)
    sig = C.sigma(b1, b2, robot)
    speed = np.abs(eta) * np.linalg.norm(sig[:, :2], axis=-1)
    ref_speed = np.hypot(xid_r[:, 0], xid_r[:, 1])
    low = (speed < ctl.spec.engagement_speed_m_s) | (ref_speed < ctl.spec.engagement_speed_m_s)
    sing = ~low & ~(kap <= ctl.spec.kappa_singular)
    ok = ~low & ~sing
    u = np.zeros((st.shape[0], 3))
    if ok.any():
        u[ok] = np.linalg.solve(delta[ok], v[ok][..., None])[..., 0]
    if low.any():
        c, s = np.cos(th[low]), np.sin(th[low])
        rot = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)      # R_theta (2, 2)
        at_rest = ((ref_speed[low] < 1e-6) & (np.abs(xid_r[low, 2]) < 1e-6))[:, None]
        q = np.where(at_rest, xidd_r[low], xid_r[low])
        tw = np.column_stack([np.einsum("mij,mj->mi", rot, q[:, :2]), q[:, 2]])
        sref = C.steering_from_twist(tw, robot)
        target = sref.beta[:, :2]
        if steer is not None:
            # a stop's angles once the robot is at rest (its wheel centres' rms speed below
            # REST_STEER_M_S); the wheels held along its motion until then
            rms = np.abs(eta[low]) * np.sqrt(sig[low, 0] ** 2 + sig[low, 1] ** 2 + robot.rho_m ** 2 * sig[low, 2] ** 2)
            still = (rms < REST_STEER_M_S)[:, None]
            held = np.column_stack([b1[low], b2[low]])
            target = np.where(np.isfinite(steer[low]), np.where(still, steer[low], held), target)
        p = v[low] - alpha[low]
        v_loc = np.column_stack([np.einsum("mij,mj->mi", rot, p[:, :2]), p[:, 2]])
        sl = sig[low]
        n2 = np.einsum("mi,mi->m", sl, sl)
        u[low, 0] = np.where(n2 > 1e-12, np.einsum("mi,mi->m", sl, v_loc) / np.where(n2 > 1e-12, n2, 1.0),
                             ctl.spec.eta_gain * (sref.eta - eta[low]))
        u[low, 1] = ctl.spec.steer_gain * wrap_mpi2_pi2_upper(target[:, 0] - b1[low])
        u[low, 2] = ctl.spec.steer_gain * wrap_mpi2_pi2_upper(target[:, 1] - b2[low])
    nu, zeta = u[:, 0], u[:, 1:]
    rates = C.all_steering_rates(b1, b2, zeta, robot)
    torques = C.computed_torque(b1, b2, eta, nu, zeta, robot)
    spins = C.wheel_speeds(b1, b2, eta, robot)
    return dict(nu=nu, zeta=zeta, steering_rates=rates, wheel_torques=torques, wheel_speeds=spins,
                kappa=kap, status=np.where(low, LOW_SPEED, np.where(sing, SINGULAR, TRACKING)),
                steering_rate_clipped=~(np.abs(rates).max(-1) <= robot.max_steering_rate_rad_s),
                torque_clipped=np.abs(torques).max(-1) > robot.max_drive_torque_nm,
                wheel_speed_clipped=np.abs(spins).max(-1) > robot.max_wheel_speed_rad_s,
                eta=eta, h1=C.h1(b1, b2, robot), phi1=C.phi1(b1, b2, robot),
                drive_gain=C.drive_gain(b1, b2, robot), pair=np.zeros(len(st), int))


def inputs(plant, cmd):
    """(nu or torques, zeta) a plant holds over a period, after the actuator limits."""
    robot = plant.robot
    zeta = cmd["zeta"]
    if plant.saturate:
        peak = np.abs(cmd["steering_rates"]).max(axis=-1)
        lim = robot.max_steering_rate_rad_s
        zeta = zeta * np.where(peak > lim, lim / np.where(peak > lim, peak, 1.0), 1.0)[:, None]
    if isinstance(plant, C.UncertainPlant):
        nu = cmd["nu"]
        if plant.saturate:
            coriolis = np.einsum("mi,mi->m", cmd["phi1"], zeta) * cmd["eta"]
            cap = robot.max_drive_torque_nm * np.abs(cmd["drive_gain"]).sum(-1)
            nu = (np.clip(cmd["h1"] * nu + coriolis, -cap, cap) - coriolis) / cmd["h1"]
        return nu, zeta
    tau = cmd["wheel_torques"]
    if plant.saturate:
        tau = np.clip(tau, -robot.max_drive_torque_nm, robot.max_drive_torque_nm)
    return tau, zeta


def gdot(a, b, robot):
    """Rows' dot products in the metric diag(1, 1, h^2 + g^2) of the chart-free direction."""
    rho2 = (0.5 * robot.wheelbase_m) ** 2 + (0.5 * robot.track_m) ** 2
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + rho2 * a[:, 2] * b[:, 2]


def paper_coordinates(state, robot):
    """eta and the four wheel angles (M, 4) of chart-free states: each wheel along its
    velocity for the direction u, and eta = speed / sigma with Sigma(beta_1, beta_2) = sigma u
    (0 where Sigma vanishes)."""
    u = state[:, 4:7]
    beta = C.steering_from_twist(u, robot).beta
    sig = C.sigma(beta[:, 0], beta[:, 1], robot)
    sigma = gdot(u, sig, robot) / gdot(u, u, robot)
    ok = sigma * sigma > 1e-24
    return np.where(ok, state[:, 3] / np.where(ok, sigma, 1.0), 0.0), beta


def state_of(y, robot):
    """Chart-free states (M, 11) of paper-chart coordinates y (M, 8): the direction
    Sigma / |Sigma|, the speed |Sigma| eta (the translation along wheel 1 at rest where Sigma
    vanishes), and the four wheels' rates from wheels 1, 2's."""
    sig = C.sigma(y[:, 4], y[:, 5], robot)
    n = np.sqrt(gdot(sig, sig, robot))
    crab = n <= 1e-12
    side = np.column_stack([np.cos(y[:, 4]), np.sin(y[:, 4]), np.zeros(len(y))])
    out = np.zeros((len(y), 11))
    out[:, :3] = y[:, :3]
    out[:, 3] = np.where(crab, 0.0, n * y[:, 3])
    out[:, 4:7] = np.where(crab[:, None], side, sig / np.where(crab, 1.0, n)[:, None])
    with np.errstate(all="ignore"):
        rates = C.all_steering_rates(y[:, 4], y[:, 5], y[:, 6:8], robot)
    out[:, 7:11] = np.where(np.isfinite(rates), rates, 0.0)
    return out


def chart(state, robot):
    """The paper-chart coordinates (M, 8) of chart-free states: x, y, theta, eta, beta_1, beta_2
    and the actual steering rates of wheels 1, 2."""
    eta, beta = paper_coordinates(state, robot)
    return np.column_stack([state[:, :3], eta, beta[:, :2], state[:, 7:9]])


def derivative(plant, y, held):
    """d y / dt (M, 8) of the plant in the paper's chart (x, y, theta, eta, beta_1, beta_2, and
    the actual rates of wheels 1, 2) with the inputs ``held`` of :func:`inputs`: (18) or (10)."""
    th, eta, b1, b2 = y[:, 2], y[:, 3], y[:, 4], y[:, 5]
    robot = plant.robot if isinstance(plant, C.UncertainPlant) else plant.true_robot
    delta = C.decoupling_matrix(th, b1, b2, eta, robot)
    xi_dot = delta[:, :, 0] * eta[:, None]
    if isinstance(plant, C.UncertainPlant):
        nu, zeta = held
        g = np.broadcast_to(plant.delta_g, (len(y), 3))
        zeta_cmd = zeta * g[:, 1:]
        tau = np.broadcast_to(plant.steering_lag_s, (len(y),))
        lag = tau > 0
        beta_dot = np.where(lag[:, None], y[:, 6:8], zeta_cmd)
        servo = np.where(lag[:, None], (zeta_cmd - y[:, 6:8]) / np.where(lag, tau, 1.0)[:, None], 0.0)
        eta_dot = plant.delta_f * eta + plant.effective_g1 * nu
        return np.column_stack([xi_dot, eta_dot, beta_dot, servo])
    torques, zeta = held
    scale = np.broadcast_to(plant.mass_scale, (len(y),))
    gain = C.drive_gain(b1, b2, robot)
    gen = np.einsum("mi,mi->m", gain, torques)
    rr = np.broadcast_to(plant.rolling_resistance, (len(y),))
    if np.any(rr > 0):
        roll = gain * robot.wheel_radius_m                 # J1 Sigma: wheel speed per unit eta, m
        force = rr * robot.total_mass_kg * 9.81 / 4.0 * scale
        gen = gen - force * np.sum(np.tanh(roll * eta[:, None] / 0.01) * roll, axis=-1)
    eta_dot = (gen - np.einsum("mi,mi->m", C.phi1(b1, b2, robot), zeta) * eta * scale) / \
        (C.h1(b1, b2, robot) * scale)
    return np.column_stack([xi_dot, eta_dot, zeta, np.zeros_like(zeta)])


def rk4(plant, x, held, h):
    """One classical Runge-Kutta step (Butcher tableau 0, 1/2, 1/2, 1; weights 1, 2, 2, 1 / 6)
    of chart-free states x in the paper's chart, and back: the direction of Sigma eta, the four
    wheels' rates from wheels 1, 2's (the applied ones without a servo lag)."""
    robot = plant.robot if isinstance(plant, C.UncertainPlant) else plant.true_robot
    y = chart(x, robot)
    k1 = derivative(plant, y, held)
    k2 = derivative(plant, y + 0.5 * h * k1, held)
    k3 = derivative(plant, y + 0.5 * h * k2, held)
    k4 = derivative(plant, y + h * k3, held)
    y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    if isinstance(plant, C.UncertainPlant):
        lag = np.broadcast_to(plant.steering_lag_s, (len(y),)) > 0
        applied = held[1] * np.broadcast_to(plant.delta_g, (len(y), 3))[:, 1:]
    else:
        lag, applied = np.zeros(len(y), bool), held[1]
    y[:, 6:8] = np.where(lag[:, None], y[:, 6:8], applied)
    out = np.full((len(y), x.shape[1]), np.nan)             # a blown-up state stays non-finite
    ok = np.all(np.isfinite(y), axis=1)
    if ok.any():
        out[ok] = state_of(y[ok], robot)
    return out


def _sample(refs, durs, groups, t):
    """Each run's reference sample at time t (clamped to its reference's end), (M, 3) x 3 and
    the wheel angles at rest (M, 4) (nan where the reference gives none)."""
    rows = []
    for r, d in zip(refs, durs):
        tt = min(t, d)
        xi, xid, xidd = (np.asarray(a, dtype=float) for a in r(tt))
        steer = np.asarray(r.steer_at(np.array([tt]))[0], dtype=float) if hasattr(r, "steer_at") \
            else np.full(4, np.nan)
        rows.append((xi, xid, xidd, steer))
    return tuple(np.stack([rows[k][j] for k in groups]) for j in range(4))


def simulate_batch(refs, robot, ctl, plant, groups, dt_control_s=0.01, substeps=1,
                   divergence_threshold_m=1.0, x0=None):
    """The closed loop across runs in array operations: per-run summaries and series (M, K, ...)
    named as fieldplan.controller.BatchResult's and SimResult's (every run is recorded until the last run
    ends; a diverged run's state is frozen)."""
    durs = np.array([r.duration_s for r in refs])
    g = np.asarray(groups)
    m = len(g)
    state = np.stack([C.closed_loop.initial_state(refs[k], robot) for k in g]) if x0 is None \
        else np.tile(np.asarray(x0, dtype=float), (m, 1))
    last = np.round(durs / dt_control_s).astype(int)[g]
    alive, diverged_at = np.ones(m, bool), np.full(m, np.nan)
    max_err, sq_err, n_live, max_kap = np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m)
    singular, clip = np.zeros(m, bool), np.zeros((m, 3))
    series = {k: [] for k in ("pose", "error", "eta", "kappa", "nu", "zeta", "steering_rates",
                              "wheel_torques", "clipped", "command_status")}
    h = dt_control_s / substeps
    for k in range(int(last.max()) + 1):
        t = k * dt_control_s
        xi, xid, xidd, steer = _sample(refs, durs, g, t)
        active = k <= last
        cmd = law(ctl, state, xi.copy(), xid, xidd, steer)
        err = xi - state[:, :3]
        err[:, 2] = wrap_mpi_pi_upper(err[:, 2])
        pos = np.hypot(err[:, 0], err[:, 1])
        bad = alive & active & ~(pos <= divergence_threshold_m)
        diverged_at[bad] = t
        alive &= ~bad
        live = alive & active
        n_live += live
        max_err = np.where(live, np.maximum(max_err, pos), max_err)
        sq_err = np.where(live, sq_err + pos ** 2, sq_err)
        max_kap = np.where(live & (cmd["status"] != LOW_SPEED), np.maximum(max_kap, cmd["kappa"]), max_kap)
        singular |= live & (cmd["status"] == SINGULAR)
        flags = np.stack([cmd["steering_rate_clipped"], cmd["torque_clipped"], cmd["wheel_speed_clipped"]], -1)
        clip += flags & live[:, None]
        for key, val in (("pose", state[:, :3].copy()), ("error", err), ("eta", cmd["eta"]),
                         ("clipped", flags), ("command_status", cmd["status"])):
            series[key].append(val)
        for key in ("kappa", "nu", "zeta", "steering_rates", "wheel_torques"):
            series[key].append(cmd[key])
        moving = alive & (k < last)
        if not moving.any():
            break
        held = inputs(plant, cmd)
        new = state.copy()
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(substeps):
                new = rk4(plant, new, held, h)
        blown = moving & ~np.all(np.isfinite(new), axis=-1)
        diverged_at[blown] = t + dt_control_s
        alive &= ~blown
        state = np.where((moving & ~blown)[:, None], new, state)
    n = np.maximum(n_live, 1)
    status = np.where(~np.isnan(diverged_at), "diverged", np.where(singular, "singular", "tracked"))
    return dict(status=status, max_position_error=max_err, rms_position_error=np.sqrt(sq_err / n),
                max_kappa=max_kap, diverged_at=diverged_at, clipped_fraction=clip / n[:, None],
                series={key: np.stack(v, axis=1) for key, v in series.items()})
