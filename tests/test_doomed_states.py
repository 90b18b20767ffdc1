"""`doomed_states` (control/st_planner/dp.py) evaluates its escapes lazily
(each later escape only for the states whose earlier ones all hit) and
returns early on an empty occupancy: the same booleans as the direct
formula, every escape of every state, on random occupancies. Its packed
form for several levels at once (`doomed_levels`, the backward recursion's
terminal cost `_terminal_extra`) against each level alone and against the
level-by-level computation it replaced."""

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
    hit = pad.ravel().take(planner._escapes[:, q_lo:q_hi]).any(axis=2)
    return hit.all(axis=0)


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


def test_closed_loop_unchanged_by_the_packed_levels(case_study, monkeypatch):
    """The graded look-ahead (the default) from the packed levels
    (`_terminal_extra`), and level by level as before it
    (`_levels_extra_reference`, with the nested levels' restriction): the
    same log bit for bit (the same booleans feed the same arithmetic), the
    planner's wall-clock columns aside; both were used."""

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
    used = {"packed": 0, "reference": 0}
    packed = _DynamicProgram._terminal_extra

    def counting(self, levels, i_lo, q_lo, n_hi):
        used["packed"] += 1
        return packed(self, levels, i_lo, q_lo, n_hi)

    def reference(self, levels, i_lo, q_lo, n_hi):
        used["reference"] += 1
        return _levels_extra_reference(self, levels, i_lo, q_lo, n_hi)

    monkeypatch.setattr(_DynamicProgram, "_terminal_extra", counting)
    fast = simulate(sc, controller="st_planner", offline=offline)
    monkeypatch.setattr(_DynamicProgram, "_terminal_extra", reference)
    plain = simulate(sc, controller="st_planner", offline=offline)
    keep = [i for i, c in enumerate(fast.columns) if not c.endswith("_ms")]
    np.testing.assert_array_equal(fast.log[:, keep], plain.log[:, keep])
    assert used["packed"] > 0 and used["packed"] == used["reference"]


def _levels_extra_reference(planner, levels, i_lo, q_lo, n_hi):
    """The look-ahead's terminal cost as computed before the packed levels
    (021ac7b's `dp_backward`): level by level with `doomed_states`, a level
    nested in an earlier one evaluated among that one's doomed states."""
    nv = len(planner.v_grid)
    extra = 0.0
    done = []
    for occ, price in levels:
        if np.any(occ[:, i_lo:]):
            among = next((d for o, d in reversed(done) if not np.any(occ > o)), None)
            doomed = planner.doomed_states(occ, q_lo, q_lo + n_hi * nv, among)
            done.append((occ, doomed))
            extra = np.maximum(extra, price * doomed.reshape(n_hi, nv))
    return extra


def _random_levels(rng, n_look, ns, count, nested):
    occs = []
    for k in range(count):
        density = rng.choice([0.0, 0.02, 0.2, 0.6, 1.0])
        occ = rng.random((n_look, ns)) < density
        for a in rng.integers(ns, size=2):
            occ[:, a : a + rng.integers(1, 30)] = density > 0
        if nested and occs:
            occ &= occs[-1]
        occs.append(occ)
    return occs


@pytest.mark.parametrize("count", [1, 2, 4, 9])
def test_packed_levels_equal_each_level_alone(planner, count):
    """`doomed_levels` (one gather of byte-packed levels for all of them;
    9 levels: two bytes) gives each level's `doomed_states` booleans, for
    nested and unrelated levels, empty and full ones."""
    rng = np.random.default_rng(count)
    n_look = planner._escapes.shape[2]
    ns = len(planner.s_grid)
    for nested in (True, False):
        occs = _random_levels(rng, n_look, ns, count, nested)
        occs[-1][:] = count == 4  # a full (4) or an empty level
        q_lo = int(rng.integers(0, planner.num_states // 2))
        got = planner.doomed_levels(occs, q_lo)
        assert got.shape == (planner.num_states - q_lo, count)
        for column, occ in enumerate(occs):
            np.testing.assert_array_equal(got[:, column], _direct(planner, occ, q_lo))


def test_or_rows_equals_the_reduce():
    """The word-wise OR of `_or_rows` equals the byte-wise reduce, on every
    bit of random bytes (widths a multiple of 8 and not)."""
    from pfs_drake.control.st_planner.dp import _or_rows

    rng = np.random.default_rng(1)
    for m in (8, 40, 41, 3):
        table = rng.integers(0, 256, size=(500, m), dtype=np.uint8)
        table[rng.random(table.shape) < 0.7] = 0
        np.testing.assert_array_equal(
            _or_rows(table), np.bitwise_or.reduce(table, axis=1)
        )


def test_terminal_extra_equals_the_level_by_level_cost(planner):
    """The backward recursion's terminal look-ahead cost from the packed
    levels equals the level-by-level computation it replaced, bit for bit
    (the same booleans times the same prices, maxima in the same order),
    on nested graded levels (the planner's), unrelated ones, levels
    occupied only below s_min's cell (skipped by both) and none."""
    rng = np.random.default_rng(7)
    n_look = planner._escapes.shape[2]
    ns, nv = len(planner.s_grid), len(planner.v_grid)
    prices = (1e3, 3e2, 1e2, 30.0)
    for trial in range(12):
        nested = trial % 2 == 0
        occs = _random_levels(rng, n_look, ns, 4, nested)
        i_lo = int(rng.integers(0, ns - 2))
        if trial == 3:
            occs[1][:, i_lo:] = False  # occupied below i_lo only
        if trial == 5:
            occs = [np.zeros_like(o) for o in occs]
        levels = list(zip(occs, prices))
        q_lo = i_lo * nv
        n_hi = int(rng.integers(1, ns - i_lo + 1))
        got = planner._terminal_extra(levels, i_lo, q_lo, n_hi)
        want = _levels_extra_reference(planner, levels, i_lo, q_lo, n_hi)
        np.testing.assert_array_equal(np.broadcast_to(got, (n_hi, nv)), want)


CASES = ["random", "ties", "empty", "blocked", "single_level", "below_s_min"]


@pytest.mark.parametrize("case", CASES)
def test_backward_recursion_equals_the_level_by_level_one(planner, monkeypatch, case):
    """`dp_backward` with the packed levels and with the level-by-level
    terminal cost (the algorithm before them): the same layers bit for bit,
    on random cell costs and look-ahead levels, integer costs (ties between
    actions), empty and fully blocked occupancies, one look-ahead array
    instead of levels, and levels occupied only below s_min's cell; from
    random s_min and v0, with and without a keep penalty."""
    from pfs_drake.control.st_planner.dp import _DynamicProgram

    rng = np.random.default_rng(CASES.index(case))
    n_t, ns = planner.N + 1, len(planner.s_grid)
    n_look = planner._escapes.shape[2]
    sub = planner.params.dp_substeps
    s_ref = planner.reference(0.0, planner.initial_retiming())[0][::sub]
    for trial in range(4):
        if case == "empty":
            cost = np.zeros((n_t, ns), dtype=bool)
            occs = [np.zeros((n_look, ns), dtype=bool) for _ in range(4)]
        elif case == "blocked":
            cost = np.ones((n_t, ns), dtype=bool)
            occs = [np.ones((n_look, ns), dtype=bool) for _ in range(4)]
        else:
            cost = rng.random((n_t, ns)) * (rng.random((n_t, ns)) < 0.3) * 1e3
            if case == "ties":
                cost = np.round(cost / 500.0) * 500.0
            occs = _random_levels(rng, n_look, ns, 4, nested=trial % 2 == 0)
        s_min = float(rng.uniform(0.0, 0.7 * planner.s_f))
        i_lo = int(s_min / planner._ds)
        if case == "below_s_min":
            for occ in occs:
                occ[:, i_lo:] = False
        later = (
            occs[0]
            if case == "single_level"
            else list(zip(occs, (1e3, 3e2, 1e2, 30.0)))
        )
        penalty = rng.random((n_t, ns)) if trial % 2 else None
        v0 = None if trial == 3 else float(rng.uniform(0.0, planner.v_top))
        args = (cost, s_ref, penalty)
        kwargs = {"s_min": s_min, "later": later, "v0": v0}
        got = planner.dp_backward(*args, **kwargs)
        with monkeypatch.context() as m:
            m.setattr(
                _DynamicProgram,
                "_terminal_extra",
                lambda self, lv, i, q, n: _levels_extra_reference(self, lv, i, q, n),
            )
            want = planner.dp_backward(*args, **kwargs)
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)
