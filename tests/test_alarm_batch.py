"""The classifier's fast path vectorised over obstacles (`alarm_batch`) against
the scalar fast path it replaces and against the paper's programs.

Oracles: (1) the scalar closed forms, obstacle by obstacle (an `AlarmClassifier`
per obstacle, which runs the scalar path); (2) the paper's LPs and the
distance QP (`method="program"`, Clarabel), an independent algorithm.
"""

import numpy as np
import pytest

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.path import Path
from pfs_drake.prediction.alarm_batch import ObstacleGroup, robot_pose
from pfs_drake.prediction.classifier import (
    BATCH_MIN_OBSTACLES,
    AlarmClassifier,
    AlarmParams,
)

ROBOT = ConvexPolygon.from_box(0.52, 0.30)
PATH = Path([[0, 0], [3, 2], [6, -1], [9, 0]])


def _random_polygon(rng, m):
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, m))
    radius = rng.uniform(0.1, 0.5)
    return ConvexPolygon.from_vertices(
        np.column_stack([radius * np.cos(angles), radius * np.sin(angles)])
    )


def _random_case(rng, polygons):
    """(s, v, estimates): obstacles near the robot, some overlapping it, some
    at rest, some moving parallel to the robot (exactly: a multiple of its
    tangent), the robot sometimes at rest."""
    k = len(polygons)
    s = float(rng.uniform(0.0, PATH.length))
    v = float(rng.choice([0.0, 1.0, rng.uniform(0.0, 2.0)]))
    q = PATH.point(s)
    E = np.zeros((k, 8))
    E[:, 0:2] = np.array([q.x, q.y]) + rng.normal(0.0, 0.8, (k, 2))
    E[:, 2:4] = rng.normal(0.0, 0.5, (k, 2))
    E[rng.random(k) < 0.25, 2:4] = 0.0
    parallel = rng.random(k) < 0.25
    E[parallel, 2:4] = np.array([q.tx, q.ty]) * rng.uniform(-1, 1, (parallel.sum(), 1))
    E[:, 4:6] = rng.normal(0.0, 0.1, (k, 2))
    E[:, 6] = rng.uniform(-3.0, 3.0, k)
    E[:, 7] = rng.normal(0.0, 0.3, k)
    return s, v, E


def _scalar_rows(polygons, params, s, v, E):
    """The scalar fast path, one obstacle at a time."""
    return np.vstack(
        [
            AlarmClassifier(PATH, ROBOT, [p], params).evaluate(s, v, [e])
            for p, e in zip(polygons, E)
        ]
    )


@pytest.mark.parametrize("mode", ["paper", "time_consistent"])
def test_batch_equals_scalar_fast_path(mode):
    """Rows identical to the scalar path on random cases (1e-12 relative and
    absolute: the same formulas in the same order; only the posing of the
    obstacle polygons may round differently, by an ulp or so, and 1e-12 is
    what the case study's reference log allows), including every branch:
    general, parallel and resting bodies, overlapping footprints, mixed
    vertex counts (several groups)."""
    rng = np.random.default_rng(11)
    params = AlarmParams(mode=mode)
    seen = {"overlap": 0, "special": 0, "alarm": 0, "apart": 0}
    for _ in range(120):
        k = int(rng.integers(BATCH_MIN_OBSTACLES, 7))
        counts = rng.choice([3, 4, 6], size=k) if rng.random() < 0.3 else [4] * k
        polygons = [_random_polygon(rng, int(m)) for m in counts]
        s, v, E = _random_case(rng, polygons)
        dut = AlarmClassifier(PATH, ROBOT, polygons, params)
        assert dut._groups, "the vectorised path must be the one under test"
        rows = dut.evaluate(s, v, E)
        ref = _scalar_rows(polygons, params, s, v, E)
        np.testing.assert_allclose(rows, ref, rtol=1e-12, atol=1e-12)
        seen["overlap"] += int(np.sum(ref[:, 3] == 0.0))
        seen["apart"] += int(np.sum(ref[:, 3] > 0.0))
        seen["alarm"] += int(np.sum(ref[:, 0] == 1.0))
        seen["special"] += int(np.sum(np.isinf(ref[:, 1])))
    # The random cases exercised every branch.
    assert min(seen.values()) >= 5, seen


def test_batch_equals_programs():
    """Against the paper's LPs and the distance QP (Clarabel at 1e-12, the QP
    polished on its active set): lambda_max, mu_max to 1e-6 s (the LPs'
    interior-point answer, ~1e-9 relative on these few-second values, plus
    margin), d to 1e-8 m (the polished QP agrees with the closed form to
    ~4e-12 m apart; overlapping pairs give 0 in both), F_a exactly, the
    derivatives to 1e-6 (they use the witnesses, whose direction is
    ill-conditioned only at a measure-zero set of ties)."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(25):
        polygons = [_random_polygon(rng, 4) for _ in range(3)]
        s, v, E = _random_case(rng, polygons)
        v = max(v, 0.5)  # moving robot: general position for the LPs
        E[:, 2:4] = rng.normal(0.0, 0.5, (3, 2))
        fast = AlarmClassifier(PATH, ROBOT, polygons, AlarmParams()).evaluate(s, v, E)
        ref = AlarmClassifier(
            PATH, ROBOT, polygons, AlarmParams(method="program")
        ).evaluate(s, v, E)
        np.testing.assert_array_equal(fast[:, 0], ref[:, 0])
        np.testing.assert_allclose(fast[:, 1:3], ref[:, 1:3], rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(fast[:, 3], ref[:, 3], atol=1e-8)
        apart = ref[:, 3] > 1e-6
        np.testing.assert_allclose(fast[apart, 4:], ref[apart, 4:], atol=1e-6)
        checked += int(apart.sum())
    assert checked >= 20


def test_group_rejects_mixed_vertex_counts():
    with pytest.raises(ValueError, match="vertex count"):
        ObstacleGroup(
            ROBOT, [_random_polygon(np.random.default_rng(0), m) for m in (3, 4)]
        )


def test_leafsystem_uses_cached_pose_and_status():
    """Through the ports: the vectorised rows, the pose cache entry, and an
    uninitialized obstacle (status 0) reported as unknown."""
    rng = np.random.default_rng(2)
    polygons = [_random_polygon(rng, 4) for _ in range(3)]
    s, v, E = _random_case(rng, polygons)
    dut = AlarmClassifier(PATH, ROBOT, polygons, AlarmParams(), use_status=True)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("state").FixValue(context, [s, v])
    for j in range(3):
        dut.GetInputPort(f"obstacle_{j}").FixValue(context, E[j])
        status = np.zeros(dut.GetInputPort(f"obstacle_{j}_status").size())
        status[0] = 0.0 if j == 1 else 1.0
        dut.GetInputPort(f"obstacle_{j}_status").FixValue(context, status)
    rows = dut.GetOutputPort("obstacles").Eval(context).reshape(3, 6)
    ref = _scalar_rows(polygons, AlarmParams(), s, v, E)
    np.testing.assert_allclose(rows[[0, 2]], ref[[0, 2]], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(rows[1], [0.0, -np.inf, -np.inf, np.inf, 0.0, 0.0])
    pose = dut._pose(s)
    expected = robot_pose(PATH, ROBOT, s)
    np.testing.assert_array_equal(pose.Vc, expected.Vc)


def test_non_finite_estimate_is_named():
    polygons = [ConvexPolygon.from_box(0.28, 0.28)] * 2
    dut = AlarmClassifier(PATH, ROBOT, polygons, AlarmParams())
    bad = [[3.0, 1.0, np.nan, 0.0, 0, 0, 0, 0], [4.0, 1.0, 0.0, 0.0, 0, 0, 0, 0]]
    with pytest.raises(ValueError, match="v_obstacle"):
        dut.evaluate(2.0, 1.0, bad)
