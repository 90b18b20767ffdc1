"""The reachability guard (`st_planner.reach_acceleration`, `reach_horizon`,
`control/st_planner/reach.py`; issue 23's falsified crossing,
docs/results/st_planner_robust.md).

Oracles: the displacement bound a_max t^2 / 2 against integrated random
acceleration histories (and reached by a constant one); the guard's cells
against shapely's polygon distance (a library used only in tests); the
plans against the closed-form gap between two boxes on a straight path and
the closed-form stopping point s0 + v0^2 / (2 U2 / m).
"""

import dataclasses

import numpy as np
import pytest
import shapely
from test_st_planner import (
    BOX,
    EXACT,
    PARAMS,
    make_planner,
    straight,  # noqa: F401  (the module-scoped fixture)
)

from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.control.st_planner.params import _REACH, PLAN_BRAKE
from pfs_drake.control.st_planner.reach import guard_mask, reach_radius
from pfs_drake.model.obstacle import ObstacleMotion

A_MAX, T_G = 0.1, 4.0
# The guard alone with its fixed bound (the return set and the per-track
# bound off, as the guard was built and measured).
PLAIN = dataclasses.replace(PARAMS, reach_bound="fixed", return_set=False)
GUARDED = dataclasses.replace(PLAIN, reach_acceleration=A_MAX, reach_horizon=T_G)


def test_reach_radius_is_the_bounded_acceleration_displacement():
    t = np.linspace(0.0, 5.0, 51)
    r = reach_radius(t, A_MAX, T_G)
    inside = t <= T_G
    np.testing.assert_allclose(r[inside], 0.5 * A_MAX * t[inside] ** 2, rtol=1e-15)
    assert np.all(r[~inside] == -np.inf)
    # Random piecewise-constant accelerations with |a| <= a_max, integrated
    # exactly per piece: the displacement from p + v t never exceeds r(t);
    # a constant a of size a_max reaches it (up to rounding).
    rng = np.random.default_rng(23)
    dt = 0.05
    steps = int(round(T_G / dt))
    for _ in range(200):
        a = rng.normal(size=(steps, 2))
        a *= A_MAX * rng.uniform(0, 1, (steps, 1)) / np.linalg.norm(a, axis=1)[:, None]
        x, v = np.zeros(2), np.zeros(2)
        for k in range(steps):
            x = x + v * dt + 0.5 * a[k] * dt**2
            v = v + a[k] * dt
            bound = reach_radius([(k + 1) * dt], A_MAX, T_G)[0]
            assert np.linalg.norm(x) <= bound * (1 + 1e-12)
    t_end = steps * dt
    assert reach_radius([t_end], A_MAX, T_G)[0] == pytest.approx(
        0.5 * A_MAX * t_end**2, rel=1e-12
    )


def test_the_guard_cells_are_the_shapely_distance_below_the_radius(straight):  # noqa: F811
    """Each cell of `guard_mask` (the planner's own path: block broad phase,
    stacked narrow phase) against shapely's distance between the robot's
    footprint at the cell and each track's predicted footprint at the knot:
    guarded exactly when some track is closer than r(t) = a_max t^2 / 2."""
    _, offline = straight
    a_max = 0.2
    planner = make_planner(
        offline, dataclasses.replace(PLAIN, reach_acceleration=a_max), n_obstacles=3
    )
    rng = np.random.default_rng(5)
    estimates, covariances = [], []
    for _ in range(3):
        yaw = rng.uniform(-np.pi, np.pi)
        speed = rng.uniform(0.0, 0.5)
        x = np.array(
            [
                rng.uniform(1.0, 6.0),
                rng.uniform(-1.2, 1.2),
                speed * np.cos(yaw),
                speed * np.sin(yaw),
                0.0,
                0.0,
                yaw,
                0.0,
            ]
        )
        estimates.append(x)
        covariances.append(1e-4 * np.eye(8))
    i_lo = 4
    s0 = (i_lo + 0.5) * planner._ds
    dut = guard_mask(planner, estimates, covariances, s0)
    tau = planner.tau
    radius = reach_radius(tau, a_max, planner.params.reach_held)
    predicted = planner._predict_all(estimates, covariances, tau)
    x, y, th = offline.path.pose_2d(planner.s_grid)
    robot = offline.robot.footprint_polygon
    bodies = [
        shapely.Polygon(robot.posed(th[i], (x[i], y[i])).vertices)
        for i in range(len(planner.s_grid))
    ]
    checked = 0
    for k in range(len(tau)):
        obstacles = [
            shapely.Polygon(BOX.posed(pred[0][k, 2], pred[0][k, :2]).vertices)
            for pred in predicted
        ]
        for i, body in enumerate(bodies):
            if i < i_lo or not radius[k] > 0:
                assert not dut[k, i]
                continue
            d = np.array([body.distance(o) for o in obstacles])  # 0 on overlap
            # 1e-9 m: on the boundary (rounding of the poses and of the
            # distance), either answer is right.
            if np.any(np.abs(d - radius[k]) < 1e-9):
                continue
            assert dut[k, i] == bool(np.any(d < radius[k])), (k, i, d, radius[k])
            checked += 1
    assert checked > 1000 and dut.any() and not dut[:, i_lo:].all()


def _gap(offline, s, x_obstacle):
    """Closed form on the straight path: the free length between the
    robot's front at s and the rear of the axis-aligned obstacle box at
    x_obstacle (both centred on the path)."""
    front = float(offline.robot.footprint_polygon.vertices[:, 0].max())
    return x_obstacle - 0.5 * 0.28 - (np.asarray(s) + front)


def _parked(x_obstacle):
    """A box at rest on the path at x_obstacle (its estimate exact)."""
    motion = ObstacleMotion(position=(x_obstacle, 0.0), velocity=(0.0, 0.0))
    return [motion.state_at(0.0)]


def test_a_robot_keeps_out_of_the_reachable_set_of_a_parked_obstacle(straight):  # noqa: F811
    """A robot at rest 3 m behind a box at rest: with the guard its plan
    keeps a gap of at least a_max t^2 / 2 at every knot up to
    reach_horizon (a cell touched by the profile is outside the guard, and
    the robot's footprint there is at most as far forward as the cell's);
    without it the plan closes to the clearance within those 4 s."""
    _, offline = straight
    x_obs = 3.5
    state = _parked(x_obs)
    guarded = make_planner(offline, GUARDED).plan(0.0, 0.0, 0.0, 0.0, state, [EXACT])
    free = make_planner(offline, PLAIN).plan(0.0, 0.0, 0.0, 0.0, state, [EXACT])
    knots = guarded.tau <= T_G
    r = 0.5 * A_MAX * guarded.tau[knots] ** 2
    gap_guarded = _gap(offline, guarded.s[knots], x_obs)
    gap_free = _gap(offline, free.s[knots], x_obs)
    # 1e-9 m: rounding of the path's arc length against the grid's cells.
    assert np.all(gap_guarded >= r - 1e-9)
    assert np.any(gap_free < r)
    assert guarded.status != PLAN_BRAKE and guarded.s.max() > 1.0


def _approaching(offline, gap_after_braking):
    """A robot at 1 m/s, 0.5 m along the path, and a parked box that
    braking at the limit stops `gap_after_braking` [m] short of (closed
    form: the stopping distance v0^2 / (2 U2 / m))."""
    robot = offline.robot
    v0, s0 = 1.0, 0.5
    stop = v0**2 / (2 * robot.U2 / robot.mass)
    front = float(robot.footprint_polygon.vertices[:, 0].max())
    x_obs = s0 + stop + front + 0.5 * 0.28 + gap_after_braking
    return s0, v0, stop, x_obs


def test_the_guard_holds_only_while_braking_keeps_out_of_it(straight):  # noqa: F811
    """Braking 1.0 m short of a parked box (outside the 0.8 m the box can
    reach in 4 s): the guard holds and the plan keeps its gap >= a_max t^2
    / 2 at every guarded knot. Braking 0.2 m short (inside it): no plan
    keeps out, the guard is dropped and the replan is the plain one (the
    same profile and cost as without the guard)."""
    _, offline = straight
    guarded = make_planner(offline, GUARDED)
    s0, v0, stop, x_obs = _approaching(offline, 1.0)
    state = _parked(x_obs)
    s_brake = guarded.brake_profile(s0, v0)[0]
    # The closed-form stopping point (exact kinematics per knot on a flat
    # straight path; 1e-9 m of rounding).
    assert s_brake[-1] == pytest.approx(s0 + stop, abs=1e-9)
    mask = guard_mask(guarded, state, [EXACT], s0)
    assert not guarded.profile_blocked(mask, s_brake)
    plan = guarded.plan(0.0, s0, v0, 0.0, state, [EXACT])
    knots = plan.tau <= T_G
    r = 0.5 * A_MAX * plan.tau[knots] ** 2
    assert np.all(_gap(offline, plan.s[knots], x_obs) >= r - 1e-9)
    assert plan.status != PLAN_BRAKE and plan.cost < _REACH

    s0, v0, _, x_obs = _approaching(offline, 0.2)
    state = _parked(x_obs)
    mask = guard_mask(guarded, state, [EXACT], s0)
    assert guarded.profile_blocked(mask, guarded.brake_profile(s0, v0)[0])
    plan = guarded.plan(0.0, s0, v0, 0.0, state, [EXACT])
    free = make_planner(offline, PLAIN).plan(0.0, s0, v0, 0.0, state, [EXACT])
    assert plan.status == free.status and plan.cost == pytest.approx(free.cost)
    np.testing.assert_allclose(plan.s, free.s, atol=1e-12)
    assert np.all(_gap(offline, plan.s, x_obs) > 0.0)


def test_estimate_bound_holds_each_track_on_its_own(straight):  # noqa: F811
    """With `reach_bound: estimate` a fast track whose ring the brake
    profile enters is dropped alone: the guard of a box parked beside the
    path ahead is kept whole (the fixed bound drops the union whole, as
    built: `test_the_guard_holds_only_while_braking_keeps_out_of_it`). Oracle:
    the box's guard planned alone, cell for cell."""
    from pfs_drake.control.st_planner.reach import held_guard

    _, offline = straight
    p = dataclasses.replace(
        PARAMS, return_set=False, reach_bound="estimate", reach_acceleration=A_MAX
    )
    parked = np.array([3.5, 0.6, 0.0, 0.0, 0.0, 0.0, -np.pi / 2, 0.0])
    # 3 m behind the robot at rest, 1.5 m to the side, |a| = 2 m/s^2: its
    # ring covers the robot's braking profile within the guard's horizon.
    fast = np.array([-3.0, 1.5, 0.0, 0.0, 0.0, 2.0, -np.pi / 2, 0.0])
    one, two = make_planner(offline, p, 1), make_planner(offline, p, 2)
    alone = held_guard(one, [parked], [EXACT], 0.0, 0.0)
    assert alone is not None and alone.any()
    brake = two.brake_profile(0.0, 0.0)[0]
    raw = guard_mask(two, [parked, fast], [EXACT, EXACT], 0.0)
    assert two.profile_blocked(raw, brake)
    both = held_guard(two, [parked, fast], [EXACT, EXACT], 0.0, 0.0)
    np.testing.assert_array_equal(both, alone)
    assert held_guard(two, [None, fast], [None, EXACT], 0.0, 0.0) is None


def test_no_guard_without_a_bound_or_a_track(straight):  # noqa: F811
    _, offline = straight
    state = _parked(3.5)
    assert guard_mask(make_planner(offline, PLAIN), state, [EXACT], 0.0) is None
    assert guard_mask(make_planner(offline, GUARDED), [None], [None], 0.0) is None


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"reach_acceleration": -0.1}, "reach_acceleration"),
        ({"reach_acceleration": 0.1, "reach_horizon": 0.0}, "reach_horizon"),
        # 50 s of 0.2 s layers: the clearance's prices alone reach a brake's.
        ({"horizon": 50.0}, "reach_horizon"),
    ],
)
def test_bad_reach_settings_name_the_field(changes, field):
    with pytest.raises(ValueError, match=field):
        StPlannerParams(**changes)


@pytest.mark.parametrize(
    "changes, held",
    [
        ({}, 4.0),
        ({"reach_horizon": 9.0}, 4.2),
        ({"horizon": 5.0}, 4.0),
        ({"horizon": 3.0}, 3.0),
        ({"horizon": 12.0}, 3.8),
        ({"dp_substeps": 1}, 1.7),
        ({"dt_plan": 0.05}, 1.7),
    ],
)
def test_the_guard_holds_to_the_longest_priced_below_a_brake(changes, held):
    """The default guard (on by `reach_bound: estimate`) loads on every
    planner: it holds to min(reach_horizon, horizon, longest) with the
    longest (0.5 _BLOCKED - 2 (H / layer) _CLEAR) / (2 _REACH) layer, in
    closed form: 4.2 s for 8 s of 0.2 s layers, 3.8 s for 12 s, 1.7 s for
    8 s of 0.1 s layers (1e-12: the formula's rounding)."""
    assert StPlannerParams(**changes).reach_held == pytest.approx(held, abs=1e-12)


def test_the_falsified_crossing_keeps_clear_with_the_guard():
    """diagrams/scenarios/decel_return.yaml (the falsified crossing: the
    obstacle decelerates, stops just past the path and comes back along its
    line), the first 11 s (the contact without the guard is from 8.8 s,
    deepest at 9.9 s): hit at rest without the guard, clear with it."""
    from pfs_drake.scenario import load_scenario
    from pfs_drake.sim.simulate import simulate

    scenario = load_scenario("diagrams/scenarios/decel_return.yaml")
    scenario = dataclasses.replace(
        scenario,
        simulator=dataclasses.replace(scenario.simulator, time_limit=11.0),
    )
    alone = {"return_set": False, "reach_bound": "fixed"}
    off = dataclasses.replace(
        scenario,
        st_planner=dataclasses.replace(
            scenario.st_planner, reach_acceleration=0.0, **alone
        ),
    )
    scenario = dataclasses.replace(
        scenario, st_planner=dataclasses.replace(scenario.st_planner, **alone)
    )
    d_on = simulate(scenario, controller="st_planner").column("d")
    d_off = simulate(off, controller="st_planner").column("d")
    # True distances of deterministic runs (measured: -0.227 m off, +0.010 m
    # on). The guarded margin is 1 cm: a closed loop of replans, which
    # another CPU's last-bit rounding could in principle steer elsewhere;
    # the sign is the claim, the docs give the numbers.
    assert np.min(d_off) < -0.1
    assert np.min(d_on) > 0.0
