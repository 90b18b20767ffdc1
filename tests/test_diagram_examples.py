"""The example scripts in diagrams/: each builds `MakePfsDiagram` by hand,
simulates it with Drake's `Simulator` and plots; each is run here.

Oracle for the case study: the summary of `simulate` on the same scenario
(conftest.case_study_runs, what `pfs-drake simulate` writes). The example
logs a different set of outputs and adds the loggers itself, but it is the
same diagram, seed and simulator configuration, so the arrival time and the
smallest true distance must agree to 1e-9 (a few ulps of a distance sampled
at the same ticks, allowing for loggers that end integrator steps
differently; nothing else may differ).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "diagrams"))

import case_study as case_study_example  # noqa: E402
import sensor_dropout  # noqa: E402
import two_obstacles  # noqa: E402


@pytest.fixture(scope="module")
def base(case_study):
    return case_study[0]


@pytest.fixture(scope="module")
def plain(base, tmp_path_factory):
    """The case-study example's run and its output folder (computed once: the
    dropout test compares against the same run)."""
    out = tmp_path_factory.mktemp("case_study_example")
    return case_study_example.run(scenario=base, out_dir=str(out)), out


def test_case_study_example_matches_simulate(plain, case_study_runs):
    dut, out = plain
    ref = case_study_runs["pfs"].summary
    assert dut["arrived"] == ref["arrived"]
    assert dut["min_distance"] == pytest.approx(ref["min_distance"], abs=1e-9)
    assert dut["final_time"] == pytest.approx(ref["final_time"], abs=1e-9)
    assert (out / "run.png").stat().st_size > 10_000


def test_two_obstacles_example(base, tmp_path):
    scenario = two_obstacles.with_second_obstacle(base)
    assert len(scenario.obstacles) == 2
    dut = two_obstacles.run(scenario=scenario, out_dir=str(tmp_path))
    # Rows: the smallest distance, then one per obstacle.
    assert dut["d"].shape[0] == 3
    np.testing.assert_allclose(dut["d"][0], dut["d"][1:].min(axis=0), rtol=0, atol=0)
    # The second box does reach the path: it comes closer than its start.
    assert dut["d"][2].min() < 0.5 * dut["d"][2][0]
    assert dut["arrived"]
    assert (tmp_path / "run.png").exists()


def test_sensor_dropout_example_changes_the_run(base, plain, tmp_path):
    scenario = sensor_dropout.with_dropout(base, 2.5, 4.0)
    assert scenario.sensor.dropouts[-1] == [2.5, 4.0]
    dut = sensor_dropout.run(scenario=scenario, out_dir=str(tmp_path))
    plain, _ = plain
    # Before the dropout the runs coincide; the dropout covers the alarm
    # onset, so afterwards the estimates and hence the trajectory differ.
    before = dut["t"] < 2.5
    np.testing.assert_array_equal(dut["s"][before], plain["s"][: before.sum()])
    assert dut["min_distance"] != pytest.approx(plain["min_distance"], abs=1e-6)
    assert dut["arrived"]
