import dataclasses
import json
import os

import numpy as np
import pytest
from test_scenario import CASE_STUDY, OBSTACLE_FOOTPRINT, _case_study_with

from pfs_drake.app.cli import main
from pfs_drake.control.wheels import contact_velocities, wheel_kinematics
from pfs_drake.scenario import ObstacleConfig
from pfs_drake.sim.diagram import DiagramOptions, MakePfsDiagram
from pfs_drake.sim.simulate import SKID_TOLERANCE, log_columns, simulate


@pytest.fixture(scope="module")
def case(case_study):
    return case_study


@pytest.mark.parametrize("num_obstacles", [1, 2])
def test_diagram_builds_with_named_systems(case, num_obstacles):
    scenario, offline = case
    obstacles = list(scenario.obstacles)
    if num_obstacles == 2:
        obstacles.append(
            ObstacleConfig(
                name="second",
                footprint=[[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]],
                position=[8.0, 2.0],
                velocity=[0.0, 0.3],
            )
        )
    sc = dataclasses.replace(scenario, obstacles=obstacles)
    diagram, handles = MakePfsDiagram(sc, offline=offline)
    names = {s.get_name() for s in diagram.GetSystems()}
    for name in [
        "path_dynamics",
        "nominal_plan",
        "alarm_classifier",
        "pfs_controller",
        "saturation",
        "collision_monitor",
        "wheel_allocation",
        # One sensor and one filter system for all obstacles (issue 22),
        # with the sensors' random sources per obstacle.
        "obstacle_sensors",
        "obstacle_estimators",
    ] + [f"sensor_{j}_noise" for j in range(num_obstacles)]:
        assert name in names
    assert not any(name.startswith("estimator_") for name in names)
    # Nothing in the diagram reads the wheel kinematics: built only on request.
    assert "wheel_kinematics" not in names
    assert diagram.GetSubsystemByName("pfs_controller").num_obstacles == num_obstacles
    assert len(handles.obstacle_polygons) == num_obstacles
    for port in ["state", "u", "mode", "true_distance", "tick", "pose", "alarm"]:
        assert diagram.HasOutputPort(port)
    for j in range(num_obstacles):
        assert diagram.HasOutputPort(f"estimate_{j}")
    # The loggers are simulate's: the PFS diagram holds none.
    assert not any(n.startswith("log_") for n in names)
    assert "pfs_controller" in diagram.GetGraphvizString(max_depth=1)


def test_verification_variant_of_the_diagram(case):
    # DiagramOptions: true obstacle states, no saturation, a forced mode, no
    # wheels: the same named systems minus the sensor chain, saturation and
    # wheels; the plant is fed the controller's u_cmd.
    scenario, offline = case
    options = DiagramOptions(
        true_obstacles=True,
        saturation=False,
        forced_mode="alarming",
        wheels=False,
        initial_state=(1.0, 0.5),
    )
    diagram, _ = MakePfsDiagram(scenario, offline=offline, options=options)
    names = {s.get_name() for s in diagram.GetSystems()}
    assert {"obstacle_state_0", "pfs_controller", "alarm_classifier"} <= names
    assert not names & {
        "saturation",
        "obstacle_estimators",
        "obstacle_sensors",
        "sensor_0_noise",
        "wheel_allocation",
    }
    assert diagram.GetSubsystemByName("pfs_controller").forced_mode == "alarming"
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("path_dynamics")
    x = plant.GetMyContextFromRoot(context).get_continuous_state_vector()
    assert x.CopyToVector().tolist() == [1.0, 0.5]
    with pytest.raises(ValueError, match="forced_mode"):
        MakePfsDiagram(
            scenario, offline=offline, options=DiagramOptions(forced_mode="x")
        )


@pytest.fixture(scope="module")
def runs(case_study_runs):
    return case_study_runs


def test_nominal_collides(runs):
    s = runs["nominal"].summary
    assert s["collided"] and s["min_distance"] < -0.1 and s["alarm_ticks"] == 0
    assert s["first_collision_time"] == pytest.approx(5.6, abs=0.3)


def test_pfs_avoids_and_arrives(runs):
    s = runs["pfs"].summary
    assert s["arrived"], s
    assert not s["collided"], s
    assert s["min_distance"] >= s["safety_distance"], s
    assert s["alarm_ticks"] > 0
    # Spec claim 3: PFS arrives near or before the nominal T.
    assert s["final_time"] <= s["nominal_final_time"] + 0.5, s


def test_log_columns_and_tracking_vdot(runs):
    r = runs["nominal"]
    assert r.columns == log_columns(1)
    col = r.column
    # Tracking mode: Vdot = -K_v (v - v_n)^2 at every tick (58).
    np.testing.assert_allclose(
        col("Vdot"), -20.0 * (col("v") - col("v_n")) ** 2, atol=1e-9
    )
    # u is the clamp of u_cmd to the logged limits.
    np.testing.assert_allclose(
        col("u"), np.clip(col("u_cmd"), col("u_lo"), col("u_hi"))
    )
    # One row per control tick.
    np.testing.assert_allclose(np.diff(col("t")), 0.01, atol=1e-9)


def test_simulate_cli_writes_outputs(tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert (
        main(["simulate", CASE_STUDY, "--controller", "nominal", "--out", str(out)])
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    for key in [
        "arrived",
        "final_time",
        "nominal_final_time",
        "collided",
        "first_collision_time",
        "min_distance",
        "alarm_ticks",
        "saturated_ticks",
        "sim_wall_time_s",
        "seed",
        "controller",
        "versions",
        "min_friction_margin",
        "skid_ticks",
        "allocation_infeasible_ticks",
    ]:
        assert key in summary
    header = (out / "log.csv").read_text().splitlines()[0].split(",")
    assert header == log_columns(1)
    for name in [
        "fig7_paths",
        "fig8_velocity",
        "fig9_time",
        "traces",
        "path",
        "velocity_band",
        "wheels",
    ]:
        assert os.path.getsize(out / "figures" / f"{name}.png") > 10_000
    assert (out / "diagram.dot").read_text().startswith("digraph")
    assert (out / "profiles.csv").exists()
    # The folder alone repeats the run: its scenario.yaml (the effective
    # scenario, yaml_dump_typed) gives the same log.csv, byte for byte.
    # The second run is for its log.csv and scenario.yaml: its figures (the
    # first run's are checked above) are closed undrawn; rendering them is
    # most of the command's time here.
    from pfs_drake.app import plots

    monkeypatch.setattr(plots, "save", lambda fig, *_: plots.plt.close(fig))
    again = tmp_path / "again"
    scenario_file = str(out / "scenario.yaml")
    argv = ["simulate", scenario_file, "--controller", "nominal", "--out", str(again)]
    assert main(argv) == 0
    assert (again / "log.csv").read_bytes() == (out / "log.csv").read_bytes()
    assert (again / "scenario.yaml").read_text() == (out / "scenario.yaml").read_text()
    # The seed the run used is in the file (the case study gives only the
    # older sensor.seed = 0, and the dump leaves null fields out).
    assert "\nrandom_seed: 0\n" in (out / "scenario.yaml").read_text()


@pytest.mark.parametrize(
    "replace, by, message",
    [
        ("  friction: 0.12", "  friction: 0.12\n  colour: red", "unknown"),
        ("  c: 0.5", "  c: 50.0", "violates the positive-definiteness bound (61)"),
        (
            OBSTACLE_FOOTPRINT,
            "    footprint: [[0, 0], [1, 0], [0.5, 0.1], [1, 1], [0, 1]]",
            "non-convex",
        ),
    ],
)
def test_simulate_bad_input_writes_nothing(tmp_path, capsys, replace, by, message):
    bad = tmp_path / "bad.yaml"
    bad.write_text(_case_study_with(replace, by))
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_retime_keeps_the_time_gained(case):
    scenario, offline = case
    sc = dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, resume="retime")
    )
    s = simulate(sc, controller="pfs", offline=offline).summary
    assert s["arrived"] and not s["collided"]
    # Passing in front and not falling back: earlier than the nominal T.
    assert s["final_time"] < offline.nominal.final_time - 0.5


WHEEL_FIELDS = ("u", "F", "margin", "spin", "steer")
ALLOCATION_COLUMNS = ["margin_min", "alloc_status", "alloc_t"] + [
    f"w{i}_{q}" for i in range(4) for q in ("u", "F", "margin")
]


def _wheels(result, field):
    """(n_rows, n_w) of one per-wheel column."""
    return np.column_stack([result.column(f"w{i}_{field}") for i in range(4)])


def _contact_speeds(offline, s):
    """c_i(s) = |w_i(s)|, the coefficient of u_i in (23') for steered wheels
    on flat ground (where the normal forces do no work)."""
    return np.linalg.norm(contact_velocities(offline.path, offline.robot, s), axis=-1)


def test_wheel_columns_logged_and_aligned(case, runs):
    _, offline = case
    r = runs["pfs"]
    col = r.column
    for name in ALLOCATION_COLUMNS + [
        f"w{i}_{q}" for i in range(4) for q in ("spin", "steer")
    ]:
        assert np.all(np.isfinite(col(name))), name
    # Every row shows the allocation of its own sample ...
    np.testing.assert_allclose(col("alloc_t"), col("t"), atol=1e-9)
    assert np.all(col("alloc_status") == 1.0)
    # ... so the wheel forces produce the row's applied u through (23'). The
    # residual is the SOCP's equality accuracy (measured 3e-8 N on ~100 N).
    c = _contact_speeds(offline, col("s"))
    U = _wheels(r, "u")
    np.testing.assert_allclose(np.sum(c * U, axis=1), col("u"), atol=1e-5)
    # The check has teeth: shifted by one tick it fails by far.
    assert np.max(np.abs(np.sum(c[1:] * U[:-1], axis=1) - col("u")[1:])) > 1.0
    # The normal forces carry the weight on flat ground (balance (11)).
    m_g = offline.robot.mass * offline.robot.gravity
    np.testing.assert_allclose(_wheels(r, "F").sum(axis=1), m_g, rtol=1e-6)
    np.testing.assert_array_equal(col("margin_min"), _wheels(r, "margin").min(axis=1))
    # Kinematics are of the row's state.
    spin, steer = wheel_kinematics(offline.path, offline.robot, col("s"), col("v"))
    np.testing.assert_allclose(_wheels(r, "spin"), spin, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(_wheels(r, "steer"), steer, atol=1e-9)
    s = r.summary
    assert s["allocation_ticks"] == s["ticks"] and s["allocation_infeasible_ticks"] == 0
    assert s["skid_ticks"] == np.count_nonzero(col("margin_min") < -SKID_TOLERANCE)
    assert s["min_friction_margin"] == col("margin_min").min()


@pytest.fixture(scope="module")
def friction_run(case):
    scenario, offline = case
    sc = dataclasses.replace(
        scenario,
        controller=dataclasses.replace(scenario.controller, saturation="friction"),
    )
    return simulate(sc, controller="pfs", offline=offline)


def test_case_study_friction(case, runs, friction_run):
    # The paper's saturation (80) lets u up to U1 = 140 N, twice eta m g =
    # 70.6 N: the alarm's full-thrust command and braking on the curves ask
    # for more than friction gives. The friction-derived limits do not.
    _, offline = case
    paper = runs["pfs"].summary
    assert paper["skid_ticks"] > 100 and paper["min_friction_margin"] < -10.0
    s = friction_run.summary
    assert s["skid_ticks"] == 0 and s["min_friction_margin"] >= -SKID_TOLERANCE
    assert s["allocation_infeasible_ticks"] == 0
    assert (
        s["arrived"] and not s["collided"] and s["min_distance"] >= s["safety_distance"]
    )
    col = friction_run.column
    eta_m_g = offline.robot.friction * offline.robot.mass * offline.robot.gravity
    assert np.max(col("u")) < offline.robot.U1 and np.max(col("u_hi")) < eta_m_g + 1e-6


@pytest.mark.parametrize("timing", ["with_tick", "after_tick"])
@pytest.mark.parametrize("period", [0.03, 0.1])
def test_slower_allocation_is_held_between_its_ticks(case, timing, period):
    # 0.1 s: n * 0.1 and 0.01 + n * 0.1 do not all round to a controller
    # tick k * 0.01 (e.g. 0.01 + 2 * 0.1 is an ulp above 21 * 0.01), which a
    # slower allocation must not depend on (a tick an ulp late reads the
    # next sample and leaves a row unallocated).
    scenario, offline = case
    sc = dataclasses.replace(
        scenario,
        controller=dataclasses.replace(
            scenario.controller, allocation_period=period, allocation_timing=timing
        ),
        simulator=dataclasses.replace(scenario.simulator, time_limit=1.5),
    )
    r = simulate(sc, offline=offline)
    col = r.column
    t, stamp = col("t"), col("alloc_t")
    assert np.all(np.isfinite(stamp))
    # Samples at multiples of the allocation period, each held for one period.
    np.testing.assert_allclose(stamp / period, np.round(stamp / period), atol=1e-6)
    assert np.all((stamp <= t + 1e-9) & (t < stamp + period - 1e-9))
    own = np.abs(stamp - t) < 1e-9
    assert np.count_nonzero(own) == -(-len(t) // round(period / 0.01))
    U = _wheels(r, "u")
    np.testing.assert_allclose(
        np.sum(_contact_speeds(offline, col("s")) * U, axis=1)[own],
        col("u")[own],
        atol=1e-5,
    )
    source = np.searchsorted(t, stamp - 1e-9)
    np.testing.assert_array_equal(U, U[source])


def test_allocation_none(case):
    scenario, offline = case
    sc = dataclasses.replace(
        scenario,
        controller=dataclasses.replace(
            scenario.controller, allocation_formulation="none"
        ),
        simulator=dataclasses.replace(scenario.simulator, time_limit=1.0),
    )
    r = simulate(sc, offline=offline)
    assert "wheel_allocation" not in {s.get_name() for s in r.diagram.GetSystems()}
    assert r.columns == log_columns(1)
    for name in ALLOCATION_COLUMNS:
        assert np.all(np.isnan(r.column(name))), name
    assert np.all(np.isfinite(_wheels(r, "spin")))
    s = r.summary
    assert (s["allocation_ticks"], s["skid_ticks"], s["min_friction_margin"]) == (
        0,
        0,
        None,
    )


def test_same_seed_same_log_different_seed_differs(case):
    scenario, offline = case
    fast = dataclasses.replace(
        scenario,
        controller=dataclasses.replace(
            scenario.controller, allocation_formulation="none"
        ),
        simulator=dataclasses.replace(scenario.simulator, time_limit=4.0),
    )
    # The top-level random_seed; sensor.seed is its old name (same seed, same
    # log: the first run uses sensor.seed = 0, the second random_seed = 0).
    a = simulate(fast, offline=offline)
    b = simulate(dataclasses.replace(fast, random_seed=0), offline=offline)
    c = simulate(dataclasses.replace(fast, random_seed=7), offline=offline)
    np.testing.assert_array_equal(a.log, b.log)
    est = a.columns.index("obs0_x_est")
    assert not np.array_equal(a.log[:, est], c.log[:, est])
    assert c.summary["seed"] == 7
