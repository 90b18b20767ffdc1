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


def test_summary_against_the_base_rows():
    dut = load("st_time_optimal")

    def row(sid, T, usc, brake, arrived="True", collided="False"):
        return {
            "scenario_id": sid,
            "arrived": arrived,
            "collided": collided,
            "final_time": str(T),
            "u_sign_changes": str(usc),
            "brake_ticks": str(brake),
            "ticks": "1000",
        }

    base = {
        "a": {**row("a", 11.0, 7, 0), "T_star": "10.0", "unavoidable": "False"},
        "b": {**row("b", 22.0, 5, 10), "T_star": "20.0", "unavoidable": "False"},
        "c": {**row("c", 9.0, 9, 0), "T_star": "nan", "unavoidable": "True"},
    }
    rows = [
        row("a", 10.5, 3, 0),
        row("b", 22.0, 5, 20),
        row("c", 9.0, 1, 0, collided="True"),
    ]
    out = dut.summarize(rows, base)
    # a: 1.05 (base 1.10), b: 1.10 (base 1.10); c has no T* and collided.
    assert out["clean"] == 2
    assert out["ratio"] == pytest.approx(1.075, rel=1e-12)
    assert out["ratio_base"] == pytest.approx(1.10, rel=1e-12)
    assert out["change"] == pytest.approx((0.5 * (10.5 / 11.0 + 1.0), 10.5 / 11.0, 1.0))
    assert out["usc"] == (3, 9) and out["usc_base"] == (7, 21)
    assert out["brake"] == pytest.approx(20 / 3000, rel=1e-12)
    assert out["collisions"] == [("c", "True")]
