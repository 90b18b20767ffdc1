"""Every run folder repeats its run: `pfs-drake simulate DIR/scenario.yaml
--out NEW`, with no other flag, writes DIR's log.csv byte for byte, for every
controller of the registry; the scenario's `controller_name` and the
`--controller` flag combine as documented (the flag wins, the folder records
the one used). Also for `pfs-drake verify` folders."""

import json

import pytest
from conftest import short_case_text

from pfs_drake.app import plots
from pfs_drake.app.cli import CONTROLLER_NAMES, main
from pfs_drake.outputs import WALL_CLOCK_COLUMNS
from pfs_drake.sim.diagram import CONTROLLERS
from pfs_drake.sim.simulate import plan_columns

# The short case-study variant cut to 3 s: long enough for the obstacle to
# raise the alarm (it does at about 1 s) and for st_planner to replan.
SHORT = short_case_text().replace("  time_limit: 5.0", "  time_limit: 3.0", 1)


@pytest.fixture
def scenario_file(tmp_path, monkeypatch):
    """The short scenario on disk; figures closed undrawn (rendering them is
    most of a command's time and they are not what is compared)."""
    monkeypatch.setattr(plots, "save", lambda fig, *_: plots.plt.close(fig))
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


def _simulate(*argv) -> None:
    assert main(["simulate", *map(str, argv)]) == 0


def test_registry_names_every_controller():
    assert sorted(CONTROLLER_NAMES) == sorted(CONTROLLERS)
    # The wall-clock columns kept out of log.csv are log columns.
    assert set(WALL_CLOCK_COLUMNS) <= set(plan_columns(1))


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_folder_repeats_its_run(controller, scenario_file, tmp_path):
    first, again = tmp_path / "first", tmp_path / "again"
    _simulate(scenario_file, "--controller", controller, "--out", first)
    written = (first / "scenario.yaml").read_text()
    assert f"\ncontroller_name: {controller}\n" in written
    _simulate(first / "scenario.yaml", "--out", again)
    assert (again / "log.csv").read_bytes() == (first / "log.csv").read_bytes()
    assert (again / "scenario.yaml").read_text() == written
    # The planner's wall times are in timing.csv, beside the log.
    assert (first / "timing.csv").exists() == (controller == "st_planner")
    assert "plan_solve_ms" not in (first / "log.csv").read_text().splitlines()[0]
    summary = json.loads((again / "summary.json").read_text())
    assert summary["controller"] == controller


def test_file_names_the_controller_and_the_flag_wins(scenario_file, tmp_path):
    named = tmp_path / "named.yaml"
    named.write_text(SHORT + "controller_name: nominal\n")
    _simulate(named, "--out", tmp_path / "from_file")
    _simulate(scenario_file, "--controller", "nominal", "--out", tmp_path / "flag")
    from_file = (tmp_path / "from_file" / "log.csv").read_bytes()
    assert from_file == (tmp_path / "flag" / "log.csv").read_bytes()
    # The flag overrides the file, and the folder records the flag's choice.
    _simulate(named, "--controller", "stop_and_go", "--out", tmp_path / "over")
    over = tmp_path / "over"
    assert json.loads((over / "summary.json").read_text())["controller"] == (
        "stop_and_go"
    )
    assert "\ncontroller_name: stop_and_go\n" in (over / "scenario.yaml").read_text()
    # A file without the key runs pfs (the default before the key existed).
    _simulate(scenario_file, "--out", tmp_path / "plain")
    plain = tmp_path / "plain"
    assert json.loads((plain / "summary.json").read_text())["controller"] == "pfs"


@pytest.mark.parametrize(
    "command, addition, message",
    [
        ("simulate", "controller_name: pid\n", "controller_name: 'pid' is not one of"),
        ("verify", "controller_name: nominal\n", "verify checks the pfs controller"),
        # SHORT's time limit is 3 s.
        ("verify", "verify:\n  map_time: 4.0\n", "verify.map_time 4.0 s is after"),
    ],
)
def test_refused_before_any_work(command, addition, message, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(SHORT + addition)
    assert main([command, str(bad), "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_verify_folder_repeats(tmp_path):
    """A verify folder made with flags: its scenario.yaml records the
    options used (a `verify:` section), and verify of it alone repeats the
    checks and the derivative tables; a flag overrides the file's value."""
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT)
    first, again = tmp_path / "first", tmp_path / "again"
    flags = ["--stationary-duration", "2.0", "--chatter-rate", "4.0"]
    assert main(["verify", str(scenario), "--out", str(first), *flags]) in (0, 1)
    written = (first / "scenario.yaml").read_text()
    assert "\ncontroller_name: pfs\n" in written
    assert "\nverify:\n" in written and "  stationary_duration: 2.0\n" in written
    rerun = ["verify", str(first / "scenario.yaml"), "--out", str(again)]
    assert main(rerun) in (0, 1)
    for name in ("derivatives_pfs.csv", "derivatives_forced_alarming.csv"):
        assert (again / name).read_bytes() == (first / name).read_bytes()
    assert (again / "scenario.yaml").read_text() == written
    doc_first = json.loads((first / "lyapunov.json").read_text())
    doc_again = json.loads((again / "lyapunov.json").read_text())
    for key in ("status", "failed_checks", "options", "checks"):
        assert doc_again[key] == doc_first[key], key
    assert doc_first["options"]["stationary_duration"] == 2.0
    assert doc_first["options"]["chatter_rate"] == 4.0


def test_verify_flag_overrides_the_file(tmp_path, capsys):
    """--map-time replaces the file's verify.map_time (the refusal then names
    the flag)."""
    named = tmp_path / "named.yaml"
    named.write_text(SHORT + "verify:\n  map_time: 1.0\n")
    argv = ["verify", str(named), "--out", str(tmp_path / "o"), "--map-time", "3.5"]
    assert main(argv) == 2
    assert "--map-time 3.5 s is after simulator.time_limit" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
