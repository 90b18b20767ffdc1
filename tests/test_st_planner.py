"""Tests for the s-t speed planner (pfs_drake.control.st_planner) and its controller.

Oracles: hand-solvable situations on a straight path (a stationary obstacle
must be stopped short of; a crossing that only yielding avoids; a crossing
that only passing in front avoids), the project's closed-form polygon
distance on the true obstacle motion along each returned profile (so the
planner's own occupancy grid is not the judge of its plans), Monte Carlo
sampling for the prediction's spread, and the path dynamics for the QP's
limits. Grids are coarse and horizons short to keep the tests fast.
"""

import dataclasses

import numpy as np
import pytest

from pfs_drake.control.st_planner import (
    PASS,
    PLAN_BRAKE,
    PLAN_DP,
    PLAN_NOMINAL,
    PLAN_QP,
    YIELD,
    StPlanner,
    StPlannerParams,
    evaluate_profile,
)
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.prediction.occupancy import predict_poses
from pfs_drake.scenario import (
    ObstacleConfig,
    PathConfig,
    ScenarioError,
    load_scenario,
    plan_offline,
)

CASE = "diagrams/scenarios/kyriakopoulos1993.yaml"
BOX = ConvexPolygon.from_box(0.28, 0.28)
CLEARANCE = 0.05
# A perfectly known obstacle: the covariance of a converged filter with no
# noise (tiny, so the inflation is negligible).
EXACT = np.eye(8) * 1e-12
PARAMS = StPlannerParams(horizon=5.0, dt_plan=0.1, ds=0.1, dv=0.2)


@pytest.fixture(scope="module")
def straight():
    """The case-study robot on a straight 12 m path, time-optimal nominal."""
    scenario = load_scenario(CASE)
    scenario = dataclasses.replace(
        scenario,
        path=PathConfig(waypoints=[[0.0, 0.0], [12.0, 0.0]]),
        plan=dataclasses.replace(
            scenario.plan, grid_points=200, nominal_final_time=None
        ),
        obstacles=[],
    )
    return scenario, plan_offline(scenario)


def make_planner(offline, params=PARAMS, n_obstacles=1):
    return StPlanner(
        offline.path,
        offline.robot,
        offline.band,
        offline.optimal,
        offline.nominal,
        [BOX] * n_obstacles,
        params,
        clearance=CLEARANCE,
    )


def true_min_distance(offline, plan, motions):
    """Smallest distance along the profile (knots and mid-knots) to the true
    obstacles, by the closed form polygon_distance (independent of the grid)."""
    path, robot = offline.path, offline.robot.footprint_polygon
    taus = np.concatenate([plan.tau, plan.tau[:-1] + 0.5 * (plan.tau[1] - plan.tau[0])])
    worst = np.inf
    for tau in taus:
        s, _, _ = evaluate_profile(
            plan.tau, plan.s, plan.v, plan.a, plan.jerk_form, tau
        )
        q = path.point(min(max(s, 0.0), path.length))
        posed = robot.posed(q.theta, (q.x, q.y))
        for motion in motions:
            x, y, yaw = motion.pose_at(plan.t0 + tau)
            d = polygon_distance(posed, BOX.posed(yaw, (x, y))).signed_distance
            worst = min(worst, d)
    return worst


def plan_for(planner, motions, t, s0, v0, a0=0.0, **kw):
    return planner.plan(
        t,
        s0,
        v0,
        a0,
        [m.state_at(t) for m in motions],
        [EXACT] * len(motions),
        **kw,
    )


def test_prediction_matches_motion_and_monte_carlo():
    motion = ObstacleMotion(
        position=(1.0, 2.0),
        velocity=(0.3, -0.1),
        acceleration=(0.05, 0.02),
        yaw_rate=0.1,
    )
    times = np.linspace(0.0, 4.0, 9)
    poses, _ = predict_poses(motion.state_at(0.0), EXACT, times)
    np.testing.assert_allclose(poses, motion.pose_at(times), atol=1e-12)
    # Spread: the largest standard deviation of the sampled extrapolations.
    rng = np.random.default_rng(3)
    L = rng.normal(size=(8, 8)) * 0.05
    P = L @ L.T
    _, sigma = predict_poses(motion.state_at(0.0), P, times)
    samples = rng.multivariate_normal(motion.state_at(0.0), P, size=40000)
    for k, t in enumerate(times):
        xy = samples[:, 0:2] + samples[:, 2:4] * t + 0.5 * samples[:, 4:6] * t * t
        worst = np.sqrt(np.linalg.eigvalsh(np.cov(xy.T)).max())
        # 40,000 samples: the relative standard error of a std is ~0.4 %.
        assert sigma[k] == pytest.approx(worst, rel=0.02)


def test_stationary_obstacle_stop_before_it(straight):
    _, offline = straight
    planner = make_planner(offline)
    obstacle = ObstacleMotion(position=(6.0, 0.0), velocity=(0.0, 0.0))
    plan = plan_for(planner, [obstacle], 0.0, 2.0, 1.5)
    assert plan.status in (PLAN_QP, PLAN_DP)
    assert plan.decisions.tolist() == [YIELD]
    # Robot half length 0.26 m, obstacle half size 0.14 m, clearance 0.05 m.
    assert plan.s.max() <= 6.0 - 0.26 - 0.14 - CLEARANCE + 1e-6
    assert plan.v[-1] == pytest.approx(0.0, abs=0.05)
    assert true_min_distance(offline, plan, [obstacle]) >= CLEARANCE - 1e-6


def crossing(s_c: float, t_c: float, speed: float = 0.5):
    """A box crossing the straight path perpendicularly at x = s_c, centred on
    it at time t_c [s]."""
    return ObstacleMotion(position=(s_c, -speed * t_c), velocity=(0.0, speed))


def test_crossing_only_yielding_avoids(straight):
    # The robot at 2 m and 1 m/s cannot reach x = 3.2 m ahead of the box: the
    # box occupies the path from t ~ 0.3 s to ~1.7 s, it would need to cover
    # 1.9 m (its rear past the box) in 0.3 s.
    _, offline = straight
    planner = make_planner(offline)
    obstacle = crossing(3.2, 1.0)
    plan = plan_for(planner, [obstacle], 0.0, 2.0, 1.0)
    assert plan.status in (PLAN_QP, PLAN_DP)
    assert plan.decisions.tolist() == [YIELD]
    assert true_min_distance(offline, plan, [obstacle]) > 0.0
    # And it is not the nominal: tracking the time-optimal plan would collide.
    nominal = planner.reference(0.0, planner.retiming_from(0.0, 2.0))[0]
    assert planner.profile_blocked(
        planner.occupancy([obstacle.state_at(0.0)], [EXACT])[0], nominal
    )


def test_crossing_only_passing_in_front_avoids(straight):
    # The box crosses at x = 2.2 m, reaching the path at ~1.2 s; the robot is at
    # 1.4 m with 1 m/s: braking at -U2/M = -1 m/s^2 stops it by 1.9 m, its
    # front at 2.16 m inside the box's strip; accelerating clears the strip.
    _, offline = straight
    planner = make_planner(offline)
    obstacle = crossing(2.2, 2.0)
    plan = plan_for(planner, [obstacle], 0.0, 1.4, 1.0)
    assert plan.status in (PLAN_QP, PLAN_DP)
    assert plan.decisions.tolist() == [PASS]
    assert true_min_distance(offline, plan, [obstacle]) > 0.0
    # Within the band.
    band = offline.band
    assert np.all(plan.v <= band.v_max_at(np.clip(plan.s, 0, band.s[-1])) + 0.02)
    # Braking would not have avoided it.
    brake = planner.brake_profile(1.4, 1.0)
    stopped = dataclasses.replace(
        plan, s=brake[0], v=brake[1], a=brake[2], jerk_form=False
    )
    assert true_min_distance(offline, stopped, [obstacle]) < 0.0


def test_qp_stays_in_corridor_and_limits(straight):
    _, offline = straight
    planner = make_planner(offline)
    obstacle = crossing(3.2, 1.0)
    plan = plan_for(planner, [obstacle], 0.0, 2.0, 1.0, a0=0.3)
    assert plan.status == PLAN_QP
    # Solver tolerance: Clarabel's 1e-8 gaps; the check allows 1e-6.
    tol = 1e-6
    assert np.all(plan.s >= plan.corridor_lo - tol)
    assert np.all(plan.s <= plan.corridor_hi + tol)
    assert (plan.s[0], plan.v[0], plan.a[0]) == pytest.approx((2.0, 1.0, 0.3), abs=tol)
    # Piecewise jerk: the knots satisfy the exact integration.
    dt = plan.tau[1]
    s, v, a = plan.s, plan.v, plan.a
    np.testing.assert_allclose(
        s[1:], s[:-1] + v[:-1] * dt + a[:-1] * dt**2 / 3 + a[1:] * dt**2 / 6, atol=1e-6
    )
    # Limits: the band (linearised about the DP profile, so allow the
    # curvature of v_max over the QP's deviation from it: 0.05 m/s) and the
    # force range through the path dynamics (linearised in v^2: a(s) = 0 on a
    # straight path, so exact up to the solver).
    band = offline.band
    assert np.all(v >= -tol)
    assert np.all(v <= band.v_max_at(np.clip(s, 0, band.s[-1])) + 0.05)
    M, acoef, gz = path_coefficients(offline.path, offline.robot, np.clip(s, 0, 12))
    u = M * a + acoef * v**2 + gz
    robot = offline.robot
    assert np.all(u[1:] <= robot.U1 + 1e-4) and np.all(u[1:] >= -robot.U2 - 1e-4)
    assert np.all(np.abs(np.diff(a)) / dt <= planner.params.qp_jerk_max + 1e-4)


def test_fallbacks(straight):
    _, offline = straight
    # QP infeasible: a jerk bound far too small to brake in time for the
    # crossing -> the DP profile is used.
    strict = make_planner(offline, dataclasses.replace(PARAMS, qp_jerk_max=0.05))
    obstacle = crossing(3.2, 1.0)
    plan = plan_for(strict, [obstacle], 0.0, 2.0, 1.0)
    assert plan.status == PLAN_DP
    assert plan.qp_result != "kSolutionFound"
    assert true_min_distance(offline, plan, [obstacle]) > 0.0
    # No collision-free profile (a box driving head-on at the robot along the
    # path): maximum braking.
    planner = make_planner(offline)
    head_on = ObstacleMotion(position=(5.0, 0.0), velocity=(-2.0, 0.0))
    plan = plan_for(planner, [head_on], 0.0, 2.0, 1.0)
    assert plan.status == PLAN_BRAKE
    brake = planner.brake_profile(2.0, 1.0)
    np.testing.assert_allclose(plan.s, brake[0])
    # Braking at -U2 on a straight flat path: a = -U2 / m until rest.
    assert plan.a[0] == pytest.approx(-offline.robot.U2 / offline.robot.mass)
    assert plan.v[-1] == 0.0


def test_clear_nominal_is_kept(straight):
    _, offline = straight
    planner = make_planner(offline)
    # Far off the path: nothing is occupied, the nominal is tracked.
    far = ObstacleMotion(position=(6.0, 5.0), velocity=(0.0, 0.1))
    plan = plan_for(planner, [far], 1.0, float(offline.nominal.s_n(1.0)), 1.0)
    assert plan.status == PLAN_NOMINAL
    assert plan.decisions.tolist() == [0]
    np.testing.assert_allclose(plan.s, offline.nominal.s_n(1.0 + plan.tau))


def test_vectorised_dp_equals_loops(straight):
    _, offline = straight
    planner = make_planner(offline, dataclasses.replace(PARAMS, horizon=1.0))
    occ = planner.occupancy([crossing(3.2, 0.5).state_at(0.0)], [EXACT])[0]
    s_ref = planner.reference(0.0, planner.initial_retiming())[0][:: PARAMS.dp_substeps]
    fast = planner.dp_backward(occ, s_ref)
    slow = planner.dp_backward_loops(occ, s_ref)
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


def test_dp_from_s_min_equals_full_dp(straight):
    # The backward recursion restricted to the states from s_min on gives the
    # full recursion's values there (nothing below is ever read).
    _, offline = straight
    planner = make_planner(offline, dataclasses.replace(PARAMS, horizon=2.0))
    occ = planner.occupancy([crossing(5.2, 1.0).state_at(0.0)], [EXACT])[0]
    s_ref = planner.reference(0.0, planner.initial_retiming())[0][:: PARAMS.dp_substeps]
    s_min = 3.37
    q_lo = int(s_min / planner.s_grid[1]) * len(planner.v_grid)
    full = planner.dp_backward(occ, s_ref)
    part = planner.dp_backward(occ, s_ref, s_min=s_min)
    for a, b in zip(full, part):
        np.testing.assert_allclose(b[q_lo:], a[q_lo:], rtol=1e-12, atol=1e-9)
        assert np.all(np.isinf(b[:q_lo]))
    # And the forward pass from s_min reads the same values.
    f_full = planner.dp_forward(full, s_min, 1.0, 0.0)
    f_part = planner.dp_forward(part, s_min, 1.0, 0.0)
    for a, b in zip(f_full, f_part):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


def test_bad_st_planner_options_name_the_field(tmp_path):
    text = open(CASE).read()
    for extra, field in (
        ("st_planner:\n  horizon: 0.55\n", "st_planner.horizon"),
        ("st_planner:\n  num_accelerations: 4\n", "st_planner.num_accelerations"),
        ("st_planner:\n  qp_solver: gurobi\n", "st_planner.qp_solver"),
    ):
        f = tmp_path / "bad.yaml"
        f.write_text(text + extra)
        with pytest.raises(ScenarioError, match=field):
            load_scenario(str(f))
    f = tmp_path / "bad_band.yaml"
    f.write_text(
        text.replace(
            "v_max_mode: controllable", "v_max_mode: controllable\n  band_limits: grip"
        )
    )
    with pytest.raises(ScenarioError, match="plan.band_limits"):
        load_scenario(str(f))


def test_st_planner_in_the_diagram(straight):
    from pfs_drake.sim.simulate import simulate

    scenario, offline = straight
    # A box reaching the path at 4 s where the nominal robot then is.
    x_meet = float(offline.nominal.s_n(4.0))
    scenario = dataclasses.replace(
        scenario,
        obstacles=[
            ObstacleConfig(
                footprint=BOX.vertices.tolist(),
                position=[x_meet, -2.0],
                velocity=[0.0, 0.5],
            )
        ],
        st_planner=dataclasses.replace(scenario.st_planner, horizon=4.0, dv=0.2),
        simulator=dataclasses.replace(scenario.simulator, time_limit=12.0),
        controller=dataclasses.replace(
            scenario.controller, allocation_formulation="none"
        ),
    )
    result = simulate(scenario, controller="st_planner", offline=offline)
    nominal = simulate(scenario, controller="nominal", offline=offline)
    # The nominal (time-optimal) run collides with this crossing; the planner's not.
    assert nominal.summary["collided"]
    assert not result.summary["collided"]
    assert result.summary["arrived"]
    for name in ("plan_status", "plan_cost", "plan_solve_ms", "obs0_plan_decision"):
        assert name in result.columns
        assert name not in nominal.columns
    status = result.column("plan_status")
    assert set(np.unique(status)) <= {0.0, 1.0, 2.0, 3.0}
    assert np.any(status == PLAN_QP)
    # Nominal ticks included (cost 0): the planner's columns are never NaN.
    assert np.any(status == 0.0)
    for name in ("plan_status", "plan_cost", "plan_solve_ms", "obs0_plan_decision"):
        assert np.all(np.isfinite(result.column(name))), name
    np.testing.assert_array_equal(result.column("plan_cost")[status == 0.0], 0.0)
    assert result.summary["plan_replans"] > 0
    assert (
        sum(result.summary["plan_status_counts"].values())
        == result.summary["plan_replans"]
    )


@pytest.fixture(scope="module")
def curved():
    """The case-study robot on a 12.9 m path with two bends (the band's
    edge varies with s), time-optimal nominal."""
    scenario = load_scenario(CASE)
    scenario = dataclasses.replace(
        scenario,
        path=PathConfig(waypoints=[[0.0, 0.0], [5.0, 0.0], [9.0, 2.5], [12.0, 2.5]]),
        plan=dataclasses.replace(
            scenario.plan, grid_points=200, nominal_final_time=None
        ),
        obstacles=[],
    )
    return plan_offline(scenario)


@pytest.mark.parametrize("s0", [6.0, 9.0])
def test_dp_rides_the_band_to_the_goal(curved, s0):
    # No obstacle: from the time-optimal state at s0 the DP must arrive
    # about as early as the time-optimal plan. Blocking the actions that
    # leave the band (instead of riding its edge) kept the DP a grid cell
    # below v_max(s) and made it creep to the goal: measured, it had not
    # arrived after the 5 s horizon from either s0 (remainders 4.6 s, 3.0 s).
    offline = curved
    planner = make_planner(offline)
    opt = offline.optimal
    t0 = float(opt.t_of_s(s0))
    v0 = float(opt.v_n(t0))
    empty = np.zeros((planner.N + 1, len(planner.s_grid)), dtype=bool)
    retiming = planner.retiming_from(t0, s0)
    s_ref = planner.reference(t0, retiming)[0][:: PARAMS.dp_substeps]
    W = planner.dp_backward(empty, s_ref, s_min=s0)
    s_l, v_l, _, _ = planner.dp_forward(W, s0, v0, 0.0)
    arrived = np.flatnonzero(s_l >= planner.s_f - 0.02)
    assert len(arrived)
    t_arrive = arrived[0] * planner.dp_dt
    # Bound: up to one layer (0.2 s) for the last layer, one for the grid's
    # speeds (dv = 0.2 m/s) under the edge (measured +0.04 s and 0.0 s).
    assert t_arrive <= opt.final_time - t0 + 0.4
    # On the band: the DP's v_max is linear between its s grid points (ds =
    # 0.1 m), the band's curvature there is worth ~0.01 m/s (measured).
    v_max = offline.band.v_max_at(np.clip(s_l, 0, planner.s_f))
    assert np.all(v_l <= v_max + 0.02)


def test_inflation_is_soft_clearance_is_hard(straight):
    # A box at rest on the path at 5 m with a spread so large that the
    # inflation ring covers the robot already: no profile clears it, but
    # stopping before the box with the clearance is possible (braking from
    # 1 m/s at 2 m ends by ~2.5 m < 5 - 0.26 - 0.14 - 0.05 = 4.55 m). The plan
    # must do that, not fall back to braking blindly.
    _, offline = straight
    params = dataclasses.replace(PARAMS, k_sigma=10.0, inflation_max=3.0)
    planner = make_planner(offline, params)
    box = ObstacleMotion(position=(5.0, 0.0), velocity=(0.0, 0.0))
    spread = np.eye(8) * 0.1
    plan = planner.plan(0.0, 2.0, 1.0, 0.0, [box.state_at(0.0)], [spread])
    soft, hard, _ = planner.occupancy_levels([box.state_at(0.0)], [spread])
    assert planner.profile_blocked(soft[0], plan.s)  # nothing clears the ring
    assert plan.status in (PLAN_QP, PLAN_DP)
    assert not planner.profile_blocked(hard[0], plan.s)
    assert true_min_distance(offline, plan, [box]) >= CLEARANCE - 1e-6


def test_terminal_states_doomed_by_later_occupancy_cost_more(straight):
    # `later` is the occupancy at the look-ahead times after the horizon: a
    # terminal state costs _SOFT more exactly when braking, coasting and
    # accelerating all run into it (`doomed_states`), whatever its speed.
    from pfs_drake.control.st_planner import _LOOKAHEAD, _SOFT

    _, offline = straight
    planner = make_planner(offline, dataclasses.replace(PARAMS, horizon=0.4))
    n_s, nv = len(planner.s_grid), len(planner.v_grid)
    s, v = planner._S.reshape(n_s, nv), planner._V.reshape(n_s, nv)
    empty = np.zeros((planner.N + 1, n_s), dtype=bool)
    s_ref = planner.reference(0.0, planner.initial_retiming())[0][:: PARAMS.dp_substeps]
    base = planner.dp_backward(empty, s_ref)[-1]

    def extra(later):
        marked = planner.dp_backward(empty, s_ref, later=later)[-1]
        return (marked - base).reshape(n_s, nv)

    # Nothing occupied later: nothing doomed, no extra cost.
    nothing = np.zeros((len(_LOOKAHEAD), n_s), dtype=bool)
    assert not planner.doomed_states(nothing).any()
    np.testing.assert_allclose(extra(nothing), 0.0)

    # A head-on obstacle sweeping the path down at 0.5 m/s, +-0.4 m, from
    # s = 9.9 m (0.2 s after the horizon) to 5.9 m (8 s after).
    centre = 10.0 - 0.5 * _LOOKAHEAD
    sweep = np.abs(planner.s_grid[None, :] - centre[:, None]) <= 0.4
    cost = extra(sweep)
    doomed = planner.doomed_states(sweep).reshape(n_s, nv)
    np.testing.assert_allclose(cost, _SOFT * doomed)
    # Anywhere in the swept stretch, at any speed: nothing escapes (it
    # cannot pass a head-on obstacle, and stopping waits for it).
    inside = (s >= 6.0) & (s <= 9.5)
    assert doomed[inside].all()
    # At rest well below the sweep's lower end (5.5 m): it waits there.
    assert not doomed[(s <= 4.5) & (v == 0.0)].any()
    # Moving below it but unable to stop before it: doomed although not in
    # the swept stretch (braking at U2 / m on the straight path).
    stop = s + v**2 / (2.0 * offline.robot.U2 / offline.robot.mass)
    late = (s < 5.0) & (stop >= 5.9) & (stop <= 9.0)
    assert late.any() and doomed[late].all()

    # A crossing occupying 5.0-6.0 m from 2 s to 3 s after the horizon: at
    # rest inside that stretch, accelerating away in time escapes (the
    # earlier rule penalised every slow state there); at rest before it,
    # waiting does.
    crossing = np.zeros((len(_LOOKAHEAD), n_s), dtype=bool)
    when = (_LOOKAHEAD >= 2.0) & (_LOOKAHEAD <= 3.0)
    crossing[np.ix_(when, (planner.s_grid >= 5.0) & (planner.s_grid <= 6.0))] = True
    doomed = planner.doomed_states(crossing).reshape(n_s, nv)
    np.testing.assert_allclose(extra(crossing), _SOFT * doomed)
    at_rest = v == 0.0
    assert not doomed[(s >= 5.2) & (s <= 5.8) & at_rest].any()
    assert not doomed[(s <= 4.0) & at_rest].any()


def test_plan_kept_only_while_nothing_is_freed(straight):
    _, offline = straight
    planner = make_planner(offline)
    box = ObstacleMotion(position=(6.0, 0.0), velocity=(0.0, 0.0))
    first = plan_for(planner, [box], 0.0, 2.0, 1.5)
    assert first.status == PLAN_QP
    previous = (
        first.t0,
        first.status,
        first.s,
        first.v,
        first.a,
        first.jerk_form,
        first.cost,
        first.made_at,
    )
    s1, v1 = first.s[1], first.v[1]
    # Same occupancy: kept, shifted by one knot.
    kept = plan_for(planner, [box], 0.1, s1, v1, a0=first.a[1], previous=previous)
    assert kept.qp_result == "kept" and kept.made_at == first.made_at
    np.testing.assert_allclose(kept.s[:-1], first.s[1:])
    # The box moved 0.5 m further: cells were freed, so it is replanned.
    moved = ObstacleMotion(position=(6.5, 0.0), velocity=(0.0, 0.0))
    new = plan_for(planner, [moved], 0.1, s1, v1, a0=first.a[1], previous=previous)
    assert new.qp_result != "kept" and new.made_at == 0.1
    # Off the plan: replanned.
    off = plan_for(planner, [box], 0.1, s1 + 0.2, v1, previous=previous)
    assert off.qp_result != "kept"
