import dataclasses
import json
import os

import numpy as np
import pytest

from pfs_drake.cli import main
from pfs_drake.diagram import MakePfsDiagram
from pfs_drake.offline import plan_offline
from pfs_drake.scenario import ObstacleConfig, load_scenario
from pfs_drake.simulate import log_columns, simulate

from test_scenario import CASE_STUDY, _case_study_with


@pytest.fixture(scope="module")
def case():
    scenario = load_scenario(CASE_STUDY)
    return scenario, plan_offline(scenario)


@pytest.mark.parametrize("num_obstacles", [1, 2])
def test_diagram_builds_with_named_systems(case, num_obstacles):
    scenario, offline = case
    obstacles = list(scenario.obstacles)
    if num_obstacles == 2:
        obstacles.append(ObstacleConfig(name="second", footprint=[[-0.2, -0.2], [0.2, -0.2],
                                                                   [0.2, 0.2], [-0.2, 0.2]],
                                        position=[8.0, 2.0], velocity=[0.0, 0.3]))
    sc = dataclasses.replace(scenario, obstacles=obstacles)
    diagram, handles = MakePfsDiagram(sc, offline=offline)
    names = {s.get_name() for s in diagram.GetSystems()}
    for name in ["path_dynamics", "nominal_plan", "alarm_classifier", "pfs_controller",
                 "saturation", "collision_monitor"] + [f"estimator_{j}" for j in range(num_obstacles)]:
        assert name in names
    assert handles.controller.num_obstacles == num_obstacles
    for port in ["state", "u", "mode", "true_distance"]:
        assert diagram.HasOutputPort(port)
    assert "pfs_controller" in diagram.GetGraphvizString(max_depth=1)


@pytest.fixture(scope="module")
def runs(case):
    scenario, offline = case
    return {c: simulate(scenario, controller=c, offline=offline) for c in ("nominal", "pfs")}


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


def test_log_columns_and_tracking_vdot(runs):
    r = runs["nominal"]
    assert r.columns == log_columns(1)
    col = r.column
    # Tracking mode: Vdot = -K_v (v - v_n)^2 at every tick (58).
    np.testing.assert_allclose(col("Vdot"), -20.0 * (col("v") - col("v_n")) ** 2, atol=1e-9)
    # u is the clamp of u_cmd to the logged limits.
    np.testing.assert_allclose(col("u"), np.clip(col("u_cmd"), col("u_lo"), col("u_hi")))
    # One row per control tick.
    np.testing.assert_allclose(np.diff(col("t")), 0.01, atol=1e-9)


def test_simulate_cli_writes_outputs(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", CASE_STUDY, "--controller", "nominal", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ["arrived", "final_time", "nominal_final_time", "collided", "first_collision_time",
                "min_distance", "alarm_ticks", "saturated_ticks", "sim_wall_time_s", "seed",
                "controller", "versions"]:
        assert key in summary
    header = (out / "log.csv").read_text().splitlines()[0].split(",")
    assert header == log_columns(1)
    for name in ["fig7_paths", "fig8_velocity", "fig9_time", "traces", "path", "velocity_band"]:
        assert os.path.getsize(out / "figures" / f"{name}.png") > 10_000
    assert (out / "diagram.dot").read_text().startswith("digraph")
    assert (out / "profiles.csv").exists()


@pytest.mark.parametrize("replace, by, message", [
    ("  friction: 0.12", "  friction: 0.12\n  colour: red", "unknown"),
    ("  c: 0.5", "  c: 50.0", "violates the positive-definiteness bound (61)"),
    ("    footprint: [[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], [-0.14, 0.14]]",
     "    footprint: [[0, 0], [1, 0], [0.5, 0.1], [1, 1], [0, 1]]", "non-convex"),
])
def test_simulate_bad_input_writes_nothing(tmp_path, capsys, replace, by, message):
    bad = tmp_path / "bad.yaml"
    bad.write_text(_case_study_with(replace, by))
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_retime_keeps_the_time_gained(case):
    scenario, offline = case
    sc = dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller,
                                                                      resume="retime"))
    s = simulate(sc, controller="pfs", offline=offline).summary
    assert s["arrived"] and not s["collided"]
    # Passing in front and not falling back: earlier than the nominal T.
    assert s["final_time"] < offline.nominal.final_time - 0.5
