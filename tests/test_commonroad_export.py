"""`pfs-drake export`: a run of an imported scene as a CommonRoad solution,
checked for collisions by the field's own tool (commonroad-drivability-
checker's `obstacle_collision` on the scene file as published),
independently of the project's distance code, on a colliding and a
collision-free run; the refusals as one-line exit-2 errors."""

from __future__ import annotations

import json
import math
import shutil
import warnings

import numpy as np
import pytest
import yaml

from pfs_drake.app.cli import main
from tests.test_commonroad_import import SCENES, TUTORIAL, extra, one_line_error  # noqa: F401

US101_4 = SCENES / "USA_US101-4_1_T-1.xml"  # NGSIM, 22 cars; PFS drives into one


@pytest.fixture(scope="module")
def runs(extra, tmp_path_factory):  # noqa: F811
    """{name: run folder}: each scene imported once, one short run each."""
    root = tmp_path_factory.mktemp("export")
    out = {}
    for name, xml in (("us101_4", US101_4), ("tutorial", TUTORIAL)):
        scene = root / name
        assert main(["import", str(xml), "--out", str(scene)]) == 0
        run = root / f"{name}_pfs"
        argv = ["simulate", str(scene / "scenario.yaml"), "--controller", "pfs"]
        assert main([*argv, "--out", str(run)]) == 0
        out[name] = run
    return out


def commonroad_collides(run, solution_file) -> bool:
    """commonroad-drivability-checker's verdict on the exported solution
    against the source scene's obstacles."""
    from commonroad.common.file_reader import CommonRoadFileReader
    from commonroad.common.solution import CommonRoadSolutionReader
    from commonroad_dc.feasibility.solution_checker import (
        CollisionException,
        obstacle_collision,
    )

    source = yaml.safe_load((run / "scenario.yaml").read_text())["source"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario, problems = CommonRoadFileReader(source["file"]).open()
    solution = CommonRoadSolutionReader.open(str(solution_file))
    try:
        return obstacle_collision(scenario, problems, solution)
    except CollisionException:
        return True


@pytest.mark.parametrize("name, collides", [("us101_4", True), ("tutorial", False)])
def test_exported_run_collides_as_the_project_says(runs, tmp_path, name, collides):
    run = runs[name]
    target = tmp_path / "solution.xml"
    assert (
        main(["export", str(run), "--format", "commonroad", "--out", str(target)]) == 0
    )
    summary = json.loads((run / "summary.json").read_text())
    # The scene's outcome as measured (not chosen): PFS drives into a car
    # ahead on US-101 and keeps clear on the tutorial; the two tools agree.
    assert summary["collided"] is collides
    assert commonroad_collides(run, target) is collides
    # The export is a function of the run folder: twice, the same bytes.
    again = tmp_path / "again.xml"
    assert (
        main(["export", str(run), "--format", "commonroad", "--out", str(again)]) == 0
    )
    assert again.read_bytes() == target.read_bytes()


def test_exported_states_are_the_run_at_the_scenes_time_steps(runs, tmp_path):
    from commonroad.common.solution import CommonRoadSolutionReader

    run = runs["us101_4"]
    target = tmp_path / "solution.xml"
    assert (
        main(["export", str(run), "--format", "commonroad", "--out", str(target)]) == 0
    )
    states = CommonRoadSolutionReader.open(str(target))
    (pps,) = states.planning_problem_solutions
    trajectory = pps.trajectory.state_list
    source = yaml.safe_load((run / "scenario.yaml").read_text())["source"]
    assert pps.planning_problem_id == source["planning_problem"]
    log = np.genfromtxt(run / "log.csv", delimiter=",", names=True)
    dt = source["time_step"]
    steps = [st.time_step for st in trajectory]
    assert steps == list(range(steps[0], steps[0] + len(steps)))
    assert steps[0] == source["initial_time_step"]
    assert len(steps) == math.floor(log["t"][-1] / dt + 1e-9) + 1
    # Speeds at t = n dt are the log's (its rows every 10 ms: exact at ticks).
    t_rows = np.round(log["t"] / dt, 6)
    for n, st in enumerate(trajectory):
        row = np.flatnonzero(t_rows == n)
        if len(row):
            assert st.velocity == pytest.approx(log["v"][row[0]], abs=1e-9)
    # Position: the footprint's centre (the log's x, y), the shift undone.
    first = trajectory[0]
    expected = np.array([log["x"][0], log["y"][0]]) - np.array(source["shift"])
    assert np.allclose(first.position, expected, atol=1e-9)
    assert first.orientation == pytest.approx(log["heading"][0], abs=1e-9)


def test_export_refuses_a_run_without_a_source_and_a_changed_source(
    runs, tmp_path, capsys
):
    # A scenario that was not imported has no source: section.
    plain = tmp_path / "plain"
    shutil.copytree(runs["tutorial"], plain)
    doc = yaml.safe_load((plain / "scenario.yaml").read_text())
    del doc["source"]
    (plain / "scenario.yaml").write_text(yaml.safe_dump(doc))
    line = one_line_error(
        capsys, "export", plain, "--format", "commonroad", "--out", tmp_path / "a.xml"
    )
    assert "no source: section" in line
    # The source file edited after the import: its SHA-256 differs.
    copy = tmp_path / "copy.xml"
    shutil.copy(TUTORIAL, copy)
    changed = tmp_path / "changed"
    shutil.copytree(runs["tutorial"], changed)
    doc = yaml.safe_load((changed / "scenario.yaml").read_text())
    doc["source"]["file"] = str(copy)
    (changed / "scenario.yaml").write_text(yaml.safe_dump(doc))
    copy.write_text(
        copy.read_text().replace("</commonRoad>", "<!-- -->\n</commonRoad>")
    )
    line = one_line_error(
        capsys, "export", changed, "--format", "commonroad", "--out", tmp_path / "b.xml"
    )
    assert "changed since the import" in line
    assert not (tmp_path / "a.xml").exists() and not (tmp_path / "b.xml").exists()
