"""The reconstructed case-study path meets the paper's premise (issue 2)."""

import numpy as np
import pytest

from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.scenario import (
    build_obstacle_motion,
    build_obstacle_polygon,
)


@pytest.fixture(scope="module")
def case(case_study):
    return case_study


def test_nominal_plan_collides_with_true_obstacle(case):
    scenario, offline = case
    o = scenario.obstacles[0]
    motion = build_obstacle_motion(o)
    polygon = build_obstacle_polygon(o)
    robot = offline.robot.footprint_polygon
    times = np.arange(0.0, offline.nominal.final_time, 0.01)
    d = []
    for t in times:
        x, y, theta = offline.path.pose_2d(float(offline.nominal.s_n(t)))
        px, py, yaw = motion.pose_at(t)
        d.append(
            polygon_distance(
                robot.posed(float(theta), [float(x), float(y)]),
                polygon.posed(float(yaw), [px, py]),
            ).signed_distance
        )
    d = np.array(d)
    overlap = times[d < 0]
    # The footprints overlap for a stretch of time (not a grazing touch).
    assert len(overlap) > 10, d.min()
    assert 4.0 < overlap[0] < 7.0
    assert d.min() < -0.05


def test_time_optimal_is_faster_and_skid_binds(case):
    _, offline = case
    assert offline.optimal.final_time < 12.1753
    v_skid = offline.profile.v_skid
    binds = np.isclose(offline.optimal.v_grid, v_skid, rtol=1e-9) & (v_skid < 7.99)
    assert np.count_nonzero(binds) > 20
