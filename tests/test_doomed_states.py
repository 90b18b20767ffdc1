"""`doomed_states` (control/st_planner/dp.py) evaluates its escapes lazily
(each later escape only for the states whose earlier ones all hit) and
returns early on an empty occupancy: the same booleans as the direct
formula, every escape of every state, on random occupancies."""

import numpy as np
import pytest
from conftest import with_boxes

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


def test_among_restricts_to_a_containing_levels_doomed_states(planner):
    """A level inside another is doomed only where that one is: evaluated
    among those states, the same booleans as evaluated everywhere."""
    rng = np.random.default_rng(5)
    n_look = planner._escapes.shape[2]
    ns = len(planner.s_grid)
    for density in (0.05, 0.3, 0.7):
        outer = rng.random((n_look, ns)) < density
        inner = outer & (rng.random((n_look, ns)) < 0.6)
        among = planner.doomed_states(outer)
        np.testing.assert_array_equal(
            planner.doomed_states(inner, among=among), planner.doomed_states(inner)
        )
        assert not np.any(planner.doomed_states(inner) & ~among)


def test_closed_loop_unchanged_by_the_nested_levels(case_study, monkeypatch):
    """The graded look-ahead (the default) with its nested levels' states
    restricted, and with every level evaluated on every state: the same
    log bit for bit (the same booleans feed the same arithmetic), the
    planner's wall-clock column aside; the restriction was used."""

    from pfs_drake.control.st_planner.dp import _DynamicProgram
    from pfs_drake.sim.simulate import simulate

    scenario, offline = case_study
    path = offline.path
    boxes = []
    for k, frac in enumerate((0.3, 0.45, 0.6, 0.75)):
        s = frac * path.length
        t = path.derivative(s)[:2]
        normal = np.array([-t[1], t[0]]) / np.linalg.norm(t)
        boxes.append((f"c{k}", path.position(s)[:2] + 1.2 * normal, -0.25 * normal))
    sc = with_boxes(scenario, boxes)
    used = {"among": 0}
    doomed = _DynamicProgram.doomed_states

    def counting(self, occ, q_lo=0, q_hi=None, among=None):
        used["among"] += among is not None
        return doomed(self, occ, q_lo, q_hi, among)

    def everywhere(self, occ, q_lo=0, q_hi=None, among=None):
        return doomed(self, occ, q_lo, q_hi)

    monkeypatch.setattr(_DynamicProgram, "doomed_states", counting)
    fast = simulate(sc, controller="st_planner", offline=offline)
    monkeypatch.setattr(_DynamicProgram, "doomed_states", everywhere)
    plain = simulate(sc, controller="st_planner", offline=offline)
    keep = [i for i, c in enumerate(fast.columns) if not c.endswith("_ms")]
    np.testing.assert_array_equal(fast.log[:, keep], plain.log[:, keep])
    assert used["among"] > 0
