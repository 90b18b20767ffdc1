"""The stop at a young track's wall (`st_planner.stop_sigma_v`,
`control/st_planner/settle.py`; issue 23, head_on-010 of the shipped
campaign, docs/results/st_planner_robust.md).

Oracles: the closed-form stopping point s0 + v0^2 / (2 a_brake), a_brake =
U2 / m on a straight flat path, for the braking plan; the wall's position
from `wall_cell` on the planner's own occupancy (tested on hand-made grids
in tests/test_st_graze.py); and, for the regression, the true distance of
the shipped campaign's head_on-010 run.
"""

import dataclasses
import math

import numpy as np
import pytest
from test_st_planner import (
    EXACT,
    PARAMS,
    make_planner,
    straight,  # noqa: F401  (the module-scoped fixture)
)

from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.control.st_planner.params import PLAN_BRAKE
from pfs_drake.control.st_planner.settle import (
    measured,
    stops_at_wall,
    wall_cell,
    young,
)
from pfs_drake.model.obstacle import ObstacleMotion


def _cov(sigma_v: float) -> np.ndarray:
    P = EXACT.copy()
    P[2, 2] = P[3, 3] = sigma_v**2
    return P


def test_measured_tracks_by_their_velocity_sigma():
    first, updated = _cov(1.0), _cov(0.28)
    assert measured([first, updated, None], 0.5).tolist() == [False, True, False]
    assert measured([first, updated], 0.0).tolist() == [False, False]  # off


def test_stacked_velocity_sigmas_equal_block_sigma():
    """`young` and `measured` read the velocity sigmas of all obstacles in
    one call (`velocity_sigmas`): the same floats as `block_sigma` per
    obstacle (random, rank-deficient, 64-vector and non-finite
    covariances), and the same booleans as comparing those."""
    from pfs_drake.control.st_planner.settle import velocity_sigmas
    from pfs_drake.prediction.covering import block_sigma

    rng = np.random.default_rng(7)
    covs = []
    for k in range(40):
        a = rng.normal(0.0, rng.uniform(0.01, 1.0), (8, 3 if k % 5 == 0 else 8))
        covs.append(a @ a.T)
    covs[3] = np.full((8, 8), np.inf)
    covs[4] = covs[4].ravel()  # a 64-vector
    covs[6][2, 3] = np.nan
    covs[9] = None
    rows = [j for j, c in enumerate(covs) if c is not None]
    want = np.array([block_sigma(covs[j], "velocity") for j in rows])
    np.testing.assert_array_equal(velocity_sigmas(covs, rows), want)
    assert np.isinf(want[3]) and np.isfinite(want[0])
    threshold = float(np.median(want[np.isfinite(want)]))
    expect = np.zeros(len(covs), dtype=bool)
    expect[rows] = want > threshold
    np.testing.assert_array_equal(young(covs, threshold), expect)
    assert 0 < expect.sum() < len(rows)
    expect[rows] = want < threshold
    updates = [None if j % 2 else j % 4 for j in range(len(covs))]
    for j in range(0, len(covs), 2):
        if covs[j] is not None:
            expect[j] = updates[j] >= 2
    np.testing.assert_array_equal(measured(covs, threshold, updates), expect)
    assert velocity_sigmas(covs, []).shape == (0,)


def test_stops_at_wall_only_when_the_plan_reaches_it_and_braking_does_not():
    plan = np.array([0.0, 0.1, 0.25, 0.4])
    short = np.array([0.0, 0.08, 0.12, 0.12])
    assert stops_at_wall(plan, short, 0.2)
    assert not stops_at_wall(plan, short, 0.5)  # the plan stays short
    assert not stops_at_wall(plan, np.array([0.0, 0.1, 0.21, 0.21]), 0.2)
    # Reaching the wall's cell counts (a position there touches it).
    assert stops_at_wall(np.array([0.0, 0.2]), np.array([0.0, 0.1]), 0.2)


def _moving_robot_young_head_on(planner, sigma_v):
    """A robot that left on the nominal (0.41 m/s, 1.33 m/s^2 at 0.045 m:
    head_on-010 at 0.2 s) and a box crossing the path 3 m ahead at 4 s
    whose young set (sigma_v) touches the path at the robot."""
    motion = ObstacleMotion(
        position=(3.0, 1.2), velocity=(0.0, -0.3), yaw=-0.5 * math.pi
    )
    state = [motion.state_at(0.0)]
    s0, v0, a0 = 0.045, 0.41, 1.33
    plan = planner.plan(0.2, s0, v0, a0, state, [_cov(sigma_v)])
    occs, _, _ = planner.occupancy_levels(state, [_cov(sigma_v)], s_min=s0)
    wall = wall_cell(occs, [True], planner.s_grid, s0)
    return plan, (s0, v0), None if wall is None else float(planner.s_grid[wall])


def test_a_measured_young_track_brakes_a_robot_that_cannot_stay_short(straight):  # noqa: F811
    _, offline = straight
    robot = offline.robot
    a_brake = robot.U2 / robot.mass
    held = make_planner(offline, dataclasses.replace(PARAMS, stop_sigma_v=0.5))
    plan, (s0, v0), s_wall = _moving_robot_young_head_on(held, 0.28)
    assert young([_cov(0.28)], PARAMS.settle_sigma_v)[0]
    assert s_wall is not None and s0 + v0**2 / (2 * a_brake) < s_wall
    assert plan.status == PLAN_BRAKE
    # Maximum braking: the closed-form stopping point (exact kinematics per
    # knot on a flat straight path; 1e-9 m of rounding).
    assert plan.s[-1] == pytest.approx(s0 + v0**2 / (2 * a_brake), abs=1e-9)
    assert plan.s.max() < s_wall
    # Without the stop (the planner as it was) the plan reaches past the
    # wall: what left head_on-010's robot inside the true sweep.
    free = make_planner(offline, dataclasses.replace(PARAMS, stop_sigma_v=0.0))
    plan_free, _, _ = _moving_robot_young_head_on(free, 0.28)
    assert plan_free.status != PLAN_BRAKE and plan_free.s.max() >= s_wall
    # A track's first estimate (the estimator's prior, 1 m/s) does not stop
    # the robot: its set touches the robot's cell in every scenario.
    plan_prior, _, _ = _moving_robot_young_head_on(held, 1.0)
    assert plan_prior.status != PLAN_BRAKE


def test_an_unknown_obstacle_holds_nothing(straight):  # noqa: F811
    _, offline = straight
    planner = make_planner(offline, dataclasses.replace(PARAMS, stop_sigma_v=0.5))
    plan = planner.plan(0.2, 0.045, 0.41, 1.33, [None], [None])
    assert plan.status != PLAN_BRAKE and plan.s.max() > 1.0


def test_bad_stop_sigma_v_names_the_field():
    with pytest.raises(ValueError, match="stop_sigma_v"):
        StPlannerParams(stop_sigma_v=-0.1)


def test_head_on_010_of_the_shipped_campaign_stops_short():
    """The shipped campaign's head_on-010 (its own seed, path and sensor
    noise), the first 7 s (its contact came at 6.8 s): with the stop the
    robot brakes at 0.2 s and waits out of contact; without it (the
    planner as it was) it stopped inside the true sweep (-0.047 m)."""
    from pfs_drake.campaign.families import generate, scenario_entry
    from pfs_drake.campaign.spec import load_campaign
    from pfs_drake.sim.simulate import simulate

    spec = load_campaign("diagrams/campaigns/crossings.yaml")
    index = next(
        i for i in range(100, 125) if scenario_entry(spec, i)[2] == "head_on-010"
    )
    fi, k, sid = scenario_entry(spec, index)
    g = generate(spec, fi, k, index, sid)
    simulator = dataclasses.replace(g.scenario.simulator, time_limit=7.0)
    d_min = {}
    for stop in (0.5, 0.0):
        config = dataclasses.replace(g.scenario.st_planner, stop_sigma_v=stop)
        scenario = dataclasses.replace(
            g.scenario, simulator=simulator, st_planner=config
        )
        run = simulate(scenario, controller="st_planner", offline=g.offline)
        d_min[stop] = float(np.min(run.column("d")))
    # Contact is d < 0; both margins are centimetres (measured +0.022 and
    # -0.047 m), far beyond the integrator's round-off.
    assert d_min[0.5] > 0.0
    assert d_min[0.0] < 0.0


def test_measured_by_the_update_count_with_counts():
    # With counts (settle_factor > 0) the stop's "velocity measured" is at
    # least STOP_UPDATES updates, whatever the sigma; None: the sigma rule.
    from pfs_drake.control.st_planner.settle import STOP_UPDATES

    covs = [_cov(0.05), _cov(5.0), _cov(0.28), None]
    counts = [STOP_UPDATES - 1, STOP_UPDATES, None, 7]
    assert measured(covs, 0.4, counts).tolist() == [False, True, True, False]
    assert measured(covs, 0.0, counts).tolist() == [False] * 4  # the stop off


def test_young_follows_the_settled_sigma_with_settle_factor():
    params = dataclasses.replace(PARAMS, settle_factor=2.0, settled_sigma_v=0.5)
    assert params.settle_threshold == 1.0
    assert young([_cov(0.9), _cov(1.1)], params.settle_threshold).tolist() == [
        False,
        True,
    ]
    with pytest.raises(ValueError, match="settled velocity sigma"):
        dataclasses.replace(PARAMS, settle_factor=2.0)


def test_the_update_count_reaches_the_planner_through_the_diagram(
    case_study, monkeypatch
):
    """The estimator bank's `updates` (EstimatorStatus) is what every replan
    gets: none before the first measurement, then one per accepted sample
    (20 Hz, nothing gated on the case study: +2 per 0.1 s replan)."""
    from pfs_drake.control.st_planner.planner import StPlanner
    from pfs_drake.sim.simulate import simulate

    scenario, offline = case_study
    scenario = dataclasses.replace(
        scenario, simulator=dataclasses.replace(scenario.simulator, time_limit=1.0)
    )
    seen = []
    plan = StPlanner.plan

    def recording(self, t, *args, **kwargs):
        seen.append((t, kwargs.get("updates")))
        return plan(self, t, *args, **kwargs)

    monkeypatch.setattr(StPlanner, "plan", recording)
    simulate(scenario, "st_planner", offline)
    times = [t for t, _ in seen]
    np.testing.assert_allclose(times, np.arange(10) * 0.1, atol=1e-9)
    assert seen[0][1] == [None]  # no track yet at t = 0
    # The track is born from the sample of t = 0, which the bank reads at
    # the tick of 0.05 s (Drake hands it the sample one period old).
    assert [u[0] for _, u in seen[1:]] == [2.0 * k for k in range(9)]
