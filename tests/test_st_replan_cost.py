"""The s-t planner's cheap replan (issue 22) against the computation it
replaces.

Oracles:
* `predict_poses_stack` and `pose_footprints_stack` (all obstacles at once)
  against `predict_poses` and `pose_footprints` per obstacle;
* a whole simulation on a multi-obstacle scene (the case study plus boxes
  beside, across and far from the path) with the planner as shipped and with
  its occupancy replaced by the per-obstacle loop over the whole grid (no
  broad phase, no stacking: the computation before issue 22) and the DP's
  and decisions' shortcuts by the plain computations (scipy's sparse
  product on every state, no memo, the look-ahead's levels one by one, the
  forward pass on numpy's scalars: tests/test_doomed_states.py's and
  tests/test_dp_forward.py's references): the logs'
  applied u, plan status, cost, decisions and the robot's motion must be
  equal bit for bit;
* the look-ahead's levels and the replan's hard and contact levels as
  unions (`occupancy_graded`'s unions) against the union of the
  per-obstacle masks, the keep penalty from counts against one masked
  table per obstacle (a test of its own too), the velocity sigmas stacked
  against one `block_sigma` per obstacle (in the closed loop);
* the DP's row products on a slice of the row pointers against
  `csr_matrix @ x`;
* the DP's backward recursion on the states within the forward pass's reach
  against the recursion on every state: the same forward profile and cost.

Why bit for bit: every occupancy cell is computed with the same floating-point
operations on the same operands in both (elementwise numpy operations
broadcast over the obstacles, minima and maxima, which do not round; the
covariance's F P F^T is the same matmul per (2, 8) @ (8, 8) slice); a cell
the broad phase skips is one whose lower bound on the distance exceeds the
threshold by more than the rounding (`_BROAD_MARGIN`). So the masks are
equal, and everything downstream (DP, QP, decisions, the diagram) sees the
same input and runs the same deterministic code. The reach-limited DP
computes each of its values with the same sparse row sums (the rows copied
in their order) of the same successors' values.
"""

import dataclasses

import numpy as np
import pytest
from test_doomed_states import _levels_extra_reference
from test_dp_forward import _reference_accel_range, _reference_brake, _reference_forward

from pfs_drake.control.st_planner.params import PASS, YIELD
from pfs_drake.control.st_planner.planner import StPlanner
from pfs_drake.prediction.occupancy import (
    STACKED_MODELS,
    occupancy_levels_from_posed,
    pose_footprints,
    pose_footprints_stack,
    predict_poses,
    predict_poses_stack,
)


def _estimates(rng, k):
    est = rng.normal(0.0, 3.0, (k, 8))
    cov = np.empty((k, 8, 8))
    for j in range(k):
        a = rng.normal(0.0, 0.1, (8, 8))
        cov[j] = a @ a.T
    cov[1] = np.inf  # an unbounded spread: sigma inf
    return est, cov


@pytest.mark.parametrize("model", STACKED_MODELS)
def test_stacked_prediction_equals_per_obstacle(model):
    rng = np.random.default_rng(3)
    est, cov = _estimates(rng, 9)
    times = np.arange(81) * 0.1
    poses, sigma = predict_poses_stack(est, cov, times, model)
    for j in range(len(est)):
        p, s = predict_poses(est[j], cov[j], times, model)
        np.testing.assert_array_equal(poses[j], p)
        # inf where the per-obstacle one has inf (an unbounded spread).
        np.testing.assert_array_equal(sigma[j], s)
    assert np.all(np.isfinite(sigma[0]))
    assert np.all(sigma[1] == np.inf)
    if model == "constant_velocity":
        # Not the constant-acceleration values (the test would otherwise
        # not tell the two branches apart).
        other, _ = predict_poses_stack(est, cov, times)
        assert not np.array_equal(other, poses)


def test_stacked_prediction_rejects_a_turning_model():
    with pytest.raises(ValueError, match="model must be one of"):
        predict_poses_stack(np.zeros((1, 8)), np.eye(8)[None], [0.0], "ctrv")


def test_stacked_inflation_equals_per_obstacle_predict(case_study):
    """`_predict_all`'s one call against `OccupancyPredictor.predict` per
    obstacle, with the acceleration bound on and off (the default
    constant-velocity prediction)."""
    from pfs_drake.sim.diagram import MakePfsDiagram

    scenario, offline = case_study
    diagram, _ = MakePfsDiagram(scenario, controller="st_planner", offline=offline)
    planner = diagram.GetSubsystemByName("pfs_controller").planner
    assert planner.prediction.model in STACKED_MODELS
    rng = np.random.default_rng(7)
    est, cov = _estimates(rng, 6)
    estimates = [est[j] if j != 3 else None for j in range(6)]
    covariances = [cov[j] if j != 3 else None for j in range(6)]
    for a_bound in (0.0, 0.7):
        monkey = planner.prediction
        saved, monkey.a_bound = monkey.a_bound, a_bound
        try:
            got = planner._predict_all(estimates, covariances, planner.tau)
            for j, (e, c) in enumerate(zip(estimates, covariances)):
                if e is None:
                    assert got[j] is None
                    continue
                want = monkey.predict(e, c, planner.tau)
                np.testing.assert_array_equal(got[j][0], want[0])
                np.testing.assert_array_equal(got[j][1], want[1])
        finally:
            monkey.a_bound = saved


def test_stacked_footprints_equal_per_obstacle():
    from pfs_drake.model.geometry import ConvexPolygon

    rng = np.random.default_rng(4)
    # Boxes whose body origin is off their centre (as the recorded cars').
    polygons = [
        ConvexPolygon.from_vertices(
            ConvexPolygon.from_box(rng.uniform(0.2, 4.0), rng.uniform(0.2, 2)).vertices
            + rng.normal(0.0, 0.3, 2)
        )
        for _ in range(5)
    ]
    x, y, yaw = (rng.normal(0.0, 5.0, (5, 7)) for _ in range(3))
    stack = pose_footprints_stack(polygons, x, y, yaw)
    for r, polygon in enumerate(polygons):
        one = pose_footprints(polygon, x[r], y[r], yaw[r])
        rows = slice(r * 7, (r + 1) * 7)
        for name in ("vertices", "normals", "offsets", "centres"):
            np.testing.assert_array_equal(
                getattr(stack, name)[rows], getattr(one, name), err_msg=name
            )
        np.testing.assert_array_equal(stack.radius[rows], one.radius)
    with pytest.raises(ValueError, match="equal vertex counts"):
        triangle = ConvexPolygon.from_vertices([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        pose_footprints_stack([polygons[0], triangle], x[:2], y[:2], yaw[:2])


def _per_obstacle_occupancy(
    self, estimates, covariances, times=None, s_min=0.0, inflation_scale=1.0
):
    """`StPlanner.occupancy_levels` as before issue 22's work: per obstacle,
    its prediction and the closed form on every cell from s_min's on (the
    inflation times inflation_scale, the graded look-ahead's half ring)."""
    times = self.tau if times is None else np.asarray(times, float)
    n_s = len(self.s_grid)
    i_lo = min(max(int(s_min / self._ds), 0), n_s - 2)
    robot = self.robot_grid.take(np.arange(i_lo, n_s))
    soft, hard, contact = [], [], []
    for polygon, est, cov in zip(self.obstacles, estimates, covariances):
        if est is None:
            for out in (soft, hard, contact):
                out.append(np.zeros((len(times), n_s), dtype=bool))
            continue
        poses, inflation = self.prediction.predict(est, cov, times)
        inflation = inflation_scale * inflation
        posed = pose_footprints(polygon, poses[:, 0], poses[:, 1], poses[:, 2])
        c, h, s = occupancy_levels_from_posed(
            robot, posed, self.clearance, self.clearance + inflation, core=0.0
        )
        pad = np.zeros((len(times), i_lo), bool)
        for out, x in zip((contact, hard, soft), (c, h, s)):
            out.append(np.concatenate([pad, x], axis=1))
    return soft, hard, contact


def _per_obstacle_graded(
    self, estimates, covariances, times, s_min, scales, unions=False
):
    """`StPlanner.occupancy_graded` from `_per_obstacle_occupancy` (one
    whole-grid pass per scale), each level asked as a union OR-ed over the
    obstacles with a loop."""
    soft, hard, contact = _per_obstacle_occupancy(
        self, estimates, covariances, times, s_min, scales[0]
    )
    further = [
        _per_obstacle_occupancy(self, estimates, covariances, times, s_min, c)[0]
        for c in scales[1:]
    ]
    names = ["contact", "hard", "soft", *(f"further_{i}" for i in range(len(further)))]
    wanted = set(names) if unions is True else set(unions or ())
    out = []
    for name, masks in zip(names, (contact, hard, soft, *further)):
        if name in wanted:
            union = np.zeros_like(masks[0])
            for m in masks:
                union |= m
            masks = union
        out.append(masks)
    contact, hard, soft, *further = out
    return soft, hard, contact, further


def keep_penalty_loop(extents, decisions, w, n_t, n_s):
    """The keep penalty as `StPlanner._keep_penalty` added it before issue
    22's fifth round: one masked table per obstacle."""
    pen = np.zeros((n_t, n_s))
    index = np.arange(n_s)
    for (rows, first, last), dec in zip(extents, decisions):
        if dec == PASS:
            other_side = index[None, :] < first[:, None]
        else:
            other_side = index[None, :] > last[:, None]
        pen[rows] += np.where(other_side, w, 0.0)
    return pen


@pytest.mark.parametrize("seed", range(4))
def test_keep_penalty_equals_the_masked_sum(seed):
    """`keep_penalty` (counts and sequential sums) against the loop, on
    many obstacles over the same cells (up to 60 sums of w = 0.1 per cell,
    where n w and the sequential sum differ), empty extents, and the
    first and last cells of the grid."""
    from pfs_drake.control.st_planner.occupancy import _row_extents, keep_penalty

    rng = np.random.default_rng(seed)
    n_t, n_s, k = 21, 37, 60
    occ = rng.random((k, n_t, n_s)) < rng.uniform(0.0, 0.2, (k, 1, 1))
    occ[0] = False
    occ[1, :, 0] = True
    occ[2, :, -1] = True
    extents = [_row_extents(o) for o in occ]
    decisions = rng.choice([PASS, YIELD], k)
    w = [0.1, 1.0 / 3.0, 2.5][seed % 3]
    got = keep_penalty(extents, decisions, w, n_t, n_s)
    want = keep_penalty_loop(extents, decisions, w, n_t, n_s)
    np.testing.assert_array_equal(got, want)
    assert np.max(want) > 20 * w  # many obstacles add to one cell
    assert not np.array_equal(np.arange(61) * 0.1, np.cumsum(np.full(61, 0.1)) - 0.1)


def _velocity_sigmas_loop(covariances, rows):
    """`settle.velocity_sigmas` obstacle by obstacle (`block_sigma`)."""
    from pfs_drake.prediction.covering import block_sigma

    return np.array([block_sigma(covariances[j], "velocity") for j in rows])


def _scene(case_study, n_boxes=9, seed=5):
    """The case study (allocation none) plus boxes near the path (some
    crossing it), and two far from it (culled)."""
    scenario, offline = case_study
    box = scenario.obstacles[0]
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.1, 0.9, n_boxes) * offline.path.length
    x, y, theta = offline.path.pose_2d(s)
    side = rng.choice([-1.0, 1.0], n_boxes) * rng.uniform(0.6, 2.0, n_boxes)
    extras = []
    for k in range(n_boxes):
        normal = np.array([-np.sin(theta[k]), np.cos(theta[k])])
        p = np.array([x[k], y[k]]) + side[k] * normal
        v = -0.25 * np.sign(side[k]) * normal if k % 3 == 0 else 0.1 * normal
        extras.append(
            dataclasses.replace(
                box, name=f"b{k}", position=p.tolist(), velocity=v.tolist()
            )
        )
    for k in range(2):
        extras.append(
            dataclasses.replace(box, name=f"far{k}", position=[40.0 + 5 * k, -30.0])
        )
    return dataclasses.replace(
        scenario,
        obstacles=[box, *extras],
        controller=dataclasses.replace(
            scenario.controller, allocation_formulation="none"
        ),
    ), offline


def test_simulation_equals_the_straightforward_replan(case_study, monkeypatch):
    """The whole closed loop with the replan's fast paths and with each
    replaced by the computation it stands for: the per-obstacle occupancy
    on the whole grid (`_per_obstacle_occupancy`, its prediction per
    obstacle too), the DP's products as `csr_matrix @ W` on every block
    (scipy's own path, no slicing to the reach), the occupancies' extents
    recomputed at every use (no memo), the terminal look-ahead cost level
    by level, the forward pass and braking profile on numpy's scalars."""
    from pfs_drake.control.st_planner import dp, settle
    from pfs_drake.control.st_planner import occupancy as st_occupancy
    from pfs_drake.control.st_planner import planner as planner_module
    from pfs_drake.sim.simulate import simulate

    scenario, offline = _scene(case_study)
    fast = simulate(scenario, controller="st_planner", offline=offline)
    monkeypatch.setattr(StPlanner, "occupancy_levels", _per_obstacle_occupancy)
    # The replan and the look-ahead ask `occupancy_graded` (the levels
    # they read only as unions: fifth round).
    monkeypatch.setattr(StPlanner, "occupancy_graded", _per_obstacle_graded)
    monkeypatch.setattr(dp, "_csr_matvec", None)
    monkeypatch.setattr(dp, "_DP_SLICE_ROWS", 10**12)
    monkeypatch.setattr(
        StPlanner, "row_extents", lambda self, occ: st_occupancy._row_extents(occ)
    )
    # The fourth round's: the look-ahead levels one by one (not packed),
    # the forward pass, braking profile and acceleration range on numpy's
    # scalars (not inlined, not Python floats).
    monkeypatch.setattr(StPlanner, "_terminal_extra", _levels_extra_reference)
    monkeypatch.setattr(StPlanner, "dp_forward", _reference_forward)
    monkeypatch.setattr(StPlanner, "brake_profile", _reference_brake)
    monkeypatch.setattr(StPlanner, "_state_accel_range", _reference_accel_range)
    # The fifth round's: the keep penalty table by table, the velocity
    # sigmas obstacle by obstacle.
    monkeypatch.setattr(st_occupancy, "keep_penalty", keep_penalty_loop)
    monkeypatch.setattr(planner_module, "keep_penalty", keep_penalty_loop)
    monkeypatch.setattr(settle, "velocity_sigmas", _velocity_sigmas_loop)
    slow = simulate(scenario, controller="st_planner", offline=offline)
    status = fast.column("plan_status")
    # The scene exercises the planner: it plans (not only the nominal) and
    # decides about several obstacles.
    assert np.any(status > 0)
    decided = [
        j
        for j in range(len(scenario.obstacles))
        if np.any(fast.column(f"obs{j}_plan_decision") != 0)
    ]
    assert len(decided) >= 2, decided
    names = [c for c in fast.columns if not c.endswith("_ms")]
    assert "u" in names or any(c.startswith("u") for c in names)
    assert fast.columns == slow.columns
    for name in names:
        np.testing.assert_array_equal(
            fast.column(name), slow.column(name), err_msg=name
        )


@pytest.fixture(scope="module")
def planner(case_study):
    from pfs_drake.sim.diagram import MakePfsDiagram

    scenario, offline = _scene(case_study)
    diagram, _ = MakePfsDiagram(scenario, controller="st_planner", offline=offline)
    return diagram.GetSubsystemByName("pfs_controller").planner


@pytest.mark.parametrize("seed", range(4))
def test_dp_within_reach_equals_the_full_dp(planner, monkeypatch, seed):
    """The backward recursion on the states within the forward pass's reach
    (`dp_backward(..., v0=)`) against every state: the forward pass's
    profile and cost bit for bit (the same sums of the same values, see the
    module docstring), the computed states' values too, and some states
    left out (else the test would pass vacuously). Every layer is sliced
    (`_DP_SLICE_ROWS` 0), not only on long paths."""
    from pfs_drake.control.st_planner import dp
    from pfs_drake.control.st_planner.params import _BLOCKED, _CLEAR, _SOFT

    monkeypatch.setattr(dp, "_DP_SLICE_ROWS", 0)
    rng = np.random.default_rng(seed)
    n_s = len(planner.s_grid)
    cost = np.zeros((planner.N + 1, n_s))
    for _ in range(6):  # random blobs of occupancy levels
        k0, i0 = rng.integers(0, planner.N), rng.integers(0, n_s)
        level = rng.choice([_SOFT, _CLEAR, _BLOCKED])
        cost[k0 : k0 + rng.integers(3, 30), i0 : i0 + rng.integers(2, 15)] = level
    later = np.zeros((40, n_s), bool)
    later[:, rng.integers(0, n_s) :] = seed % 2 == 0
    s0 = float(rng.uniform(0.0, 0.3 * planner.s_f))
    # Above the band's top speed too (the forward pass's first step).
    v0 = float(rng.uniform(0.0, 1.5 * planner.v_top))
    s_ref = np.linspace(s0, planner.s_f, planner.N // planner.params.dp_substeps + 1)
    full = planner.dp_backward(cost, s_ref, s_min=s0, later=later)
    part = planner.dp_backward(cost, s_ref, s_min=s0, later=later, v0=v0)
    for a, b in zip(
        planner.dp_forward(full, s0, v0, 0.0), planner.dp_forward(part, s0, v0, 0.0)
    ):
        np.testing.assert_array_equal(a, b)
    skipped = 0
    for w_full, w_part in zip(full, part):
        done = np.isfinite(w_part)
        np.testing.assert_array_equal(w_part[done], w_full[done])
        skipped += np.sum(~done & np.isfinite(w_full))
    assert skipped > 0


def test_row_products_equal_the_sparse_product():
    """`dp._row_products` (scipy's CSR kernel on views) against
    `csr_matrix @ x` and its own fallback: bit for bit (the same kernel
    summing each row's entries in their stored order), on a slice of the rows
    (its pointers into the whole arrays, as the DP's slices)."""
    import scipy.sparse

    from pfs_drake.control.st_planner import dp

    rng = np.random.default_rng(11)
    A = scipy.sparse.random(300, 80, density=0.05, random_state=12, format="csr")
    x = rng.normal(size=80)
    x[3] = np.inf  # unset successors are +inf in the DP
    r0, r1 = 40, 260
    assert A.indptr[r0] > 0  # the slice's pointers are not rebased
    ptr = A.indptr[r0 : r1 + 1]
    want = A[r0:r1] @ x
    got = dp._row_products(ptr, A.indices, A.data, 80, x)
    np.testing.assert_array_equal(got, want)
    saved, dp._csr_matvec = dp._csr_matvec, None
    try:
        fallback = dp._row_products(ptr, A.indices, A.data, 80, x)
    finally:
        dp._csr_matvec = saved
    np.testing.assert_array_equal(fallback, want)
    assert saved is not None  # the fast path was the one measured
