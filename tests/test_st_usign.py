"""The s-t planner's options against sign changes of u (issue 23,
docs/results/st_planner_sticky.md, "The sign changes by cause"): the
smoothing QP's L1 cost on the acceleration (`qp_w_a1`) against its
optimality condition and scipy, and the final arc's entry (`arc_entry`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.control.st_planner.qp import PiecewiseJerkQp

N, DT = 5, 0.4


def rollout(s0, v0, a):
    """(s, v) at the knots of a piecewise-jerk profile with knot
    accelerations a (a[0] the start's), integrated exactly (a linear on each
    interval): an independent statement of the QP's dynamics."""
    s, v = [s0], [v0]
    for k in range(len(a) - 1):
        j = (a[k + 1] - a[k]) / DT
        s.append(s[-1] + v[-1] * DT + a[k] * DT**2 / 2 + j * DT**3 / 6)
        v.append(v[-1] + a[k] * DT + j * DT**2 / 2)
    return np.array(s), np.array(v)


def smooth_cost(p, a, s_ref, v_ref, s0, v0):
    """The QP's quadratic cost (its docstring) of knot accelerations a."""
    s, v = rollout(s0, v0, a)
    jerk = np.diff(a) / DT
    return (
        p.qp_w_s * np.sum((s - s_ref) ** 2)
        + p.qp_w_v * np.sum((v - v_ref) ** 2)
        + p.qp_w_a * np.sum(a**2)
        + p.qp_w_jerk * np.sum(jerk**2)
    )


def solve(p, s_ref, v_ref, s0, v0, a0):
    """The QP with a wide corridor, band and force rows (none active)."""
    qp = PiecewiseJerkQp(N, DT, p, sub=1)
    n = N + 1
    wide = np.full(n, 1e3)
    ok, s, v, a, name = qp.solve(
        s_ref,
        v_ref,
        -wide,
        wide,
        100.0,
        (-10.0, 10.0),
        (s0, v0, a0),
        (np.zeros(n), wide),
        (np.zeros(n), np.ones(n), -wide, wide),
    )
    assert ok, name
    return qp, s, v, a


def reference(wiggle: float):
    """A constant-speed line from (0, 1 m/s) with a wiggle [m] on it: the
    DP profile's small, alternating departures from holding the speed."""
    t = np.arange(N + 1) * DT
    s_ref = t + wiggle * np.sin(2.5 * t)
    v_ref = np.ones(N + 1) + wiggle * 2.5 * np.cos(2.5 * t)
    return s_ref, v_ref


def gradient_at_zero(p, s_ref, v_ref):
    """d(smooth cost)/d a_k at a = 0, k = 1..N, by central differences of
    the cost (quadratic: exact up to rounding)."""
    h = 1e-5
    g = []
    for k in range(1, N + 1):
        e = np.zeros(N + 1)
        e[k] = h
        g.append(
            (
                smooth_cost(p, e, s_ref, v_ref, 0.0, 1.0)
                - smooth_cost(p, -e, s_ref, v_ref, 0.0, 1.0)
            )
            / (2 * h)
        )
    return np.array(g)


@pytest.mark.parametrize("wiggle", [0.002, 0.01])
def test_the_l1_cost_coasts_exactly_where_the_optimality_condition_says(wiggle):
    # a = 0 (the profile holds its speed) is optimal iff the quadratic
    # part's gradient at a = 0 lies within [-w_a1, w_a1] at every free knot
    # (the subgradient of w_a1 |a_k|; the constraints are inactive here).
    s_ref, v_ref = reference(wiggle)
    g = np.max(np.abs(gradient_at_zero(StPlannerParams(), s_ref, v_ref)))
    _, _, _, a_free = solve(StPlannerParams(), s_ref, v_ref, 0.0, 1.0, 0.0)
    # Without the L1 term the profile follows the wiggle with both signs.
    assert np.min(a_free[1:]) < 0 < np.max(a_free[1:])
    above = StPlannerParams(qp_w_a1=1.05 * g)
    _, _, _, a = solve(above, s_ref, v_ref, 0.0, 1.0, 0.0)
    # The interior-point solver keeps its slacks z_k > |a_k| by its barrier
    # (Clarabel's default tolerances): ~2e-5 m/s^2 is left either wiggle,
    # 1e-3 N on 60 kg. 1e-4 m/s^2 (6 mN) is far below the metric's 1 N.
    assert np.max(np.abs(a)) < 1e-4
    below = StPlannerParams(qp_w_a1=0.5 * g)
    _, _, _, a = solve(below, s_ref, v_ref, 0.0, 1.0, 0.0)
    assert np.max(np.abs(a[1:])) > 1e-4


@pytest.mark.parametrize("w_a1", [0.001, 0.01, 0.05])
def test_the_l1_qp_matches_scipy(w_a1):
    # The same problem solved by scipy's SLSQP over the knot accelerations
    # (a_0 fixed) with slacks z_k >= |a_k|, the dynamics rolled out
    # independently: the solutions agree to the solvers' tolerances (1e-4
    # m/s^2: SLSQP's ftol 1e-12 on a cost of order 1e-3).
    p = StPlannerParams(qp_w_a1=w_a1)
    s_ref, v_ref = reference(0.01)
    a0 = 0.02
    _, s, v, a = solve(p, s_ref, v_ref, 0.0, 1.0, a0)

    def cost(x):
        acc = np.concatenate([[a0], x[:N]])
        return smooth_cost(p, acc, s_ref, v_ref, 0.0, 1.0) + w_a1 * (
            abs(a0) + np.sum(x[N:])
        )

    cons = [
        {"type": "ineq", "fun": lambda x: x[N:] - x[:N]},
        {"type": "ineq", "fun": lambda x: x[N:] + x[:N]},
    ]
    x0 = np.concatenate([np.zeros(N), np.full(N, 0.1)])
    ref = minimize(
        cost,
        x0,
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert ref.success, ref.message
    np.testing.assert_allclose(a[1:], ref.x[:N], atol=1e-4)
    s_roll, v_roll = rollout(0.0, 1.0, a)
    np.testing.assert_allclose(s, s_roll, atol=1e-9)
    np.testing.assert_allclose(v, v_roll, atol=1e-9)


def test_without_the_l1_weight_the_program_is_unchanged():
    # qp_w_a1 = 0 builds the program as before (no slack variables): the
    # planner's profiles, and every output pinned with it, stay the same.
    n = N + 1
    assert PiecewiseJerkQp(N, DT, StPlannerParams(), 1).prog.num_vars() == 3 * n
    assert (
        PiecewiseJerkQp(N, DT, StPlannerParams(qp_w_a1=0.1), 1).prog.num_vars() == 4 * n
    )


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("qp_w_a1", -0.1, "st_planner.qp_w_a1 must be >= 0"),
        ("qp_w_a1", math.nan, "st_planner.qp_w_a1 must be >= 0"),
        ("arc_entry", "late", "st_planner.arc_entry must be 'any' or 'braking'"),
    ],
)
def test_bad_options_name_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        StPlannerParams(**{field: value})


class _Band:
    """A band on [0, 10] m whose v_max(s) is min(2, sqrt(2 (10 - s))) [m/s]:
    it ends on the braking arc at 1 m/s^2 (FinalArc reads s and v_max)."""

    s = np.linspace(0.0, 10.0, 101)
    v_max = np.minimum(2.0, np.sqrt(2.0 * (10.0 - s)))


@pytest.mark.parametrize("entry", ["any", "braking"])
def test_the_final_arc_enters_on_a_braking_reference(entry):
    from pfs_drake.control.st_controller import FinalArc

    arc = FinalArc(_Band(), 0.8, 0.05, entry)
    # Closed form: a_b = 0.8 x 1 m/s^2, v_arc(s) = sqrt(1.6 (10 - s)).
    assert arc.a_b == pytest.approx(0.8)
    assert arc.speed(9.0) == pytest.approx(math.sqrt(1.6))
    # A finishing reference (just above the arc at its own position, 9 m)
    # with the robot 0.2 m behind it, where the arc is faster than it.
    s, s_r = 8.8, 9.0
    v_r = 1.01 * arc.speed(s_r)
    assert arc.finishing(s_r, v_r) and arc.speed(s) > v_r
    # Braking or holding its speed: the arc takes over either way.
    assert arc.takes_over(s, s_r, v_r, -1.0)
    assert arc.takes_over(s, s_r, v_r, 0.0)
    # Accelerating (a time-optimal nominal crossing the arc on its way up
    # to its own braking point): only "any" takes over.
    assert arc.takes_over(s, s_r, v_r, 0.5) == (entry == "any")
    # At the goal the arc pulls a lagging robot in, either way.
    assert arc.takes_over(9.7, 10.0, 0.0, 0.5)


def test_a_bad_arc_entry_names_the_field():
    from pfs_drake.control.st_controller import FinalArc

    with pytest.raises(ValueError, match="st_planner.arc_entry"):
        FinalArc(_Band(), 0.8, 0.05, "late")
