"""Tests for the s-t planner's plan stitching (`st_planner.stitch_da`,
pfs_drake.control.st_planner.sticky.shifted_profile / stitch_agrees and
`StPlanner._stitched`, issue 23) and the committed side's memory
(`st_planner.side_memory`, `StPlannerController._committed`).

Oracles: the previous plan's own knots (a stitched plan is its remainder,
element for element: the stitch copies arrays, no arithmetic on the knots
it keeps, so exact equality is the contract); the unstitched replan's own
first-segment difference from that remainder (stitched just above it,
refused just below); the closed-form polygon distance of the true obstacle
motion along the plan (`true_min_distance`, not the planner's grid).
"""

import dataclasses

import numpy as np
import pytest
from test_st_planner import (
    PARAMS,
    crossing,
    make_planner,
    plan_for,
    straight,  # noqa: F401  (the module-scoped fixture)
    true_min_distance,
)
from test_st_sticky import _meeting, _run

from pfs_drake.control.laws import PfsGains
from pfs_drake.control.st_controller import StPlannerController
from pfs_drake.control.st_planner import (
    NONE,
    PASS,
    PLAN_DP,
    PLAN_QP,
    YIELD,
    StPlannerParams,
)
from pfs_drake.control.st_planner.sticky import shifted_profile, stitch_agrees

DT = PARAMS.dt_plan


def test_shifted_profile_is_the_remainder_then_the_last_speed():
    s = np.array([0.0, 1.0, 2.5, 4.0])
    v = np.array([1.0, 2.0, 1.5, 1.0])
    a = np.array([0.5, -0.2, -0.4, 0.0])
    s2, v2, a2 = shifted_profile(s, v, a, 2, 0.5, 10.0)
    np.testing.assert_array_equal(s2, [2.5, 4.0, 4.5, 5.0])
    np.testing.assert_array_equal(v2, [1.5, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(a2, [-0.4, 0.0, 0.0, 0.0])
    # Capped at the path's end.
    s3, _, _ = shifted_profile(s, v, a, 2, 0.5, 4.2)
    np.testing.assert_array_equal(s3, [2.5, 4.0, 4.2, 4.2])


def test_stitch_agrees_on_the_first_segment_only():
    a_old = np.array([0.10, 0.12, 0.14, 1.0])
    a_new = np.array([0.10, 0.15, 0.11, -1.0])  # differs by 0.03 on knots 0..2
    assert stitch_agrees(a_new, a_old, 2, 0.0301)
    assert not stitch_agrees(a_new, a_old, 2, 0.0299)
    assert not stitch_agrees(a_new, a_old, 3, 0.0301)  # knot 3 is beyond it
    assert not stitch_agrees(a_old, a_old, 2, 0.0)  # 0: off


def _previous(plan):
    return (
        plan.t0,
        plan.status,
        plan.s,
        plan.v,
        plan.a,
        plan.jerk_form,
        plan.cost,
        plan.made_at,
    )


def _replan(offline, first, motions, stitch_da, t=DT):
    """Replan at t on the first plan's remainder, by a fresh planner (no
    memo of the first plan's DP: the keep rule `_kept` does not apply)."""
    planner = make_planner(
        offline, dataclasses.replace(PARAMS, stitch_da=stitch_da), len(motions)
    )
    m = int(round(t / DT))
    return planner, plan_for(
        planner,
        motions,
        t,
        float(first.s[m]),
        float(first.v[m]),
        float(first.a[m]),
        previous=_previous(first),
    )


@pytest.fixture(scope="module")
def yielding(straight):  # noqa: F811
    """A first plan yielding to a box crossing at x = 3.2 m at 1 s (only
    yielding avoids it: test_st_planner), from 2 m at 1 m/s."""
    _, offline = straight
    obstacle = crossing(3.2, 1.0)
    first = plan_for(make_planner(offline), [obstacle], 0.0, 2.0, 1.0)
    assert first.status in (PLAN_QP, PLAN_DP)
    return offline, obstacle, first


def test_a_stitched_plan_is_the_previous_remainder(yielding):
    offline, obstacle, first = yielding
    _, free = _replan(offline, first, [obstacle], 0.0)
    assert free.qp_result != "stitched"
    s_old, v_old, a_old = shifted_profile(
        first.s, first.v, first.a, 1, DT, offline.path.length
    )
    sub = PARAMS.dp_substeps
    d = float(np.max(np.abs(free.a[: sub + 1] - a_old[: sub + 1])))
    # The replan moved (the horizon's new end); the stitch hides exactly that.
    assert d > 1e-6
    _, kept = _replan(offline, first, [obstacle], 1.01 * d)
    assert kept.qp_result == "stitched"
    assert kept.status == first.status and kept.made_at == first.made_at
    assert kept.jerk_form == first.jerk_form
    np.testing.assert_array_equal(kept.s, s_old)
    np.testing.assert_array_equal(kept.v, v_old)
    np.testing.assert_array_equal(kept.a, a_old)
    np.testing.assert_array_equal(kept.s[:-1], first.s[1:])
    assert kept.decisions.tolist() == free.decisions.tolist()
    assert true_min_distance(offline, kept, [obstacle]) > 0.0
    # Just below the difference: the new plan, unchanged by the option.
    _, fresh = _replan(offline, first, [obstacle], 0.99 * d)
    assert fresh.qp_result != "stitched"
    np.testing.assert_array_equal(fresh.s, free.s)


def test_the_stitch_is_refused_where_the_old_plan_collides(yielding):
    offline, obstacle, first = yielding
    # A second box the new prediction puts on the first plan's remainder:
    # centred on the path where the first plan is at 3 s, then (braking
    # from 1 m/s stops within 0.5 m: the robot can still wait for it).
    k = int(round(3.0 / DT))
    other = crossing(float(first.s[k]), 3.0)
    planner, plan = _replan(offline, first, [obstacle, other], 100.0)
    s_old, _, _ = shifted_profile(first.s, first.v, first.a, 1, DT, offline.path.length)
    union = planner.occupancy(
        [m.state_at(DT) for m in (obstacle, other)], [np.eye(8) * 1e-12] * 2
    )
    assert planner.profile_blocked(union[0] | union[1], s_old)
    assert plan.qp_result != "stitched"
    assert plan.status in (PLAN_QP, PLAN_DP)
    assert true_min_distance(offline, plan, [obstacle, other]) > 0.0


def test_no_stitch_from_a_plan_older_than_half_the_horizon(yielding):
    offline, obstacle, first = yielding
    t = 0.5 * PARAMS.horizon + DT
    old = dataclasses.replace(first, made_at=first.t0 - t + DT)
    planner = make_planner(offline, dataclasses.replace(PARAMS, stitch_da=100.0))
    plan = plan_for(
        planner,
        [obstacle],
        DT,
        float(first.s[1]),
        float(first.v[1]),
        float(first.a[1]),
        previous=_previous(old),
    )
    assert plan.qp_result != "stitched"


def test_bad_stitch_da_names_the_field():
    with pytest.raises(ValueError, match="stitch_da"):
        StPlannerParams(stitch_da=-0.1)


# ------------------------------------------------------------ side memory
@pytest.mark.parametrize(
    "memory, age, expect", [(1.0, 0.5, PASS), (1.0, 1.5, NONE), (0.0, 0.5, NONE)]
)
def test_committed_side_is_remembered_through_replans_without_one(
    straight,  # noqa: F811
    memory,
    age,
    expect,
):
    _, offline = straight
    params = dataclasses.replace(PARAMS, side_memory=memory)
    dut = StPlannerController(
        make_planner(offline, params), PfsGains(K_p=80.0, K_v=20.0), 1, 0.01
    )
    x = dut.CreateDefaultContext().get_discrete_state(dut._xd).get_value().copy()
    t = 3.0
    x[dut._o_info + 4] = NONE  # the last replan: no side for the obstacle
    x[dut._o_memory], x[dut._o_memory + 1] = PASS, t - age
    assert dut._committed(x, t).tolist() == [expect]
    # A side of the last replan is the committed one, whatever the memory.
    x[dut._o_info + 4] = YIELD
    assert dut._committed(x, t).tolist() == [YIELD]


def test_the_side_memory_records_each_replans_side(straight):  # noqa: F811
    _, offline = straight
    params = dataclasses.replace(PARAMS, side_memory=1.0)
    dut = StPlannerController(
        make_planner(offline, params), PfsGains(K_p=80.0, K_v=20.0), 1, 0.01
    )
    states = _run(dut, offline, _meeting(offline), 31)
    for x in states:
        decision = x[dut._o_info + 4]
        replan_t = x[dut._o_book]
        if decision != NONE:
            assert x[dut._o_memory] == decision
            assert x[dut._o_memory + 1] == replan_t
    assert any(x[dut._o_info + 4] != NONE for x in states)
