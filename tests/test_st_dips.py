"""Tests for riding through the dips of v_max(s) (`st_planner.dip_budget`,
pfs_drake.control.st_planner.dips, issue 23).

Oracles: closed-form times of hand-made profiles (constant speed L / v;
constant acceleration from rest sqrt(2 L / a)); a hand-made profile's dips
found by inspection; on the case study's time-optimal plan, the frozen-
coefficient path dynamics in closed form (a held speed needs exactly the
resistances, a(s) v^2 + m g z'), the plan's own time law (the filled plan's
s_n(t) reproduces its sigma at its grid times), the budget's bound on the
added time and the force limits [-U2, U1].
"""

import dataclasses

import numpy as np
import pytest
from test_st_planner import make_planner

from pfs_drake.build import plan_offline
from pfs_drake.control.laws import PfsGains
from pfs_drake.control.st_controller import StPlannerController
from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.control.st_planner.dips import (
    dips,
    fill,
    filled,
    filled_plan,
    profile_time,
)
from pfs_drake.offline.band import SigmaSteps
from pfs_drake.scenario import load_scenario
from pfs_drake.sim.metrics import sign_changes

CASE = "diagrams/scenarios/kyriakopoulos1993.yaml"


def test_profile_time_closed_forms():
    h = np.full(10, 0.5)  # 5 m
    assert profile_time(h, np.full(11, 4.0)) == pytest.approx(5.0 / 2.0, rel=1e-12)
    # sigma = 2 a s from rest: T = sqrt(2 L / a) (exact: constant acceleration).
    s = np.linspace(0.0, 5.0, 11)
    assert profile_time(h, 2 * 0.8 * s) == pytest.approx(np.sqrt(2 * 5.0 / 0.8))


def test_dips_and_fill_on_a_hand_made_profile():
    v = np.array([0.0, 1.0, 2.0, 3.0, 2.0, 1.5, 1.5, 2.5, 3.0, 2.0, 0.0])
    sigma = v**2
    # One dip: the plateau at 1.5 m/s from point 5; the profile last was at
    # or below 1.5 m/s at point 1 (1.0 m/s). The final braking is no dip.
    assert dips(sigma) == [(1, 5)]
    np.testing.assert_array_equal(
        np.sqrt(fill(sigma, 1, 5)), [0.0, 1.0, 1.5, 1.5, 1.5, 1.5, 1.5, 2.5, 3, 2, 0]
    )
    h = np.full(10, 1.0)
    extra = profile_time(h, fill(sigma, 1, 5)) / profile_time(h, sigma) - 1
    assert extra > 0
    # The budget: just below the dip's cost nothing is filled, just above it is.
    np.testing.assert_array_equal(filled(h, sigma, 0.99 * extra), sigma)
    np.testing.assert_array_equal(filled(h, sigma, 1.01 * extra), fill(sigma, 1, 5))
    np.testing.assert_array_equal(filled(h, sigma, 0.0), sigma)


@pytest.fixture(scope="module")
def case_plan():
    return plan_offline(load_scenario(CASE))


@pytest.mark.parametrize("budget", [0.01, 0.05, np.inf])
def test_filled_plan_of_the_case_study(case_plan, budget):
    plan = case_plan.optimal
    n0 = len(dips(plan.v_grid**2))
    assert n0 >= 2  # the case study's turns
    new = filled_plan(plan, budget)
    sigma0, sigma = plan.v_grid**2, new.v_grid**2
    assert np.all(sigma <= sigma0 + 1e-12)  # below the plan: inside the band
    assert plan.final_time <= new.final_time <= (1 + budget) * plan.final_time + 1e-9
    assert new.time_optimal_time == new.final_time
    assert len(dips(sigma)) < n0
    if budget == np.inf:
        assert dips(sigma) == []
    # Its own time law: s_n at its grid times is the grid, v_n the speeds.
    np.testing.assert_allclose(new.s_n(new.t_grid), plan.profile.s, atol=1e-9)
    np.testing.assert_allclose(new.v_n(new.t_grid[1:-1]), new.v_grid[1:-1], atol=1e-9)
    # Held speed (sigma constant on an interval): the force is the
    # resistances in closed form, a(s) sigma + m g z' (frozen coefficients).
    steps = SigmaSteps(plan.profile)
    held = np.flatnonzero(np.abs(np.diff(sigma)) < 1e-12 * np.maximum(sigma[1:], 1))
    held = held[(sigma[held] > 0) & (np.abs(np.diff(sigma0))[held] > 1e-9)]
    assert len(held)
    u_closed = steps.a_bar[held] * sigma[held] + steps.gz_bar[held]
    np.testing.assert_allclose(new.interval_force[held], u_closed, rtol=1e-9, atol=1e-9)
    p = plan.profile
    assert np.all(new.interval_force >= -p.U2 - 1e-6)
    assert np.all(new.interval_force <= p.U1 + 1e-6)
    assert sign_changes(new.interval_force) < sign_changes(plan.interval_force)


def test_planner_and_controller_track_the_filled_plan(case_plan):
    case = case_plan
    params = StPlannerParams(horizon=5.0, dt_plan=0.1, ds=0.1, dv=0.2)
    # The case study's plan (with dips) in the planner: filled, and the
    # controller starts on it (re-timed), not on the nominal input.
    planner = make_planner(case, dataclasses.replace(params, dip_budget=0.05))
    assert planner.optimal.final_time > case.optimal.final_time
    assert planner.nominal is case.nominal
    # The band capped at the filled plan's held speeds, unchanged elsewhere.
    held = planner.optimal.v_grid < case.optimal.v_grid - 1e-6
    assert np.any(held)
    v_cap, v_band = planner.band.v_max, case.band.v_max
    np.testing.assert_array_equal(v_cap[~held], v_band[~held])
    np.testing.assert_array_equal(
        v_cap[held], np.minimum(v_band[held], planner.optimal.v_grid[held])
    )
    assert np.all(planner.optimal.v_grid <= v_cap + 1e-12)  # the plan fits
    t_opt, t_nom = planner.optimal.final_time, case.nominal.final_time
    assert planner.initial_retiming() == (0.0, 0.0, min(1.0, t_opt / t_nom))
    dut = StPlannerController(planner, PfsGains(K_p=80.0, K_v=20.0), 1, 0.01)
    x = dut.CreateDefaultContext().get_discrete_state(dut._xd).get_value()
    assert x[dut._o_book + 7] == 1.0
    t = 1.0
    s_ref, v_ref, _ = dut._reference(x, t, [np.nan, np.nan, np.nan])
    k = min(1.0, t_opt / t_nom)
    assert s_ref == pytest.approx(float(planner.optimal.s_n(k * t)), abs=1e-12)
    assert v_ref == pytest.approx(k * float(planner.optimal.v_n(k * t)), abs=1e-12)
    # Off: the time-optimal plan, the nominal input tracked as given.
    plain = make_planner(case, params)
    assert plain.optimal is case.optimal and plain.band is case.band
    dut0 = StPlannerController(plain, PfsGains(K_p=80.0, K_v=20.0), 1, 0.01)
    x0 = dut0.CreateDefaultContext().get_discrete_state(dut0._xd).get_value()
    assert x0[dut0._o_book + 7] == 0.0


def test_bad_dip_budget_names_the_field():
    with pytest.raises(ValueError, match="dip_budget"):
        StPlannerParams(dip_budget=-0.5)


def test_fill_with_a_margin_holds_below_the_dip_and_leaves_at_full_thrust():
    v = np.array([0.0, 1.0, 2.0, 3.0, 2.0, 1.5, 1.5, 2.5, 3.0, 2.0, 0.0])
    sigma = v**2
    # Full thrust adds 1.2 m^2/s^2 per interval (gain 1: no drag).
    forward = (np.ones(10), np.full(10, 1.2))
    out = fill(sigma, 1, 5, 0.5, forward)
    # Held at 1.0 m/s (1.5 - 0.5) from point 1 (the last at or below it) to
    # point 5, then sigma + 1.2 per interval (2.2, 3.4, 4.6 below the plan's
    # 2.25, 6.25, 9) until that would exceed the plan (5.8 > 4 at point 9).
    np.testing.assert_allclose(out[:6], [0.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(out[6:9], [2.2, 3.4, 4.6])
    np.testing.assert_array_equal(out[9:], sigma[9:])
    assert np.all(out <= sigma + 1e-12)
