"""The process noise a recording implies, and the filter's settled spread.

**Process noise from recorded samples** (`jerk_psd_from_samples`,
`acceleration_psd_from_samples`). The constant-acceleration model drives x
and y with white jerk of spectral density q [m^2/s^5]: a position is the
jerk integrated three times. Its third difference over a step T,

    D3 p_k = p_{k+3} - 3 p_{k+2} + 3 p_{k+1} - p_k,

is the jerk weighted by the quadratic B-spline of knot spacing T (the
third difference of the triple integral of a function is its convolution
with that spline), so with white jerk E[D3 p^2] = q T^5 int B_2(u)^2 du =
(11/20) q T^5; a constant acceleration drops out. The white-acceleration
(constant-velocity) model likewise gives E[D2 p^2] = (2/3) q T^3 with the
linear B-spline. Equating these to the recordings' mean squares (pooled
over the obstacles and both axes) is the method-of-moments estimate of q:
the process noise under which the recorded motions are what the model
expects, so that the filter's innovations follow its own covariance and
the chi-square gate rejects at its stated rate (tests: the closed forms by
Monte Carlo of the exactly discretized process, the gate's rate on a
simulated track). It matches the second moment only: recorded third
differences need not be white jerk (their lag correlations on the US-101
scenes fit neither white jerk nor white position jitter:
docs/real_scenes.md), so q is the noise that makes the innovations' size
right, not a model of the drivers.

**Settled spread** (`steady_state_covariance`). A track measured at every
sample of period T converges to the fixed point of the Riccati recursion of
its model, rate and noise: P = F (P - P H^T (H P H^T + R)^-1 H P) F^T + Q
(the predicted covariance, just before an update: the largest of a
sensor period). `steady_velocity_sigma` is its velocity block's longest
semi-axis (`prediction.covering.block_sigma`'s rule), the value the s-t
planner's settle rule compares a track's spread with.

Units: m, s.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.estimation.kalman import (
    MEASUREMENT_MATRIX,
    EstimatorParams,
    measurement_covariance,
)
from pfs_drake.estimation.models import (
    IMM_MODELS,
    linear_matrices,
    model_initial_covariance,
)

# int B_2(u)^2 du and int B_1(u)^2 du (unit knot spacing).
THIRD_DIFFERENCE_FACTOR = 11.0 / 20.0
SECOND_DIFFERENCE_FACTOR = 2.0 / 3.0


def _uniform_runs(samples, dt: float, order: int):
    """The position differences of `order` of each sample table (rows [t
    (s), x (m), y (m), ...]) over its runs at the uniform step dt [s]."""
    out = []
    for table in samples:
        table = np.asarray(table, dtype=float)
        if table.ndim != 2 or len(table) <= order:
            continue
        steps = np.diff(table[:, 0])
        uniform = np.abs(steps - dt) <= 1e-6 * dt
        # The differences whose `order` steps are all uniform.
        ok = np.ones(len(steps) - order + 1, dtype=bool)
        for i in range(order):
            ok &= uniform[i : len(steps) - order + 1 + i]
        d = np.diff(table[:, 1:3], order, axis=0)
        out.append(d[ok])
    return np.concatenate(out) if out else np.zeros((0, 2))


def _psd(samples, dt: float, order: int, factor: float, name: str) -> float:
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be finite and > 0 [s], got {dt!r}")
    d = _uniform_runs(samples, dt, order)
    if len(d) == 0:
        raise ValueError(
            f"{name}: no obstacle has {order + 1} samples at the step {dt:g} s"
        )
    return float(np.mean(d * d) / (factor * dt ** (2 * order - 1)))


def jerk_psd_from_samples(samples, dt: float) -> float:
    """The white-jerk PSD q [m^2/s^5] under which the recorded positions'
    third differences at step dt [s] have their mean square (module
    docstring): samples, one table per obstacle, rows [t, x, y, ...] (SI)."""
    return _psd(samples, dt, 3, THIRD_DIFFERENCE_FACTOR, "jerk_psd")


def acceleration_psd_from_samples(samples, dt: float) -> float:
    """The white-acceleration PSD q [m^2/s^3] of the constant-velocity model
    from the recorded positions' second differences (module docstring)."""
    return _psd(samples, dt, 2, SECOND_DIFFERENCE_FACTOR, "acceleration_psd")


def steady_state_covariance(
    params: EstimatorParams,
    *,
    model: str | None = None,
    tol: float = 1e-12,
    max_steps: int = 100_000,
) -> np.ndarray:
    """The predicted covariance (8x8, SI) a track of `model` (default
    `params.model`) converges to when measured every `params.period`
    (module docstring), iterated from the track's initial covariance; ctrv
    takes the constant-velocity matrices (the motion at zero turn rate).
    The IMM has no single fixed point (its mixed covariance follows the
    model probabilities): ask for one of its models, or use
    `steady_velocity_sigma`, which takes the largest of them. Raises
    ValueError for "imm" and RuntimeError when the recursion does not
    converge within `max_steps`."""
    model = params.model if model is None else model
    if model == "imm":
        raise ValueError(
            "steady_state_covariance: the imm has no single steady state; pass "
            "model= one of its models (models.IMM_MODELS)"
        )
    if model == "ctrv":
        model = "constant_velocity"
    F, Q = linear_matrices(model, params.period, params)
    H, R = np.array(MEASUREMENT_MATRIX), measurement_covariance(params)
    P = F @ model_initial_covariance(model, params) @ F.T + Q
    for _ in range(max_steps):
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        filtered = P - K @ S @ K.T
        nxt = F @ filtered @ F.T + Q
        nxt = 0.5 * (nxt + nxt.T)
        if np.max(np.abs(nxt - P)) <= tol * max(1.0, np.max(np.abs(P))):
            return nxt
        P = nxt
    raise RuntimeError(
        f"steady_state_covariance: the Riccati recursion of {model!r} did "
        f"not converge in {max_steps} steps"
    )


def steady_velocity_sigma(params: EstimatorParams) -> float:
    """The settled track's velocity sigma [m/s]: the longest semi-axis of
    the 1-sigma ellipse of `steady_state_covariance`'s velocity block. For
    the imm, the largest over its models (`models.IMM_MODELS`): the settle
    rule must not call a track settled while its constant-acceleration
    filter, which the mixture can weight fully, is not."""
    models = IMM_MODELS if params.model == "imm" else (params.model,)
    sigmas = []
    for model in models:
        P = steady_state_covariance(params, model=model)
        sigmas.append(np.sqrt(np.max(np.linalg.eigvalsh(P[2:4, 2:4]))))
    return float(max(sigmas))


__all__ = [
    "SECOND_DIFFERENCE_FACTOR",
    "THIRD_DIFFERENCE_FACTOR",
    "acceleration_psd_from_samples",
    "jerk_psd_from_samples",
    "steady_state_covariance",
    "steady_velocity_sigma",
]
