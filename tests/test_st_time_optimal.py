"""analysis/st_time_optimal.py's pieces: the KEY=VALUE overrides, which
scenarios of a spec have time-optimal nominals (the family's
nominal_stretch cycle), and the summary against a campaign's rows
(hand-made rows with known ratios)."""

import pytest
from test_analysis_cli import ANALYSIS, load

from pfs_drake.campaign.spec import load_campaign


def test_overrides_read_yaml_values_and_name_a_bad_item():
    dut = load("st_time_optimal")
    items = ["dip_budget=0.02", "retime=cruise", "failsafe=false"]
    assert dut.overrides(items, "--set") == {
        "dip_budget": 0.02,
        "retime": "cruise",
        "failsafe": False,
    }
    with pytest.raises(ValueError, match=r"--set 'dip_budget': expected KEY=VALUE"):
        dut.overrides(["dip_budget"], "--set")


def test_time_optimal_entries_follow_the_stretch_cycle():
    dut = load("st_time_optimal")
    spec = load_campaign(str(ANALYSIS.parent / "diagrams/campaigns/crossings.yaml"))
    entries = dut.time_optimal_entries(spec, 3, ["crossing", "head_on"])
    # nominal_stretch [1.0, 1.6] cycled: k = 0, 2, 4 of each family; head_on is
    # the third family, after 60 crossings and 40 two_crossings.
    assert [sid for *_, sid in entries] == [
        "crossing-000",
        "crossing-002",
        "crossing-004",
        "head_on-000",
        "head_on-002",
        "head_on-004",
    ]
    assert [index for index, *_ in entries][3:] == [100, 102, 104]
    assert all(
        spec.families[fi].nominal_stretch[k % 2] == 1.0 for _, fi, k, _ in entries
    )


def test_summary_and_the_comparison_with_another_run():
    dut = load("st_time_optimal")

    def row(sid, T, usc, brake, star, collided="False", unavoidable="False"):
        return {
            "scenario_id": sid,
            "arrived": "True",
            "collided": collided,
            "final_time": str(T),
            "u_sign_changes": str(usc),
            "brake_ticks": str(brake),
            "ticks": "1000",
            "T_star": star,
            "unavoidable": unavoidable,
        }

    rows = [
        {**row("a", 10.5, 3, 0, "10.0"), "band_violation_ticks": "2"},
        row("b", 22.0, 5, 20, "20.0"),
        row("c", 9.0, 1, 0, "nan", collided="True", unavoidable="True"),
        row("d", 12.0, 4, 0, "10.0"),
    ]
    # "d" is not in the other run; "c" has no T* and collided.
    against = {
        "a": row("a", 11.0, 7, 0, ""),
        "b": row("b", 22.0, 5, 10, ""),
        "c": row("c", 9.0, 9, 0, ""),
    }
    alone = dut.summarize(rows)
    # T/T*: a 1.05, b 1.10, d 1.20 -> median 1.10.
    assert alone["clean"] == 3 and alone["ratio"] == pytest.approx(1.10, rel=1e-12)
    assert alone["usc"] == (3.5, 13)
    assert alone["brake"] == pytest.approx(20 / 4000, rel=1e-12)
    assert alone["collisions"] == [("c", "True")] and "shared" not in alone
    # Rows without the column (an older CSV) count none.
    assert alone["band_violations"] == 2
    out = dut.summarize(rows, against)
    assert out["shared"] == 3 and out["both"] == 2
    # With the rows' T*: a 1.05 against 1.10, b 1.10 against 1.10.
    assert out["ratio_both"] == pytest.approx(1.075, rel=1e-12)
    assert out["ratio_against"] == pytest.approx(1.10, rel=1e-12)
    assert out["change"] == pytest.approx((0.5 * (10.5 / 11.0 + 1.0), 10.5 / 11.0, 1.0))
    assert out["usc_shared"] == (3, 9) and out["usc_against"] == (7, 21)
    assert out["brake_against"] == pytest.approx(10 / 3000, rel=1e-12)


def test_read_runs_takes_the_planner_rows_of_a_campaign(tmp_path):
    dut = load("st_time_optimal")
    path = tmp_path / "results.csv"
    path.write_text(
        "scenario_id,controller,error,final_time\n"
        "a,pfs,,9.0\na,st_planner,,8.0\nb,st_planner,boom,\n"
    )
    assert {k: r["final_time"] for k, r in dut.read_runs(str(path)).items()} == {
        "a": "8.0"
    }
