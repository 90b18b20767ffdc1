"""The bad-input corpus (tests/corpus/, issue 14): every file is refused by
`pfs-drake simulate` with exit 2 and one line naming the field, no traceback,
no output folder, within 10 s; plus the bad command lines, and determinism.

The files are run in-process through `pfs_drake.app.cli.main` (a fresh
interpreter per file would add ~2 s of imports each); two go through the real
console script.
"""

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import time

import pytest
from conftest import short_case_text

from pfs_drake.app.cli import main, write_csv

CORPUS = os.path.join(os.path.dirname(__file__), "corpus")
MANIFEST = json.load(open(os.path.join(CORPUS, "manifest.json")))
# The bound for a refusal; the slowest in-process case takes < 1 s.
WALL_LIMIT_S = 10.0


def _load_generator():
    spec = importlib.util.spec_from_file_location(
        "make_corpus", os.path.join(CORPUS, "make_corpus.py")
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_corpus"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_corpus_files_match_their_generator():
    generated = _load_generator().generate()
    on_disk = sorted(
        n for n in os.listdir(CORPUS) if n.endswith(".yaml") or n == "manifest.json"
    )
    assert on_disk == sorted(generated), "rerun tests/corpus/make_corpus.py"
    for name, data in generated.items():
        with open(os.path.join(CORPUS, name), "rb") as f:
            assert f.read() == data, f"{name} is stale: rerun make_corpus.py"
    assert len(MANIFEST) >= 60
    assert len({m["class"] for m in MANIFEST}) >= 6


def _assert_refused(code, err, out, expected_code, expect, elapsed):
    assert code == expected_code, err
    assert "Traceback" not in err, err
    # One line, or for several errors of one file (envelope.FieldErrors) a
    # first line naming their count, then one indented line each.
    first, *rest = err.splitlines()
    count = re.search(r": (\d+) errors:$", first)
    assert len(rest) == (int(count.group(1)) if count else 0), err
    assert all(line.startswith("  ") and line.strip() for line in rest), err
    assert expect in err, err
    assert not os.path.exists(out), "output folder written"
    assert elapsed < WALL_LIMIT_S


@pytest.mark.parametrize("case", MANIFEST, ids=[m["file"] for m in MANIFEST])
def test_corpus_case_is_refused(case, tmp_path, capsys):
    out = tmp_path / "out"
    start = time.perf_counter()
    code = main(["simulate", os.path.join(CORPUS, case["file"]), "--out", str(out)])
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err
    _assert_refused(code, err, out, case["exit_code"], case["expect"], elapsed)
    assert os.listdir(tmp_path) == [], "staging folder left behind"


def _console_script() -> str:
    script = os.path.join(os.path.dirname(sys.executable), "pfs-drake")
    return script if os.path.exists(script) else shutil.which("pfs-drake")


@pytest.mark.parametrize("name", ["19_mass_huge.yaml", "39_alias_bomb.yaml"])
def test_console_script_refuses(name, tmp_path):
    case = next(m for m in MANIFEST if m["file"] == name)
    out = tmp_path / "out"
    start = time.perf_counter()
    proc = subprocess.run(
        [_console_script(), "profile", os.path.join(CORPUS, name), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    elapsed = time.perf_counter() - start
    _assert_refused(
        proc.returncode, proc.stderr, out, case["exit_code"], case["expect"], elapsed
    )


@pytest.mark.parametrize(
    "kind, expect",
    [
        ("folder", "is a folder, not a scenario file"),
        ("missing", "scenario file not found"),
        ("too_big", "bytes, more than the 1000000 bytes"),
    ],
)
def test_bad_scenario_paths(kind, expect, tmp_path, capsys):
    if kind == "folder":
        scenario = tmp_path / "scenario.yaml"
        scenario.mkdir()
    elif kind == "missing":
        scenario = tmp_path / "none.yaml"
    else:
        scenario = tmp_path / "big.yaml"
        scenario.write_text(short_case_text() + "#" + "x" * 1_000_000 + "\n")
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert expect in err and str(scenario) in err and err.count("\n") == 1, err
    assert not out.exists()


def test_same_scenario_and_seed_give_identical_log_bytes(tmp_path):
    # Two independent loads, plans and simulations of one file, each log
    # written as `pfs-drake simulate` writes log.csv (the figures, which do
    # not feed the log, are skipped to keep the test short).
    from pfs_drake.scenario import load_scenario, plan_offline
    from pfs_drake.sim.simulate import simulate

    scenario_file = tmp_path / "short.yaml"
    scenario_file.write_text(short_case_text())
    logs = []
    for run in ("a", "b"):
        scenario = load_scenario(str(scenario_file))
        result = simulate(scenario, controller="pfs", offline=plan_offline(scenario))
        write_csv(str(tmp_path / f"{run}.csv"), result.columns, result.log)
        logs.append((tmp_path / f"{run}.csv").read_bytes())
    assert result.summary["alarm_ticks"] > 0  # the obstacle is seen and avoided
    assert len(logs[0]) > 10_000 and logs[0] == logs[1]
