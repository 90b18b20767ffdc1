"""Faults (issue 14 item 4): outliers, stalls, model mismatch, large noise and
dropouts, on the sensor -> estimator chain, in scenarios and in the full diagram.

The estimator's stated bound is its own covariance: the position error e of a
consistent filter has e^T P^-1 e ~ chi-square(2), so it exceeds the 0.9999
quantile (18.42) on one tick in 10^4. The tests below check that it stays below
it on every tick after the start-up under each fault (238 ticks per run, so a
consistent filter passes with probability ~0.98 per run; the seeds are fixed),
and that without the defence (gate or stall check) the same run breaks it, so
each test can fail.
"""

import copy
import dataclasses
import re

import numpy as np
import pytest
import scipy.stats

from paper_case import PAPER_OBSTACLE_MOTION
from pfs_drake.estimation.estimator import (
    EstimatorParams,
    SensorParams,
    SimulateObstacleTracking,
)
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.scenario import build_obstacle_motion
from pfs_drake.verification.faults import (
    FAULTS,
    apply_fault,
    reconvergence_time,
    tracking_errors,
)

T_END = 12.0  # s: the case study's horizon
SEED = 0
BOUND = scipy.stats.chi2.ppf(0.9999, df=2)  # 18.42


def _run(sensor, motion=PAPER_OBSTACLE_MOTION, seed=SEED, **estimator):
    params = EstimatorParams(
        sigma_x=max(sensor.sigma_x, 1e-4),
        sigma_y=max(sensor.sigma_y, 1e-4),
        **estimator,
    )
    return SimulateObstacleTracking(motion, sensor, params, t_end=T_END, seed=seed)


def test_random_outliers_are_10_sigma_jumps_at_the_rate_and_gated():
    sensor = SensorParams(outlier_rate_hz=5.0)
    log = _run(sensor)
    valid = log.measurement[:, 3] > 0.5
    jump = np.linalg.norm(log.measurement[:, :2] - log.truth[:, :2], axis=1)
    # 10 sigma = 20 cm against 2 cm noise (the noise adds at most ~4 sigma).
    outliers = valid & (jump > 0.5 * 10 * sensor.sigma_x)
    n = int(np.count_nonzero(outliers))
    expected = 5.0 * T_END  # 60 on average; Poisson sd ~ 7.7
    assert abs(n - expected) < 4 * np.sqrt(expected), n
    np.testing.assert_array_less(jump[outliers], 10 * sensor.sigma_x + 0.1)
    gated = log.status[-1][3]
    assert gated >= 0.95 * n  # the chi-square gate rejects (nearly) all of them
    errors = tracking_errors(log)
    assert errors.nees.max() < BOUND
    assert errors.position.max() < 0.06  # 3 sigma of 2 cm noise, about
    # The same run without the gate leaves the stated bound.
    ungated = tracking_errors(_run(sensor, gate_chi2=1e12))
    assert ungated.nees.max() > 3 * BOUND


def test_stalled_sensor_is_rejected_as_stale():
    start, end = 3.001, 5.001
    sensor = SensorParams(stalls=((start, end),))
    log = _run(sensor, reject_repeats=True)
    m = log.measurement
    stalled = (log.times > start + 0.05) & (log.times < end)
    # The sensor repeats one sample's values bit for bit, with fresh stamps.
    assert np.all(m[stalled, :3] == m[np.nonzero(stalled)[0][0], :3])
    assert np.all(np.diff(m[stalled, 4]) > 0) and np.all(m[stalled, 3] == 1.0)
    status = log.status[-1]
    assert status[7] == 40  # 2 s at 20 Hz rejected as stale
    assert status[3] == 0  # none reached the gate
    errors = tracking_errors(log)
    assert errors.nees.max() < BOUND
    # Without the check the filter believes the obstacle stopped: it gates the
    # live samples when they come back and re-starts its track.
    blind = _run(sensor)
    assert blind.status[-1][7] == 0
    assert tracking_errors(blind).position.max() > 0.5


def test_acceleration_change_reconverges():
    t_s = 4.0
    clean = PAPER_OBSTACLE_MOTION
    changed = dataclasses.replace(
        clean, switch_time=t_s, acceleration_after=[-0.5, 0.5]
    )
    # The reference run has the same seed, so the same noise.
    log, reference = _run(SensorParams(), changed), _run(SensorParams(), clean)
    time, peak_p, peak_v = reconvergence_time(log, reference, t_s)
    # Measured 1.55 s (peak excess errors 6 cm, 0.30 m/s) at this jerk PSD; the
    # white-jerk model has no faster mode for a step of 0.80 m/s^2.
    assert 0.5 < time < 3.0
    assert 0.02 < peak_p < 0.2 and 0.1 < peak_v < 0.6
    # A stiffer model (jerk PSD 100x) re-converges faster: the measure tracks it.
    stiff = _run(SensorParams(), changed, jerk_psd=1.0)
    stiff_ref = _run(SensorParams(), clean, jerk_psd=1.0)
    assert reconvergence_time(stiff, stiff_ref, t_s)[0] < time


def test_motion_with_acceleration_change_is_c1_and_matches_its_trajectory():
    m = ObstacleMotion([1.0, 2.0], [0.1, 0.2], [0.1, 0.0], 0.3, 0.1, 2.0, [-0.5, 0.3])
    t = np.linspace(0.0, 5.0, 501)
    trajectory = m.trajectory(5.0)
    poses = np.array([trajectory.value(x).ravel() for x in t])
    np.testing.assert_allclose(poses, m.pose_at(t), atol=1e-12)
    # Central differences of the position give the velocity (h = 1e-5 s:
    # truncation ~ h^2 |a'| is 0 on each side, round-off ~ 1e-16 / h).
    h = 1e-5
    for x in (1.0, 3.5):
        fd = (m.pose_at(x + h)[:2] - m.pose_at(x - h)[:2]) / (2 * h)
        np.testing.assert_allclose(fd, m.velocity_at(x), atol=1e-8)
    # At the switch the velocity is continuous (C1): the central difference is
    # off by h |a_after - a| / 4 only (the one-sided accelerations differ).
    fd = (m.pose_at(2.0 + h)[:2] - m.pose_at(2.0 - h)[:2]) / (2 * h)
    np.testing.assert_allclose(fd, m.velocity_at(2.0), atol=h * 0.7 / 4 + 1e-9)
    np.testing.assert_allclose(m.state_at(3.0)[4:6], [-0.5, 0.3])
    with pytest.raises(ValueError, match="acceleration_after"):
        ObstacleMotion([0, 0], [0, 0], switch_time=1.0)


def test_noise_of_10_cm_stays_within_the_stated_bound():
    sensor = SensorParams(sigma_x=0.1, sigma_y=0.1)
    errors = tracking_errors(_run(sensor))
    assert errors.nees.max() < BOUND
    # The filter averages: its error is well below the raw 10 cm noise.
    assert np.median(errors.position) < 0.06


def test_every_fault_gives_a_valid_scenario(case_study):
    from pfs_drake.scenario import check_scenario

    scenario, offline = case_study
    T = offline.nominal.final_time
    for name in FAULTS:
        faulted = apply_fault(scenario, name, T)
        check_scenario(faulted)
    with pytest.raises(ValueError, match="fault"):
        apply_fault(scenario, "meteor", T)
    # apply_fault copies: the shared fixture is untouched.
    assert scenario.sensor.outlier_rate_hz == 0.0 and not scenario.sensor.stalls


@pytest.mark.parametrize(
    "edit, field",
    [
        ({"outlier_sigmas": 1.0}, "sensor.outlier_sigmas"),
        ({"outlier_rate_hz": 50.0}, "sensor.outlier_rate_hz"),
        ({"stalls": [[0.0, 1.0]]}, "sensor.stalls[0]"),
        ({"stalls": [[2.0, 1.0]]}, "sensor.stalls[0]"),
    ],
)
def test_bad_fault_options_name_the_field(case_study, edit, field):
    from pfs_drake.scenario import check_scenario

    scenario = copy.deepcopy(case_study[0])
    for key, value in edit.items():
        setattr(scenario.sensor, key, value)
    with pytest.raises(ValueError, match=field.replace("[", r"\[")):
        check_scenario(scenario)


def test_acceleration_change_fields_go_together(case_study):
    from pfs_drake.scenario import check_scenario

    scenario = copy.deepcopy(case_study[0])
    scenario.obstacles[0].acceleration_change_time = 3.0
    with pytest.raises(ValueError, match=r"obstacles\[0\].acceleration_after"):
        check_scenario(scenario)


def test_faults_in_the_full_diagram(case_study):
    """Outliers and a stall in the case study, 5 s: the estimator's counters in
    the diagram show the gate and the stall check at work, and the run is
    deterministic."""
    from pfs_drake.sim.simulate import simulate

    scenario, offline = case_study
    faulted = copy.deepcopy(scenario)
    faulted.sensor.outlier_rate_hz = 2.0
    faulted.sensor.stalls = [[2.001, 3.001]]
    faulted.simulator.time_limit = 5.0
    faulted.controller.allocation_formulation = "none"
    result = simulate(faulted, controller="pfs", offline=offline)
    again = simulate(faulted, controller="pfs", offline=offline)
    np.testing.assert_array_equal(result.log, again.log)
    assert np.all(np.isfinite(result.column("d")))
    # The estimate error stays small despite 10-sigma jumps.
    ex = result.column("obs0_x_est") - result.column("obs0_x")
    ey = result.column("obs0_y_est") - result.column("obs0_y")
    t = result.column("t")
    assert np.max(np.hypot(ex, ey)[t > 1.0]) < 0.2


# ---------------------------------------------------------------------------
# Faults in campaigns: the spec's `faults` section.

FAULT_SPEC = "diagrams/campaigns/faults.yaml"


def test_shipped_fault_campaign_is_the_fault_table_on_every_family():
    from pfs_drake.campaign.families import fault_name, scenario_list
    from pfs_drake.campaign.spec import load_campaign
    from pfs_drake.verification.faults import fault_configs

    spec = load_campaign(FAULT_SPEC)
    assert spec.faults == fault_configs()  # the README table, same levels
    assert len(spec.controllers) == 6
    listing = scenario_list(spec)
    assert len(listing) == len(FAULTS) * sum(f.count for f in spec.families)
    assert {spec.families[fi].family for fi, _, _ in listing} == {
        "crossing",
        "two_crossings",
        "head_on",
        "slower_ahead",
        "stationary",
        "near_miss",
    }
    # The faults vary fastest; every (family, k) gets each fault once.
    names = list(FAULTS)
    for i, (fi, k, sid) in enumerate(listing):
        assert fault_name(spec, i) == names[i % len(names)]
        assert sid.endswith("+" + names[i % len(names)])


def test_campaign_fault_puts_each_fault_into_the_same_generated_scenario():
    from pfs_drake.campaign.families import generate, scenario_list
    from pfs_drake.campaign.spec import load_campaign

    spec = load_campaign(FAULT_SPEC)
    spec.families = spec.families[:1]  # crossing, k = 0 and 1
    listing = scenario_list(spec)
    by_fault = {}
    for i, (fi, k, sid) in enumerate(listing[: len(FAULTS)]):
        g = generate(spec, fi, k, i, sid)
        assert g.fault == sid.split("+", 1)[1]
        by_fault[g.fault] = g
    clean = by_fault["none"].scenario
    T = by_fault["none"].offline.nominal.final_time
    t0 = round(0.25 * T, 3) + 0.001
    for name, g in by_fault.items():
        sc = g.scenario
        # The same path, plan, seed and obstacle draw for every fault ...
        assert sc.path == clean.path and sc.sensor.seed == clean.sensor.seed
        assert [o.position for o in sc.obstacles] == [
            o.position for o in clean.obstacles
        ]
        # ... and the fault's own fields, at 0.25 T.
        kind, level = FAULTS[name]
        if kind == "dropout":
            assert sc.sensor.dropouts == [[t0, t0 + level]]
        elif kind == "stall":
            assert sc.sensor.stalls == [[t0, t0 + level]]
        elif kind == "outliers":
            assert (sc.sensor.outlier_rate_hz, sc.sensor.outlier_sigmas) == (
                level,
                10.0,
            )
        elif kind == "noise":
            assert sc.sensor.sigma_xy == level
        elif kind == "drop_probability":
            assert sc.sensor.drop_probability == level
        elif kind == "acceleration_change":
            (o,) = sc.obstacles
            assert o.acceleration_change_time == t0
            step = np.subtract(o.acceleration_after, o.acceleration)
            motion = build_obstacle_motion(clean.obstacles[0])
            v = motion.velocity_at(t0)
            np.testing.assert_allclose(step, level * v / np.linalg.norm(v))
            # The nominal clearance is against the faulted truth.
            assert g.nominal_clearance != by_fault["none"].nominal_clearance
        else:
            assert sc == clean
        if kind != "acceleration_change":
            assert g.nominal_clearance == by_fault["none"].nominal_clearance


@pytest.mark.parametrize(
    "entry, field",
    [
        ({"name": ""}, "faults[0].name"),
        ({"name": "a b"}, "faults[0].name"),
        ({"name": "x", "start_fraction": 1.0}, "faults[0].start_fraction"),
        ({"name": "x", "drop_probability": 1.0}, "faults[0].drop_probability"),
        ({"name": "x", "outlier_sigmas": 2.0}, "faults[0].outlier_sigmas"),
        ({"name": "x", "outlier_rate_hz": 50.0}, "faults[0].outlier_rate_hz"),
        ({"name": "x", "sigma_xy": 0.2}, "faults[0].sigma_xy"),
        ({"name": "x", "sigma_xy": 0.0}, "faults[0].sigma_xy"),
        ({"name": "x", "dropout": -1.0}, "faults[0].dropout"),
        ({"name": "x", "stall": 1e308}, "faults[0].stall"),
        ({"name": "x", "acceleration_change": 6.0}, "faults[0].acceleration_change"),
        ({"name": "x", "magic": 1.0}, "faults[0].magic"),
        ({"name": "x", "dropout": "1"}, "faults[0].dropout"),
        # A built-in name is reserved for the built-in fault (the study's
        # tables read it so): not a stall, not another dropout length.
        ({"name": "none", "stall": 2.0}, "faults[0].name: 'none' is a built-in"),
        ({"name": "dropout_2s"}, "faults[0].name: 'dropout_2s' is a built-in"),
        ({"name": "dropout_2s", "dropout": 1.0}, "faults[0].name"),
    ],
)
def test_bad_campaign_fault_names_the_field(tmp_path, entry, field):
    import yaml

    from pfs_drake.campaign.spec import load_campaign
    from pfs_drake.scenario import ScenarioError

    doc = yaml.safe_load(open(FAULT_SPEC))
    doc["faults"] = [entry]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError, match=re.escape(field)):
        load_campaign(str(path))


def test_duplicate_campaign_fault_names_are_refused(tmp_path):
    import yaml

    from pfs_drake.campaign.spec import load_campaign
    from pfs_drake.scenario import ScenarioError

    doc = yaml.safe_load(open(FAULT_SPEC))
    doc["faults"] = [{"name": "a"}, {"name": "a", "stall": 1.0}]
    path = tmp_path / "dup.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError, match=r"faults\[1\]\.name: duplicate"):
        load_campaign(str(path))


def test_fault_campaign_rows_carry_the_fault(tmp_path):
    """A tiny fault campaign end to end: one short crossing, two faults, one
    controller; results.csv has a row per fault with its name and the faulted
    run (the acceleration change moves the obstacle, so the clearance
    changes; the reference sees the faulted truth)."""
    from pfs_drake.campaign import runner
    from pfs_drake.campaign.spec import PathGenConfig, check_campaign, load_campaign

    spec = load_campaign(FAULT_SPEC)
    spec.families = spec.families[:1]
    spec.families[0].count = 1
    spec.families[0].nominal_stretch = [1.6]
    spec.controllers = ["pfs"]
    spec.faults = [f for f in spec.faults if f.name in ("none", "accel_+0.3")]
    spec.path = PathGenConfig(length=[3.0, 4.0], segments=2, max_turn_deg=20.0)
    spec.base.plan.grid_points = 100
    spec.time_limit_factor, spec.time_limit_margin = 1.2, 0.5
    check_campaign(spec)
    runner.run_campaign(spec, str(tmp_path), workers=1, progress=False)
    rows = runner.read_results(str(tmp_path / "results.csv"))
    assert [r["fault"] for r in rows] == ["none", "accel_+0.3"]
    assert [r["scenario_id"] for r in rows] == [
        "crossing-000+none",
        "crossing-000+accel_+0.3",
    ]
    assert all(r["error"] == "" for r in rows), rows
    assert rows[0]["seed"] == rows[1]["seed"]
    assert rows[0]["nominal_clearance"] != rows[1]["nominal_clearance"]


def test_fault_study_tables_every_fault_of_a_campaign_and_refuses_bad_input(
    tmp_path, monkeypatch, capsys
):
    # analysis/fault_study.py --campaign-only on a hand-made results.csv: a
    # spec's own fault name is tabulated after the built-in ones (it was
    # dropped), and unusable input is one line, exit 2, nothing written.
    import importlib.util
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "analysis" / "fault_study.py"
    spec = importlib.util.spec_from_file_location("fault_study", script)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    results = tmp_path / "results.csv"
    columns = "fault,controller,collided,unavoidable,arrived,min_clearance,error"
    results.write_text(
        columns
        + "\nmy_fault,pfs,True,False,True,-0.2,\nnone,pfs,False,False,True,0.3,\n"
    )

    def run(*flags):
        monkeypatch.setattr(sys, "argv", ["fault_study.py", *flags])
        try:
            study.main()
        except SystemExit as e:
            return e.code
        return 0

    out = tmp_path / "table"
    assert run("--campaign", str(results), "--campaign-only", "--out", str(out)) == 0
    table = (out / "campaign.md").read_text()
    assert table.index("| none |") < table.index("| my_fault |")
    capsys.readouterr()
    for flags, message in (
        (["--campaign-only"], "--campaign-only needs --campaign"),
        (["--campaign", str(tmp_path / "no.csv"), "--campaign-only"], "cannot read"),
        (["--controllers", "bogus", "--campaign", str(results)], "unknown ['bogus']"),
    ):
        assert run(*flags, "--out", str(tmp_path / "never")) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "never").exists()
