"""analysis/st_sticky_table.py on a hand-made campaign folder: every value of
its table against the hand computation from the rows and logs written here."""

import csv

import pytest
from test_analysis_cli import load

HEADER = [
    "scenario_id",
    "controller",
    "error",
    "unavoidable",
    "collided",
    "arrived",
    "final_time",
    "T_star",
    "T_nominal",
    "nominal_stretch",
    "ticks",
    "brake_ticks",
    "max_flips_1s",
    "decision_flips",
    "u_sign_changes",
    "rms_jerk",
]
ROWS = [
    # id, unavoidable, collided, arrived, T, T*, T_nom, stretch, ticks,
    # brake, max flips 1 s, flips, u sign changes, rms jerk
    ["a", "False", "True", "True", 11.0, 10.0, 10.0, 1.0, 100, 10, 5, 7, 9, 2.0],
    ["b", "False", "False", "True", 12.0, 10.0, 10.0, 1.0, 100, 0, 1, 1, 3, 4.0],
    ["c", "True", "True", "True", 15.0, 12.0, 14.0, 1.6, 200, 30, 4, 2, 5, 6.0],
    ["d", "False", "False", "False", 0.0, 10.0, 10.0, 1.6, 100, 0, 0, 0, 1, 8.0],
]


@pytest.fixture
def folder(tmp_path):
    with open(tmp_path / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        for r in ROWS:
            w.writerow([r[0], "st_planner", "", *r[1:]])
        w.writerow(["e", "pfs", "", *ROWS[0][1:]])  # not the planner's
    for r in ROWS:
        run = tmp_path / "runs" / r[0] / "st_planner"
        run.mkdir(parents=True)
        with open(run / "log.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["t", "plan_status"])
            # One fail-safe tick (status 4) in run a, in 4 + 3 * 2 rows.
            n = 4 if r[0] == "a" else 2
            for k in range(n):
                w.writerow([k * 0.01, 4.0 if (r[0] == "a" and k == 0) else 1.0])
    return tmp_path


def test_column_against_hand_computation(folder):
    dut = load("st_sticky_table").column(folder)
    assert dut["runs"] == 4 and dut["avoidable"] == 3
    assert dut["collided"] == ["a"]  # c collided but was unavoidable
    assert dut["flips4"] == 2 and dut["max_flips_1s"] == 5
    assert dut["decision_flips"] == 1.5  # median of 7, 1, 2, 0
    assert dut["u_sign_changes"] == 4 and dut["u_sign_max"] == 9
    assert dut["brake_share"] == pytest.approx(40 / 500)
    assert dut["failsafe_share"] == pytest.approx(1 / 10)
    assert dut["rms_jerk"] == 5.0
    # Time-optimal and arrived: a (1.1), b (1.2); stretched and arrived: c.
    assert dut["T_over_Tstar"] == pytest.approx(1.15) and dut["n_optimal"] == 2
    assert dut["stretched_dev"] == pytest.approx(1 / 14)
    text = load("st_sticky_table").run(folders={"x": str(folder)})
    assert "| collisions / avoidable | 1 / 3 (a) |" in text
    assert "| fail-safe stop, share of ticks | 10.00 % |" in text


def test_no_planner_rows_is_an_error(tmp_path):
    with open(tmp_path / "results.csv", "w", newline="") as f:
        csv.writer(f).writerow(HEADER)
    with pytest.raises(ValueError, match="no st_planner rows"):
        load("st_sticky_table").column(tmp_path)
