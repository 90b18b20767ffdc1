"""`dp_forward` (control/st_planner/dp.py) inlines the per-state helpers it
called (`_state_accel_range`, `_uniform`, `_interp_state`): the same
operations in the same order on the same doubles. Compared here, bit for
bit, with that forward pass as it was written on the helpers (the
reference below), on random cost-to-go layers (finite, blocked, +inf and
NaN entries) from random states: at rest, rolling back, above the band,
at and beyond the goal, under the actuator and the friction limits (whose
NaN region makes the pass brake as the actuators allow)."""

import math

import numpy as np
import pytest

from pfs_drake.control.st_planner import StPlanner, StPlannerParams
from pfs_drake.control.st_planner.params import _BLOCKED
from pfs_drake.control.st_planner.profile import _step
from pfs_drake.model.geometry import ConvexPolygon

BOX = ConvexPolygon.from_vertices(
    np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]])
)
PARAMS = StPlannerParams(horizon=3.0, dt_plan=0.1, ds=0.1, dv=0.2)


def _reference_accel_range(planner, s, v):
    """021ac7b's `_state_accel_range`: `ForceLimits.at` (numpy scalars)
    and `_uniform`."""
    lo, hi = planner.limits.at(s, v)
    M_l, a_l, gz_l, _, _ = planner._lists()
    M = planner._uniform(M_l, s)
    a, gz = planner._uniform(a_l, s), planner._uniform(gz_l, s)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = -planner.robot.U2, -planner.robot.U2
    return (lo - a * v * v - gz) / M, (hi - a * v * v - gz) / M


def _reference_brake(planner, s0, v0, n=None):
    """021ac7b's `brake_profile` (numpy's `_step`)."""
    dt = planner.params.dt_plan
    n = planner.N if n is None else int(n)
    s, v, a = [s0], [v0], []
    for _ in range(n):
        if v[-1] <= 0:
            rest = n - len(a)
            a.extend([0.0] * rest)
            s.extend([s[-1]] * rest)
            v.extend([v[-1]] * rest)
            break
        a_lo, _ = _reference_accel_range(planner, s[-1], v[-1])
        acc = min(a_lo, 0.0)
        s1, v1 = _step(s[-1], v[-1], acc, dt, planner.s_f)
        a.append(acc)
        s.append(float(s1))
        v.append(float(v1))
    a.append(0.0)
    return np.array(s), np.array(v), np.array(a)


def _reference_forward(planner, W_layers, s0, v0, a0):
    """The forward pass on the helpers (021ac7b's `dp_forward`)."""
    p = planner.params
    dt = planner.dp_dt
    s_f = planner.s_f
    w_acc, w_jerk = dt * p.w_acc, dt * p.w_jerk
    _, _, _, vmax_l, fractions = planner._lists()
    v0 = max(v0, 0.0)
    s_out, v_out, a_out = [s0], [v0], []
    s, v, a_prev = s0, v0, a0
    cost0 = None
    for W in W_layers:
        a_lo, a_hi = _reference_accel_range(planner, s, v)
        top = max(a_lo, a_hi)
        best, best_step = math.inf, None
        for f in fractions:
            acc = -f * a_lo if f < 0 else f * a_hi
            acc = min(max(acc, a_lo), top)
            v1 = v + acc * dt
            if v1 < 0.0:
                s1, v1 = s + v * v / (-2.0 * acc), 0.0
            else:
                s1 = s + 0.5 * (v + v1) * dt
            s1 = min(s1, s_f)
            cap = planner._uniform(vmax_l, s1)
            if v1 > cap:
                v1 = cap
                s1 = min(s + 0.5 * (v + v1) * dt, s_f)
                acc = (v1 - v) / dt
            jerk = (acc - a_prev) / dt
            val = (
                w_acc * acc * acc
                + w_jerk * jerk * jerk
                + planner._interp_state(W, s1, v1)
            )
            if val < best:
                best, best_step = val, (acc, s1, v1)
        if best_step is None:
            acc = a_lo
            s1, v1 = _step(s, v, acc, dt, s_f)
            best, best_step = _BLOCKED, (acc, float(s1), float(v1))
        if cost0 is None:
            cost0 = best
        acc, s, v = best_step
        a_out.append(acc)
        s_out.append(s)
        v_out.append(v)
        a_prev = acc
    return np.array(s_out), np.array(v_out), np.array(a_out), float(cost0)


@pytest.fixture(scope="module", params=["actuator", "friction"])
def planner(case_study, request):
    _, offline = case_study
    return StPlanner(
        offline.path,
        offline.robot,
        offline.band,
        offline.optimal,
        offline.nominal,
        [BOX],
        PARAMS,
        limits=request.param,
    )


def _layers(rng, planner, kind):
    K = planner.N // planner.params.dp_substeps
    n = planner.num_states
    if kind == "smooth":  # a cost-to-go like the DP's: decreasing in s
        s = np.repeat(planner.s_grid, len(planner.v_grid))
        base = planner.s_f - s
        return [base + rng.random(n) * 0.1 for _ in range(K)]
    layers = []
    for _ in range(K):
        W = rng.random(n) * 10.0
        W[rng.random(n) < 0.2] = _BLOCKED
        W[rng.random(n) < 0.1] = np.inf
        if kind == "nan":
            W[rng.random(n) < 0.05] = np.nan
        if kind == "ties":  # equal values: the first candidate wins in both
            W = np.round(W, 0)
        layers.append(W)
    if kind == "all_nan":
        layers = [np.full(n, np.nan) for _ in range(K)]
    return layers


KINDS = ["smooth", "random", "nan", "ties", "all_nan"]


@pytest.mark.parametrize("kind", KINDS)
def test_inlined_forward_pass_equals_the_helpers(planner, kind):
    rng = np.random.default_rng(KINDS.index(kind))
    v_top = planner.v_top
    starts = [
        (0.0, 0.0, 0.0),
        (0.0, -0.05, 0.3),
        (planner.s_f, 0.0, 0.0),
        (planner.s_f + 0.3, 0.2, -1.0),
    ]
    starts += [(planner.s_f * 0.5, 1.5 * v_top + 0.5, 0.0)]  # above the band
    for _ in range(12):
        starts.append(
            (
                float(rng.uniform(0.0, planner.s_f)),
                float(rng.uniform(0.0, 1.3 * v_top)),
                float(rng.uniform(-1.0, 1.0)),
            )
        )
    layers = _layers(rng, planner, kind)
    for s0, v0, a0 in starts:
        with np.errstate(invalid="ignore"):  # 0 * inf in the interpolation
            got = planner.dp_forward(layers, s0, v0, a0)
            want = _reference_forward(planner, layers, s0, v0, a0)
        for g, w in zip(got[:3], want[:3]):
            np.testing.assert_array_equal(g, w)
        assert got[3] == want[3] or (math.isnan(got[3]) and math.isnan(want[3]))


def test_forward_pass_equal_on_dp_layers(planner, case_study):
    """On the backward recursion's own layers (an occupied crossing band)."""
    n_t, n_s = planner.N + 1, len(planner.s_grid)
    occ = np.zeros((n_t, n_s), dtype=bool)
    occ[10:20, n_s // 3 : n_s // 3 + 15] = True
    s_ref = planner.reference(0.0, planner.initial_retiming())[0][
        :: planner.params.dp_substeps
    ]
    for s0, v0 in ((0.0, 0.0), (0.4, 0.3), (1.0, planner.v_top)):
        W = planner.dp_backward(occ, s_ref, s_min=s0, v0=v0)
        got = planner.dp_forward(W, s0, v0, 0.0)
        want = _reference_forward(planner, W, s0, v0, 0.0)
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)


def test_brake_profile_and_accel_range_equal_the_numpy_forms(planner):
    """`brake_profile` (scalar steps) and `_state_accel_range` (Python
    floats) equal their numpy-scalar forms bit for bit, from random states
    (rest, rolling back, above the band, beyond the goal), any n."""
    rng = np.random.default_rng(3)
    states = [(0.0, 0.0), (0.0, -0.1), (planner.s_f, 0.3), (planner.s_f + 1.0, 0.5)]
    states += [(0.5 * planner.s_f, 2.0 * planner.v_top)]
    states += [
        (float(rng.uniform(0, planner.s_f)), float(rng.uniform(0, 1.3 * planner.v_top)))
        for _ in range(40)
    ]
    for k, (s0, v0) in enumerate(states):
        got = planner._state_accel_range(s0, v0)
        want = _reference_accel_range(planner, s0, v0)
        assert got == want or np.array_equal(got, want, equal_nan=True)
        n = None if k % 3 else int(rng.integers(0, 30))
        for g, w in zip(
            planner.brake_profile(s0, v0, n), _reference_brake(planner, s0, v0, n)
        ):
            np.testing.assert_array_equal(g, w)
