"""The law in the chart of any steering pair, and the controller that chooses its pair.

Independent truths: the rolling constraints of the two wheels and finite differences (Sigma_p
and N of a pair), an SVD (kappa of every pair), geometry (where each pair is singular), the
physical command being one motion whatever chart it was computed in, and the feedback
linearization itself checked on the plant's derivative (xi_ddot = xi_ref_ddot + Kd e_dot + Kp e).
"""

import math

import numpy as np
import pytest

from fieldplan import controller as C
from fieldplan.controller import RobotParams
from fieldplan.controller import equations as eq
from fieldplan.controller.layouts import LOW_SPEED, TRACKING
from fieldplan.controller.references import ShiftReference
from fieldplan.controller.references import SpiralReference
from fieldplan.planner.manoeuvres import Manoeuvre, ManoeuvreKind
from fieldplan.planner.uncertainty import UncertaintySpec

R0 = RobotParams.default()
PAIRS = C.STEERING_PAIRS


def chart_terms(pair, b_i, b_j, robot=R0):
    i, j = pair[0] - 1, pair[1] - 1
    (xi, yi), (xj, yj) = robot.wheel_xy[i], robot.wheel_xy[j]
    return eq.pair_sigma_terms(np.cos(b_i), np.sin(b_i), xi, yi, np.cos(b_j), np.sin(b_j), xj, yj)


def lateral(b, x, y, v):
    """A wheel's velocity across its rolling direction for the body twist v (3,)."""
    vx, vy = v[0] - v[2] * y, v[1] + v[2] * x
    return -math.sin(b) * vx + math.cos(b) * vy


@pytest.mark.parametrize("pair", PAIRS)
def test_sigma_of_a_pair_keeps_both_wheels_rolling_and_n_is_its_derivative(pair):
    rng = np.random.default_rng(sum(pair))
    i, j = pair[0] - 1, pair[1] - 1
    (xi, yi), (xj, yj) = R0.wheel_xy[i], R0.wheel_xy[j]
    for b_i, b_j in rng.uniform(-1.5, 1.5, (20, 2)):
        sig, ni, nj = (np.array(a) for a in chart_terms(pair, b_i, b_j))
        assert abs(lateral(b_i, xi, yi, sig)) < 1e-14 and abs(lateral(b_j, xj, yj, sig)) < 1e-14
        h = 1e-6
        fd_i = (np.array(chart_terms(pair, b_i + h, b_j)[0]) - np.array(chart_terms(pair, b_i - h, b_j)[0])) / (2 * h)
        fd_j = (np.array(chart_terms(pair, b_i, b_j + h)[0]) - np.array(chart_terms(pair, b_i, b_j - h)[0])) / (2 * h)
        np.testing.assert_allclose(ni, fd_i, atol=1e-8)
        np.testing.assert_allclose(nj, fd_j, atol=1e-8)


def test_the_paper_pair_is_the_printed_sigma():
    """(12) as printed (docs/model.md, sections 2-3) is the chart of wheels 1 and 2."""
    rng = np.random.default_rng(1)
    b1, b2 = rng.uniform(-3, 3, (2, 200))
    h, g = 0.5 * R0.wheelbase_m, 0.5 * R0.track_m
    D, S = b1 - b2, b1 + b2
    printed = ((g * np.sin(D) - h * (np.cos(D) + np.cos(S)), -h * np.sin(S), np.sin(D)),
               (h * (np.sin(S) + np.sin(D)) + g * np.cos(D), -h * np.cos(S), np.cos(D)),
               (h * (np.sin(S) - np.sin(D)) - g * np.cos(D), -h * np.cos(S), -np.cos(D)))
    for got, want in zip(chart_terms((1, 2), b1, b2), printed):
        np.testing.assert_allclose(np.array(got), np.array(want), atol=1e-14)


def direction_of(twist):
    tw = np.asarray(twist, dtype=float)
    return tw / C.twist_norm(tw, R0)[..., None]


def chart_kappa(twist, pair):
    """kappa of [Sigma_p, N_i eta, N_j eta] by an SVD, the wheels along the twist's velocities."""
    beta = C.steering_from_twist(twist, R0).beta
    i, j = pair[0] - 1, pair[1] - 1
    sig, ni, nj = (np.array(a) for a in chart_terms(pair, beta[i], beta[j]))
    eta = np.dot(sig, twist) / np.dot(sig, sig)
    s = np.linalg.svd(np.column_stack([sig, ni * eta, nj * eta]), compute_uv=False)
    return s[0] / s[2] if s[2] > 0 else math.inf


@pytest.mark.parametrize("pair", PAIRS)
def test_kappa_of_every_pair_is_its_svd_condition_number(pair):
    rng = np.random.default_rng(7 + sum(pair))
    tw = rng.normal(0, 1, (60, 3)) * [0.8, 0.8, 0.6]
    got, used = C.pair_kappa(tw, R0, C.ControllerSpec(steering_pair=pair))
    assert np.all(used == PAIRS.index(pair))
    want = np.array([chart_kappa(t, pair) for t in tw])
    ok = want < 1e8
    assert ok.sum() > 50
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-8)


def test_kappa_in_given_pairs_is_each_samples_svd_condition_number():
    rng = np.random.default_rng(11)
    tw = rng.normal(0, 1, (120, 3)) * [0.8, 0.8, 0.6]
    which = rng.integers(0, len(PAIRS), len(tw))
    got = C.kappa_in_pairs(tw, R0, which)
    want = np.array([chart_kappa(t, PAIRS[p]) for t, p in zip(tw, which)])
    ok = want < 1e8
    assert ok.sum() > 100 and set(which[ok].tolist()) == set(range(len(PAIRS)))
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-8)
    assert C.kappa_in_pairs([[0.0, 0.0, 0.0]], R0, [2])[0] == math.inf          # at rest


@pytest.mark.parametrize("pairs", [[0], [0, 6], [-1, 0], [0.0, 1.0]])
def test_kappa_in_pairs_refuses_what_is_not_one_pair_a_sample(pairs):
    with pytest.raises(C.ModelInputError, match="pairs"):
        C.kappa_in_pairs([[0.8, 0.0, 0.0]] * 2, R0, pairs)


def test_each_pair_is_singular_where_the_icr_is_on_its_line():
    """Geometry: a pair's delta is singular when the ICR lies on the line through its wheels
    (at infinity for a straight or sideways translation along that line's normal); the other
    pairs stay regular there, so a controller with six pairs is singular only at rest (and with
    the ICR at a wheel)."""
    xy = R0.wheel_xy
    cases = {"straight": [0.8, 0.0, 0.0], "crab": [0.0, 0.8, 0.0]}
    # a turn whose ICR is on the line through wheels 1 and 3, beyond wheel 3
    p = xy[2] + 1.5 * (xy[2] - xy[0])
    cases["diagonal 1-3"] = [p[1] * 0.4, -p[0] * 0.4, 0.4]        # v = omega x (-p)
    # a turn about wheel 4: the ICR on the lines of wheel 4's three pairs
    cases["about wheel 4"] = [xy[3, 1] * 0.5, -xy[3, 0] * 0.5, 0.5]
    singular_for = {"straight": {(1, 4), (2, 3)}, "crab": {(1, 2), (3, 4)}, "diagonal 1-3": {(1, 3)},
                    "about wheel 4": {(1, 4), (2, 4), (3, 4)}}
    for name, tw in cases.items():
        for pair in PAIRS:
            k = C.pair_kappa([tw], R0, C.ControllerSpec(steering_pair=pair))[0][0]
            if pair in singular_for[name]:
                assert k > 1e12, (name, pair, k)
            else:
                assert k < 1e3, (name, pair, k)
        assert C.pair_kappa([tw], R0, C.ControllerSpec(steering_pair="best"))[0][0] < 1e3
    assert np.isinf(C.pair_kappa([[0.0, 0.0, 0.0]], R0)[0][0])


def test_the_best_pair_is_within_the_hysteresis_of_the_best_and_switches_only_beyond_it():
    """Along a motion from straight driving into a crab and back the chosen pair's kappa is at
    most the hysteresis ratio times the best pair's, and a switch happens only where the pair
    held so far has become that much worse than the best one."""
    a = np.concatenate([np.linspace(0, np.pi / 2, 200), np.linspace(np.pi / 2, 0, 200)])
    tw = np.column_stack([0.8 * np.cos(a), 0.8 * np.sin(a), 0.05 * np.sin(3 * a)])
    k, pair = C.pair_kappa(tw, R0, C.ControllerSpec(steering_pair="best"))
    each = np.column_stack([C.pair_kappa(tw, R0, C.ControllerSpec(steering_pair=p))[0] for p in PAIRS])
    best = each.min(axis=1)
    ratio = C.ControllerSpec().pair_hysteresis
    assert np.all(k <= ratio * best * (1 + 1e-9))
    np.testing.assert_allclose(k, each[np.arange(len(tw)), pair], rtol=1e-12)
    switches = np.flatnonzero(np.diff(pair) != 0) + 1
    assert len(switches) >= 1 and pair[0] != pair[199]   # it leaves its first pair for the crab
    assert PAIRS[pair[199]] not in ((1, 2), (3, 4))       # whose line the crab's ICR is on
    for s in switches:
        assert each[s, pair[s - 1]] > ratio * best[s] * (1 - 1e-9)
    assert np.all(np.isfinite(k)) and k.max() < 50
    assert C.pair_kappa(tw, R0, C.ControllerSpec(steering_pair="paper"))[0].max() > 100 * k.max()


def regular_states(rng, n):
    """Chart-free states moving at 0.4-1 m/s in directions where every pair is regular, and
    reference samples near them."""
    tw = rng.normal(0, 1, (4 * n, 3)) * [0.7, 0.7, 0.5]
    each = np.column_stack([C.pair_kappa(tw, R0, C.ControllerSpec(steering_pair=p))[0] for p in PAIRS])
    tw = tw[(each < 1e3).all(axis=1)][:n]
    pose = rng.normal(0, 1, (len(tw), 3))
    st = C.state_from_twist(pose, tw, R0)
    st[:, 3] = np.abs(st[:, 3]) * rng.uniform(0.5, 1.2, len(tw)) / np.maximum(np.abs(st[:, 3]), 1e-9)
    ref = (pose + rng.normal(0, 0.05, pose.shape), rng.normal(0, 0.6, pose.shape) + [0.5, 0, 0],
           rng.normal(0, 0.4, pose.shape))
    return st, ref


def pose_acceleration(plant, st, u):
    """xi_ddot of the plant with inputs u held, from its derivative in the inputs' chart:
    d/dt R^T Sigma_p eta = (dR^T/dtheta) theta_dot Sigma_p eta + R^T (Sigma_p eta_dot
    + (N_i beta_i_dot + N_j beta_j_dot) eta)."""
    y, d = plant.chart(st, u), plant.derivative(st, u)
    out = []
    for k in range(len(y)):
        pair = PAIRS[int(u[k, 7])]
        sig, ni, nj = (np.array(a) for a in chart_terms(pair, y[k, 4], y[k, 5], plant.integrated_robot))
        eta = y[k, 3]
        acc = sig * d[k, 3] + (ni * d[k, 4] + nj * d[k, 5]) * eta
        v = sig * eta
        c, s = math.cos(y[k, 2]), math.sin(y[k, 2])
        w = d[k, 2]
        out.append([c * acc[0] - s * acc[1] + w * (-s * v[0] - c * v[1]),
                    s * acc[0] + c * acc[1] + w * (c * v[0] - s * v[1]), acc[2]])
    return np.array(out)


@pytest.mark.parametrize("pair", list(PAIRS) + ["best"])
def test_the_law_linearizes_the_nominal_plant_in_every_chart(pair):
    rng = np.random.default_rng(2)
    st, (xi, xid, xidd) = regular_states(rng, 60)
    ctl = C.FeedbackLinearizingController(R0, C.ControllerSpec(steering_pair=pair))
    cmd = ctl.step(0.0, st, (xi, xid, xidd))
    ok = cmd.status == TRACKING
    assert ok.sum() > 40
    plant = C.UncertainPlant(R0, saturate=False)
    got = pose_acceleration(plant, st[ok], plant.inputs(st[ok], cmd_rows(cmd, ok)))
    th = st[ok, 2]
    vel = np.column_stack([np.cos(th) * st[ok, 3] * st[ok, 4] - np.sin(th) * st[ok, 3] * st[ok, 5],
                           np.sin(th) * st[ok, 3] * st[ok, 4] + np.cos(th) * st[ok, 3] * st[ok, 5],
                           st[ok, 3] * st[ok, 6]])
    e = xi[ok] - st[ok, :3]
    e[:, 2] = (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    want = xidd[ok] + 4.0 * (xid[ok] - vel) + 4.0 * e
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8)


def cmd_rows(cmd, rows):
    return C.Command(**{k: getattr(cmd, k)[rows] for k in cmd.__dataclass_fields__})


def test_the_command_is_one_motion_whatever_pair_it_is_written_in():
    """The physical command (the four steering rates, the four torques, the motion it gives the
    plant) is the same in every regular chart: a switch of pairs is continuous in what the
    motors get."""
    rng = np.random.default_rng(5)
    st, ref = regular_states(rng, 40)
    cmds = {p: C.FeedbackLinearizingController(R0, C.ControllerSpec(steering_pair=p)).step(0.0, st, ref) for p in PAIRS}
    ok = np.all([c.status == TRACKING for c in cmds.values()], axis=0)
    assert ok.sum() > 25
    base = cmds[(1, 2)]
    plant = C.UncertainPlant(R0, saturate=False)
    full = C.FullDynamicsPlant(R0, R0, saturate=False)
    d0 = pose_acceleration(plant, st[ok], plant.inputs(st[ok], cmd_rows(base, ok)))
    f0 = pose_acceleration(full, st[ok], full.inputs(st[ok], cmd_rows(base, ok)))
    for p, c in cmds.items():
        assert np.all(c.pair == PAIRS.index(p))
        np.testing.assert_allclose(c.steering_rates[ok], base.steering_rates[ok], rtol=1e-7, atol=1e-7, err_msg=str(p))
        np.testing.assert_allclose(c.wheel_torques[ok], base.wheel_torques[ok], rtol=1e-7, atol=1e-6, err_msg=str(p))
        np.testing.assert_allclose(pose_acceleration(plant, st[ok], plant.inputs(st[ok], cmd_rows(c, ok))), d0,
                                   rtol=1e-7, atol=1e-7, err_msg=str(p))
        np.testing.assert_allclose(pose_acceleration(full, st[ok], full.inputs(st[ok], cmd_rows(c, ok))), f0,
                                   rtol=1e-7, atol=1e-7, err_msg=str(p))



def test_the_paper_pair_cannot_start_a_crab_and_the_best_pair_can():
    """At rest with the wheels sideways (Sigma(pi/2, pi/2) = 0) the paper's chart has no eta;
    the best pair's chart has, and the controller drives the crab."""
    st = C.state_from_twist([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], R0, at_rest=[0.0, 1.0, 0.0])
    ref = (np.array([0.0, 0.05, 0.0]), np.array([0.0, 0.5, 0.0]), np.zeros(3))
    paper = C.FeedbackLinearizingController(R0).step(0.0, st, ref)
    best = C.FeedbackLinearizingController(R0, C.ControllerSpec(steering_pair="best")).step(0.0, st, ref)
    assert paper.status == LOW_SPEED and paper.eta == 0.0 and paper.pair == 0
    assert best.status == LOW_SPEED and PAIRS[best.pair] in ((1, 4), (2, 3)) and best.nu != 0
    plant = C.UncertainPlant(R0)
    for cmd, moves in ((paper, False), (best, True)):
        u = plant.inputs(st, cmd)
        assert (np.linalg.norm(pose_acceleration(plant, st[None], u)) > 0.1) == moves


def sideways_shift():
    """A pure 90-degree crab from rest to rest: 1.5 m sideways across a headland."""
    return ShiftReference(1.5, math.pi / 2, 0.5)


def onto_line12():
    """A left turn tightening until the ICR lies on the line through wheels 1 and 2."""
    g = 0.5 * R0.track_m
    return Manoeuvre(ManoeuvreKind.LINE12_INSIDE, 0.0, SpiralReference(0.8, 1.0 / (0.6 * g), 1.0 / g, 2.0))


def test_a_shift_reference_is_its_quintic():
    ref = ShiftReference(1.5, math.pi / 2, 0.5, heading_rad=0.3)
    t = np.linspace(0, ref.duration_s, 2001)
    xi, xid, xidd = ref.xi_at(t)
    np.testing.assert_allclose(xi[[0, -1], :2], [[0, 0], [1.5 * math.cos(0.3 + math.pi / 2), 1.5 * math.sin(0.3 + math.pi / 2)]], atol=1e-12)
    assert np.hypot(xid[:, 0], xid[:, 1]).max() == pytest.approx(0.5, rel=1e-6)
    np.testing.assert_allclose(xid[1:-1], np.gradient(xi, t, axis=0)[1:-1], atol=1e-5)
    np.testing.assert_allclose(xidd[1:-1], np.gradient(xid, t, axis=0)[1:-1], atol=1e-4)
    assert np.all(xi[:, 2] == 0.3) and np.all(xid[[0, -1]] == 0)


def uncertain_runs(runs=12):
    spec = UncertaintySpec.parse("eta=0.1,steer=0.02")
    return spec.plant(R0, spec.draw(np.random.default_rng(0), runs))


def test_a_sideways_crab_is_tracked_by_the_best_pair_and_not_by_the_paper_pair():
    """From rest the paper's chart has no eta for the sideways wheels: the robot stays and the
    reference leaves it; the best pair drives the shift within millimetres."""
    ref, plant = sideways_shift(), uncertain_runs()
    paper = C.simulate_batch(ref, R0, C.FeedbackLinearizingController(R0), plant)
    best = C.simulate_batch(ref, R0, C.FeedbackLinearizingController(R0, C.ControllerSpec(steering_pair="best")), plant)
    assert np.all(best.status == "tracked") and best.max_position_error.max() < 0.02
    assert best.max_kappa.max() < 10
    assert np.all(paper.status != "tracked") and paper.max_position_error.min() > 0.5


def test_a_curve_onto_the_wheel_1_2_line_is_tracked_by_the_best_pair():
    """The ICR reaches the line through wheels 1 and 2: the paper's kappa passes 1e5 in every
    run and most runs meet a singular delta; the best pair keeps kappa near 3 and tracks all."""
    ref, plant = onto_line12(), uncertain_runs()
    paper = C.simulate_batch(ref, R0, C.FeedbackLinearizingController(R0), plant)
    best = C.simulate_batch(ref, R0, C.FeedbackLinearizingController(R0, C.ControllerSpec(steering_pair="best")), plant)
    assert np.all(best.status == "tracked") and best.max_position_error.max() < 0.01
    assert best.max_kappa.max() < 10
    assert paper.max_kappa.min() > 1e5 and np.mean(paper.status != "tracked") >= 0.5
    assert paper.max_position_error.max() > 3 * best.max_position_error.max()


class Hold(C.Reference):
    """At rest at the origin for ``duration_s`` s, the wheels to be steered to ``beta`` (4,)."""

    def __init__(self, beta, duration_s=4.0):
        self.beta, self._duration_s = np.asarray(beta, dtype=float), duration_s

    @property
    def duration_s(self):
        return self._duration_s

    def xi_at(self, t):
        n = np.size(t)
        return np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))

    def steer_at(self, t):
        return np.tile(self.beta, (np.size(t), 1))


def spin_angles():
    xy = R0.wheel_xy
    return C.wheel_turn(0.0, np.arctan2(xy[:, 0], -xy[:, 1]))


@pytest.mark.parametrize("start, goal", [("spin", "straight"), ("straight", "spin"), ("straight", "crab"),
                                         ("crab", "spin")])
def test_at_rest_the_best_pair_steers_the_wheels_where_they_are_to_go(start, goal):
    """A re-steer at a stop (the joins of a path) from one wheel setting to another: the pair
    is one whose chart is regular both where the wheels are and where they are going, so all
    four wheels arrive (within 1 mrad) and the robot stays put."""
    twist = {"spin": [0.0, 0.0, 1.0], "straight": [1.0, 0.0, 0.0], "crab": [0.0, 1.0, 0.0]}
    beta = {k: C.steering_from_twist(v, R0).beta for k, v in twist.items()}
    np.testing.assert_allclose(np.abs(beta["spin"]), np.abs(spin_angles()), atol=1e-12)
    x0 = C.state_from_twist([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], R0, at_rest=twist[start])
    ctl = C.FeedbackLinearizingController(R0, C.ControllerSpec(steering_pair="best"))
    res = C.simulate(Hold(beta[goal]), R0, ctl, C.UncertainPlant(R0), x0=x0)
    assert res.status == "tracked" and res.max_position_error < 1e-9
    turn = C.wheel_turn(res.beta[-1], beta[goal])
    assert np.all(np.abs(turn) < 1e-3), (turn, np.unique(res.pair))


def test_with_six_pairs_kappa_is_bounded_for_every_motion():
    """Whatever the direction of motion (20,000 drawn, crabs and turns about a wheel among
    them), some pair's delta is well conditioned: at 0.8 m/s the best pair's kappa stays below
    2.8 and the controller's (within its hysteresis) below 5.6; the paper's pair alone reaches
    1e12 on the same draws. At the engagement speed (0.2 m/s) the bound is 8.6."""
    rng = np.random.default_rng(11)
    u = rng.normal(size=(20000, 3))
    u /= C.twist_norm(u, R0)[:, None]
    # a crab, straight, a turn on the spot, a turn about wheel 4 (the ICR at (-L/2, -W/2))
    x4, y4 = R0.wheel_xy[3]
    u[:4] = direction_of([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [y4, -x4, 1.0]])
    for speed, bound in ((0.8, 2.8), (0.2, 8.6)):
        tw = u * speed
        each = np.column_stack([C.pair_kappa(tw, R0, C.ControllerSpec(steering_pair=p))[0] for p in PAIRS])
        assert each.min(axis=1).max() < bound
        assert C.pair_kappa(tw, R0, C.ControllerSpec(steering_pair="best"))[0].max() < C.ControllerSpec().pair_hysteresis * bound
        assert each[:, 0].max() > 1e12


def test_kappa_at_least_is_sound_and_decides_every_matrix_three_times_past_its_threshold():
    """The bounds of kappa_at_least against an SVD: where it says 'surely at least' the SVD's
    kappa is at least the threshold, and from its derivation (lambda_1 >= p / 3, lambda_3 <= 3
    d^2 / q <= 3 lambda_3) it is sure wherever kappa is three times the threshold or more."""
    from fieldplan.controller.kappa_kernels import kappa_at_least
    rng = np.random.default_rng(11)
    sure = decided = 0
    for _ in range(3000):
        u, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        v, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        s = np.sort(10.0 ** rng.uniform(-6, 2, 3))[::-1] * 10.0 ** rng.uniform(-3, 3)
        a = (u * s) @ v.T
        sv = np.linalg.svd(a, compute_uv=False)
        kappa = sv[0] / sv[2]
        t = kappa * 10.0 ** rng.uniform(-1.5, 0.5)
        got = kappa_at_least(tuple(a[:, 0]), tuple(a[:, 1]), tuple(a[:, 2]), t * t)
        if got:
            sure += 1
            assert kappa >= t * (1 - 1e-9), (kappa, t)
        if kappa >= 3.0 * t * (1 + 1e-6):
            decided += 1
            assert got, (kappa, t, sv)
    assert sure > 1000 and decided > 500
    zero = (1.0, 0.0, 0.0)
    assert kappa_at_least(zero, (0.0, 1.0, 0.0), (1.0, 1.0, 0.0), 1e6)   # singular: kappa is inf


def brute_force_pair(twist, previous, ratio):
    """The rule of docs/model.md, section 9 from the six pairs' SVD kappas: the best pair, or
    the previous one while its kappa is within the ratio of the best; None where the rule's
    comparison is within rounding (kappa_prev / best = ratio to 1e-9)."""
    each = np.array([chart_kappa(twist, p) for p in PAIRS])
    best = int(np.argmin(each))
    if previous < 0 or previous == best:
        return best
    q = each[previous] / each[best]
    if abs(q - ratio) < 1e-9 * ratio or np.sort(each)[1] <= each[best] * (1 + 1e-9):
        return None
    return previous if q <= ratio else best


@pytest.mark.parametrize("ratio", [1.0, 2.0, 5.0])
def test_the_pair_the_law_chooses_is_the_rule_applied_to_all_six_svd_kappas(ratio):
    """The law's choice (which scores the other pairs only where bounds cannot exclude them)
    against the rule applied to the six pairs' SVD kappas, for drawn motions whose translation
    is above the engagement speed (below it the law also scores where the wheels are steered
    to) and every previous pair (none, each of the six)."""
    rng = np.random.default_rng(int(ratio * 10))
    tw = rng.normal(0, 1, (400, 3)) * [0.8, 0.8, 0.6]
    tw *= (rng.uniform(0.3, 1.5, len(tw)) / np.hypot(tw[:, 0], tw[:, 1]))[:, None]   # above the engagement speed
    spec = C.ControllerSpec(steering_pair="best", pair_hysteresis=ratio)
    ctl = C.FeedbackLinearizingController(R0, spec)
    st = C.state_from_twist(np.zeros((len(tw), 3)), tw, R0)
    ref = (np.zeros(3), np.array([0.5, 0.0, 0.0]), np.zeros(3))
    compared = 0
    for previous in range(-1, len(PAIRS)):
        got = ctl.step(0.0, st, ref, previous_pair=np.full(len(tw), previous)).pair
        for k in range(len(tw)):
            want = brute_force_pair(tw[k], previous, ratio)
            if want is not None:
                compared += 1
                assert got[k] == want, (previous, tw[k], got[k], want)
    assert compared > 0.95 * 7 * len(tw)
