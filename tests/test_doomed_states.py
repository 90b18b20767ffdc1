"""`doomed_states` (control/st_planner/dp.py) evaluates its escapes lazily
(each later escape only for the states whose earlier ones all hit) and
returns early on an empty occupancy: the same booleans as the direct
formula, every escape of every state, on random occupancies."""

import numpy as np
import pytest

from pfs_drake.sim.diagram import MakePfsDiagram


@pytest.fixture(scope="module")
def planner(case_study):
    scenario, offline = case_study
    diagram, _ = MakePfsDiagram(scenario, controller="st_planner", offline=offline)
    return diagram.GetSubsystemByName("pfs_controller").planner


def _direct(planner, later_occ, q_lo=0, q_hi=None):
    """Every escape of every state (the formula before the lazy one)."""
    n_look, ns = later_occ.shape
    pad = np.zeros((n_look, ns + 1), dtype=bool)
    pad[:, :ns] = later_occ
    pad[:, : ns - 1] |= later_occ[:, 1:]
    hit = pad.ravel().take(planner._escapes[q_lo:q_hi]).any(axis=2)
    return hit.all(axis=1)


@pytest.mark.parametrize("density", [0.0, 0.01, 0.1, 0.5, 0.95])
def test_lazy_escapes_equal_the_direct_formula(planner, density):
    rng = np.random.default_rng(int(density * 100))
    n_look = planner._escapes.shape[2]
    ns = len(planner.s_grid)
    for _ in range(3):
        occ = rng.random((n_look, ns)) < density
        # Blocks of cells too (obstacles are intervals, not noise).
        start = rng.integers(ns, size=3)
        for a in start:
            occ[:, a : a + rng.integers(1, 20)] = density > 0
        q_lo = int(rng.integers(0, planner.num_states // 2))
        got = planner.doomed_states(occ, q_lo)
        want = _direct(planner, occ, q_lo)
        np.testing.assert_array_equal(got, want)
        if density >= 0.5:
            assert want.any()
