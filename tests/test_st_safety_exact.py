"""The safety sets made cheap (issue 22's sixth round) are the same cells as
before: `return_mask`, `return_masks`, `guard_mask` and `held_guard`
against their code of 80db26f (analysis/_safety_reference.py, the oracle),
on random tracks and replayed closed loop (every replan of a falsified
crossing), compared cell for cell. Equal masks are equal plans (the planner
reads nothing else of them); analysis/bench_safety_sets.py makes the same
comparison on the 54-car scene and the 50-box replan.
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from test_st_planner import (
    BOX,
    PARAMS,
    make_planner,
    straight,  # noqa: F401  (the module-scoped fixture)
)

from pfs_drake.control.st_planner.reach import _touched, guard_mask, held_guard
from pfs_drake.control.st_planner.returns import return_mask, return_masks
from pfs_drake.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "analysis"))
import _safety_reference as ref  # noqa: E402
import bench_safety_sets  # noqa: E402


def _tracks(rng, n: int, spread: float = 3.0):
    """n random estimates around the straight path (x in [-2, 14] m, y within
    `spread` m) moving along their yaw, with random accelerations and
    positive definite covariances, some tracks unknown (None)."""
    estimates, covariances = [], []
    for _ in range(n):
        yaw = rng.uniform(-np.pi, np.pi)
        e = np.array([np.cos(yaw), np.sin(yaw)])
        x = np.concatenate(
            [
                [rng.uniform(-2.0, 14.0), rng.uniform(-spread, spread)],
                rng.uniform(-0.8, 0.8) * e,
                rng.uniform(-0.5, 0.5, 2),
                [yaw, rng.uniform(-0.05, 0.05)],
            ]
        )
        a = rng.normal(size=(8, 8)) * rng.uniform(0.01, 0.3)
        estimates.append(x)
        covariances.append(a @ a.T + 1e-6 * np.eye(8))
    for j in rng.choice(n, size=n // 6, replace=False):
        estimates[j] = covariances[j] = None
    return estimates, covariances


def test_the_return_set_is_the_80db26f_one(straight):  # noqa: F811
    """Random tracks, bounds, start cells and steps: the same cells."""
    _, offline = straight
    planner = make_planner(offline, PARAMS)
    rng = np.random.default_rng(22)
    grid, tau, clearance = planner.robot_grid, planner.tau, planner.clearance
    held = 0
    batch = []
    for trial in range(60):
        estimates, covariances = _tracks(rng, 1)
        if estimates[0] is None:
            continue
        a_m = rng.choice([0.0, rng.uniform(0.01, 0.3), rng.uniform(0.5, 3.0)])
        i_lo = int(rng.integers(0, len(planner.s_grid)))
        step = 0.05 if trial % 3 else rng.uniform(0.02, 0.2)
        args = (grid, BOX, estimates[0], covariances[0], a_m, tau, clearance, i_lo)
        dut = return_mask(*args, step=step)
        oracle = ref.return_mask(*args, step=step)
        np.testing.assert_array_equal(dut, oracle, err_msg=f"trial {trial}")
        held += int(dut.any())
        if step == 0.05:
            batch.append(((BOX, estimates[0], covariances[0], a_m, None), oracle))
    assert held > 10  # the comparison saw sets, not only empty ones
    # Many tracks evaluated together (`return_masks`, as a replan does),
    # with the narrow phase's bounds: each its own set, from one start cell.
    bounds = (
        planner._narrow_constants()[0],
        float(planner._narrow_constants()[1][0]),
        planner._narrow_constants()[2][0],
    )
    tracks = [(*track[:4], bounds) for track, _ in batch]
    i_lo = 5
    masks = return_masks(grid, tracks, tau, clearance, i_lo)
    for track, m in zip(tracks, masks):
        args = (grid, *track[:4], tau, clearance, i_lo)
        np.testing.assert_array_equal(m, ref.return_mask(*args))
    assert len(tracks) > 20 and sum(m.any() for m in masks) > 5


def test_the_guard_cells_are_the_80db26f_ones(straight):  # noqa: F811
    """`guard_mask` (the block broad phase and the stacked narrow phase)
    and `held_guard` of 30 random tracks (some far, some unknown), both
    bounds, with and without a braking profile, against the reference's
    every-pair `reachable_mask` underneath its `guard_mask`."""
    _, offline = straight
    rng = np.random.default_rng(23)
    n = 30
    guarded = dropped = 0
    for reach_bound, a in (("estimate", 0.0), ("estimate", 0.1), ("fixed", 0.3)):
        params = dataclasses.replace(
            PARAMS, reach_bound=reach_bound, reach_acceleration=a
        )
        planner = make_planner(offline, params, n_obstacles=n)
        for trial in range(8):
            estimates, covariances = _tracks(rng, n, spread=rng.choice([1.0, 6.0]))
            s0 = float(rng.uniform(0.0, 11.0))
            v0 = float(rng.uniform(0.0, 1.5))
            msg = f"{reach_bound} {a} trial {trial}"
            for dut, oracle in (
                (guard_mask, ref.guard_mask),
                (held_guard, ref.held_guard),
            ):
                extra = (v0,) if dut is held_guard else ()
                got = dut(planner, estimates, covariances, s0, *extra)
                want = oracle(planner, estimates, covariances, s0, *extra)
                assert (got is None) == (want is None), msg
                if want is not None:
                    np.testing.assert_array_equal(got, want, err_msg=msg)
                    guarded += int(want.any())
            brake = planner.brake_profile(s0, v0)[0]
            got = guard_mask(planner, estimates, covariances, s0, keep_out_of=brake)
            want = ref.guard_mask(
                planner, estimates, covariances, s0, keep_out_of=brake
            )
            assert (got is None) == (want is None), msg
            if want is not None:
                np.testing.assert_array_equal(got, want, err_msg=msg)
            full = guard_mask(planner, estimates, covariances, s0)
            dropped += int(want is None or (full is not None and (full & ~want).any()))
    # The comparison saw guards, and tracks dropped for the braking profile.
    assert guarded > 10 and dropped > 2, (guarded, dropped)


def test_the_touched_cells_are_the_ones_profile_blocked_reads(straight):  # noqa: F811
    """`reach._touched`: a random sparse mask blocks a profile exactly when
    it holds one of its cells (against `profile_blocked` itself)."""
    _, offline = straight
    planner = make_planner(offline, PARAMS)
    rng = np.random.default_rng(24)
    shape = (len(planner.tau), len(planner.s_grid))
    seen = set()
    for _ in range(300):
        s0, v0 = rng.uniform(0.0, 11.5), rng.uniform(0.0, 1.5)
        profile = planner.brake_profile(s0, v0)[0]
        touched = _touched(planner, profile)
        mask = rng.random(shape) < rng.choice([1e-4, 1e-3, 1e-2])
        want = planner.profile_blocked(mask, profile)
        assert bool((mask & touched).any()) == want
        seen.add(want)
    assert seen == {True, False}


@pytest.mark.parametrize(
    "path, time_limit",
    [
        ("diagrams/scenarios/decel_return.yaml", 12.0),
        ("diagrams/scenarios/decel_return_500.yaml", 13.0),
        ("diagrams/scenarios/head_on_graze.yaml", 12.0),
    ],
)
def test_every_replan_of_a_falsified_crossing_has_the_80db26f_sets(path, time_limit):
    """The falsifier's crossing replayed closed loop with the defaults
    (decel_return.yaml pins main's planner: set back here): at every replan
    the guard and the return set of both codes are equal."""
    scenario = load_scenario(ROOT / path)
    st = dataclasses.replace(
        scenario.st_planner,
        return_set=True,
        reach_bound="estimate",
        reach_acceleration=0.0,
    )
    sim = dataclasses.replace(scenario.simulator, time_limit=time_limit)
    scenario = dataclasses.replace(scenario, st_planner=st, simulator=sim)
    counts = bench_safety_sets.compare(scenario)
    assert counts["replans"] > 50
    assert counts["mismatches"] == 0
