"""Tests for riding a nominal's slack at a capped speed (`st_planner.retime:
cruise`, pfs_drake.control.st_planner.cruise, issue 23).

Oracles: the time-optimal plan's own forward pass (an infinite cap is that
plan, to the last bit: the same operations on the same numbers); closed
forms of a held speed (an interval at the cap takes h / v_c, and its force is
the resistances a(s) v_c^2 + m g z'); a second root finder (scipy's brentq on
the remaining time) for the cap's bisection; the final arc's closed form
sqrt(v_end^2 + 2 a_b (s_f - s)) for the capped plan's stop; the force limits
[-U2, U1].
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq
from test_st_planner import make_planner

from pfs_drake.build import plan_offline
from pfs_drake.control.laws import PfsGains
from pfs_drake.control.st_controller import FinalArc, StPlannerController
from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.control.st_planner.cruise import (
    CruisePlans,
    capped_sigma,
    final_arc_sigma,
)
from pfs_drake.offline.band import SigmaSteps
from pfs_drake.scenario import load_scenario
from pfs_drake.sim.metrics import sign_changes

CASE = "diagrams/scenarios/kyriakopoulos1993.yaml"
PARAMS = StPlannerParams(horizon=5.0, dt_plan=0.1, ds=0.1, dv=0.2)


@pytest.fixture(scope="module")
def case_plan():
    return plan_offline(load_scenario(CASE))


def test_an_infinite_cap_is_the_time_optimal_plan(case_plan):
    plan = case_plan.optimal
    # The same forward pass on the same numbers; the plan keeps v = sqrt(sigma),
    # whose square is sigma to a few ulps (2e-16 relative).
    np.testing.assert_allclose(capped_sigma(plan, 1e6), plan.v_grid**2, rtol=1e-14)
    with pytest.raises(ValueError, match="cap"):
        capped_sigma(plan, 0.0)


def test_a_capped_plan_holds_the_cap_inside_the_band(case_plan):
    plan = case_plan.optimal
    cruise = CruisePlans(plan, 0.8)
    cap = 0.6 * cruise.v_top
    new = cruise.plan_for(cap)
    sigma = new.v_grid**2
    final = final_arc_sigma(plan.band, 0.8)
    # Inside the band, under the cap and under the final arc (rounding of
    # the squares: 1e-12).
    assert np.all(sigma <= plan.v_grid**2 + 1e-12)
    assert np.all(sigma <= cap**2 + 1e-12)
    assert np.all(sigma <= final + 1e-12)
    # The final arc in closed form: a_b = 0.8 x the band's last interval's
    # deceleration.
    s, vb = plan.band.s, plan.band.v_max
    a_band = (vb[-2] ** 2 - vb[-1] ** 2) / (2 * (s[-1] - s[-2]))
    np.testing.assert_allclose(
        final, vb[-1] ** 2 + 2 * 0.8 * a_band * (s[-1] - s), rtol=1e-12
    )
    # Held at the cap: each interval takes h / v_c, its force the resistances.
    steps = SigmaSteps(plan.profile)
    held = np.flatnonzero(
        (np.abs(sigma[:-1] - cap**2) < 1e-9) & (np.abs(sigma[1:] - cap**2) < 1e-9)
    )
    assert len(held) > 10
    np.testing.assert_allclose(
        np.diff(new.t_grid)[held], steps.h[held] / cap, rtol=1e-9
    )
    u_closed = steps.a_bar[held] * cap**2 + steps.gz_bar[held]
    np.testing.assert_allclose(new.interval_force[held], u_closed, rtol=1e-9, atol=1e-9)
    p = plan.profile
    assert np.all(new.interval_force >= -p.U2 - 1e-6)
    assert np.all(new.interval_force <= p.U1 + 1e-6)
    # The dips above the cap are gone: fewer sign changes of the plan's input.
    assert sign_changes(new.interval_force) < sign_changes(plan.interval_force)
    assert cruise.plan_for(cap) is new  # kept
    assert cruise.plan_for(math.inf) is plan


def test_the_capped_plans_kept_are_bounded_and_recomputed_the_same(case_plan):
    """A long run bisects a new cap at every replan: the cache keeps the
    latest `_PLANS_KEPT`, and a plan computed again after eviction is the
    same (a pure function of its cap: the same floats)."""
    from pfs_drake.control.st_planner.cruise import _PLANS_KEPT

    cruise = CruisePlans(case_plan.optimal, 0.8)
    caps = np.linspace(0.3, 0.9, 3 * _PLANS_KEPT) * cruise.v_top
    first = cruise.plan_for(float(caps[0]))
    for cap in caps[1:]:
        cruise.plan_for(float(cap))
    assert len(cruise._plans) == _PLANS_KEPT
    again = cruise.plan_for(float(caps[0]))
    assert again is not first
    np.testing.assert_array_equal(again.t_grid, first.t_grid)
    np.testing.assert_array_equal(again.v_grid, first.v_grid)


@pytest.mark.parametrize("s0, spare", [(0.0, 1.5), (5.0, 0.4), (9.0, 0.3)])
def test_the_lowest_cap_that_arrives_in_time(case_plan, s0, spare):
    plan = case_plan.optimal
    cruise = CruisePlans(plan, 0.8)
    own = float(plan.final_time - plan.t_of_s(s0))
    target = own * (1.0 + spare)

    def remaining(cap):
        p = cruise.plan_for(cap)
        return float(p.final_time - p.t_of_s(s0))

    cap = cruise.cap_for(s0, target)
    assert np.isfinite(cap) and 0 < cap < cruise.v_top
    # Arrives in time, to the bisection's resolution (1e-6 s).
    assert remaining(cap) <= target + 1e-6
    assert remaining(cap) == pytest.approx(target, abs=1e-6)
    # A second root finder on the same function agrees.
    root = brentq(
        lambda c: remaining(c) - target, 1e-3, cruise.v_top - 1e-9, xtol=1e-12
    )
    assert cap == pytest.approx(root, abs=1e-6)
    # Lower caps are late: the cap is the lowest.
    assert remaining(0.999 * cap) > target


def test_no_cap_where_the_plan_itself_is_late(case_plan):
    plan = case_plan.optimal
    cruise = CruisePlans(plan, 0.8)
    own = float(plan.final_time - plan.t_of_s(3.0))
    assert cruise.cap_for(3.0, own) == math.inf
    assert cruise.cap_for(3.0, 0.5 * own) == math.inf
    # Nor where only the band's own stop is in time: even uncapped, the
    # final arc's stop (0.8 of the band's deceleration) takes longer.
    own9 = float(plan.final_time - plan.t_of_s(9.0))
    slowest = CruisePlans(plan, 0.8).plan_for(0.999999 * cruise.v_top)
    stop = float(slowest.final_time - slowest.t_of_s(9.0))
    assert stop > 1.01 * own9
    assert cruise.cap_for(9.0, 0.5 * (own9 + stop)) == math.inf


def test_the_planner_re_times_onto_the_capped_plan(case_plan):
    case = case_plan
    t_nom, t_opt = case.nominal.final_time, case.optimal.final_time
    assert t_nom > 1.2 * t_opt  # the case study has slack
    warp = make_planner(case, PARAMS)
    # warp (the default): the rule before, a 3-tuple.
    assert warp.cruise is None
    assert warp.initial_retiming() == (0.0, 0.0, min(1.0, t_opt / t_nom))
    planner = make_planner(case, dataclasses.replace(PARAMS, retime="cruise"))
    t0, sigma0, k, cap = planner.initial_retiming()
    assert (t0, sigma0) == (0.0, 0.0) and 0 < cap < planner.cruise.v_top
    assert k == pytest.approx(1.0, abs=1e-6)
    retiming = (t0, sigma0, k, cap)
    # Arrives at the nominal's final time, never above the cap.
    times = np.linspace(0.0, t_nom, 400)
    s, v, _ = planner.reference_at(retiming, times)
    assert s[-1] == pytest.approx(case.path.length, abs=1e-6)
    assert v[-1] == pytest.approx(0.0, abs=1e-6)
    assert np.max(v) <= cap + 1e-9
    # A late robot (less time left than the time-optimal remainder): no
    # cap, the time-optimal remainder at k = 1, as warp re-times it.
    late = planner.retiming_from(t_nom - 1.0, 5.0)
    assert late[3] == math.inf
    assert late[:3] == warp.retiming_from(t_nom - 1.0, 5.0)
    # The controller starts on the capped plan, not on the nominal input.
    dut = StPlannerController(planner, PfsGains(K_p=80.0, K_v=20.0), 1, 0.01)
    x = dut.CreateDefaultContext().get_discrete_state(dut._xd).get_value()
    assert x[dut._o_book + 7] == 1.0
    assert x[dut._o_cap] == cap
    s_ref, v_ref, _ = dut._reference(x, 2.0, [np.nan, np.nan, np.nan])
    s_p, v_p, _ = planner.reference_at(retiming, 2.0)
    assert (s_ref, v_ref) == (float(s_p), float(v_p))
    dut0 = StPlannerController(warp, PfsGains(K_p=80.0, K_v=20.0), 1, 0.01)
    x0 = dut0.CreateDefaultContext().get_discrete_state(dut0._xd).get_value()
    assert x0[dut0._o_book + 7] == 0.0 and x0[dut0._o_cap] == math.inf


def test_a_reference_on_the_arc_up_to_rounding_is_finishing(case_plan):
    arc = FinalArc(case_plan.band, 0.8, 0.05, "braking")
    s = arc.s_f - 1.0
    v = arc.speed(s)
    # Rounding of the plans' speeds where they brake along the arc: ~1e-14.
    assert arc.finishing(s, v - 1e-14)
    assert not arc.finishing(s, v - 1e-6)


def test_bad_retime_names_the_field():
    with pytest.raises(ValueError, match="st_planner.retime"):
        StPlannerParams(retime="stretch")
