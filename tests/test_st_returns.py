"""The "may return" set of stopping tracks (`st_planner.return_set`,
`control/st_planner/returns.py`) and the guard's per-track bound
(`st_planner.reach_bound: estimate`); issue 23's falsified crossings,
docs/results/st_planner_robust.md.

Oracles: the interval u t +- a_m t^2 / 2 against integrated random
acceleration histories (and reached by constant ones); the set's cells
against shapely's distance to the swept footprint (the convex hull of the
footprint at the interval's ends: a library used only in tests); which
tracks are flagged against the closed-form stopping time u / |alpha|; the
replayed worst cases of the falsifier closed loop.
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

from pfs_drake.config import StPlannerConfig
from pfs_drake.control.st_planner.reach import track_bound
from pfs_drake.control.st_planner.returns import (
    STEP,
    ReturnSets,
    return_interval,
    return_mask,
    returning,
)
from pfs_drake.declarations import default_of

OFF = dataclasses.replace(PARAMS, return_set=False, reach_bound="fixed")
ON = dataclasses.replace(OFF, return_set=True)


def test_the_interval_holds_every_bounded_acceleration_history():
    """x'' = a(t), |a| <= a_m, x(0) = 0, x'(0) = u, integrated exactly per
    piecewise-constant step: never outside [u t - a_m t^2/2, u t + a_m
    t^2/2]; the constant accelerations +-a_m reach its ends."""
    rng = np.random.default_rng(23)
    a_m, dt, n = 0.3, 0.05, 160
    t = np.arange(1, n + 1) * dt
    for u in (-0.4, 0.0, 0.7):
        lo, hi = return_interval(u, a_m, t)
        for _ in range(200):
            a = rng.uniform(-a_m, a_m, n)
            v = u + np.concatenate([[0.0], np.cumsum(a * dt)])
            x = np.cumsum(v[:-1] * dt + 0.5 * a * dt * dt)
            # 1e-12 m: the cumulative sums' rounding over 160 steps.
            assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
        np.testing.assert_allclose(u * t + 0.5 * a_m * t * t, hi, rtol=1e-12)
        np.testing.assert_allclose(u * t - 0.5 * a_m * t * t, lo, rtol=1e-12)


def _state(position, speed, alpha, yaw):
    """An estimate 8-vector moving along its yaw at `speed` with
    acceleration `alpha` along it."""
    e = np.array([np.cos(yaw), np.sin(yaw)])
    return np.concatenate([position, speed * e, alpha * e, [yaw, 0.0]])


def test_the_set_covers_the_swept_footprint_and_exceeds_it_by_half_a_step(straight):  # noqa: F811
    """Each cell against shapely's distance from the robot's footprint to
    the obstacle's footprint swept along its heading (the hull of its two
    end poses): every cell closer than the clearance is in the set, and
    none farther than clearance + STEP / 2 is."""
    _, offline = straight
    planner = make_planner(offline, ON)
    rng = np.random.default_rng(7)
    times = planner.tau
    clearance = planner.clearance
    checked = 0
    for _ in range(6):
        yaw = rng.uniform(-np.pi, np.pi)
        pos = np.array([rng.uniform(2.0, 10.0), rng.uniform(-1.0, 1.0)])
        est = _state(pos, rng.uniform(-0.5, 0.5), 0.0, yaw)
        a_m = rng.uniform(0.05, 0.4)
        dut = return_mask(
            planner.robot_grid, BOX, est, EXACT, a_m, times, clearance, i_lo=5
        )
        assert not dut[:, :5].any()
        lo, hi = return_interval(est[2:4] @ [np.cos(yaw), np.sin(yaw)], a_m, times)
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s], [s, c]])
        for k in range(0, len(times), 5):
            ends = [
                BOX.vertices @ R.T + pos + x * np.array([c, s]) for x in (lo[k], hi[k])
            ]
            swept = shapely.MultiPoint(np.vstack(ends)).convex_hull
            for i in range(5, len(planner.s_grid)):
                robot = shapely.Polygon(planner.robot_grid.vertices[i])
                d = robot.distance(swept)
                # 1e-9 m: the two distance computations' rounding.
                if d < clearance - 1e-9:
                    assert dut[k, i], (k, i, d)
                if d > clearance + 0.5 * STEP + 1e-9:
                    assert not dut[k, i], (k, i, d)
                checked += 1
    assert checked > 1000


def test_which_tracks_keep_the_set():
    """Flagged: a track that has moved and stops within the horizon by its
    own deceleration (u / |alpha| <= horizon), or is at rest after moving.
    Not: one that stops later, one that speeds up, one that has not moved.
    a_m = |alpha| + sigma_alpha along the heading."""
    cov = np.eye(8) * 1e-4  # sigma 0.01 in every component
    yaw = 0.7
    # Stops after 0.4 / 0.1 = 4 s <= 8 s.
    flagged, a_m = returning(_state([0, 0], 0.4, -0.1, yaw), cov, True, 2.0, 8.0)
    assert flagged and a_m == pytest.approx(0.11)
    assert not returning(_state([0, 0], 0.4, -0.1, yaw), cov, False, 2.0, 8.0)[0]
    # Stops after 12 s > 8 s; speeds up.
    assert not returning(_state([0, 0], 1.2, -0.1, yaw), cov, True, 2.0, 8.0)[0]
    assert not returning(_state([0, 0], 0.4, 0.1, yaw), cov, True, 2.0, 8.0)[0]
    # At rest (|u| <= 2 sigma_u).
    assert returning(_state([0, 0], 0.01, 0.0, yaw), cov, True, 2.0, 8.0)[0]
    # Reversing (u < 0) while still accelerating backwards: not flagged.
    assert not returning(_state([0, 0], -0.3, -0.1, yaw), cov, True, 2.0, 8.0)[0]
    bad = np.full(8, np.nan)
    assert returning(bad, cov, True, 2.0, 8.0) == (False, 0.0)


def test_a_track_has_moved_once_it_leaves_its_first_disc(straight):  # noqa: F811
    """`ReturnSets` latches `moved` once the estimate is farther than the
    footprint's radius + k_sigma sigma_p from its first position: a box
    at rest (its estimate jittering by 5 cm) has no set; once it has
    driven 0.5 m and stopped it keeps one."""
    _, offline = straight
    planner = make_planner(offline, ON)
    rng = np.random.default_rng(3)
    cov = np.eye(8) * 1e-4
    sets = ReturnSets()
    for _ in range(50):
        jitter = np.array([4.0, 0.6]) + rng.normal(0.0, 0.05 / 3, 2)
        parked = [_state(jitter, 0.0, 0.0, -np.pi / 2)]
        assert sets.mask(planner, parked, [cov], 0.0) is None
    stopped = [_state([4.0, 0.1], 0.0, -0.1, -np.pi / 2)]
    assert sets.mask(planner, stopped, [cov], 0.0) is not None
    assert ReturnSets().mask(make_planner(offline, OFF), stopped, [cov], 0.0) is None


def test_a_robot_does_not_park_on_the_line_of_a_stopped_obstacle(straight):  # noqa: F811
    """A box stopped 0.45 m beside a straight path, heading across it (it
    came from that side), the robot at 1.2 m/s 1.3 m before its line: with
    the set every knot of the plan keeps out of it (a cell the box can
    reach along its line by then); without it the plan crosses the line
    where the box could be back (the set's cells)."""
    _, offline = straight
    s0, v0 = 2.0, 1.2
    box = _state([4.0, 0.45], 0.0, -0.1, -np.pi / 2)
    cov = np.eye(8) * 1e-6
    on = make_planner(offline, ON)
    on.returns._moved.add(0)
    plan_on = on.plan(0.0, s0, v0, 0.0, [box], [cov])
    a_m = returning(box, cov, True, ON.k_sigma, ON.horizon)[1]
    mask = return_mask(on.robot_grid, BOX, box, cov, a_m, on.tau, on.clearance)
    mask_on = on.returns.mask(on, [box], [cov], s0)
    assert mask_on is not None and mask_on.any()
    assert not on.profile_blocked(mask_on, plan_on.s)
    off = make_planner(offline, OFF)
    plan_off = off.plan(0.0, s0, v0, 0.0, [box], [cov])
    assert off.profile_blocked(mask, plan_off.s)
    assert plan_on.s[-1] < plan_off.s[-1]


def test_the_guards_bound_from_the_estimate():
    """|a| + the acceleration block's worst-axis sigma; 0 without a
    finite estimate."""
    cov = np.diag([1, 1, 1, 1, 0.04, 0.01, 1, 1.0])
    est = np.array([0, 0, 1, 0, 0.3, 0.4, 0, 0.0])
    assert track_bound(est, cov) == pytest.approx(0.5 + 0.2)
    assert track_bound(np.full(8, np.nan), cov) == 0.0


def _closed_loop(path, time_limit, **changes):
    from pfs_drake.scenario import load_scenario
    from pfs_drake.sim.simulate import simulate

    scenario = load_scenario(path)
    scenario = dataclasses.replace(
        scenario,
        simulator=dataclasses.replace(scenario.simulator, time_limit=time_limit),
        st_planner=dataclasses.replace(scenario.st_planner, **changes),
    )
    return simulate(scenario, controller="st_planner").column("d")


MAIN = {"return_set": False, "reach_bound": "fixed", "reach_acceleration": 0.0}
# The defaults (decel_return.yaml pins main's planner with the fixed guard).
NOW = {name: default_of(StPlannerConfig, name) for name in MAIN}


@pytest.mark.parametrize(
    "path, time_limit, deep",
    [
        # The hand-made crossing (main: -0.227 m at 9.9 s).
        ("diagrams/scenarios/decel_return.yaml", 12.0, -0.1),
        # main's budget-500 worst case (-0.348 m; with the fixed 4 s guard
        # -0.187 m at 11.7 s).
        ("diagrams/scenarios/decel_return_500.yaml", 13.0, -0.1),
        # The head-on budget-30 worst case (-0.191 m at 8.5 s).
        ("diagrams/scenarios/head_on_graze.yaml", 12.0, -0.1),
    ],
)
def test_the_falsified_cases_keep_clear_with_the_defaults(path, time_limit, deep):
    """The falsifier's worst cases replayed closed loop: in contact with
    main's planner (the set and the guard off), clear with the defaults
    (set explicitly: decel_return.yaml pins main's). Deterministic
    runs; the margins are the sign, the docs give the numbers."""
    d_main = _closed_loop(path, time_limit, **MAIN)
    d_now = _closed_loop(path, time_limit, **NOW)
    assert np.min(d_main) < deep
    assert np.min(d_now) > 0.0
