"""Bad input of the analysis scripts' command lines (analysis/_baseline.py's
argument types and --before check, analysis/soak.py): one line naming the
option, exit 2, nothing written."""

import csv
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ANALYSIS = Path(__file__).resolve().parents[1] / "analysis"


def load(name):
    sys.path.insert(0, str(ANALYSIS))
    try:
        spec = importlib.util.spec_from_file_location(name, ANALYSIS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(ANALYSIS))


def test_benchmark_argument_types_and_before_name_the_problem(capsys):
    import argparse

    baseline = load("_baseline")
    assert baseline.positive_int("3") == 3 and baseline.non_negative_int("0") == 0
    for parse, text, message in (
        (baseline.positive_int, "0", "must be >= 1, got 0"),
        (baseline.positive_int, "two", "'two' is not an integer"),
        (baseline.non_negative_int, "-1", "must be >= 0, got -1"),
        (baseline.positive_float, "-0.01", "must be a finite number > 0"),
        (baseline.positive_float, "nan", "must be a finite number > 0"),
    ):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            parse(text)
    with pytest.raises(SystemExit) as exit_:
        baseline.export_tree("notacommit")
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and len(err.splitlines()) == 1
    assert "--before notacommit: not a commit of this repository" in err


@pytest.mark.parametrize(
    "flags, message",
    [
        (["/no/such/spec.yaml"], "scenario file not found: /no/such/spec.yaml"),
        (["SPEC", "--workers", "0"], "argument --workers: must be >= 1, got 0"),
        (["SPEC", "--limit", "0"], "argument --limit: must be >= 1, got 0"),
    ],
)
def test_soak_bad_input_is_one_line_exit_2_and_writes_nothing(
    tmp_path, capsys, flags, message
):
    soak = load("soak")
    spec = str(ANALYSIS.parent / "diagrams" / "campaigns" / "soak.yaml")
    out = tmp_path / "never"
    argv = [spec if f == "SPEC" else f for f in flags] + ["--out", str(out)]
    with pytest.raises(SystemExit) as exit_:
        soak.main(argv)
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and message in err
    assert len(err.splitlines()) == 1 and not out.exists()


def test_soak_out_that_is_a_file_is_refused(tmp_path, capsys):
    soak = load("soak")
    spec = str(ANALYSIS.parent / "diagrams" / "campaigns" / "soak.yaml")
    taken = tmp_path / "file"
    taken.write_text("mine")
    with pytest.raises(SystemExit) as exit_:
        soak.main([spec, "--out", str(taken)])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and "exists and is not a folder" in err
    assert taken.read_text() == "mine"


def test_compare_campaigns_ignores_only_the_wall_times(tmp_path, capsys):
    """analysis/compare_campaigns.py: equal but for a wall time -> exit 0; one
    computed cell changed -> exit 1 naming it; unreadable -> exit 2."""
    compare = load("compare_campaigns")
    header = "scenario,controller,final_time,sim_wall_time_s\n"
    before = tmp_path / "before.csv"
    before.write_text(header + "a,pfs,12.04,0.8\nb,pfs,11.0,0.9\n")
    after = tmp_path / "after.csv"
    after.write_text(header + "a,pfs,12.04,1.3\nb,pfs,11.0,0.1\n")
    assert compare.main([str(before), str(after)]) == 0
    assert "2 rows x 3 columns (wall times aside): 6 cells compared, 0 differing" in (
        capsys.readouterr().out
    )
    after.write_text(header + "a,pfs,12.05,1.3\nb,pfs,11.0,0.1\n")
    assert compare.main([str(before), str(after)]) == 1
    assert "row 1, final_time: '12.04' vs '12.05'" in capsys.readouterr().out
    assert compare.main([str(before), str(tmp_path / "missing.csv")]) == 2


def test_quick_markdown_page_is_the_printed_report(tmp_path, capsys, monkeypatch):
    """`--quick --markdown FILE`: the page holds the printed report verbatim,
    names the command and says it was a quick run; the quick settings apply
    only to options left at their defaults."""
    skid = load("bench_skid")
    monkeypatch.syspath_prepend(str(ANALYSIS))
    page = tmp_path / "results" / "bench_skid.md"
    argv = ["--quick", "--markdown", str(page), "--out", str(tmp_path / "json")]
    monkeypatch.setattr(sys, "argv", ["bench_skid.py", *argv])
    assert skid.main(argv) == 0
    printed = capsys.readouterr().out.rstrip("\n")
    assert "200 points" in printed and "now only (--no-before)" in printed
    text = page.read_text()
    assert text.startswith("# Benchmark: the skid programs\n")
    assert "**quick run**" in text
    assert f"`python analysis/bench_skid.py {' '.join(argv)}`" in text
    assert f"```text\n{printed}\n```" in text
    parser = skid._baseline.OneLineParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true")
    quick = {"repeats": 1}
    assert skid._baseline.parse(parser, ["--quick"], quick).repeats == 1
    assert (
        skid._baseline.parse(parser, ["--quick", "--repeats", "3"], quick).repeats == 3
    )
    assert skid._baseline.parse(parser, [], quick).repeats == 5


def test_every_benchmark_has_a_linked_results_page():
    """Each analysis/bench_*.py takes --quick and --markdown, and its page
    is linked from docs/benchmarks.md and listed in mkdocs.yml's nav."""
    docs = ANALYSIS.parent / "docs"
    benchmarks = (docs / "benchmarks.md").read_text()
    nav = (ANALYSIS.parent / "mkdocs.yml").read_text()
    scripts = sorted(ANALYSIS.glob("bench_*.py"))
    assert len(scripts) >= 12
    for script in scripts:
        source = script.read_text()
        assert "_baseline.report(" in source and "QUICK = " in source, script.name
        page = f"results/{script.stem}.md"
        assert f"]({page})" in benchmarks, page
        assert f": {page}\n" in nav, page


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--counts", "0,5"], "argument --counts: must be >= 1, got 0"),
        (["--counts", "5,x"], "argument --counts: 'x' is not an integer"),
        (["--counts", "5,5"], "argument --counts: repeated count in '5,5'"),
        (["--repeats", "0"], "argument --repeats: must be >= 1, got 0"),
        (["--markdown", "/no/such/dir/t.md"], "--markdown /no/such/dir/t.md"),
    ],
)
def test_bench_scaling_bad_input_is_one_line_exit_2(tmp_path, capsys, flags, message):
    bench = load("bench_scaling")
    with pytest.raises(SystemExit) as exit_:
        bench.main([*flags, "--no-before", "--out", str(tmp_path / "never")])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and len(err.splitlines()) == 1, err
    assert message in err
    assert not (tmp_path / "never").exists()


def test_bench_scaling_slope_is_the_least_squares_slope():
    bench = load("bench_scaling")
    # Wall per tick 100 us + 7 us per obstacle, exactly: slope 7 us.
    points = [(n, 100e-6 + 7e-6 * n) for n in (1, 5, 10, 20, 50)]
    assert bench.slope_us(points) == pytest.approx(7.0, rel=1e-9)
    # Symmetric noise about the line leaves the slope (normal equations).
    noisy = [(1, 1.0e-4), (2, 1.2e-4), (3, 1.2e-4), (4, 1.4e-4)]
    assert bench.slope_us(noisy) == pytest.approx(12.0, rel=1e-9)
    assert bench.slope_us([(5, 1e-4)]) is None


def test_bench_scaling_scene_is_seeded_and_nested(case_study):
    bench = load("bench_scaling")
    scenario, offline = case_study
    a = bench.scene(scenario, offline, 5)
    b = bench.scene(scenario, offline, 10)
    assert len(a.obstacles) == 5 and len(b.obstacles) == 10
    assert a.obstacles == b.obstacles[:5]  # N + 1 is N plus one box
    assert a.obstacles[0] == scenario.obstacles[0]  # the case study's own
    assert a.controller.allocation_formulation == "none"


def test_bench_memory_samples_a_process_tree_and_refuses_bad_counts(capsys):
    """bench_memory reads the resident sets of a command and its descendants
    from /proc (a child `sleep` is found, each set is positive), and its
    count lists are checked before any work."""
    memory = load("bench_memory")
    child = subprocess.Popen(["sleep", "5"])
    try:
        sets = memory.resident_sets(os.getpid())
        assert os.getpid() in sets and child.pid in sets
        assert all(mb > 0 for mb in sets.values())
    finally:
        child.kill()
        child.wait()
    for flags, message in (
        (["--scenarios", "12,6"], "counts must increase"),
        (["--workers", "0"], "every count must be >= 1"),
        (["--scenarios", "a"], "'a' is not a list of integers"),
    ):
        with pytest.raises(SystemExit) as exit_:
            memory.main(flags)
        assert exit_.value.code == 2
        assert message in capsys.readouterr().err


def _coverage_module():
    """analysis/coverage.py, registered under its own name: its dataclasses
    look their module up in sys.modules, and "coverage" is coverage.py's
    package."""
    name = "analysis_coverage"
    if name in sys.modules:
        return sys.modules[name]
    sys.path.insert(0, str(ANALYSIS))
    try:
        spec = importlib.util.spec_from_file_location(name, ANALYSIS / "coverage.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ANALYSIS))
    return module


SCENES = ANALYSIS.parent / "diagrams" / "scenes"


def test_coverage_script_writes_its_table(tmp_path):
    # One recorded scene, one model: the table has its rows (two velocity
    # priors and the recorded process noise x six sets x all / settled
    # tracks) and coverages in [0, 1],
    # and the first steps' tables their rows (the four calibrated sets;
    # the scores per model: all, coasting, updated samples); the per-scene
    # table the scene and all scenes for the three sets compared, the CSV
    # every step 0.1 .. 4 s of those rows.
    coverage = _coverage_module()
    out = tmp_path / "coverage.md"
    rows = coverage.run(
        out=str(out),
        recorded=str(SCENES / "ZAM_Tutorial-1_2_T-1.xml"),
        generated=None,
        count=1,
        models=["constant_velocity"],
    )
    assert len(rows) == 36
    text = out.read_text()
    assert text.count("| recorded scenes") == 36 + 4
    covering = "recorded process noise | all | constant_velocity | covering |"
    assert text.count(covering) == 1
    assert text.count("\n| constant_velocity | ") == 3
    for warmup in ("pooled", "scaled", "scaled, alpha 0.04"):
        for scene in ("ZAM_Tutorial-1_2_T-1.xml", "all scenes"):
            assert text.count(f"\n| {scene} | constant_velocity | {warmup} | ") == 1
    with open(tmp_path / "coverage_steps.csv") as f:
        steps = list(csv.DictReader(f))
    assert len(steps) == 3 * 2 * 40
    assert {r["step_s"] for r in steps} == {f"{0.1 * h:.1f}" for h in range(1, 41)}
    for row in rows:
        assert row["n"] > 0
        assert all(0.0 <= c <= 1.0 for c in row["coverage"] if c == c)
    bad = subprocess.run(
        [sys.executable, str(ANALYSIS / "coverage.py"), "--count", "0"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "--count" in bad.stderr, bad.stderr


def test_leave_one_scene_out_prior_learns_only_from_the_other_scenes():
    # Two recorded scenes: each scene's prior is the conformal radius per
    # step of the other scene's prediction errors alone (its own are left
    # out), cut at the last step with enough of them.
    coverage = _coverage_module()
    from pfs_drake.prediction.calibration import conformal_prior

    pair = coverage.Dataset(
        "pair",
        [
            coverage.recorded_dataset(
                str(SCENES / name), coverage.ROAD_VELOCITY_SIGMA
            ).cases[0]
            for name in ("ZAM_Tutorial-1_2_T-1.xml", "FRA_Anglet-1_1_T-1.xml")
        ],
    )
    priors = coverage.loo_priors(pair, "constant_velocity", 0.05)
    for i, other in ((0, 1), (1, 0)):
        c, _, y, _ = coverage.evaluate(
            coverage.Dataset("one", [pair.cases[other]]),
            "constant_velocity",
            {"occupancy": "calibrated"},
        )
        want = conformal_prior(np.hypot(*(y - c).transpose(2, 0, 1)), 0.05)[1:]
        n = len(priors[i])
        assert n > 0 and (n == len(want) or not np.isfinite(want[n]))
        np.testing.assert_array_equal(priors[i], want[:n])


def test_write_prior_writes_each_models_prior_from_every_scene(tmp_path):
    # --write-prior: the YAML holds per model the prior `conformal_prior`
    # learns from every given scene's errors (here one, the tutorial), to
    # the millimetre; a bad alpha is one line, exit 2.
    import yaml

    coverage = _coverage_module()
    from pfs_drake.prediction.calibration import conformal_prior

    scene = str(SCENES / "ZAM_Tutorial-1_2_T-1.xml")
    data = coverage.recorded_dataset(scene, coverage.ROAD_VELOCITY_SIGMA, True)
    out = tmp_path / "prior.yaml"
    coverage.write_priors(str(out), data, ["constant_velocity"], 0.05)
    written = yaml.safe_load(out.read_text())
    c, _, y, _ = coverage.evaluate(
        data, "constant_velocity", {"occupancy": "calibrated"}
    )
    want = conformal_prior(np.hypot(*(y - c).transpose(2, 0, 1)), 0.05)[1:]
    got = written["constant_velocity"]
    assert 0 < len(got) <= len(want)
    np.testing.assert_allclose(got, want[: len(got)], atol=5e-4)  # 3 decimals
    bad = subprocess.run(
        [
            sys.executable,
            str(ANALYSIS / "coverage.py"),
            "--write-prior",
            str(out),
            "--prior-alpha",
            "1.5",
            "--recorded",
            scene,
        ],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "--prior-alpha" in bad.stderr, bad.stderr


def test_prediction_error_per_model_on_recorded_traffic():
    # US-101 (NGSIM, 22 cars over 10 s) with the road-traffic velocity
    # prior: each model's median error at 1, 2, 4 s grows with the horizon,
    # and constant velocity extrapolates better than constant acceleration
    # at 4 s (4.49 m against 6.34 m measured on this scene; ctrv 5.22, imm
    # 5.31: a noisy acceleration estimate extrapolated over t^2 / 2), the
    # issue's observation on recorded traffic. Deterministic (seeded noise).
    coverage = _coverage_module()
    from pfs_drake.prediction.calibration import coverage as covered

    data = coverage.recorded_dataset(
        str(SCENES / "USA_US101-4_1_T-1.xml"), coverage.ROAD_VELOCITY_SIGMA
    )
    errors = {}
    for model in ("constant_acceleration", "constant_velocity", "ctrv", "imm"):
        c, r, y, _ = coverage.evaluate(
            data, model, {"occupancy": "inflated", "velocity_cover": False}
        )
        _, median = covered(c, r, y)
        errors[model] = median[[10, 20, 40]]
        assert np.all(np.diff(errors[model]) > 0), (model, errors[model])
    assert errors["constant_velocity"][2] < errors["constant_acceleration"][2], errors


def test_bench_simulate_cpu_clock_times_the_simulators_spans(
    case_study, monkeypatch, capsys
):
    """`--clock cpu`: the Simulators `simulate` builds add the clock's time
    of their Initialize and AdvanceTo calls to the last span (a fake clock
    that advances by 1 per reading: 1 per call), and a bad clock is one line,
    exit 2."""
    import dataclasses

    import pfs_drake.sim.simulate as simulate_module

    bench = load("bench_simulate")
    monkeypatch.setattr(simulate_module, "Simulator", simulate_module.Simulator)
    ticks = iter(range(10**6))
    spans = bench._time_simulators(lambda: float(next(ticks)))
    scenario, offline = case_study
    short = dataclasses.replace(
        scenario,
        simulator=dataclasses.replace(scenario.simulator, time_limit=0.05),
    )
    spans.append(0.0)
    simulate_module.simulate(short, controller="nominal", offline=offline)
    assert spans[-1] == 2.0  # one Initialize, one AdvanceTo
    with pytest.raises(SystemExit) as exit_:
        bench.main(["--clock", "sundial"])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and len(err.splitlines()) == 1
    assert "--clock" in err and "sundial" in err


def test_per_scene_replaces_only_the_per_scene_section(tmp_path):
    # --per-scene: the page's text before the per-scene heading is kept, the
    # section after it is recomputed (two scenes, one model: each scene and
    # all scenes for every per-scene occupancy, the leave-one-scene-out
    # prior and envelope rows included), and the CSV has every step of
    # them; a page without the section is refused, naming it.
    coverage = _coverage_module()
    out = tmp_path / "coverage.md"
    out.write_text("# kept\n" + coverage.SCENE_HEADING + "stale\n")
    pattern = str(SCENES / "[ZF][AR][MA]_[TA]*.xml")  # the tutorial and Anglet
    rows = coverage.run_scenes(
        out=str(out), recorded=pattern, models=["constant_velocity"]
    )
    text = out.read_text()
    assert text.startswith("# kept\n") and "stale" not in text
    labels = [label for label, _ in coverage.PER_SCENE + coverage.PRIOR_SCENE]
    assert "scaled + prior + envelope, alpha 0.04" in labels
    for label in labels:
        for scene in ("ZAM_Tutorial-1_2_T-1.xml", "FRA_Anglet-1_1_T-1.xml"):
            assert text.count(f"\n| {scene} | constant_velocity | {label} | ") == 1
    assert len(rows[0][1]) == 3 * len(labels)
    with open(tmp_path / "coverage_steps.csv") as f:
        assert len(list(csv.DictReader(f))) == 3 * len(labels) * 40
    bare = tmp_path / "bare.md"
    bare.write_text("# no section\n")
    with pytest.raises(ValueError, match="no per-scene section"):
        coverage.run_scenes(out=str(bare), recorded=pattern, models=["ctrv"])


def test_schedule_replay_against_hand_worked_schedules(tmp_path):
    """Tasks of 5, 1, 1, 1 s on 2 workers, 1 task per process, 1 s start-up,
    worked by hand. Generations: pool 1 runs 5 and 1 (ends at 1 + 5 = 6),
    pool 2 starts at 6 and ends at 6 + 1 + 1 = 8. Per worker: worker A runs
    the 5 s task (1 to 6) while worker B runs 1 s tasks at 1-2, (restart)
    3-4, (restart) 5-6: 6 s. Idle = workers x makespan - the tasks' 8 s."""
    dut = load("schedule_replay")
    times = [5.0, 1.0, 1.0, 1.0]
    assert dut.makespan_generations(times, 2, 1, 1.0) == (8.0, 8.0)
    assert dut.makespan_per_worker(times, 2, 1, 1.0) == (6.0, 4.0)
    # One worker: both schedules are the same sequence.
    assert dut.makespan_generations(times, 1, 2, 1.0) == (10.0, 2.0)
    assert dut.makespan_per_worker(times, 1, 2, 1.0) == (10.0, 2.0)
    with pytest.raises(ValueError, match="must be >= 1, got 0, 1"):
        dut.makespan_per_worker(times, 0, 1, 1.0)
    # From a results.csv: plan + reference once per scenario, the runs summed.
    results = tmp_path / "results.csv"
    with open(results, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(
            ["index", "plan_wall_time_s", "reference_wall_time_s", "sim_wall_time_s"]
        )
        w.writerows([[1, 0.5, 1.5, 1.0], [1, 0.5, 1.5, 2.0], [0, 1, 1, ""]])
    assert dut.task_times(str(results)) == [2.0, 5.0]
    out = dut.run(results=str(results), workers=2, tasks_per_worker=1, startup=0.0)
    assert out["generations"] == (5.0, 3.0) and out["per_worker"] == (5.0, 3.0)
    # Scaled to 14 s the tasks take 4 and 10 s. Forked workers: the server's
    # start (1 s, once) delays the first tasks, then 0.5 s per worker start:
    # the 10 s task ends at 1 + 0.5 + 10 = 11.5 s.
    out = dut.run(
        results=str(results),
        workers=2,
        tasks_per_worker=1,
        startup=1.0,
        startup_forked=0.5,
        task_seconds=14.0,
    )
    assert out["task_seconds"] == 14.0
    assert out["per_worker_forked"] == (1.5 + 10.0, 2 * 11.5 - 14.0)
