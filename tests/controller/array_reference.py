"""The tracking law, the plants and the closed loop in numpy array operations: test oracles.

They are written in the paper's chart (eta, beta_1, beta_2) on the public array API
(decoupling_matrix, drift, steering_from_twist, all_steering_rates, computed_torque, h1, phi1,
drive_gain, wheel_speeds, sigma, sigma_jacobian) and numpy.linalg.solve, not on the compiled
kernels, and integrate with an RK4 written out here. A chart-free state (controller.layouts.
State) enters through controller.paper_chart, and the paper chart's derivative leaves by the
chain rule (the twist Sigma eta and its direction): the compiled law, plants and loop of
controller.kernels, which work chart-free, are held against them. The model's formulas
themselves (Sigma, N, the drive terms, kappa) have oracles of their own in test_kinematics,
test_dynamics and test_decoupling.
"""

from __future__ import annotations

import numpy as np

import controller as C
from controller.layouts import LOW_SPEED, SINGULAR, TRACKING
from fieldplan.angles import wrap_mpi2_pi2_upper, wrap_mpi_pi_upper


def rho2(robot):
    return (0.5 * robot.wheelbase_m) ** 2 + (0.5 * robot.track_m) ** 2


def gdot(a, b, robot):
    """Rows' dot products in the metric diag(1, 1, h^2 + g^2)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + rho2(robot) * a[:, 2] * b[:, 2]


def law(ctl, st, xi_r, xid_r, xidd_r, steer=None):
    """The law of Section 2 in the paper's chart for chart-free states (M, >= 7) and reference
    samples (M, 3): a dict of arrays named as :class:`controller.Command`'s fields."""
    robot = ctl.robot
    kp, kd = np.array(ctl.kp), np.array(ctl.kd)
    eta, beta = C.paper_chart(st, robot)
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
    low = (speed < ctl.engagement_speed_m_s) | (ref_speed < ctl.engagement_speed_m_s)
    sing = ~low & ~(kap <= ctl.kappa_singular)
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
            target = np.where(np.isfinite(steer[low]), steer[low], target)
        p = v[low] - alpha[low]
        v_loc = np.column_stack([np.einsum("mij,mj->mi", rot, p[:, :2]), p[:, 2]])
        sl = sig[low]
        n2 = np.einsum("mi,mi->m", sl, sl)
        u[low, 0] = np.where(n2 > 1e-12, np.einsum("mi,mi->m", sl, v_loc) / np.where(n2 > 1e-12, n2, 1.0),
                             ctl.eta_gain * (sref.eta - eta[low]))
        u[low, 1] = ctl.steer_gain * wrap_mpi2_pi2_upper(target[:, 0] - b1[low])
        u[low, 2] = ctl.steer_gain * wrap_mpi2_pi2_upper(target[:, 1] - b2[low])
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


def derivative(plant, state, held):
    """d state / dt (M, 10) of the plant with the inputs ``held`` of :func:`inputs`: eta_dot
    and beta_dot of (18) or (10) in the paper's chart, carried to the chart-free state by the
    chain rule (speed = sigma eta with Sigma = sigma u, u_dot = the part of Sigma_dot normal
    to u over sigma)."""
    robot = plant.robot if isinstance(plant, C.UncertainPlant) else plant.true_robot
    th = state[:, 2]
    eta, beta = C.paper_chart(state, robot)
    b1, b2 = beta[:, 0], beta[:, 1]
    u, speed = state[:, 4:7], state[:, 3]
    sig = C.sigma(b1, b2, robot)
    nmat = C.sigma_jacobian(b1, b2, robot)                 # (M, 3, 2)
    norm2 = gdot(u, u, robot)                              # 1 but in a Runge-Kutta stage
    sigma = gdot(u, sig, robot) / norm2
    c, s = np.cos(th), np.sin(th)
    pose_dot = np.column_stack([c * speed * u[:, 0] - s * speed * u[:, 1],
                                s * speed * u[:, 0] + c * speed * u[:, 1], speed * u[:, 2]])

    def normal_part(v):
        return v - (gdot(u, v, robot) / norm2)[:, None] * u

    def beta_rates(udot):
        """d beta_1, beta_2 / dt of wheels 1, 2 as the direction turns at udot: each wheel's
        angle atan2(v_y, v_x) of its velocity v = P_i u."""
        out = []
        for x, y in robot.wheel_xy[:2]:
            vx, vy = u[:, 0] - u[:, 2] * y, u[:, 1] + u[:, 2] * x
            dx, dy = udot[:, 0] - udot[:, 2] * y, udot[:, 1] + udot[:, 2] * x
            out.append((vx * dy - vy * dx) / (vx * vx + vy * vy))
        return np.column_stack(out)

    if isinstance(plant, C.UncertainPlant):
        nu, zeta = held
        g = np.broadcast_to(plant.delta_g, (len(state), 3))
        zeta_cmd = zeta * g[:, 1:]
        udot_cmd = normal_part(np.einsum("mij,mj->mi", nmat, zeta_cmd)) / sigma[:, None]
        tau = np.broadcast_to(plant.servo_time_constant_s, (len(state),))
        lag = tau > 0
        udot = np.where(lag[:, None], normal_part(state[:, 7:10]), udot_cmd)
        servo = np.where(lag[:, None], (udot_cmd - state[:, 7:10]) / np.where(lag, tau, 1.0)[:, None], 0.0)
        beta_dot = np.where(lag[:, None], beta_rates(udot), zeta_cmd)
        eta_dot = plant.delta_f * eta + plant.effective_g1 * nu
    else:
        torques, zeta = held
        scale = np.broadcast_to(plant.mass_scale, (len(state),))
        gain = C.drive_gain(b1, b2, robot)
        gen = np.einsum("mi,mi->m", gain, torques)
        rr = np.broadcast_to(plant.rolling_resistance, (len(state),))
        if np.any(rr > 0):
            roll = gain * robot.wheel_radius_m                 # J1 Sigma: wheel speed per unit eta, m
            force = rr * robot.total_mass_kg * 9.81 / 4.0 * scale
            gen = gen - force * np.sum(np.tanh(roll * eta[:, None] / 0.01) * roll, axis=-1)
        eta_dot = (gen - np.einsum("mi,mi->m", C.phi1(b1, b2, robot), zeta) * eta * scale) / \
            (C.h1(b1, b2, robot) * scale)
        beta_dot = zeta
        udot = normal_part(np.einsum("mij,mj->mi", nmat, zeta)) / sigma[:, None]
        servo = np.zeros_like(udot)
    sigma_dot = gdot(u, np.einsum("mij,mj->mi", nmat, beta_dot), robot) / norm2
    speed_dot = sigma_dot * eta + sigma * eta_dot
    return np.column_stack([pose_dot, speed_dot, udot, servo])


def rk4(plant, x, held, h):
    """One classical Runge-Kutta step (Butcher tableau 0, 1/2, 1/2, 1; weights 1, 2, 2, 1 / 6),
    then the direction scaled back to unit length (the speed the other way: the same twist)."""
    k1 = derivative(plant, x, held)
    k2 = derivative(plant, x + 0.5 * h * k1, held)
    k3 = derivative(plant, x + 0.5 * h * k2, held)
    k4 = derivative(plant, x + h * k3, held)
    out = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    robot = plant.robot if isinstance(plant, C.UncertainPlant) else plant.true_robot
    with np.errstate(invalid="ignore"):
        n = np.sqrt(gdot(out[:, 4:7], out[:, 4:7], robot))
        ok = np.isfinite(n) & (n > 0)
        out[:, 3] = np.where(ok, out[:, 3] * n, out[:, 3])
        out[:, 4:7] = np.where(ok[:, None], out[:, 4:7] / np.where(ok, n, 1.0)[:, None], out[:, 4:7])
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


def simulate_batch(refs, robot, ctl, plant, groups, dt_control=0.01, substeps=1,
                   divergence_threshold_m=1.0, x0=None):
    """The closed loop across runs in array operations: per-run summaries and series (M, K, ...)
    named as controller.BatchResult's and SimResult's (every run is recorded until the last run
    ends; a diverged run's state is frozen)."""
    durs = np.array([r.duration for r in refs])
    g = np.asarray(groups)
    m = len(g)
    state = np.stack([C.closed_loop.initial_state(refs[k], robot) for k in g]) if x0 is None \
        else np.tile(np.asarray(x0, dtype=float), (m, 1))
    last = np.round(durs / dt_control).astype(int)[g]
    alive, diverged_at = np.ones(m, bool), np.full(m, np.nan)
    max_err, sq_err, n_live, max_kap = np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m)
    singular, clip = np.zeros(m, bool), np.zeros((m, 3))
    series = {k: [] for k in ("pose", "error", "eta", "kappa", "nu", "zeta", "steering_rates",
                              "wheel_torques", "clipped", "command_status")}
    h = dt_control / substeps
    for k in range(int(last.max()) + 1):
        t = k * dt_control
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
        diverged_at[blown] = t + dt_control
        alive &= ~blown
        state = np.where((moving & ~blown)[:, None], new, state)
    n = np.maximum(n_live, 1)
    status = np.where(~np.isnan(diverged_at), "diverged", np.where(singular, "singular", "tracked"))
    return dict(status=status, max_position_error=max_err, rms_position_error=np.sqrt(sq_err / n),
                max_kappa=max_kap, diverged_at=diverged_at, clipped_fraction=clip / n[:, None],
                series={key: np.stack(v, axis=1) for key, v in series.items()})
