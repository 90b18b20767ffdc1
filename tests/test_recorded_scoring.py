"""Scoring for recorded traffic (issue 26 item 4): the optimal reference with
trajectory obstacles and lifetimes against closed-form brackets, its rate
bounds against dense sampling, and the at-fault / rear contact counts of
simulated runs against the geometry of who drove into whom."""

from __future__ import annotations

import numpy as np
import pytest

from pfs_drake.campaign.reference import _motion_bounds, optimal_reference
from pfs_drake.config import ObstacleConfig
from pfs_drake.model.obstacle import TrajectoryMotion
from pfs_drake.scenario import build_obstacles
from pfs_drake.sim.scoring import contact_episodes
from pfs_drake.sim.simulate import simulate
from tests.test_campaign import straight_case

BOX = [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]
# The case-study robot's front is 0.26 m ahead of its origin.
ROBOT_FRONT = 0.26


def parked(x: float, t_0: float, t_n: float) -> ObstacleConfig:
    """A recorded obstacle standing on the straight path at x [m], present on
    [t_0, t_n) [s]."""
    return ObstacleConfig(
        name="parked",
        footprint=BOX,
        trajectory=[[t_0, x, 0.0, 0.0], [t_n, x, 0.0, 0.0]],
    )


@pytest.fixture(scope="module")
def free():
    """The obstacle-free reference on the 6 m straight path."""
    sc, offline = straight_case([])
    return offline, optimal_reference(offline, [], 25.0)


def test_an_obstacle_that_appears_after_the_arrival_changes_nothing(free):
    offline, ref_free = free
    t_0 = ref_free.T_star + 1.0
    sc, _ = straight_case([parked(3.0, t_0, t_0 + 5.0)])
    ref = optimal_reference(offline, build_obstacles(sc), 25.0)
    # Absent on every row the search reads: the same search, the same T*.
    assert ref.T_star == ref_free.T_star
    assert ref.progress == pytest.approx(offline.path.length)
    # The old rule (a recorded obstacle always there, at its first pose)
    # blocks the path: as a stationary constant-acceleration box it does.
    always = [ObstacleConfig(footprint=BOX, position=[3.0, 0.0])]
    sc_always, _ = straight_case(always)
    assert not optimal_reference(offline, build_obstacles(sc_always), 25.0).arrived


def test_an_obstacle_that_vanishes_is_waited_for(free):
    offline, ref_free = free
    t_n = 4.0
    sc, _ = straight_case([parked(3.0, 0.0, t_n)])
    ref = optimal_reference(offline, build_obstacles(sc), 25.0)
    assert ref.arrived and not ref.unavoidable
    # While present, the robot's front stays behind the box's rear face.
    while_present = ref.t < t_n
    assert ref.s[while_present].max() < 3.0 - 0.2 - ROBOT_FRONT
    # Bracket: the path is blocked until t_n; waiting at the start until t_n
    # and then the obstacle-free optimum is feasible (plus one layer, 0.05 s).
    assert t_n < ref.T_star <= t_n + ref_free.T_star + 0.05


def test_progress_is_the_last_clear_position_before_a_recorded_blockade(free):
    offline, _ = free
    sc, _ = straight_case([parked(3.0, 0.0, 100.0)])
    ref = optimal_reference(offline, build_obstacles(sc), 12.0)
    assert not ref.arrived and not ref.unavoidable
    touch = 3.0 - 0.2 - ROBOT_FRONT  # front on the box's rear face
    # The search keeps d > its margin: at rest L_s |s - s_i| <= L_s ds_occ / 2
    # (L_s = 1 on a straight path, occupancy_ds = 0.02 m) plus its speed cells
    # (0.1 m): the furthest state is at most ~0.15 m short of the face.
    assert touch - 0.15 < ref.progress < touch


@pytest.mark.parametrize("interpolation", ["cubic_hermite", "first_order_hold"])
def test_rate_bounds_hold_between_the_samples(interpolation):
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 4.01, 0.1)
    # A car-like recording: speeds 3 m/s +- a random walk (accelerations of
    # ~1 m/s^2, within the samples' 30 m/s^2 check), a wandering heading.
    velocity = np.array([3.0, 0.0]) + np.cumsum(rng.normal(0.0, 0.1, (len(t), 2)), 0)
    xy = np.cumsum(velocity * 0.1, axis=0)
    yaw = np.cumsum(rng.normal(0.0, 0.05, len(t)))
    motion = TrajectoryMotion(np.column_stack([t, xy, yaw]), interpolation)
    h = 0.01
    fine = np.arange(-0.5, 4.5, h)
    present, speed, yaw_rate = _motion_bounds(motion, fine, h)
    # Brute force: the rates on a 100x finer grid over [t - h, t + h] within
    # the lifetime (Drake's derivative of the interpolant).
    pose = motion.trajectory(0.0)
    rate = pose.derivative(1)
    dense = np.arange(0.0, 4.0, h / 100)
    r = rate.vector_values(dense)
    v_dense, w_dense = np.linalg.norm(r[:2], axis=0), np.abs(r[2])
    for m in range(0, len(fine), 7):
        window = np.abs(dense - fine[m]) <= h
        if not window.any():
            assert not present[m] or fine[m] + h / 2 >= 0.0
            continue
        assert speed[m] >= v_dense[window].max() - 1e-9
        assert yaw_rate[m] >= w_dense[window].max() - 1e-9
    # Presence: counted where [t - h/2, t + h/2] meets [0, 4).
    assert np.array_equal(present, (fine + h / 2 >= 0.0) & (fine - h / 2 < 4.0))


def test_contact_episodes_are_maximal_runs_of_negative_distance():
    d = np.array([1.0, -0.1, -0.2, 0.3, np.nan, -0.1, np.nan, -1.0, -1.0])
    assert contact_episodes(d) == [(1, 3), (5, 6), (7, 9)]
    assert contact_episodes(np.array([0.5, 0.0])) == []


def test_a_follower_is_rear_and_a_parked_car_ahead_is_at_fault():
    # The nominal controller ignores obstacles: on a 6 m straight path it
    # drives into a box parked at x = 4 m (ahead: at fault), and a recorded
    # box starting 1.5 m behind it at 3 m/s drives into its back (rear)
    # before it has gathered speed.
    ahead = ObstacleConfig(name="ahead", footprint=BOX, position=[4.0, 0.0])
    follower = ObstacleConfig(
        name="follower",
        footprint=BOX,
        trajectory=[[0.0, -1.5, 0.0, 0.0], [3.0, 7.5, 0.0, 0.0]],
    )
    sc, offline = straight_case([ahead, follower])
    sc.simulator.time_limit = 6.0
    s = simulate(sc, controller="nominal", offline=offline).summary
    kinds = {e["obstacle"]: e["kind"] for e in s["contacts"]}
    assert kinds == {"ahead": "at_fault", "follower": "rear"}
    assert (s["at_fault"], s["rear"], s["contacts_at_start"]) == (1, 1, 0)
    follower_contact = next(e for e in s["contacts"] if e["obstacle"] == "follower")
    assert follower_contact["ahead"] < 0.0 < follower_contact["t_first"]
    # Progress: the arc length of the last row (the nominal plan arrives).
    assert s["arrived"] and s["progress"] == pytest.approx(
        offline.path.length, abs=0.05
    )


def test_a_moving_constant_acceleration_obstacle_bounds_the_time_lipschitz_constant(
    free,
):
    """The reference's margin L_t (a bound of |dd/dt|) is at least a
    constant-acceleration obstacle's speed at every row: an obstacle without
    a lifetime always counts (a regression: its bound was once dropped)."""
    from pfs_drake.campaign.reference import DistanceTable

    offline, _ = free
    box = ObstacleConfig(
        footprint=BOX,
        position=[3.0, -4.0],
        velocity=[0.0, 0.5],
        acceleration=[0.0, 0.1],
    )
    sc, _ = straight_case([box])
    t = np.linspace(0.0, 10.0, 201)
    table = DistanceTable(offline, build_obstacles(sc), t, np.linspace(0.0, 6.0, 61))
    speed = np.hypot(0.0, 0.5 + 0.1 * t)
    assert np.all(table.L_t >= speed - 1e-12)
