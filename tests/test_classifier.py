import numpy as np
import pytest

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.path import Path
from pfs_drake.prediction.alarm_function import alarm
from pfs_drake.prediction.classifier import AlarmClassifier, AlarmParams, summarize

ROBOT = ConvexPolygon.from_box(0.52, 0.30)
SQUARE = ConvexPolygon.from_box(0.28, 0.28)
PATH = Path([[0, 0], [10, 0]])  # straight along x: pose and velocity by hand


def _eval(dut, state, estimates):
    context = dut.CreateDefaultContext()
    dut.GetInputPort("state").FixValue(context, state)
    for j, est in enumerate(estimates):
        dut.GetInputPort(f"obstacle_{j}").FixValue(context, est)
    return (
        dut.GetOutputPort("obstacles").Eval(context).reshape(-1, 6),
        dut.GetOutputPort("summary").Eval(context),
    )


@pytest.mark.parametrize("method", ["closed_form", "program"])
def test_crossing_obstacle_alarms(method):
    # Robot at x = 2 moving +x at 1 m/s; obstacle at (5, -3) moving +y at 1 m/s:
    # both reach the crossing at x = 5, y = 0 in ~3 s.
    dut = AlarmClassifier(
        PATH,
        ROBOT,
        [SQUARE] * 3,
        AlarmParams(lambda_alarm=5, mu_alarm=5, method=method),
    )
    crossing = [5.0, -3.0, 0.0, 1.0, 0, 0, 0.0, 0.0]
    ahead = [5.0, 0.0, 0.5, 0.0, 0, 0, 0.0, 0.0]  # ahead, parallel: unbounded
    beside = [5.0, 3.0, 1.0, 0.0, 0, 0, 0.0, 0.0]  # parallel strips miss: S empty
    rows, summary = _eval(dut, [2.0, 1.0], [crossing, ahead, beside])
    F_a, lam, mu, d, dd_ds, dd_dt = rows[0]
    assert F_a == 1.0
    # Closed form by hand: the robot's swept strip reaches x = 5 + 0.14 at
    # lambda = 5.14 - 2 + 0.26 ... its maximum is when the back edge (x - 0.26)
    # passes the obstacle's far side x = 5.14: lambda_max = 5.14 + 0.26 - 2 = 3.4 s;
    # mu_max = 0.15 + 0.14 + 3 = 3.29 s.
    assert lam == pytest.approx(3.4, abs=1e-9)
    assert mu == pytest.approx(3.29, abs=1e-9)
    # Distance: corner (2.26, -0.15) to corner (4.86, -2.86).
    assert d == pytest.approx(np.hypot(2.6, 2.71), abs=1e-9)
    assert rows[1, 0] == 0.0 and rows[1, 1] == np.inf  # spec 3.1: unbounded => F_a = 0
    assert rows[2, 0] == 0.0 and rows[2, 1] == -np.inf  # empty S => F_a = 0
    np.testing.assert_allclose(summary, summarize(rows))
    assert summary[0] == 1.0 and summary[3] == pytest.approx(min(rows[:, 3]))


def test_matches_library_call_on_curved_path():
    path = Path([[0, 0], [3, 2], [6, -1], [9, 0]])
    dut = AlarmClassifier(path, ROBOT, [SQUARE], AlarmParams())
    s, v = 3.0, 1.5
    est = [4.0, 1.5, 0.2, -0.4, 0, 0, 0.3, 0.1]
    rows, _ = _eval(dut, [s, v], [est])
    p, t, th = path.position(s), path.tangent(s), float(path.theta(s))
    expected = alarm(
        ROBOT.posed(th, p[:2]),
        v * t[:2] / np.linalg.norm(t[:2]),
        SQUARE.posed(0.3, [4.0, 1.5]),
        [0.2, -0.4],
        lambda_alarm=4.0,
        mu_alarm=4.0,
    )
    assert rows[0, 0] == expected.alarm
    assert rows[0, 1] == pytest.approx(expected.lambda_max)


@pytest.mark.parametrize("slope", [0.0, 0.4])
def test_exact_and_numerical_derivatives_agree(slope):
    # On a grade (slope 0.4) the horizontal tangent is shorter than 1: the exact
    # dd/ds must use dr_xy/ds, as the numerical derivative of d(s, t) does.
    from pfs_drake.model.path import PlaneTerrain

    terrain = PlaneTerrain(slope_x=slope) if slope else None
    path = Path([[0, 0], [3, 2], [6, -1], [9, 0]], terrain=terrain)
    est = [4.5, 3.0, 0.3, -0.5, 0, 0, 0.2, 0.3]
    exact = AlarmClassifier(path, ROBOT, [SQUARE], AlarmParams(derivatives="exact"))
    numeric = AlarmClassifier(
        path,
        ROBOT,
        [SQUARE],
        AlarmParams(derivatives="numerical", fd_step_s=1e-5, fd_step_t=1e-5),
    )
    r1, _ = _eval(exact, [3.0, 1.0], [est])
    r2, _ = _eval(numeric, [3.0, 1.0], [est])
    # Central differences, step 1e-5: O(h^2) truncation, ~1e-11/h round-off.
    np.testing.assert_allclose(r1[0, 4:], r2[0, 4:], atol=1e-6)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(lambda_alarm=0.0), "alarm.lambda_alarm"),
        (dict(method="lp"), "alarm.method"),
        (dict(derivatives="smooth"), "alarm.derivatives"),
        (dict(mode="eager"), "eager"),
    ],
)
def test_bad_params(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AlarmParams(**kwargs)


def test_scalar_rows_are_the_library_calls_bit_for_bit():
    # The one-obstacle fast path works on Python floats (`_evaluate_floats`);
    # the oracle is the public calls on arrays, composed as the classifier's
    # docstring says (posed robot at r(s), V_r = v t_xy, the obstacle posed
    # from its estimate, `polygon_distance` and `distance_derivatives`). The
    # logs of the reference runs depend on equal floats, not close ones.
    from pfs_drake.model.path import PlaneTerrain
    from pfs_drake.prediction.distance import distance_derivatives, polygon_distance

    path = Path([[0, 0], [3, 2], [6, -1], [9, 0]], terrain=PlaneTerrain(0.1, 0.05))
    dut = AlarmClassifier(path, ROBOT, [SQUARE], AlarmParams())
    rng = np.random.default_rng(5)
    for _ in range(300):
        s, v = rng.uniform(0.0, path.length), rng.uniform(0.0, 2.0)
        q = path.point(s)
        xy = rng.normal(size=2) * 0.8 + [q.x, q.y]  # near: overlaps and misses
        est = [*xy, *rng.normal(size=2), 0.0, 0.0, rng.uniform(-4, 4), rng.normal()]
        rows, _ = _eval(dut, [s, v], [est])
        robot = ROBOT.posed(q.theta, np.array([q.x, q.y]))
        obstacle = SQUARE.posed(est[6], np.array(est[:2]))
        tangent = np.array([q.tx, q.ty])
        a = alarm(robot, v * tangent, obstacle, est[2:4], lambda_alarm=4, mu_alarm=4)
        dist = polygon_distance(robot, obstacle)
        der = distance_derivatives(
            dist,
            path_point=np.array([q.x, q.y]),
            path_tangent=tangent,
            yaw_per_length=q.f,
            obstacle_velocity=est[2:4],
            obstacle_yaw_rate=est[7],
            obstacle_center=est[:2],
        )
        expected = [
            a.alarm,
            a.lambda_max,
            a.mu_max,
            dist.distance,
            der.dd_ds,
            der.dd_dt,
        ]
        np.testing.assert_array_equal(rows[0], expected)


@pytest.mark.parametrize(
    "state, estimate, message",
    [
        ([2.0, np.nan], [5.0, 0.0, 0.1, 0.0, 0, 0, 0.0, 0.0], "v_robot"),
        ([2.0, 1.0], [5.0, 0.0, np.inf, 0.0, 0, 0, 0.0, 0.0], "v_obstacle"),
        ([2.0, 1.0], [np.nan, 0.0, 0.1, 0.0, 0, 0, 0.0, 0.0], "finite poses"),
    ],
)
def test_one_obstacle_rows_name_a_non_finite_input(state, estimate, message):
    """The one-obstacle path skips the per-call checks of `alarm` and
    `polygon_distance_floats` but still names a non-finite velocity or
    pose, as those checks do."""
    dut = AlarmClassifier(PATH, ROBOT, [SQUARE], AlarmParams())
    with pytest.raises(ValueError, match=message):
        _eval(dut, state, [estimate])
