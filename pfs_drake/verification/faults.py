"""Sensor and model faults: how they are put into a scenario, and how the
estimator's behaviour under them is measured.

Faults (scenario fields, declared in `pfs_drake.envelope`):

* `dropout`: `sensor.dropouts` (intervals without samples) or
  `sensor.drop_probability` (independent drops);
* `outliers`: `sensor.outlier_rate_hz` random jumps of `sensor.outlier_sigmas`
  (default 10) noise standard deviations, gated by the estimator's chi-square
  innovation gate;
* `stall`: `sensor.stalls`, intervals in which the sensor repeats its last
  sample bit for bit (with fresh stamps), rejected by the estimator as stale;
* `acceleration_change`: `obstacles[].acceleration_change_time` and
  `acceleration_after` (model mismatch: the estimator assumes a constant
  acceleration, driven by white jerk, and has to re-converge);
* `noise`: `sensor.sigma_xy` up to 10 cm (the estimator assumes the sensor's
  sigma).

`apply_fault` writes one of them into a copy of a scenario, with times
relative to the scenario's nominal final time so that the same fault means
the same thing on the case study and on generated scenarios.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

# Declared with the configuration (`campaign.spec` needs them too); re-exported
# here, where the fault study and the tests have always imported them.
from pfs_drake.faults_config import (  # noqa: F401
    FAULT_START_FRACTION,
    FAULTS,
    FaultConfig,
    fault_configs,
)


def apply_fault(scenario, fault: str, T: float):
    """A copy of `scenario` with the fault `fault` (a key of `FAULTS`); times
    are placed at FAULT_START_FRACTION x T, T the nominal final time [s]."""
    (config,) = fault_configs([fault])
    return apply_fault_config(scenario, config, T)


def apply_fault_config(scenario, config, T: float):
    """A copy of `scenario` with the faults of `config` (a campaign
    `FaultConfig`), starting at `config.start_fraction` x T, T the nominal
    final time [s] (rounded to 1 ms, plus 1 ms: off the 50 ms sample grid).

    `acceleration_change` adds that many m/s^2 to each obstacle's
    acceleration along its direction of motion at the start time (its yaw
    direction if it is at rest then); an obstacle that already changes its
    acceleration keeps its own change."""
    out = copy.deepcopy(scenario)
    t0 = round(config.start_fraction * T, 3) + 0.001
    sensor = out.sensor
    if config.dropout > 0:
        sensor.dropouts = sorted([*sensor.dropouts, [t0, t0 + config.dropout]])
    if config.drop_probability > 0:
        sensor.drop_probability = config.drop_probability
    if config.outlier_rate_hz > 0:
        sensor.outlier_rate_hz = config.outlier_rate_hz
        sensor.outlier_sigmas = config.outlier_sigmas
    if config.stall > 0:
        sensor.stalls = sorted([*sensor.stalls, [t0, t0 + config.stall]])
    if config.sigma_xy is not None:
        sensor.sigma_xy = config.sigma_xy
    if config.acceleration_change != 0:
        from pfs_drake.scenario import build_obstacle_motion

        for o in out.obstacles:
            if o.acceleration_change_time is not None:
                continue
            motion = build_obstacle_motion(o)
            v = motion.velocity_at(t0)
            speed = float(np.linalg.norm(v))
            u = v / speed if speed > 1e-9 else np.array([np.cos(o.yaw), np.sin(o.yaw)])
            o.acceleration_change_time = t0
            o.acceleration_after = (
                np.asarray(o.acceleration) + config.acceleration_change * u
            ).tolist()
    return out


@dataclass(frozen=True)
class TrackingErrors:
    """Per-tick errors of a `TrackingLog` (times after `settle` only).

    Attributes:
        times: (n,) [s].
        position: (n,) |p_est - p_true| [m].
        velocity: (n,) |v_est - v_true| [m/s].
        nees: (n,) squared Mahalanobis distance of the position error under
            the estimator's own position covariance (its stated bound) [-].
    """

    times: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    nees: np.ndarray


def tracking_errors(log, settle: float = 1.0) -> TrackingErrors:
    """The errors of `log` (an `estimation.estimator.TrackingLog`) after
    `settle` seconds (the filter's start-up from one sample)."""
    keep = log.times >= settle
    e = (log.estimate[:, :2] - log.truth[:, :2])[keep]
    ev = (log.estimate[:, 2:4] - log.truth[:, 2:4])[keep]
    P = log.covariance[keep][:, :2, :2]
    nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e)
    return TrackingErrors(
        log.times[keep], np.linalg.norm(e, axis=1), np.linalg.norm(ev, axis=1), nees
    )


def reconvergence_time(log, clean_log, t_switch: float, settle: float = 1.0):
    """Seconds after `t_switch` until the model mismatch no longer shows.

    `log` is the run with the acceleration change and `clean_log` the same
    run (same sensor seed, so the same noise) of the obstacle without it,
    each error taken against its own run's truth: the filter is linear, so, as
    long as the gate does not intervene, the difference between the two
    runs' errors is the mismatch's own effect, free of noise. Re-converged:
    from then on, the excess position error and excess velocity error (the
    norms of the differences of the two runs' error vectors) stay below one
    steady-state standard deviation of the clean run (the median of
    sqrt(P_xx) and of sqrt(P_vxvx) after `settle`, the estimator's stated
    accuracy). Returns (time [s] or nan if not by the end of the log,
    largest excess position error [m], largest excess velocity error [m/s]).
    """
    keep = log.times >= settle
    e = (log.estimate - log.truth)[keep]
    e_clean = (clean_log.estimate - clean_log.truth)[keep]
    P = clean_log.covariance[keep]
    sigma_p = float(np.median(np.sqrt(P[:, 0, 0])))
    sigma_v = float(np.median(np.sqrt(P[:, 2, 2])))
    dp = np.linalg.norm(e[:, :2] - e_clean[:, :2], axis=1)
    dv = np.linalg.norm(e[:, 2:4] - e_clean[:, 2:4], axis=1)
    times = log.times[keep]
    after = times >= t_switch
    bad = after & ((dp > sigma_p) | (dv > sigma_v))
    peak_p, peak_v = float(dp[after].max()), float(dv[after].max())
    if not np.any(bad):
        return 0.0, peak_p, peak_v
    last = np.nonzero(bad)[0][-1]
    if last + 1 >= len(times):
        return float("nan"), peak_p, peak_v
    return float(times[last + 1] - t_switch), peak_p, peak_v
