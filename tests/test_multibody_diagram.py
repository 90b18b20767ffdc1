"""The PFS diagram with the multibody robot (`plant.model: multibody`).

Oracles: the 1-D path dynamics' run of the same scenario (where no wheel
slips the multibody body must follow it: the twist law keeps it on r(s)
and the wheel forces are the 1-D model's u by virtual work), the body's own
pose for the logged distances, and the scenario checks' refusals.
"""

import dataclasses
import os

import numpy as np
import pytest
from conftest import short_case_text

from pfs_drake.config import ScenarioError
from pfs_drake.scenario import load_scenario
from pfs_drake.sim.diagram import CONTROLLERS
from pfs_drake.sim.simulate import run_diagram, simulate

FRICTION = {
    "  saturation: near_edge": "  saturation: friction",
    "  v_max_mode: controllable": "  v_max_mode: controllable\n  band_limits: friction",
}


def _scenario(tmp_path, edits=None, plant="plant:\n  model: multibody\n", name="s"):
    text = short_case_text()
    for a, b in (edits or {}).items():
        assert a in text, a
        text = text.replace(a, b, 1)
    file = tmp_path / f"{name}.yaml"
    file.write_text(text + plant)
    return load_scenario(str(file))


@pytest.fixture(scope="module")
def friction_runs(tmp_path_factory):
    """(1-D run, multibody run) of the short case with the friction
    saturation and band."""
    tmp = tmp_path_factory.mktemp("mb")
    one_d = simulate(_scenario(tmp, FRICTION, plant="", name="one_d"))
    body = simulate(_scenario(tmp, FRICTION, name="body"))
    return one_d, body


def test_friction_saturated_run_follows_the_path_dynamics(friction_runs):
    one_d, body = friction_runs
    a, b = one_d.summary, body.summary
    assert a["arrived"] and b["arrived"]
    assert b["plant_model"] == "multibody"
    # The friction saturation applies u on the friction edge (margin 0):
    # there the wheels creep, held by the slip dampers to centimetres per
    # second (docs/multibody.md), never running away.
    assert b["max_slip_speed"] < 0.1
    # The twist law holds the body within millimetres of r(s): its errors
    # decay at 2 and 4 1/s and the path turns slowly against them.
    assert b["max_lateral_error"] < 0.01
    assert b["max_heading_error"] < 0.02
    # The 2 % target of the case study (docs/multibody.md), on the time to
    # cover 95 % of the path: the arrival itself ends a creep at a few cm/s
    # within the tolerances (here 4.30 s against 3.37 s for 1 cm of s).
    L = one_d.handles.offline.path.length

    def t95(r):
        return r.column("t")[np.argmax(r.column("s") >= 0.95 * L)]

    assert t95(body) == pytest.approx(t95(one_d), rel=0.02)
    # The path state along the run, tick by tick where both ran.
    n = min(len(one_d.log), len(body.log))
    s1, s2 = one_d.column("s")[:n], body.column("s")[:n]
    v1, v2 = one_d.column("v")[:n], body.column("v")[:n]
    # The run starts on the friction edge (u = eta m g): the wheels creep
    # and the body gains speed more slowly (measured: at most 6.9 cm behind,
    # 0.12 m/s slower, 10 % of the top speed), and the laws close the gap.
    assert np.max(np.abs(s1 - s2)) < 0.1
    assert np.max(np.abs(v1 - v2)) < 0.2
    assert abs(s1[-1] - s2[-1]) < 0.03


def test_logs_carry_the_body_and_its_wheels(friction_runs):
    _, body = friction_runs
    cols = body.columns
    for name in ("lateral_error", "heading_error", "w0_slip", "w3_normal"):
        assert name in cols
    # The logged x, y are the body's own pose: within the lateral error of
    # r(s) (the footprint of the case study is centred, no offset).
    path = body.handles.offline.path
    r = path.position(body.column("s"))[:, :2]
    offset = np.hypot(body.column("x") - r[:, 0], body.column("y") - r[:, 1])
    np.testing.assert_allclose(offset, np.abs(body.column("lateral_error")), atol=1e-9)
    # The wheels carry the weight while the body rolls (pitching moves load
    # between the axles, not off the ground).
    normal = sum(body.column(f"w{i}_normal") for i in range(4))[1:]
    robot = body.handles.offline.robot
    np.testing.assert_allclose(normal, robot.mass * robot.gravity, rtol=0.02)


def test_plane_terrain_is_refused(tmp_path):
    edits = {"    type: flat": "    type: plane\n    slope_x: 0.05"}
    with pytest.raises(ScenarioError, match=r"plant.model.*path.terrain"):
        _scenario(tmp_path, edits)


@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
def test_every_controller_drives_the_body(tmp_path, controller):
    scenario = _scenario(tmp_path)
    run = run_diagram(scenario, controller=controller, t_end=0.6)
    _, state = run.log("state")
    _, projection = run.log("projection")
    assert state[0, -1] > 0.01, "the body moved along the path"
    np.testing.assert_array_equal(state, projection[:2])


def test_a_campaign_runs_on_the_multibody_robot(tmp_path):
    from test_campaign import small_spec

    from pfs_drake.campaign import runner
    from pfs_drake.campaign.families import FamilyConfig
    from pfs_drake.plant_config import PlantConfig

    spec = small_spec([FamilyConfig(family="crossing", count=1)], controllers=["pfs"])
    spec.base.plant = PlantConfig(model="multibody")
    out = str(tmp_path / "campaign")
    runner.run_campaign(spec, out, workers=1, progress=False)
    rows = runner.read_results(f"{out}/results.csv")
    assert len(rows) == 1 and not rows[0]["error"], rows
    assert rows[0]["arrived"] in ("True", "False")


def test_the_1d_model_predicts_the_body_where_no_wheel_slips(friction_runs, tmp_path):
    from pfs_drake.verification.common import PASS
    from pfs_drake.verification.multibody import (
        check_multibody_prediction,
        prediction_deviation,
    )

    one_d, body = friction_runs
    scenario = _scenario(tmp_path, FRICTION)
    result = check_multibody_prediction(body, scenario)
    assert result.status == PASS, result.summary
    assert result.data["compared_ticks"] > 100
    # The predictor on the path dynamics' own run: its integration error.
    path, robot = one_d.handles.offline.path, one_d.handles.offline.robot
    cols = [one_d.column(c) for c in ("t", "s", "v", "u")]
    none = np.zeros(len(one_d.log), dtype=bool)
    ds, dv, _, _ = prediction_deviation(path, robot, *cols, none)
    assert ds < 1e-4 and dv < 1e-4
    # It can fail: a model 10 % too heavy mispredicts the same run.
    heavy = dataclasses.replace(robot, mass=1.1 * robot.mass)
    ds, dv, _, _ = prediction_deviation(path, heavy, *cols, none)
    assert dv > 0.02
    # And on the body: counting the slipping ticks as non-slipping (a
    # threshold above every slip) brings in the friction edge's ticks.
    loose = dataclasses.replace(
        scenario, plant=dataclasses.replace(scenario.plant, slip_speed=10.0)
    )
    assert check_multibody_prediction(body, loose).data["slipping_ticks"] == 0


def test_memo_allocation_answers_what_a_fresh_solve_returns():
    # Oracle: a second, independent program solving the same problems.
    from conftest import make_robot

    from pfs_drake.control.allocation_program import AllocationProgram
    from pfs_drake.model.path import Path
    from pfs_drake.sim.multibody_drive import MemoAllocation

    path, robot = Path([[0, 0], [3, 2], [6, -1], [9, 0]]), make_robot()
    memo = MemoAllocation(AllocationProgram(path, robot, formulation="socp"), size=2)
    fresh = AllocationProgram(path, robot, formulation="socp")
    calls = []
    solve = memo.program.solve
    memo.program.solve = lambda *a, **k: calls.append(a) or solve(*a, **k)
    problems = [(1.0, 0.8, 12.0), (4.0, 1.2, -20.0), (1.0, 0.8, 12.0)]
    for s, v, u in problems:
        got, want = memo.solve(s, v, u), fresh.solve(s, v, u)
        assert got.feasible == want.feasible
        # The same convex program through the same solver: its result up to
        # the solver's tolerance on ~100 N forces.
        np.testing.assert_allclose(got.u_wheel, want.u_wheel, atol=1e-6)
    assert len(calls) == 2  # the repeated problem came from memory
    memo.solve(7.0, 1.0, 5.0)
    memo.solve(8.0, 1.0, 5.0)
    memo.solve(1.0, 0.8, 12.0)  # evicted (size 2): solved again
    assert len(calls) == 5


def test_a_multibody_tick_solves_one_allocation(tmp_path, monkeypatch):
    # The drive's split and the logged allocation share one SOCP per tick.
    from pfs_drake.control.allocation_program import AllocationProgram

    calls = []
    solve = AllocationProgram.solve
    monkeypatch.setattr(
        AllocationProgram,
        "solve",
        lambda self, *a, **k: calls.append(1) or solve(self, *a, **k),
    )
    scenario = _scenario(
        tmp_path,
        {"  allocation_formulation: none": "  allocation_formulation: socp"},
    )
    assert scenario.controller.allocation_formulation == "socp"
    scenario = dataclasses.replace(
        scenario, simulator=dataclasses.replace(scenario.simulator, time_limit=1.0)
    )
    run = run_diagram(scenario, stop_at_goal=False)
    ticks = round(1.0 / scenario.controller.period)
    # One per tick (+ the initialization's and the run's last sample);
    # without the shared memory the drive's would double them.
    assert ticks <= len(calls) <= ticks + 3
    assert run.simulator.get_context().get_time() == pytest.approx(1.0)


def test_multibody_wheel_columns_are_the_plants_joint_states(friction_runs, tmp_path):
    from pfs_drake.control.wheels import wheel_kinematics

    one_d, body = friction_runs
    path, robot = body.handles.offline.path, body.handles.offline.robot
    n = robot.num_wheels
    spin = np.array([body.column(f"w{i}_spin") for i in range(n)])
    steer = np.array([body.column(f"w{i}_steer") for i in range(n)])
    # Oracle 1, the physics: where no wheel slips each wheel rolls at its
    # ground speed over its radius, which the 1-D kinematics of the measured
    # (s, v) give up to the body's small lateral and heading errors (mm,
    # 0.02 rad) and its rolling radius (0.2 % below r): 3 % of the spin, and
    # the steering angles within the twist law's corrections (0.05 rad).
    ideal_spin, ideal_steer = wheel_kinematics(
        path, robot, body.column("s"), body.column("v")
    )
    slips = np.array([body.column(f"w{i}_slip") for i in range(n)])
    rolling = np.all(slips < 0.002, axis=0) & (body.column("v") > 0.3)
    assert np.count_nonzero(rolling) > 50
    np.testing.assert_allclose(spin[:, rolling], ideal_spin.T[:, rolling], rtol=0.03)
    np.testing.assert_allclose(steer[:, rolling], ideal_steer.T[:, rolling], atol=0.05)
    # ... and they are not the 1-D kinematics themselves (the old columns).
    assert np.max(np.abs(spin[:, rolling] - ideal_spin.T[:, rolling])) > 1e-4
    # Oracle 2, the plant: the last logged row is the joint state of the
    # plant's context at that time.
    scenario = _scenario(tmp_path, FRICTION)
    scenario = dataclasses.replace(
        scenario, simulator=dataclasses.replace(scenario.simulator, time_limit=0.5)
    )
    run = run_diagram(scenario, stop_at_goal=False)
    times, joints = run.log("wheel_joints")
    assert times[-1] == pytest.approx(0.5)
    plant, model = run.handles.body.plant, run.handles.body.model
    pc = plant.GetMyContextFromRoot(run.simulator.get_context())
    for i in range(n):
        rate = model.drive_joints[i].get_angular_rate(pc)
        assert joints[i, -1] == pytest.approx(rate, rel=1e-12, abs=1e-12)
        if model.steer_joints[i] is not None:
            angle = model.steer_joints[i].get_angle(pc)
            assert joints[n + i, -1] == pytest.approx(angle, abs=1e-12)


def test_path_dynamics_wheel_columns_stay_the_1d_kinematics(friction_runs):
    from pfs_drake.control.wheels import wheel_kinematics

    one_d, _ = friction_runs
    path, robot = one_d.handles.offline.path, one_d.handles.offline.robot
    spin, steer = wheel_kinematics(path, robot, one_d.column("s"), one_d.column("v"))
    # The same closed form of the same logged state: to round-off.
    for i in range(robot.num_wheels):
        np.testing.assert_allclose(one_d.column(f"w{i}_spin"), spin[:, i], atol=1e-9)
        np.testing.assert_allclose(one_d.column(f"w{i}_steer"), steer[:, i], atol=1e-9)


def test_the_drive_runs_at_the_control_period(tmp_path, monkeypatch):
    # The drive's Python runs once per control tick (+ its initialization);
    # at the plant step only the dampers' rate map is evaluated.
    from pfs_drake.sim.multibody_drive import WheelDrive

    counts = {"Update": 0, "CalcDesiredState": 0}
    for name in counts:
        method = getattr(WheelDrive, name)

        def counted(self, *a, _method=method, _name=name, **k):
            counts[_name] += 1
            return _method(self, *a, **k)

        monkeypatch.setattr(WheelDrive, name, counted)
    scenario = _scenario(tmp_path)
    T = 0.5
    scenario = dataclasses.replace(
        scenario, simulator=dataclasses.replace(scenario.simulator, time_limit=T)
    )
    run_diagram(scenario, stop_at_goal=False)
    ticks = round(T / scenario.controller.period)
    steps = round(T / scenario.plant.time_step)
    assert ticks <= counts["Update"] <= ticks + 1
    # Once per plant step (the plant reads it), not more.
    assert steps <= counts["CalcDesiredState"] <= steps + 2


def test_shipped_multibody_case_study_is_the_case_study_on_the_body():
    # diagrams/scenarios/kyriakopoulos1993_multibody.yaml is a copy of the
    # case study with a plant section (docs/multibody.md runs it): every
    # other field must stay the case study's, or the docs' comparison of the
    # two runs would compare different scenarios.
    folder = os.path.join(os.path.dirname(__file__), "..", "diagrams", "scenarios")
    base = load_scenario(os.path.join(folder, "kyriakopoulos1993.yaml"))
    body = load_scenario(os.path.join(folder, "kyriakopoulos1993_multibody.yaml"))
    assert base.plant is None and body.plant.model == "multibody"
    assert dataclasses.replace(body, plant=None, name=base.name) == base


def test_a_plant_step_longer_than_the_control_period_is_refused(tmp_path):
    plant = "plant:\n  model: multibody\n  time_step: 0.01\n"
    edits = {"  period: 0.01": "  period: 0.005"}
    with pytest.raises(
        ScenarioError,
        match=r"plant.time_step = 0.01 s exceeds controller.period = 0.005 s",
    ):
        _scenario(tmp_path, edits, plant=plant)
    # a step equal to the period steps once per tick: accepted
    assert _scenario(tmp_path, plant=plant).plant.time_step == 0.01


def test_the_console_line_names_the_multibody_plant(tmp_path):
    from pfs_drake.app.cli.simulate import plant_label

    assert plant_label(_scenario(tmp_path)) == ", multibody plant (step 0.001 s)"
    assert plant_label(_scenario(tmp_path, plant="", name="one_d")) == ""
