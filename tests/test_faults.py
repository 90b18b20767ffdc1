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
