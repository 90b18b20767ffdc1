"""Tests for the s-t planner's sticky decisions (pfs_drake.control.st_planner.sticky,
issue 23 item 3): the side timers, the pass commitment, the fail-safe stop
profile, the stitching, the jerk limit and the drive hysteresis.

Oracles: the timers' stated delays on a hand-made sequence of replans; the
closed-form stopping distance v^2 / (2 a_brake) with a_brake = U2 / m on a
straight flat path; the project's closed-form polygon distance on the true
obstacle motion along the fail-safe (not the planner's own grid); the
tracked profile's state at the replan time (`evaluate_profile`); finite
differences of the applied reference's acceleration; the closed-form input
M a + a(s) v^2 + m g z' of a robot exactly on a constant-acceleration plan,
and the closed-form time A / jerk_max of a jerk-limited step to A.
"""

import dataclasses
import math

import numpy as np
import pytest
from test_st_planner import (
    CASE,
    CLEARANCE,
    EXACT,
    PARAMS,
    crossing,
    make_planner,
    plan_for,
    straight,  # noqa: F401  (the module-scoped fixture)
    true_min_distance,
)

from pfs_drake.control.laws import PfsGains
from pfs_drake.control.st_controller import _A_REF, StPlannerController
from pfs_drake.control.st_planner import (
    NONE,
    PASS,
    PLAN_BRAKE,
    PLAN_FAILSAFE,
    YIELD,
    Plan,
    SideTimers,
    StPlannerParams,
    evaluate_profile,
)
from pfs_drake.control.st_planner.sticky import (
    REST_SPEED,
    drive_hysteresis,
    failsafe_profile,
    jerk_limited,
    must_pass,
    nearest_occupied_ahead,
    standstill,
    stitched_start,
    stopping_distance,
)
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.prediction.classifier import ALARM_SIZE


# ----------------------------------------------------------------- timers
@pytest.mark.parametrize(
    "committed, challenger, delay", [(PASS, YIELD, 0.3), (YIELD, PASS, 1.0)]
)
def test_a_side_switch_waits_for_its_delay(committed, challenger, delay):
    dut = SideTimers.fresh(1, yield_on_delay=0.3, pass_on_delay=1.0)
    times = np.round(np.arange(0.0, 2.0, 0.1), 10)
    held = [bool(dut.hold(t, [committed], [challenger])[0]) for t in times]
    # Held while the challenge is younger than the delay, free from then on.
    np.testing.assert_array_equal(held, times < delay - 1e-9)
    # A replan the committed side wins ends the challenge: it starts again.
    assert not dut.hold(2.0, [committed], [committed])[0]
    assert dut.challenger[0] == NONE and math.isnan(dut.since[0])
    assert dut.hold(2.1, [committed], [challenger])[0]
    assert dut.since[0] == 2.1
    # No committed side (a first decision), or no side: never held.
    assert not dut.hold(2.2, [NONE], [challenger])[0]
    assert not dut.hold(2.3, [committed], [NONE])[0]


def test_settle_ends_the_challenge_of_a_switched_side():
    dut = SideTimers(0.3, 1.0, [YIELD, PASS], [0.5, 0.7])
    dut.settle([PASS, YIELD], [YIELD, YIELD])
    assert dut.challenger.tolist() == [NONE, PASS]
    assert math.isnan(dut.since[0]) and dut.since[1] == 0.7


def test_planner_holds_the_committed_side_until_the_delay(straight):  # noqa: F811
    _, offline = straight
    planner = make_planner(offline)
    # Passing this box (crossing x = 4 m at 2 s) is the free choice; yielding
    # is feasible too.
    obstacle = crossing(4.0, 2.0)
    t = 3.0
    moved = ObstacleMotion(
        position=tuple(obstacle.pose_at(-t)[:2]), velocity=(0.0, 0.5)
    )  # the same situation at t
    free = plan_for(planner, [moved], t, 2.0, 1.0)
    assert free.decisions.tolist() == [PASS]
    for age, expect in ((0.95, YIELD), (1.05, PASS)):
        timers = SideTimers(0.3, 1.0, [PASS], [t - age])
        plan = plan_for(
            planner,
            [moved],
            t,
            2.0,
            1.0,
            previous_decisions=np.array([YIELD]),
            timers=timers,
        )
        assert plan.decisions.tolist() == [expect], age
        assert plan.held.tolist() == [expect == YIELD]
        assert true_min_distance(offline, plan, [moved]) > 0.0
    # Zero delays: the switch at once (the hold is what kept the side).
    plan = plan_for(
        planner,
        [moved],
        t,
        2.0,
        1.0,
        previous_decisions=np.array([YIELD]),
        timers=SideTimers.fresh(1, 0.0, 0.0),
    )
    assert plan.decisions.tolist() == [PASS]


# ------------------------------------------------------------ commitment
def test_stopping_distance_closed_form():
    assert stopping_distance(1.5, 1.0) == pytest.approx(1.125)
    assert stopping_distance(0.0, 1.0) == 0.0
    assert stopping_distance(1.0, 0.0) == math.inf
    assert must_pass(2.0, 1.5, 1.0, 3.1)  # stops at 3.125
    assert not must_pass(2.0, 1.5, 1.0, 3.15)


@pytest.mark.parametrize("dv", [-0.05, 0.05])
def test_passing_is_committed_once_stopping_is_impossible(straight, dv):  # noqa: F811
    _, offline = straight
    params = dataclasses.replace(PARAMS, yield_on_delay=0.0, pass_on_delay=0.0)
    planner = make_planner(offline, params)
    # A box standing across the path at x = 5 m.
    box = ObstacleMotion(position=(5.0, 0.0), velocity=(0.0, 0.0))
    occ = planner.occupancy([box.state_at(0.0)], [EXACT])[0]
    s0 = 2.0
    s_occ = nearest_occupied_ahead(occ, planner.s_grid, s0)
    # Closed form: on a straight flat path the braking limit is U2 / m.
    a_brake = offline.robot.U2 / offline.robot.mass
    v_edge = math.sqrt(2.0 * a_brake * (s_occ - s0))
    v0 = v_edge + dv
    timers = SideTimers.fresh(1, 0.0, 0.0)
    held = planner._holds(0.0, s0, v0, [occ], np.array([PASS]), [YIELD], timers)
    assert held.tolist() == [dv > 0]
    # Only a passed obstacle is committed.
    held = planner._holds(0.0, s0, v0, [occ], np.array([YIELD]), [PASS], timers)
    assert held.tolist() == [False]


# ------------------------------------------------------------- fail-safe
def _as_plan(t0, tau, s, v, a):
    return Plan(
        status=PLAN_FAILSAFE,
        t0=t0,
        tau=tau,
        s=s,
        v=v,
        a=a,
        jerk_form=False,
        decisions=np.zeros(1, int),
        cost=0.0,
        solve_ms=0.0,
        corridor_lo=None,
        corridor_hi=None,
    )


@pytest.mark.parametrize("s_c, t_c", [(3.2, 1.0), (4.0, 2.0), (6.0, 3.0)])
def test_failsafe_stops_out_of_the_occupancy(straight, s_c, t_c):  # noqa: F811
    _, offline = straight
    planner = make_planner(offline)
    obstacle = crossing(s_c, t_c)
    plan = plan_for(planner, [obstacle], 0.0, 2.0, 1.0)
    assert plan.failsafe is not None
    s, v, a = plan.failsafe
    assert len(s) == planner.N + 1
    # A stop profile: at rest by the horizon's end, never reversing, the
    # plan itself up to its branch.
    assert v[-1] == 0.0 and np.all(np.diff(s) >= -1e-12) and np.all(v >= 0)
    branch = int(np.argmax(~np.isclose(s, plan.s)))
    assert branch >= 1
    np.testing.assert_allclose(s[:branch], plan.s[:branch])
    # Braking after the branch at the limit U2 / m (straight flat path).
    moving = v[branch:-1] > 0
    np.testing.assert_allclose(
        a[branch:-1][moving], -offline.robot.U2 / offline.robot.mass
    )
    # Out of the true obstacle's way (closed-form distance, not the grid).
    fs_plan = _as_plan(0.0, plan.tau, s, v, a)
    assert true_min_distance(offline, fs_plan, [obstacle]) > 0.0


def test_failsafe_takes_the_latest_clear_branch(straight):  # noqa: F811
    _, offline = straight
    planner = make_planner(offline)
    # A plan at 1 m/s from s = 2 m; the cells 5 m <= s <= 8 m occupied from
    # 4.5 s on. Braking at 1 m/s^2 (closed form: 0.5 m to stop in 1 s) from
    # a branch at s_k stops at s_k + 0.5, so a branch is clear when it has
    # stopped short of 5 m by then: s_k < 4.5 m, or when it stops beyond
    # 8 m (not within this horizon).
    tau = planner.tau
    s, v, a = 2.0 + tau, np.ones_like(tau), np.zeros_like(tau)
    occ = np.zeros((len(tau), len(planner.s_grid)), bool)
    occ[
        np.ix_(tau >= 4.5 - 1e-9, (planner.s_grid >= 5.0) & (planner.s_grid <= 8.0))
    ] = True

    def brake(s_k, v_k, n):
        h = np.arange(n + 1) * planner.params.dt_plan
        t_stop = v_k / 1.0
        hs = np.minimum(h, t_stop)
        return (
            s_k + v_k * hs - 0.5 * hs**2,
            np.maximum(v_k - h, 0.0),
            np.where(h < t_stop, -1.0, 0.0),
        )

    step = 5
    dut = failsafe_profile(s, v, a, brake, occ, planner.profile_blocked, step)
    assert dut is not None
    s_fs, v_fs, _ = dut
    assert not planner.profile_blocked(occ, s_fs)
    branch = int(np.argmax(~np.isclose(s_fs, s)))
    assert s[branch - 1] + 0.5 < 5.0
    # The next later branch tried is blocked (the latest clear one was taken).
    later = branch - 1 + step
    s_b, _, _ = brake(s[later], v[later], len(tau) - 1 - later)
    assert planner.profile_blocked(occ, np.concatenate([s[:later], s_b]))


def test_last_failsafe_is_used_where_it_still_fits(straight):  # noqa: F811
    _, offline = straight
    planner = make_planner(offline)
    obstacle = crossing(6.0, 3.0)
    plan = plan_for(planner, [obstacle], 0.0, 2.0, 1.0)
    s, v, a = plan.failsafe
    occ = planner.occupancy_levels([obstacle.state_at(0.3)], [EXACT], s_min=0.0)
    hard, contact = occ[1][0], occ[2][0]
    s_at, v_at, _ = evaluate_profile(plan.tau, s, v, a, False, 0.3)
    dut = planner._failsafe_now(0.3, s_at, v_at, (0.0, s, v, a), hard, contact)
    assert dut is not None
    # The same stop shifted by 0.3 s.
    np.testing.assert_allclose(dut[0][0], s_at)
    np.testing.assert_allclose(dut[0][-1], s[-1])
    # A robot that has left it (0.5 m behind) does not take it.
    assert (
        planner._failsafe_now(0.3, s_at - 0.5, v_at, (0.0, s, v, a), hard, contact)
        is None
    )
    # Nor one whose stop the obstacle now sweeps (a box standing on it).
    standing = ObstacleMotion(position=(float(s[-1]), 0.0), velocity=(0.0, 0.0))
    occ = planner.occupancy_levels([standing.state_at(0.3)], [EXACT])
    assert (
        planner._failsafe_now(0.3, s_at, v_at, (0.0, s, v, a), occ[1][0], occ[2][0])
        is None
    )


# -------------------------------------------------- stitching, jerk limit
def test_stitched_start():
    assert stitched_start(1.0, 0.5, 1.05, 0.6, 0.1, 0.2) == (1.05, 0.6, True)
    assert stitched_start(1.0, 0.5, 1.15, 0.6, 0.1, 0.2) == (1.0, 0.5, False)
    assert stitched_start(1.0, 0.5, 1.05, 0.75, 0.1, 0.2) == (1.0, 0.5, False)
    assert stitched_start(1.0, 0.5, 1.05, 0.6, 0.0, 0.2) == (1.0, 0.5, False)


def test_jerk_limited():
    assert jerk_limited(0.0, 2.0, 10.0, 0.01) == pytest.approx(0.1)
    assert jerk_limited(0.0, -2.0, 10.0, 0.01) == pytest.approx(-0.1)
    assert jerk_limited(0.0, 0.05, 10.0, 0.01) == 0.05
    assert jerk_limited(0.0, 2.0, 0.0, 0.01) == 2.0


@pytest.mark.parametrize(
    "target, jerk_max, dt", [(2.0, 10.0, 0.01), (-1.0, 10.0, 0.01), (0.7, 3.0, 0.02)]
)
def test_jerk_limited_step_reaches_its_target_in_the_closed_form_time(
    target, jerk_max, dt
):
    a, ticks = 0.0, 0
    # 1e-12: the sum of the steps jerk_max dt in floating point lands within
    # rounding of an exact multiple, not on it.
    while abs(a - target) > 1e-12:
        a = jerk_limited(a, target, jerk_max, dt)
        ticks += 1
        # Never past the target, each step at most jerk_max dt.
        assert abs(a) <= abs(target)
    # |A| / jerk_max seconds, rounded up to whole periods (1e-9: the ratio
    # of floats that are exact multiples).
    assert ticks == math.ceil(abs(target) / (jerk_max * dt) - 1e-9)


def test_drive_hysteresis():
    # Braking is applied at once and remembered.
    assert drive_hysteresis(-0.5, False, 10.0) == (-0.5, True)
    assert drive_hysteresis(-30.0, True, 10.0) == (-30.0, True)
    # After braking, a driving input below the threshold coasts.
    assert drive_hysteresis(9.99, True, 10.0) == (0.0, True)
    assert drive_hysteresis(0.0, True, 10.0) == (0.0, True)
    # At the threshold, or without a braking history, it is applied.
    assert drive_hysteresis(10.0, True, 10.0) == (10.0, False)
    assert drive_hysteresis(3.0, False, 10.0) == (3.0, False)
    # Off (threshold 0): the input as it is.
    assert drive_hysteresis(0.2, True, 0.0) == (0.2, False)


def _on_plan(dut, a_p, braking, t=0.05, s0=2.0, v0=1.0):
    """A state tracking a QP plan of constant acceleration a_p [m/s^2] from
    (s0, v0) at t0 = 0 (no replan due at t), the robot exactly on it at t,
    the drive hysteresis' flag `braking`: (state, s, v)."""
    x = dut.CreateDefaultContext().get_discrete_state(dut._xd).get_value().copy()
    n, o, ob = dut._n_k, dut._o_prof, dut._o_book
    tau = dut.planner.tau
    x[o : o + n] = s0 + v0 * tau + 0.5 * a_p * tau**2
    x[o + n : o + 2 * n] = v0 + a_p * tau
    x[o + 2 * n : o + 3 * n] = a_p
    x[ob], x[ob + 2], x[ob + 3] = 0.0, 0.0, 0.0  # replanned at 0, not jerk form
    x[dut._o_info] = 1.0  # QP
    x[_A_REF] = a_p  # the jerk limit passes a_p
    x[dut._o_braking] = 1.0 if braking else 0.0
    return x, s0 + v0 * t + 0.5 * a_p * t * t, v0 + a_p * t


@pytest.mark.parametrize("a_p", [0.5, 0.02, -0.3])
@pytest.mark.parametrize("drive_on_force", [0.0, 5.0])
def test_on_a_constant_acceleration_plan_u_is_its_force(
    straight,  # noqa: F811
    a_p,
    drive_on_force,
):
    _, offline = straight
    params = dataclasses.replace(PARAMS, drive_on_force=drive_on_force)
    dut = _controller(offline, params)
    for braking in (False, True):
        x, s, v = _on_plan(dut, a_p, braking)
        M, a, gz = (float(c) for c in path_coefficients(offline.path, offline.robot, s))
        nom = [0.0, 0.0, 0.0]

        def estimates():
            raise AssertionError("no replan is due")

        out = dut.compute(0.05, [s, v], nom, np.zeros(ALARM_SIZE), estimates, x)
        # The law's feedback is 0 on the plan: u = M a + a(s) v^2 + m g z'
        # (the law's a v v_n with v_n = v) up to the rounding of s(t), v(t).
        force = M * a_p + a * v * v + gz
        coasts = braking and drive_on_force > 0 and 0 <= force < drive_on_force
        expect = 0.0 if coasts else force
        assert out[0] == pytest.approx(expect, abs=1e-9), (braking, force)
        assert out[dut._o_braking] == (
            float(force < 0 or coasts) if drive_on_force > 0 else braking
        )


def test_standstill():
    def brake(s0, v0):
        return np.full(3, s0), np.zeros(3), np.zeros(3)

    plan = np.array([1.0, 1.05, 1.1])
    free, wall = (lambda s: False), (lambda s: True)
    rest = standstill(plan, 1.0, 0.0, 0.2, brake, free)
    np.testing.assert_array_equal(rest[0], [1.0, 1.0, 1.0])
    # Moving, travelling at least the distance, resting blocked, or off.
    assert standstill(plan, 1.0, REST_SPEED, 0.2, brake, free) is None
    assert standstill(plan, 1.0, 0.0, 0.1, brake, free) is None
    assert standstill(plan, 1.0, 0.0, 0.2, brake, wall) is None
    assert standstill(plan, 1.0, 0.0, 0.0, brake, free) is None


def test_a_robot_at_rest_before_a_stop_stays_there(straight):  # noqa: F811
    _, offline = straight
    obstacle = ObstacleMotion(position=(6.0, 0.0), velocity=(0.0, 0.0))
    # Where the planner stops before the box, from 2 m at 1.5 m/s.
    s_stop = float(plan_for(make_planner(offline), [obstacle], 0.0, 2.0, 1.5).s[-1])
    s0 = s_stop - 0.1
    creep = plan_for(make_planner(offline), [obstacle], 0.0, s0, 0.0)
    assert 0.0 < creep.s[-1] - s0 < 0.2  # the plan inches on to its stop
    params = dataclasses.replace(PARAMS, depart_distance=0.2)
    held = plan_for(make_planner(offline, params), [obstacle], 0.0, s0, 0.0)
    assert held.status == creep.status
    # At rest from rest: s = s0, v = 0 at every knot (braking from v = 0).
    np.testing.assert_array_equal(held.s, np.full(len(held.s), s0))
    np.testing.assert_array_equal(held.v, np.zeros(len(held.v)))
    assert held.decisions.tolist() == [YIELD]
    assert true_min_distance(offline, held, [obstacle]) >= CLEARANCE - 1e-6
    # A plan that moves the robot on by more is followed.
    far = plan_for(make_planner(offline, params), [obstacle], 0.0, s0 - 1.0, 0.0)
    assert far.s[-1] - (s0 - 1.0) > 0.2


def _controller(offline, params):
    planner = make_planner(offline, params)
    return StPlannerController(planner, PfsGains(K_p=80.0, K_v=20.0), 1, 0.01)


def _meeting(offline):
    """A box reaching the path at 4 s where the nominal robot then is."""
    x_meet = float(offline.nominal.s_n(4.0))
    return ObstacleMotion(position=(x_meet, -2.0), velocity=(0.0, 0.5))


def _run(dut, offline, obstacle, ticks, offset=None):
    """Call `compute` tick by tick, the robot on the last tick's reference
    (plus `offset(k)` [m] along the path); returns the states."""
    x = dut.CreateDefaultContext().get_discrete_state(dut._xd).get_value().copy()
    nominal = offline.nominal
    cov = EXACT.ravel()
    status = np.zeros(7)
    status[0] = 1.0
    out = []
    for k in range(ticks):
        t = k * dut.period
        s, v = (x[8], x[9]) if k else (0.0, 0.0)
        if offset is not None:
            s += offset(k)
        nom = [float(nominal.s_n(t)), float(nominal.v_n(t)), float(nominal.vdot_n(t))]

        def estimates(t=t):
            return [(obstacle.state_at(t), cov, status)]

        x = dut.compute(t, [s, v], nom, np.zeros(ALARM_SIZE), estimates, x)
        out.append(x.copy())
    return out


# 0.07 m: within stitch_ds (0.1 m) but beyond the keep tolerance (_KEEP_DS,
# 0.05 m), so without stitching the replan would start at the measured s.
@pytest.mark.parametrize("by, stitched", [(0.07, True), (0.3, False)])
def test_replan_stitches_to_the_tracked_profile(straight, by, stitched):  # noqa: F811
    _, offline = straight
    dut = _controller(offline, PARAMS)
    states = _run(dut, offline, _meeting(offline), 11, lambda k: by * (k == 10))
    before, after = states[9], states[10]
    n, o, ob = dut._n_k, dut._o_prof, dut._o_book
    # Both replans planned (not the nominal): the profile is what is tracked.
    assert before[dut._o_info] != 0 and after[dut._o_info] != 0
    assert after[ob] == pytest.approx(0.1)
    # The tracked profile's state at the replan time (t = 0.1 s).
    s_ref, v_ref, _ = evaluate_profile(
        dut.planner.tau,
        before[o : o + n],
        before[o + n : o + 2 * n],
        before[o + 2 * n : o + 3 * n],
        before[ob + 3] > 0.5,
        0.1 - before[ob + 2],
    )
    s_measured = before[8] + by
    expect = s_ref if stitched else s_measured
    assert after[o] == pytest.approx(expect, abs=1e-9)
    assert abs(s_ref - s_measured) > 0.02  # the two starts differ


@pytest.mark.parametrize("jerk_max", [10.0, 0.0])
def test_applied_reference_respects_the_jerk_limit(straight, jerk_max):  # noqa: F811
    _, offline = straight
    dut = _controller(offline, dataclasses.replace(PARAMS, jerk_max=jerk_max))
    states = _run(dut, offline, _meeting(offline), 150)
    a = np.array([x[_A_REF] for x in states])
    status = np.array([x[dut._o_info] for x in states])
    # Finite differences of the applied reference's acceleration.
    jerk = np.abs(np.diff(np.concatenate([[0.0], a]))) / dut.period
    # Exempt: the nominal plan (0), braking (3) and the fail-safe (4).
    exempt = np.isin(status, (0, 3, 4))
    assert np.count_nonzero(~exempt) > 100
    if jerk_max > 0:
        # 1e-9: the clip is exact up to the rounding of a_prev +- jerk_max dt.
        assert np.all(jerk[~exempt] <= jerk_max * (1 + 1e-9))
    else:
        # Without the limit the reference's acceleration steps (able to fail).
        assert np.max(jerk[~exempt]) > 10.0


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("w_hold", 100.0, "st_planner.w_hold x horizon must be <= 250"),
        ("jerk_max", -1.0, "st_planner.jerk_max must be >= 0"),
        ("yield_on_delay", math.nan, "st_planner.yield_on_delay must be >= 0"),
        ("stitch_ds", -0.1, "st_planner.stitch_ds must be >= 0"),
    ],
)
def test_bad_sticky_options_name_the_field(field, value, message):
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        StPlannerParams(**{field: value})


def test_blocked_dp_takes_the_last_failsafe_before_braking(straight, monkeypatch):  # noqa: F811
    _, offline = straight
    planner = make_planner(offline)
    obstacle = crossing(6.0, 3.0)
    first = plan_for(planner, [obstacle], 0.0, 2.0, 1.0)
    s, v, a = first.failsafe
    s_at, v_at, _ = evaluate_profile(first.tau, s, v, a, False, 0.3)
    # The DP finding nothing (its cost at the blocked level), as on a grid
    # that cannot hold the fail-safe's exact braking.
    real = planner.dp_forward

    def blocked(*args, **kw):
        s_l, v_l, a_l, _ = real(*args, **kw)
        return s_l, v_l, a_l, 2.0e8

    monkeypatch.setattr(planner, "dp_forward", blocked)
    plan = plan_for(planner, [obstacle], 0.3, s_at, v_at, failsafe=(0.0, s, v, a))
    assert plan.status == PLAN_FAILSAFE
    np.testing.assert_allclose(plan.s[0], s_at)
    assert true_min_distance(offline, plan, [obstacle]) > 0.0
    # Its own fail-safe is itself.
    np.testing.assert_array_equal(plan.failsafe[0], plan.s)
    # Without one: plain braking.
    plan = plan_for(planner, [obstacle], 0.3, s_at, v_at)
    assert plan.status == PLAN_BRAKE


def test_drive_hysteresis_never_goes_below_the_floor():
    # The floor (the never-reverse input) holds a robot on an uphill where
    # coasting would roll it back.
    assert drive_hysteresis(9.0, True, 20.0, floor=4.0) == (4.0, True)
    assert drive_hysteresis(9.0, True, 20.0, floor=-4.0) == (0.0, True)
    assert drive_hysteresis(25.0, True, 20.0, floor=4.0) == (25.0, False)


def test_after_braking_on_an_uphill_at_rest_the_robot_is_held_not_rolled_back():
    # The case-study robot at rest on a 5 % uphill (m g z' ~ 29 N on 60 kg)
    # after braking: holding needs u = m g z' > 0, and the law asks for
    # about that; below drive_on_force (50 N here) the hysteresis would
    # coast (u = 0) and the robot would roll back (M s'' = -m g z' < 0).
    from pfs_drake.build import plan_offline
    from pfs_drake.config import PathConfig, TerrainConfig
    from pfs_drake.scenario import load_scenario

    scenario = load_scenario(CASE)
    scenario = dataclasses.replace(
        scenario,
        path=PathConfig(
            waypoints=[[0.0, 0.0], [12.0, 0.0]],
            terrain=TerrainConfig(type="plane", slope_x=0.05),
        ),
        plan=dataclasses.replace(
            scenario.plan, grid_points=200, nominal_final_time=None
        ),
        obstacles=[],
    )
    offline = plan_offline(scenario)
    params = dataclasses.replace(PARAMS, drive_on_force=50.0)
    dut = _controller(offline, params)
    x, s, v = _on_plan(dut, 0.0, True, s0=2.0, v0=0.0)
    M, a, gz = (float(c) for c in path_coefficients(offline.path, offline.robot, s))
    assert 0 < gz < params.drive_on_force  # the case this test is about

    def estimates():
        raise AssertionError("no replan is due")

    out = dut.compute(0.05, [s, v], [0.0, 0.0, 0.0], np.zeros(ALARM_SIZE), estimates, x)
    # At rest on the plan the law asks for gz; the applied input is at least
    # the never-reverse input (gz at v = 0), so s'' = (u - gz) / M >= 0.
    assert out[0] >= gz - 1e-9


def test_fallback_sides_keep_the_committed_ones():
    from pfs_drake.control.st_planner.params import NONE
    from pfs_drake.control.st_planner.sticky import fallback_sides

    profile = np.array([YIELD, PASS, YIELD, NONE])
    committed = np.array([PASS, NONE, YIELD, PASS])
    np.testing.assert_array_equal(
        fallback_sides(profile, committed), [PASS, PASS, YIELD, PASS]
    )
    np.testing.assert_array_equal(fallback_sides(profile, None), profile)


@pytest.mark.parametrize(
    "brake_sides, previous, expected",
    [
        ("committed", PASS, PASS),  # the fallback keeps the committed side
        ("profile", PASS, YIELD),  # the braking profile's side, as before
        ("committed", 0, YIELD),  # no committed side: the profile's
    ],
)
def test_brake_fallback_reports_the_committed_side(
    straight,  # noqa: F811
    monkeypatch,
    brake_sides,
    previous,
    expected,
):
    _, offline = straight
    planner = make_planner(
        offline, dataclasses.replace(PARAMS, brake_sides=brake_sides)
    )
    obstacle = crossing(6.0, 3.0)
    real = planner.dp_forward

    def blocked(*args, **kw):
        s_l, v_l, a_l, _ = real(*args, **kw)
        return s_l, v_l, a_l, 2.0e8

    monkeypatch.setattr(planner, "dp_forward", blocked)
    plan = plan_for(planner, [obstacle], 0.3, 2.0, 1.0, previous_decisions=[previous])
    assert plan.status == PLAN_BRAKE
    # The braking profile stops short of the crossing: it reads yield.
    assert planner.decisions(
        planner.occupancy([obstacle.state_at(0.3)], [EXACT])[0:1], plan.s
    ).tolist() == [YIELD]
    assert plan.decisions.tolist() == [expected]


def test_bad_brake_sides_names_the_field():
    with pytest.raises(ValueError, match=r"st_planner\.brake_sides must be"):
        StPlannerParams(brake_sides="random")
