"""The CLI's failure paths: exit codes, one-line messages, nothing written."""

import os

import pytest
from conftest import short_case_text

from pfs_drake.app.cli import main
from pfs_drake.app.cli import simulate as cli


def _short_case(tmp_path) -> str:
    p = tmp_path / "short.yaml"
    p.write_text(short_case_text())
    return str(p)


def _leftovers(folder) -> list[str]:
    return [n for n in os.listdir(folder) if n.startswith(".pfs-drake-")]


def test_no_obstacles_runs_and_reports_no_distance(tmp_path, capsys):
    scenario = _short_case(tmp_path)
    body = open(scenario).read()
    open(scenario, "w").write(
        body[: body.index("obstacles:\n")]
        + "obstacles: []\n"
        + body[body.index("# Sensor, gains") :]
    )
    out = tmp_path / "out"
    assert main(["simulate", scenario, "--out", str(out)]) == 0
    assert "min distance n/a" in capsys.readouterr().out
    assert (out / "log.csv").exists() and not _leftovers(tmp_path)


@pytest.mark.parametrize("kind", ["file", "under_file", "empty"])
def test_unusable_out_is_exit_2_before_work(tmp_path, capsys, monkeypatch, kind):
    scenario = _short_case(tmp_path)
    (tmp_path / "afile").write_text("x")
    out = {"file": "afile", "under_file": "afile/sub", "empty": ""}[kind]
    monkeypatch.chdir(tmp_path)

    def no_work(*args, **kwargs):
        raise AssertionError("work started before --out was checked")

    monkeypatch.setattr(cli, "load_and_plan", no_work)
    assert main(["simulate", scenario, "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and err.count("\n") == 1, err
    assert sorted(os.listdir(tmp_path)) == ["afile", "short.yaml"]


def test_internal_error_is_exit_1_one_line_with_hint(tmp_path, capsys, monkeypatch):
    import pfs_drake.sim.simulate as sim

    def broken(*args, **kwargs):
        raise RuntimeError("solver exploded\nsecond line")

    monkeypatch.setattr(sim, "simulate", broken)
    scenario, out = _short_case(tmp_path), tmp_path / "out"
    assert main(["simulate", scenario, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "internal error: RuntimeError: solver exploded; second line" in err
    assert "--debug" in err
    assert not out.exists() and not _leftovers(tmp_path)
    # --debug (anywhere on the line) prints the traceback.
    assert main(["simulate", scenario, "--out", str(out), "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_failure_while_writing_leaves_nothing(tmp_path, capsys, monkeypatch):
    from pfs_drake.app import plots

    def broken(*args, **kwargs):
        raise ValueError("cannot plot")

    monkeypatch.setattr(plots, "fig9", broken)
    scenario, out = _short_case(tmp_path), tmp_path / "out"
    assert main(["simulate", scenario, "--out", str(out)]) == 1
    assert "internal error: ValueError: cannot plot" in capsys.readouterr().err
    assert not out.exists() and not _leftovers(tmp_path)


def test_errors_of_one_file_are_reported_together(tmp_path, capsys):
    """Three mistakes of different kinds (a typo, a quoted number, a list
    where a number is due) in three sections: one message, the count first,
    one line each in document order, nothing written."""
    text = (
        short_case_text()
        .replace("  grid_points: 200", "  grid_ponts: 200", 1)
        .replace("  mass: 60.0", '  mass: "60.0"', 1)
        .replace("  K_p: 80.0", "  K_p: [80.0]", 1)
    )
    scenario = tmp_path / "three.yaml"
    scenario.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 2
    first, *rest = capsys.readouterr().err.splitlines()
    assert first == f"pfs-drake simulate: error: {scenario}: 3 errors:"
    assert rest == [
        "  wrong type for 'robot.mass': expected a number [kg], got the quoted "
        "string '60.0' (remove the quotes: numbers are not quoted)",
        "  unknown key(s) plan.grid_ponts (did you mean 'grid_points'?)",
        "  wrong type for 'controller.K_p': expected a number [N/m], got a list",
    ]
    assert not out.exists() and not _leftovers(tmp_path)


def test_many_errors_are_capped(tmp_path, capsys):
    """30 wrong waypoints: the first MAX_REPORTED_ERRORS, and the first line
    says there were more."""
    from pfs_drake.envelope import MAX_REPORTED_ERRORS

    waypoints = ", ".join(f"[{i}, x{i}]" for i in range(30))
    text = short_case_text()
    start = text.index("  waypoints:")
    end = text.index("\n", start)
    scenario = tmp_path / "many.yaml"
    scenario.write_text(text[:start] + f"  waypoints: [{waypoints}]" + text[end:])
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "o")]) == 2
    first, *rest = capsys.readouterr().err.splitlines()
    n = MAX_REPORTED_ERRORS
    assert first.endswith(f": more than {n} errors (the first {n} shown):")
    assert len(rest) == n
    assert rest[0].startswith("  wrong type for 'path.waypoints[0][1]'")
    assert rest[-1].startswith(f"  wrong type for 'path.waypoints[{n - 1}][1]'")
