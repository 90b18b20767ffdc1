"""Trajectory obstacles (issue 26 item 1): tabulated samples interpolated by a
Drake PiecewisePolynomial, a lifetime, and presence through the sensor, the
estimator, the classifier, the controllers and the log."""

import csv
import dataclasses
import os
import shutil

import numpy as np
import pytest

from pfs_drake.app.cli import main
from pfs_drake.estimation.estimator import (
    EstimatorParams,
    EstimatorStatus,
    SensorParams,
    SimulateObstacleTracking,
)
from pfs_drake.model.obstacle import (
    MAX_SAMPLE_ACCELERATION,
    MAX_SAMPLE_SPEED,
    ObstacleMotion,
    TrajectoryMotion,
    TrajectorySampleError,
)
from pfs_drake.scenario import (
    ObstacleConfig,
    ScenarioError,
    check_scenario,
    load_scenario,
    plan_offline,
)
from pfs_drake.sim.diagram import DiagramOptions
from pfs_drake.sim.simulate import run_diagram, simulate

ROOT = os.path.join(os.path.dirname(__file__), "..")
SCENARIOS = os.path.join(ROOT, "diagrams", "scenarios")
CASE_STUDY = os.path.join(SCENARIOS, "kyriakopoulos1993.yaml")
RECORDED = os.path.join(SCENARIOS, "recorded_crossing.yaml")
STATUS = {name: i for i, name in enumerate(EstimatorStatus.get_fields())}


def circle_samples(t, radius=10.0, omega=0.5):
    """[t, x, y, yaw] on a circle (counter-clockwise, yaw the heading)."""
    t = np.asarray(t, dtype=float)
    angle = omega * t
    return np.column_stack(
        [t, radius * np.cos(angle), radius * np.sin(angle), angle + np.pi / 2]
    )


# -- interpolation -------------------------------------------------------------


@pytest.mark.parametrize("interpolation", ["cubic_hermite", "first_order_hold"])
def test_interpolation_is_exact_at_the_knots(interpolation):
    rng = np.random.default_rng(26)
    t = np.cumsum(rng.uniform(0.05, 0.2, 30))
    samples = np.column_stack(
        [t, rng.uniform(-5, 5, 30).cumsum() * 0.01, np.sin(t), 0.3 * t]
    )
    dut = TrajectoryMotion(samples, interpolation)
    # Exact to rounding: the polynomial of each segment evaluated at its ends
    # (Drake stores segments in local time; 1e-12 m covers the round-off of a
    # cubic in t - t_k with |values| < 10).
    np.testing.assert_allclose(dut.pose_at(t[:-1]), samples[:-1, 1:], atol=1e-12)
    np.testing.assert_allclose(dut.pose_at(t[-1]), samples[-1, 1:], atol=1e-12)


def test_hermite_reproduces_a_circle_within_its_error_bound():
    # Knot spacing h = 0.1 s; radius R = 10 m, omega = 0.5 rad/s: |p'''| =
    # R omega^3, |p''''| = R omega^4. The bound (TrajectoryMotion's docstring):
    # h^4 R omega^4 / 384 (Hermite remainder) + h^3 R omega^3 / 12 (the
    # finite-difference slopes' error h^2/3 |p'''| at the ends, times h/4) =
    # 1.04e-4 m.
    h, R, w = 0.1, 10.0, 0.5
    dut = TrajectoryMotion(circle_samples(np.arange(0.0, 8.0 + h / 2, h), R, w))
    t = np.linspace(0.0, 7.999, 4001)
    truth = circle_samples(t, R, w)
    error = np.linalg.norm(dut.pose_at(t)[:, :2] - truth[:, 1:3], axis=1)
    bound = h**4 * R * w**4 / 384 + h**3 * R * w**3 / 12
    assert error.max() <= bound
    # Inside (away from the one-sided end slopes) the slopes' error is h^2/6
    # |p'''|: half the end bound, and the measured error is below it too.
    inside = (t > 2 * h) & (t < 8.0 - 2 * h)
    assert error[inside].max() <= h**4 * R * w**4 / 384 + h**3 * R * w**3 / 24
    # The yaw is the heading, linear in t: reproduced to rounding.
    np.testing.assert_allclose(dut.pose_at(t)[:, 2], truth[:, 3], atol=1e-9)
    # The velocity against the closed form R omega (-sin, cos): the slope
    # error h^2/3 R omega^3 = 4.2e-3 m/s at the ends bounds it.
    v = dut.velocity_at(t)
    v_true = R * w * np.column_stack([-np.sin(w * t), np.cos(w * t)])
    assert np.abs(v - v_true).max() <= h**2 / 3 * R * w**3


def test_hermite_is_exact_on_a_parabola_with_uneven_knots():
    # The 3-point slopes are exact on a quadratic, and a cubic Hermite with
    # exact slopes reproduces it: position, velocity and acceleration to
    # rounding (an independent oracle for the slopes of unequal spacing).
    t = np.array([0.0, 0.13, 0.3, 0.34, 0.9, 1.4])
    p0, v0, a = np.array([1.0, -2.0]), np.array([3.0, 0.5]), np.array([-1.2, 2.0])

    def p(t):
        return p0 + v0 * t[:, None] + 0.5 * a * t[:, None] ** 2

    samples = np.column_stack([t, p(t), 0.1 * t])
    dut = TrajectoryMotion(samples)
    tt = np.linspace(0.0, 1.39, 200)
    np.testing.assert_allclose(dut.pose_at(tt)[:, :2], p(tt), atol=1e-12)
    state = dut.state_at(tt)
    np.testing.assert_allclose(state[:, 2:4], v0 + a * tt[:, None], atol=1e-11)
    np.testing.assert_allclose(state[:, 4:6], np.broadcast_to(a, (200, 2)), atol=1e-9)
    np.testing.assert_allclose(state[:, 7], 0.1, atol=1e-12)


def test_first_order_hold_is_piecewise_linear():
    samples = np.array(
        [[1.0, 0.0, 0.0, 0.0], [2.0, 1.0, 2.0, 0.5], [4.0, 1.0, 0.0, 1.0]]
    )
    dut = TrajectoryMotion(samples, "first_order_hold")
    np.testing.assert_allclose(dut.pose_at(1.5), [0.5, 1.0, 0.25])
    np.testing.assert_allclose(dut.pose_at(3.0), [1.0, 1.0, 0.75])
    np.testing.assert_allclose(dut.velocity_at(np.array([1.5, 3.0])), [[1, 2], [0, -1]])
    np.testing.assert_allclose(dut.state_at(3.0)[4:6], 0.0)  # no acceleration


def test_the_yaw_is_unwrapped():
    # A yaw wrapped at +-pi (as a recording gives it) turns the short way.
    samples = np.array(
        [[0.0, 0.0, 0.0, 3.0], [1.0, 1.0, 0.0, -3.0], [2.0, 2.0, 0.0, -2.9]]
    )
    dut = TrajectoryMotion(samples)
    np.testing.assert_allclose(
        dut.samples[:, 3], [3.0, 2 * np.pi - 3.0, 2 * np.pi - 2.9]
    )
    yaw = dut.pose_at(np.linspace(0.0, 2.0, 50))[:, 2]
    assert np.all(np.abs(np.diff(yaw)) < 0.1)


def test_lifetime_absent_before_the_first_and_from_the_last_sample():
    samples = circle_samples([2.0, 2.5, 3.0, 3.5])
    dut = TrajectoryMotion(samples)
    assert dut.lifetime == (2.0, 3.5)
    t = np.array([0.0, 1.999, 2.0, 3.0, 3.4999, 3.5, 10.0])
    np.testing.assert_array_equal(
        dut.present_at(t), [False, False, True, True, True, False, False]
    )
    presence = dut.presence(t_end=5.0)
    np.testing.assert_array_equal(
        [presence.value(x)[0, 0] for x in t], dut.present_at(t).astype(float)
    )
    # Absent: the end pose is held (a placeholder), nothing moves.
    np.testing.assert_allclose(dut.pose_at(0.0), samples[0, 1:])
    np.testing.assert_allclose(dut.pose_at(10.0), samples[-1, 1:])
    np.testing.assert_array_equal(dut.state_at(np.array([0.0, 10.0]))[:, 2:6], 0.0)
    np.testing.assert_array_equal(dut.state_at(np.array([0.0, 10.0]))[:, 7], 0.0)
    # Present from t = 0: the presence starts at 1.
    assert TrajectoryMotion(circle_samples([0.0, 1.0])).presence(2.0).value(0.0) == 1
    # The paper's obstacle has no lifetime.
    motion = ObstacleMotion([0, 0], [1, 0])
    assert motion.lifetime is None and motion.presence(5.0) is None
    assert motion.present_at(np.array([0.0, 100.0])).all()


@pytest.mark.parametrize(
    "samples, row, text",
    [
        ([[0.0, 0, 0, 0]], None, "at least 2 samples"),
        ([[0.0, 0, 0, 0], [0.0, 1, 0, 0]], 1, "increase strictly"),
        ([[0.0, 0, 0, 0], [1.0, 0, 0, 0], [0.5, 0, 0, 0]], 2, "increase strictly"),
        ([[0.0, 0, 0, 0], [1.0, np.nan, 0, 0]], 1, "not finite"),
        ([[-1.0, 0, 0, 0], [1.0, 0, 0, 0]], 0, "t >= 0"),
        ([[0.0, 0, 0, 0], [1.0, 1.01 * MAX_SAMPLE_SPEED, 0, 0]], 1, "faster than"),
        (
            [
                [0.0, 0, 0, 0],
                [1.0, 0, 0, 0],
                [2.0, 1.01 * MAX_SAMPLE_ACCELERATION, 0, 0],
            ],
            1,
            "an acceleration of",
        ),
    ],
)
def test_bad_samples_name_the_row(samples, row, text):
    with pytest.raises(TrajectorySampleError, match=text) as e:
        TrajectoryMotion(samples)
    assert e.value.row == row


# -- scenarios: fields, files, validation ----------------------------------------

OBSTACLE = """obstacles:
  - name: obstacle
    footprint: [[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], [-0.14, 0.14]]
    position: [4.0, 7.0]
    velocity: [0.04, -0.075]
    acceleration: [0.094, -0.041]
    yaw: 0.0
    yaw_rate: 0.0
"""
FOOTPRINT = (
    "    footprint: [[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], [-0.14, 0.14]]\n"
)


def scenario_text(motion: str, extra_sensor: str = "") -> str:
    """The case study with its obstacle's motion replaced by `motion` (YAML
    lines at the obstacle's indentation)."""
    text = open(CASE_STUDY).read()
    assert OBSTACLE in text
    text = text.replace(
        OBSTACLE, "obstacles:\n  - name: obstacle\n" + FOOTPRINT + motion
    )
    if extra_sensor:
        text = text.replace("  seed: 0\n", "  seed: 0\n" + extra_sensor, 1)
    return text


def write_csv_file(path, rows, header="t,x,y,yaw"):
    with open(path, "w", encoding="utf-8") as f:
        f.write(header + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) for v in r) + "\n")


def test_trajectory_file_is_relative_to_the_scenario_file(tmp_path, monkeypatch):
    folder = tmp_path / "scene"
    (folder / "data").mkdir(parents=True)
    rows = circle_samples(np.arange(0.0, 3.01, 0.1), radius=3.0) + [0, 8.0, 0.0, 0]
    write_csv_file(folder / "data" / "car.csv", rows)
    (folder / "s.yaml").write_text(scenario_text("    trajectory_file: data/car.csv\n"))
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    dut = load_scenario(str(folder / "s.yaml"))
    o = dut.obstacles[0]
    assert o.trajectory_file is None  # inlined: the run folder is self-contained
    np.testing.assert_array_equal(np.array(o.trajectory), rows)  # repr round-trips


def test_inline_and_file_trajectories_give_the_same_scenario(tmp_path):
    rows = circle_samples(np.arange(0.0, 2.01, 0.25), radius=2.0) + [0, 9.0, 0.0, 0]
    write_csv_file(tmp_path / "car.csv", rows)
    (tmp_path / "a.yaml").write_text(scenario_text("    trajectory_file: car.csv\n"))
    inline = "".join(f"      - {list(map(float, r))}\n" for r in rows)
    (tmp_path / "b.yaml").write_text(scenario_text("    trajectory:\n" + inline))
    a, b = (load_scenario(str(tmp_path / f)) for f in ("a.yaml", "b.yaml"))
    assert a == b


BAD = [
    # (obstacle motion lines, CSV rows or None, the field the message names)
    ("    trajectory: [[0.0, 9.0, 0.0, 0.0]]\n", None, "obstacles[0].trajectory:"),
    (
        "    trajectory: [[0.0, 9.0, 0.0, 0.0], [0.0, 9.5, 0.0, 0.0]]\n",
        None,
        "obstacles[0].trajectory[1]: t = 0 s does not follow",
    ),
    (
        "    trajectory: [[0.0, 9.0, 0.0, 0.0], [1.0, 9.0, .nan, 0.0]]\n",
        None,
        "obstacles[0].trajectory[1][2]",
    ),
    (
        "    trajectory: [[0.0, 9.0, 0.0, 0.0], [0.1, 17.0, 0.0, 0.0]]\n",
        None,
        "obstacles[0].trajectory[1]: 80 m/s",
    ),
    (
        "    trajectory: [[0.0, 9.0, 0.0, 0.0], [1.0, 9.0, 0.0, 0.0],"
        " [1.5, 29.0, 0.0, 0.0]]\n",
        None,
        "obstacles[0].trajectory[1]: an acceleration of 53.33 m/s^2",
    ),
    (
        "    trajectory: [[0.0, 9.0, 0.0, 0.0], [1.0, 9.0, 0.0, 0.0],"
        " [2.0, 9.0, 0.0, 0.0], [2.5, 28.0, 0.0, 0.0]]\n",
        None,
        "obstacles[0].trajectory[2]: an acceleration of 50.67 m/s^2",
    ),
    (
        "    velocity: [1.0, 0.0]\n    trajectory: [[0.0, 9.0, 0.0, 0.0], "
        "[1.0, 9.5, 0.0, 0.0]]\n",
        None,
        "obstacles[0].velocity: a trajectory obstacle follows its samples",
    ),
    (
        "    position: [9.0, 0.0]\n    trajectory_file: car.csv\n",
        [[0.0, 9.0, 0.0, 0.0], [1.0, 9.5, 0.0, 0.0]],
        "obstacles[0].position: a trajectory obstacle",
    ),
    (
        "    trajectory: [[0.0, 9.0, 0.0, 0.0], [1.0, 9.5, 0.0, 0.0]]\n"
        "    trajectory_file: car.csv\n",
        [[0.0, 9.0, 0.0, 0.0], [1.0, 9.5, 0.0, 0.0]],
        "obstacles[0].trajectory_file and obstacles[0].trajectory both",
    ),
    (
        "    position: [4.0, 7.0]\n    trajectory_interpolation: first_order_hold\n",
        None,
        "obstacles[0].trajectory_interpolation: set, but the obstacle has no",
    ),
    (
        "    trajectory_interpolation: linear\n",
        None,
        "obstacles[0].trajectory_interpolation: 'linear' is not one of",
    ),
    ("    trajectory_file: missing.csv\n", None, "obstacles[0].trajectory_file: "),
    (
        "    trajectory_file: car.csv\n",
        [[0.0, 9.0, 0.0, 0.0], [1.0, 9.0, 0.0, 0.0], [0.5, 9.0, 0.0, 0.0]],
        "car.csv line 4: t = 0.5 s does not follow",
    ),
    (
        "    trajectory_file: car.csv\n",
        [[0.0, 9.0, 0.0, 0.0], [1.0, 200.0, 0.0, 0.0]],
        "car.csv line 3: 191 m/s",
    ),
    (
        "    trajectory: [[0.0, 0.5, 0.5, 0.0], [1.0, 0.6, 0.5, 0.0]]\n",
        None,
        "obstacles[0].trajectory: the obstacle at (0.5, 0.5) m overlaps the robot",
    ),
]


@pytest.mark.parametrize("motion, rows, message", BAD, ids=[m for *_, m in BAD])
def test_bad_trajectories_are_one_line_naming_the_field(
    tmp_path, motion, rows, message
):
    if rows is not None:
        write_csv_file(tmp_path / "car.csv", rows)
    (tmp_path / "s.yaml").write_text(scenario_text(motion))
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(tmp_path / "s.yaml"))
    text = str(e.value)
    assert "\n" not in text and message in text, text
    assert text.count("obstacles[0].") >= 1


@pytest.mark.parametrize(
    "content, message",
    [
        ("time,x,y,yaw\n0,9,0,0\n1,9,0,0\n", "line 1 must be the header t,x,y,yaw"),
        ("t,x,y,yaw\n0,9,0\n", "line 2: needs 4 values"),
        ("t,x,y,yaw\n0,9,0,0\n1,nine,0,0\n", "line 3: '1,nine,0,0' is not four"),
        ("t,x,y,yaw\n0,9,0,0\n1,inf,0,0\n", "line 3: '1,inf,0,0' is not finite"),
        ("t,x,y,yaw\n0,9,0,0\n", "needs at least 2 samples"),
    ],
)
def test_bad_trajectory_files(tmp_path, content, message):
    (tmp_path / "car.csv").write_text(content)
    (tmp_path / "s.yaml").write_text(scenario_text("    trajectory_file: car.csv\n"))
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(tmp_path / "s.yaml"))
    text = str(e.value)
    assert "\n" not in text and "obstacles[0].trajectory_file" in text
    assert message in text, text


def test_trajectory_resource_budget(tmp_path):
    from pfs_drake.config import MAX_TRAJECTORY_FILE_BYTES, MAX_TRAJECTORY_SAMPLES

    # More samples than one obstacle may have (a slow, legal motion).
    n = MAX_TRAJECTORY_SAMPLES + 1
    t = np.arange(n) * 0.1
    write_csv_file(
        tmp_path / "car.csv", np.column_stack([t, 9 + 1e-4 * t, 0 * t, 0 * t])
    )
    (tmp_path / "s.yaml").write_text(scenario_text("    trajectory_file: car.csv\n"))
    with pytest.raises(
        ScenarioError, match=f"more than {MAX_TRAJECTORY_SAMPLES} samples"
    ):
        load_scenario(str(tmp_path / "s.yaml"))
    # A file larger than the budget is refused before it is parsed.
    (tmp_path / "car.csv").write_text("t,x,y,yaw\n" + " " * MAX_TRAJECTORY_FILE_BYTES)
    with pytest.raises(
        ScenarioError, match="bytes, more than the 1000000 bytes a trajectory"
    ):
        load_scenario(str(tmp_path / "s.yaml"))
    # Over all obstacles: two legal obstacles of 6,000 samples each.
    base = load_scenario(RECORDED)
    t = np.arange(6000) * 0.1
    rows = np.column_stack([t, 9 + 1e-4 * t, 0 * t, 0 * t]).tolist()
    o = dataclasses.replace(base.obstacles[0], trajectory=rows)
    with pytest.raises(ValueError, match="1.2e[+]04 trajectory samples"):
        check_scenario(dataclasses.replace(base, obstacles=[o, o]))


def test_shipped_recorded_scenario_loads():
    dut = load_scenario(RECORDED)
    o = dut.obstacles[0]
    assert o.trajectory_file is None and len(o.trajectory) == 51
    assert (o.trajectory[0][0], o.trajectory[-1][0]) == (4.0, 9.0)
    assert dut.sensor.track_timeout == 2.5
    # It turns (by 2.25 rad) and its file's yaw wraps through pi.
    yaw = np.array(o.trajectory)[:, 3]
    assert np.abs(np.diff(yaw)).max() > np.pi
    assert np.ptp(np.unwrap(yaw)) == pytest.approx(2.25, abs=1e-3)


# -- sensor and estimator ----------------------------------------------------------


def test_no_measurement_of_an_absent_obstacle_and_a_track_is_born_and_dropped():
    # Present on [1.0, 3.0); the track survives 0.5 s unseen.
    motion = TrajectoryMotion(circle_samples(np.arange(1.0, 3.01, 0.1), radius=3.0))
    log = SimulateObstacleTracking(
        motion,
        SensorParams(),
        EstimatorParams(track_timeout=0.5),
        t_end=5.0,
        seed=3,
    )
    stamp, valid = log.measurement[:, 4], log.measurement[:, 3]
    measured = valid > 0.5
    assert measured.any()
    assert np.all(motion.present_at(stamp[measured]))  # only while present
    # Every sample taken while present is valid (no drops configured; the
    # hold's first value, stamped 0, is the hold's zero, invalid).
    taken = stamp > 0
    np.testing.assert_array_equal(measured[taken], motion.present_at(stamp[taken]))
    initialized = log.status[:, STATUS["initialized"]] > 0.5
    # Born at the first valid sample; dropped once unseen for > 0.5 s.
    first_seen = log.times[np.argmax(measured)]
    assert not initialized[log.times < first_seen].any()
    last_seen = stamp[measured].max()
    # The last sample before 3.0 s: at 60 periods (k / 20 Hz), a float an
    # ulp off 3.0 s on the side the sensor took it (present_at says so above).
    assert last_seen == pytest.approx(3.0, abs=1e-9)
    alive = log.times[initialized]
    assert alive.min() >= first_seen
    # Dropped at the first sensor tick more than 0.5 s after it (one period
    # later at most; the log shows it at the tick after the update).
    assert last_seen + 0.5 < alive.max() <= last_seen + 0.5 + 0.1 + 1e-9
    assert log.status[-1, STATUS["lost"]] == 1
    # While absent and dropped the estimate is zeros and the covariance inf.
    gone = log.times > alive.max()
    assert np.all(log.estimate[gone] == 0.0)
    assert np.all(np.isinf(np.diagonal(log.covariance[gone], axis1=1, axis2=2)))


@pytest.mark.parametrize("dropout, lost", [(1.0, 0), (3.0, 1)])
def test_a_dropout_longer_than_the_timeout_drops_the_track(dropout, lost):
    # The paper's (always present) obstacle: a 1 s dropout is bridged by the
    # default 2.5 s timeout, a 3 s one ends the track and a new one is born.
    motion = ObstacleMotion([4.0, 7.0], [0.04, -0.075], [0.094, -0.041])
    log = SimulateObstacleTracking(
        motion,
        SensorParams(dropouts=((2.025, 2.025 + dropout),)),
        EstimatorParams(),
        t_end=8.0,
        seed=0,
    )
    assert log.status[-1, STATUS["lost"]] == lost
    assert log.status[-1, STATUS["initialized"]] == 1.0  # tracked again at the end


# -- the full diagram -------------------------------------------------------------


def appearing_scenario():
    return load_scenario(RECORDED)


def vanishing_scenario(tmp_path, timeout=0.5):
    """An obstacle at rest on the path 6 m ahead (the nominal robot reaches it
    near 5 s) that vanishes at 3.0 s."""
    text = scenario_text(
        "    trajectory: [[0.0, 5.45, 5.55, 0.0], [3.0, 5.45, 5.55, 0.0]]\n",
        f"  track_timeout: {timeout}\n",
    )
    (tmp_path / "v.yaml").write_text(text)
    return load_scenario(str(tmp_path / "v.yaml"))


def columns(result):
    return {name: result.column(name) for name in result.columns}


def test_an_obstacle_that_appears_alarms_only_once_it_is_there():
    scenario = appearing_scenario()
    result = simulate(scenario, controller="pfs")
    c = columns(result)
    t, present = c["t"], c["obs0_present"]
    np.testing.assert_array_equal(present, ((t >= 4.0) & (t < 9.0)).astype(float))
    # Absent: no distance (NaN in the log, empty in log.csv), no alarm.
    assert np.all(np.isnan(c["obs0_d"][present == 0]))
    assert np.all(np.isnan(c["obs0_x"][present == 0]))
    assert np.all(np.isinf(c["d"][t < 4.0]))
    assert np.all(c["F_a"][t < 4.0] == 0) and np.all(c["mode"][t < 4.0] == 0)
    # It is seen, tracked and alarms once it is there.
    alarms = t[c["obs0_F_a"] > 0.5]
    assert len(alarms) > 0 and alarms.min() > 4.0
    assert np.all(np.isfinite(c["obs0_d"][present == 1]))


def test_an_obstacle_that_vanishes_is_forgotten(tmp_path):
    scenario = vanishing_scenario(tmp_path)
    result = simulate(scenario, controller="pfs")
    c = columns(result)
    t = c["t"]
    assert np.all(c["obs0_present"] == (t < 3.0))
    # The robot drives through where it was, after it vanished: no contact.
    assert not result.summary["collided"]
    assert np.all(np.isnan(c["obs0_d"][t >= 3.0]))
    # Last seen at 2.95 s, dropped after 0.5 s: no alarm after that.
    assert np.all(c["obs0_F_a"][t > 2.95 + 0.5 + 0.1] == 0)
    assert np.all(c["mode"][t > 2.95 + 0.5 + 0.1] == 0)


def test_true_obstacle_diagram_reads_the_presence(tmp_path):
    # The verification's diagram (the classifier on true states): an absent
    # obstacle is not there either.
    scenario = appearing_scenario()
    run = run_diagram(scenario, "pfs", options=DiagramOptions(true_obstacles=True))
    t, alarm = run.log("alarm")
    absent = (t < 4.0) | (t >= 9.0)
    assert np.all(alarm[0, absent] == 0) and np.all(np.isinf(alarm[3, absent]))
    assert np.any(alarm[0, ~absent] > 0.5)


@pytest.mark.parametrize(
    "controller",
    ["nominal", "pfs", "pfs_retime", "stop_and_go", "cbf_filter", "st_planner"],
)
def test_every_controller_ignores_an_absent_obstacle(controller):
    # Oracle: the same scenario with no obstacle. Until the first measurement
    # of the obstacle reaches the estimator (taken at 4.0 s, read at the
    # sensor tick after), every controller must do exactly what it does
    # without it.
    scenario = dataclasses.replace(
        appearing_scenario(),
        simulator=dataclasses.replace(appearing_scenario().simulator, time_limit=6.0),
    )
    offline = plan_offline(scenario)
    with_obstacle = simulate(scenario, controller=controller, offline=offline)
    without = simulate(
        dataclasses.replace(scenario, obstacles=[]),
        controller=controller,
        offline=offline,
    )
    t = with_obstacle.column("t")
    before = t <= 4.0
    # Equal up to the integrator's round-off: the sensor's ticks (k / 20 Hz)
    # fall an ulp off the control ticks (k / 100 Hz) and end integrator
    # steps of their own, which moves s and v by ~1e-16 relative (measured
    # 4.4e-16 m); the laws' gains (K_p = 80 N/m) keep u within 1e-9 N. The
    # mode (the decision) must be identical.
    for name, atol in (("s", 1e-12), ("v", 1e-12), ("u_cmd", 1e-9), ("u", 1e-9)):
        np.testing.assert_allclose(
            with_obstacle.column(name)[before],
            without.column(name)[before],
            rtol=0,
            atol=atol,
            err_msg=name,
        )
    np.testing.assert_array_equal(
        with_obstacle.column("mode")[before], without.column("mode")[before]
    )


def test_simulate_cli_writes_presence_and_its_run_folder_reruns(tmp_path, capsys):
    out, again = tmp_path / "run", tmp_path / "again"
    assert main(["simulate", RECORDED, "--out", str(out)]) == 0
    with open(out / "log.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert "obs0_present" in header
    col = {name: k for k, name in enumerate(header)}
    absent = [r for r in body if r[col["obs0_present"]] == "0.0"]
    present = [r for r in body if r[col["obs0_present"]] == "1.0"]
    assert absent and present
    assert all(r[col["obs0_d"]] == "" and r[col["obs0_x"]] == "" for r in absent)
    assert all(r[col["obs0_d"]] not in ("", "nan") for r in present)
    # The run folder is self-contained: moved away from the CSV, its
    # scenario.yaml (samples inlined) gives the same log.csv, byte for byte.
    moved = tmp_path / "elsewhere"
    shutil.copytree(out, moved)
    text = (moved / "scenario.yaml").read_text()
    assert "trajectory_file" not in text and "trajectory:" in text
    assert main(["simulate", str(moved / "scenario.yaml"), "--out", str(again)]) == 0
    assert (out / "log.csv").read_bytes() == (again / "log.csv").read_bytes()


def test_constant_acceleration_logs_have_no_presence_columns():
    # Without a recorded obstacle the log keeps its columns (the references
    # compare them exactly).
    scenario = load_scenario(CASE_STUDY)
    scenario = dataclasses.replace(
        scenario, simulator=dataclasses.replace(scenario.simulator, time_limit=0.5)
    )
    result = simulate(scenario, controller="nominal")
    assert not any(name.endswith("_present") for name in result.columns)


def test_obstacle_config_defaults_are_the_paper_motion():
    o = ObstacleConfig(footprint=[[0, 0], [1, 0], [0, 1]])
    assert o.trajectory == [] and o.trajectory_file is None
    assert o.trajectory_interpolation == "cubic_hermite"
