"""The PFS diagram with the multibody robot (`plant.model: multibody`).

Oracles: the 1-D path dynamics' run of the same scenario (where no wheel
slips the multibody body must follow it: the twist law keeps it on r(s)
and the wheel forces are the 1-D model's u by virtual work), the body's own
pose for the logged distances, and the scenario checks' refusals.
"""

import dataclasses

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
