import csv
import json
import os

import numpy as np
import pytest
from test_scenario import CASE_STUDY, WAYPOINTS, _case_study_with

from pfs_drake.app.cli import PROFILE_COLUMNS, main
from pfs_drake.scenario import load_scenario


@pytest.fixture(scope="module")
def case_study_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("profile") / "k93"
    assert main(["profile", CASE_STUDY, "--out", str(out)]) == 0
    return out


def test_profile_outputs(case_study_out):
    out = case_study_out
    with open(out / "profiles.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == PROFILE_COLUMNS
    data = np.array(rows[1:], dtype=float)
    summary = json.loads((out / "summary.json").read_text())
    assert data.shape == (summary["grid_points"], len(PROFILE_COLUMNS))
    col = {name: data[:, i] for i, name in enumerate(PROFILE_COLUMNS)}
    # The contract for the reconstructed path.
    assert abs(summary["path_length"] - 14.60) <= 0.05
    assert summary["time_optimal_final_time"] < 12.1753
    assert summary["nominal_final_time"] == pytest.approx(12.1753, abs=1e-9)
    assert summary["v_skid_binds_in_time_optimal"]
    # The band is ordered and the nominal plan lies inside it.
    assert np.all(col["v_min"] <= col["v_max"] + 1e-12)
    assert np.all(col["v_max"] <= col["v_skid"] + 1e-12)
    assert np.all(col["v_nominal"] <= col["v_max"] + 1e-9)
    assert col["t_nominal"][-1] == pytest.approx(12.1753, abs=1e-6)
    assert np.all(np.diff(col["t_nominal"]) > 0)
    for name in ("path", "velocity_band"):
        assert os.path.getsize(out / "figures" / f"{name}.png") > 10_000
    # The effective scenario, loadable as it is.
    assert load_scenario(str(out / "scenario.yaml")).name == "kyriakopoulos1993"


@pytest.mark.parametrize(
    "replace, by, message",
    [
        ("  mass: 60.0", "  mass: -60.0", "robot.mass"),
        ("  nominal_final_time: 12.1753", "  nominal_final_time: 5.0", "5.000 s"),
        (
            WAYPOINTS,
            "  waypoints: [[0.5, 0.5]]",
            "waypoints",
        ),
    ],
)
def test_bad_input_writes_nothing(tmp_path, capsys, replace, by, message):
    scenario = tmp_path / "bad.yaml"
    scenario.write_text(_case_study_with(replace, by))
    out = tmp_path / "out"
    assert main(["profile", str(scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()
    assert os.listdir(tmp_path) == ["bad.yaml"]


def test_missing_file(tmp_path, capsys):
    assert (
        main(["profile", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")])
        == 2
    )
    assert "not found" in capsys.readouterr().err
