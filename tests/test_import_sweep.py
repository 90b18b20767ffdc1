"""analysis/import_sweep.py: the import's contract (exit 0, or exit 2 with
one stderr line) classified per file, refusals grouped by template, and a
sweep of a small folder (run in-process: no extra needed for files refused
before commonroad-io is loaded)."""

from __future__ import annotations

import csv
import importlib
import sys
from pathlib import Path

import pytest

ANALYSIS = Path(__file__).resolve().parents[1] / "analysis"

REPORT = (
    "source: a.xml, planning problem 1\n"
    "obstacles: 12 recorded trajectories, 1 stationary; dropped: none\n"
)


@pytest.fixture(scope="module")
def sweep():
    # Imported by name (the pool's workers unpickle its functions by it).
    sys.path.insert(0, str(ANALYSIS))
    try:
        yield importlib.import_module("import_sweep")
    finally:
        sys.path.remove(str(ANALYSIS))


@pytest.mark.parametrize(
    "code, out, err, outcome, message",
    [
        (
            0,
            REPORT,
            "",
            "imported",
            "obstacles: 12 recorded trajectories, 1 stationary",
        ),
        (
            2,
            "",
            "pfs-drake import: error: f.xml: no route\n",
            "refused",
            "f.xml: no route",
        ),
        (
            2,
            "",
            "Scenario tag 'x' not valid.\npfs-drake import: error: f\n",
            "broken",
            "exit 2 with 2 lines on stderr",
        ),
        (2, "", "", "broken", "exit 2 with 0 lines on stderr"),
        (
            1,
            "",
            "pfs-drake import: internal error: IndexError: x\n",
            "broken",
            "exit 1: pfs-drake import: internal error: IndexError: x",
        ),
        (
            1,
            "",
            "Traceback (most recent call last):\n  File ...\nIndexError: x\n",
            "broken",
            "traceback: IndexError: x",
        ),
        (0, "no report\n", "", "broken", "exit 0 without the obstacles line"),
        (None, "", "", "broken", "timed out"),
    ],
)
def test_classify(sweep, code, out, err, outcome, message):
    dut = sweep.classify("f.xml", code, out, err, 1.5)
    assert dut.outcome == outcome and dut.message.startswith(message), dut
    if outcome == "imported":
        assert (dut.recorded, dut.stationary) == (12, 1)


def test_templates_group_refusals_of_one_kind(sweep):
    a = "A.xml: obstacles[3].trajectory_file: trajectories/car_1.csv line 29: 48 m/s^2"
    b = "B.xml: obstacles[7].trajectory_file: trajectories/bus_9.csv line 3: 31 m/s^2"
    assert sweep.template(a, "A.xml") == sweep.template(b, "B.xml")
    c = "C.xml: 12 planning problems (IDs 100, 101, 102): choose one"
    assert (
        sweep.template(c, "C.xml")
        == "FILE: # planning problems (IDs #, ...): choose one"
    )


def test_sweep_of_a_folder(sweep, tmp_path, capsys):
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    (scenes / "osm.xml").write_text("<osm version='0.6'/>")
    (scenes / "broken.xml").write_text("not xml <")
    (scenes / "notes.txt").write_text("not swept")
    out = tmp_path / "out"
    code = sweep.main([str(scenes), "--out", str(out), "--in-process"])
    assert code == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert sorted(r["file"].rsplit("/", 1)[-1] for r in rows) == [
        "broken.xml",
        "osm.xml",
    ]
    assert {r["outcome"] for r in rows} == {"refused"} and {
        r["exit_code"] for r in rows
    } == {"2"}
    summary = (out / "summary.md").read_text()
    assert "| refused (exit 2, one line) | 2 |" in summary
    assert "not CommonRoad XML (root element <osm>" in summary
    # --resume skips what results.csv has.
    assert sweep.main([str(scenes), "--out", str(out), "--in-process", "--resume"]) == 0
    assert len(list(csv.DictReader(open(out / "results.csv")))) == 2
    capsys.readouterr()
