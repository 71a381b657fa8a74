"""TOPPRA's reachability analysis as fieldplan compiles it (fieldplan.planner.reachability)
against the ``toppra`` package (its Seidel solver) on the rows of real paths, from rest and
from a moving start, and against the closed form of a bang-bang profile; where there is no
timing, both say so."""

import dataclasses

import numpy as np
import pytest
import toppra
import toppra.algorithm as ta
import toppra.constraint as tc

from fieldplan.controller import RobotParams
from fieldplan.planner import timing
from fieldplan.planner.path import as_pieces
from fieldplan.planner.path_kinematics import PathKinematics, path_kinematics
from fieldplan.planner.reachability import parameterize

R0 = RobotParams.default()


class Rows(tc.LinearConstraint):
    """Rows |a u + b x| <= 1 and 0 <= x <= x_max as a toppra canonical linear constraint."""

    def __init__(self, a, b, x_max):
        super().__init__()
        self.identical = True
        self.a, self.b, self.x_max = a, b, x_max

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        m = self.a.shape[1]
        return (self.a, self.b, np.zeros_like(self.a), np.vstack([np.eye(m), -np.eye(m)]), np.ones(2 * m), None,
                np.column_stack([np.zeros_like(self.x_max), self.x_max]))


def by_toppra(a, b, x_max, grid, sd_start, sd_end):
    path = toppra.SplineInterpolator(grid, np.column_stack([grid, grid]))
    inst = ta.TOPPRA([Rows(a, b, x_max)], path, gridpoints=grid, solver_wrapper="seidel")
    _, sd, _, k = inst.compute_parameterization(sd_start, sd_end, return_data=True)
    ok = inst.problem_data.return_code == ta.ParameterizationReturnCode.Ok
    return (sd if ok else None), k


def rows_of(piece, v_max=1.0):
    """The rows and speed bounds fieldplan's timing gives TOPPRA for a path piece."""
    grid = timing.solver_grid(piece.length_m)
    dense = np.linspace(0.0, piece.length_m, timing.VERIFY_SUB * (len(grid) - 1) + 1)
    kd = path_kinematics(piece, dense, R0)
    step = timing.VERIFY_SUB // timing.CONSTRAINT_SUB
    kf = PathKinematics(*(getattr(kd, f.name)[::step] for f in dataclasses.fields(kd)))
    xf = timing.speed_bound_sq(kd, R0, v_max)
    sub = timing.VERIFY_SUB
    pad = np.concatenate([[xf[0]] * sub, xf, [xf[-1]] * sub])
    x_max = np.lib.stride_tricks.sliding_window_view(pad, 2 * sub + 1)[::sub].min(axis=1)[:len(grid)]
    a, b = timing.constraint_rows(kf, timing.CONSTRAINT_SUB, grid, R0.max_accel_m_s2, 1.0)
    return a, b, x_max, grid


def test_the_speeds_and_controllable_sets_are_toppras_on_real_paths(small_plan):
    full = [c.in_full() for leg in small_plan.legs for c in leg.candidates]
    pieces = [p for c in full if c.path is not None for p in as_pieces(c.path)]
    assert len(pieces) >= 10
    for piece in pieces:
        a, b, x_max, grid = rows_of(piece)
        for sd_start in (0.0, 0.5 * np.sqrt(x_max[0])):
            sd, k = parameterize(a, b, x_max, grid, sd_start, 0.0)
            want, k_want = by_toppra(a, b, x_max, grid, sd_start, 0.0)
            assert (sd is None) == (want is None)
            np.testing.assert_allclose(k, k_want, rtol=1e-9, atol=1e-12)
            if sd is not None:
                np.testing.assert_allclose(sd, want, rtol=1e-9, atol=1e-9 * want.max())


def test_bang_bang_controllable_set_is_the_braking_parabola():
    """|u| <= A on a path of length L, s_dot^2 <= x_max: the set of speeds that still stop is
    s_dot^2 <= min(x_max, 2 A (L - s)) exactly; the greedy profile accelerates at A, cruises, and
    brakes, within toppra's 0.01 % a step of the bound."""
    length, accel, cap = 3.0, 0.8, 1.5
    grid = np.linspace(0.0, length, 301)
    a = np.full((301, 1), 1.0 / accel)
    sd, k = parameterize(a, np.zeros((301, 1)), np.full(301, cap), grid, 0.0, 0.0)
    np.testing.assert_allclose(k[:, 1], np.minimum(cap, 2 * accel * (length - grid)), rtol=1e-12, atol=1e-12)
    assert np.all(k[:, 0] == 0.0)
    bound = np.minimum.reduce([np.full(301, cap), 2 * accel * grid, 2 * accel * (length - grid)])
    assert np.all(sd ** 2 <= bound + 1e-12)
    assert np.all(sd ** 2 >= bound * (1 - 1e-4) ** 301 - 1e-6)
    want, _ = by_toppra(a, np.zeros((301, 1)), np.full(301, cap), grid, 0.0, 0.0)
    np.testing.assert_allclose(sd, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("sd_start,sd_end", [(0.0, 2.0), (3.0, 0.0)])
def test_without_a_timing_both_say_so(sd_start, sd_end):
    """An end speed the limits cannot reach (2 m/s with s_dot^2 <= 1) leaves no controllable
    set; a start faster than any that stops is outside it."""
    grid = np.linspace(0.0, 2.0, 101)
    a, b, x_max = np.ones((101, 1)), np.zeros((101, 1)), np.ones(101)
    sd, k = parameterize(a, b, x_max, grid, sd_start, sd_end)
    want, k_want = by_toppra(a, b, x_max, grid, sd_start, sd_end)
    assert sd is None and want is None
    assert np.isnan(k).any() == np.isnan(k_want).any()


@pytest.mark.parametrize("spoil", ["row", "bound", "grid", "speed"])
def test_undefined_limits_give_no_timing_not_nan(spoil):
    grid = np.linspace(0.0, 2.0, 51)
    a, b, x_max = np.ones((51, 1)), np.zeros((51, 1)), np.ones(51)
    sd_start = 0.0
    if spoil == "row":
        a[20, 0] = np.nan
    elif spoil == "bound":
        x_max[30] = np.nan
    elif spoil == "grid":
        grid[10] = grid[9]
    else:
        sd_start = np.inf
    sd, k = parameterize(a, b, x_max, grid, sd_start, 0.0)
    assert sd is None and np.isnan(k).all()
