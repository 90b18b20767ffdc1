"""analysis/pfs_dwell_table.py: the committed specs are current and differ
from the shipped campaign only where they say (both loaded by
`load_campaign`, compared field by field), and the table's counts against a
hand-made results.csv."""

import csv
import dataclasses

from test_analysis_cli import load

from pfs_drake.campaign.spec import load_campaign


def test_specs_are_current_and_differ_only_in_the_controller():
    table = load("pfs_dwell_table")
    shipped = load_campaign(str(table.SHIPPED))
    text = table.SHIPPED.read_text(encoding="utf-8")
    for tag, settings in table.SPECS.items():
        path = table.ROOT / "analysis" / "campaigns" / f"pfs_dwell_{tag}.yaml"
        assert path.read_text(encoding="utf-8") == table.spec_text(text, tag, settings)
        spec = load_campaign(str(path))
        assert spec.controllers == ["pfs"]
        assert spec.name == f"pfs_dwell_{tag}"
        assert spec.seed == shipped.seed and spec.families == shipped.families
        for name, value in settings.items():
            assert getattr(spec.base.controller, name) == value
        base = dataclasses.replace(
            spec.base,
            controller=dataclasses.replace(
                spec.base.controller,
                **{k: getattr(shipped.base.controller, k) for k in settings},
            ),
        )
        assert base == shipped.base


def _write(folder, rows):
    folder.mkdir()
    header = [
        "scenario_id",
        "family",
        "controller",
        "error",
        "collided",
        "unavoidable",
        "max_switches_1s",
        "mode_switches",
        "arrived",
        "final_time",
    ]
    with open(folder / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow([r[0], r[1], "pfs", "", *r[2:]])


def test_table_counts(tmp_path):
    table = load("pfs_dwell_table")
    # id, family, collided, unavoidable, max 1 s, switches, arrived, T
    a = [
        ("x", "f", "True", "False", 5, 9, "True", 10.0),
        ("y", "f", "True", "True", 1, 2, "True", 12.0),
        ("z", "g", "False", "False", 4, 4, "False", 30.0),
    ]
    b = [
        ("x", "f", "False", "False", 2, 3, "True", 11.0),
        ("y", "f", "True", "True", 1, 2, "True", 13.0),
        ("z", "g", "True", "False", 3, 5, "True", 20.0),
    ]
    _write(tmp_path / "a", a)
    _write(tmp_path / "b", b)
    runs = {
        "0": table.read_rows(tmp_path / "a"),
        "0.5": table.read_rows(tmp_path / "b"),
    }
    s = table.family_stats(runs["0"])
    assert (s["collided"], s["avoidable_collided"], s["avoidable"]) == (2, 1, 2)
    assert (s["chatter"], s["sw_median"], s["sw_max"]) == (2, "4", 5)
    assert (s["arrived"], s["final_time"]) == (2, "11.00")
    text = table.campaign_table(runs)
    assert "| f | 0.5 | 2 | 1 | 0 / 1 | 0 | 1.5 / 2 | 2.5 / 3 | 2 | 12.00 |" in text
    assert "| all | 0 | 3 | 2 | 1 / 2 | 2 |" in text
    assert "collisions added 1 (z), removed 1 (x)" in table.paired(runs)
    assert "(target 0: met)" in table.targets(runs)
