"""The skid bound by the programs' optimality conditions (`skid_active_set`,
`plan.skid_solver: active_set`) against the programs themselves
(`SkidBoundProgram`, Clarabel, solved at every point), on flat ground, slopes
and terrain grids.

Tolerance: 1e-6 relative on v_skid. Points the method certifies are exact KKT
points of the program (residuals <= 1e-10), so the two differ by the
programs' own error: Clarabel at its default tolerances is within 4e-8 of a
1e-12-tolerance solve at well-conditioned points of the case study and within
1.7e-6 at its worst, degenerate one (four friction cones active at once, where
v_skid moves by ~1e-6 for a 1e-9 change of the balance's coefficients); the
method leaves such points to the program. Measured differences: 2.5e-8 on the
case study.
"""

import dataclasses

import numpy as np
import pytest
from conftest import circle_path, make_robot

from pfs_drake.model.path import GridTerrain, Path, PlaneTerrain
from pfs_drake.offline.skid import SkidBoundProgram, skid_bound_profile
from pfs_drake.offline.skid_active_set import skid_profile_active_set

RTOL = 1e-6


def _compare(path, robot, s, min_certified):
    stats = {}
    fast = skid_profile_active_set(SkidBoundProgram(path, robot), s, stats=stats)
    ref = SkidBoundProgram(path, robot).profile(s)
    np.testing.assert_allclose(fast, ref, rtol=RTOL)
    # Most points came from the optimality conditions, not from the programs.
    assert stats["certified"] >= min_certified * len(s), stats
    return stats


def test_case_study_grid(case_study):
    scenario, offline = case_study
    path, robot = offline.path, offline.robot
    s = np.linspace(0.0, path.length, 400)
    stats = _compare(path, robot, s, 0.8)
    assert stats["anchors"] == 26  # points 0, 16, ..., 384 and the last, 399


def test_flat_circle_and_straight():
    # A circle (friction-limited everywhere) joined to straight ends (the
    # cap binds there: the cap shortcut) with the case-study CoG height.
    robot = make_robot(cog_height=0.15)
    path = Path([[0, 0], [4, 0], [6, 1], [7, 3], [7, 7]])
    _compare(path, robot, np.linspace(0.0, path.length, 300), 0.7)
    circle = circle_path(3.0)
    _compare(circle, robot, np.linspace(0.0, circle.length, 200), 0.7)


@pytest.mark.parametrize("slope", [(0.05, 0.0), (0.08, -0.04)])
def test_slopes(slope):
    sx, sy = slope
    path = Path(
        [[0, 0], [3, 1], [6, -1], [9, 0.5]],
        terrain=PlaneTerrain(slope_x=sx, slope_y=sy),
    )
    _compare(path, make_robot(cog_height=0.15), np.linspace(0, path.length, 300), 0.7)


def test_terrain_grid():
    x = np.linspace(-2.0, 12.0, 15)
    y = np.linspace(-4.0, 4.0, 9)
    X, Y = np.meshgrid(x, y, indexing="ij")
    z = 0.15 * np.sin(0.5 * X) * np.cos(0.6 * Y)
    path = Path([[0, 0], [3, 1.5], [6, -1], [10, 0.5]], terrain=GridTerrain(x, y, z))
    _compare(path, make_robot(cog_height=0.15), np.linspace(0, path.length, 300), 0.7)


def test_sdd_free_uses_the_programs():
    path = circle_path(3.0)
    s = np.linspace(0.0, path.length, 20)
    robot = make_robot()
    np.testing.assert_array_equal(
        skid_bound_profile(path, robot, s, solver="active_set", sdd_free=True),
        SkidBoundProgram(path, robot, sdd_free=True).profile(s),
    )


def test_plan_offline_option(case_study):
    """`plan.skid_solver: active_set` in a scenario: the same plan to the
    programs' tolerance (the band and the plans follow v_skid)."""
    from pfs_drake.scenario import plan_offline

    scenario, offline = case_study
    fast = plan_offline(
        dataclasses.replace(
            scenario, plan=dataclasses.replace(scenario.plan, skid_solver="active_set")
        )
    )
    np.testing.assert_allclose(fast.profile.v_skid, offline.profile.v_skid, rtol=RTOL)
    np.testing.assert_allclose(fast.band.v_max, offline.band.v_max, rtol=RTOL)
    assert fast.nominal.final_time == pytest.approx(
        offline.nominal.final_time, rel=1e-6
    )
