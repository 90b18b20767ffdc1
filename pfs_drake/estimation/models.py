"""The obstacles' motion models (the scenario's `estimator.model`,
docs/prediction.md): each one's Kalman transition and process noise, and its
prediction of the obstacle's pose over a horizon.

Every model keeps the estimate layout of `pfs_drake.estimation.kalman`,
[x, y, vx, vy, ax, ay, yaw, yaw_rate] (m, m/s, m/s^2, rad, rad/s), so the
ports, the alarm and the controllers read the same 8-vector whatever the
model:

* `constant_acceleration` (the paper's): x, y with constant acceleration
  driven by white jerk, yaw with a constant rate (`kalman.transition_matrix`);
* `constant_velocity`: x, y with constant velocity driven by white
  acceleration (PSD `acceleration_psd`); ax, ay are pinned to 0 (their rows
  and columns of F are zero, so they hold no information and stay 0);
* `ctrv` (constant turn rate and velocity): the velocity vector turns at the
  yaw rate, v(t) = R(w t) v, so the obstacle drives an arc of radius |v|/w
  while its yaw turns with it; ax, ay pinned to 0. Nonlinear in w: the filter
  is an extended Kalman filter (the transition's Jacobian, exact);
* `imm`: the three filters above mixed (`pfs_drake.estimation.bank_imm`).

The prediction of every model is one kinematic formula with two switches,
`predict_states`: p(t) = p + A(w t) v + a t^2 / 2, yaw(t) = yaw + w t, where
A(w t) v is the arc of the velocity turning at w (the straight line v t when
the model does not turn), and the acceleration term is there only for the
models that estimate one. `imm` predicts with both on: its mixed estimate
carries the probability-weighted acceleration (only the constant-acceleration
filter has one) and yaw rate, and it extrapolates the acceleration's
component along the velocity only (`_predicted_acceleration`).
"""

from __future__ import annotations

import numpy as np

from pfs_drake.estimation.kalman import (
    _AX,
    _AY,
    _VX,
    _VY,
    _X,
    _Y,
    _YAW,
    _YAW_RATE,
    NUM_STATES,
    EstimatorParams,
    initial_covariance,
    process_noise_covariance,
    transition_matrix,
)
from pfs_drake.estimator_config import MOTION_MODELS

# Below this speed [m/s] the IMM's prediction keeps the whole acceleration
# (the velocity's direction is noise there).
_REST_SPEED = 0.1
# The models the IMM mixes, in this order.
IMM_MODELS = ("constant_acceleration", "constant_velocity", "ctrv")
# Below this |w t| [rad] the arc terms use their Taylor series (the closed
# forms divide by w): the series' first omitted terms are (w t)^4 t / 120
# relative, below 1e-17 at 1e-4 rad.
_SMALL_TURN = 1e-4


def check_model(name: str) -> str:
    """`name` if it is a motion model, else ValueError naming the field."""
    if name not in MOTION_MODELS:
        raise ValueError(
            f"estimator.model must be one of {MOTION_MODELS}, got {name!r}"
        )
    return name


def turns(model: str) -> bool:
    """Whether `model`'s prediction turns the velocity at the yaw rate."""
    return model in ("ctrv", "imm")


def accelerates(model: str) -> bool:
    """Whether `model`'s prediction uses the estimated acceleration."""
    return model in ("constant_acceleration", "imm")


def arc_terms(w, t):
    """(S, C, dS/dw, dC/dw) of the arc p(t) - p = [[S, -C], [C, S]] v for a
    velocity v turning at w [rad/s] for t [s]: S = sin(w t) / w,
    C = (1 - cos(w t)) / w (S = t, C = 0 at w = 0). Arrays broadcast."""
    w, t = np.broadcast_arrays(np.asarray(w, float), np.asarray(t, float))
    wt = w * t
    small = np.abs(wt) < _SMALL_TURN
    safe_w = np.where(small, 1.0, w)
    s, c = np.sin(wt), np.cos(wt)
    S = np.where(small, t - w * w * t**3 / 6.0, s / safe_w)
    C = np.where(small, w * t * t / 2.0 - w**3 * t**4 / 24.0, (1.0 - c) / safe_w)
    dS = np.where(small, -w * t**3 / 3.0, (t * c * safe_w - s) / safe_w**2)
    dC = np.where(
        small,
        t * t / 2.0 - w * w * t**4 / 8.0,
        (t * s * safe_w - (1.0 - c)) / safe_w**2,
    )
    return S, C, dS, dC


def cv_transition_matrix(dt: float) -> np.ndarray:
    """F(dt), 8x8, of `constant_velocity`: p + v dt, v held, a pinned to 0,
    yaw with a constant rate."""
    F = np.eye(NUM_STATES)
    F[_X, _VX] = F[_Y, _VY] = dt
    F[_AX, _AX] = F[_AY, _AY] = 0.0
    F[_YAW, _YAW_RATE] = dt
    return F


def white_acceleration_noise(dt: float, params: EstimatorParams) -> np.ndarray:
    """Q(dt), 8x8, of `constant_velocity` and `ctrv`: white acceleration of
    PSD `params.acceleration_psd` on x and y (q [[dt^3/3, dt^2/2], [dt^2/2,
    dt]] per axis; for ctrv in world axes, an approximation of the noise on
    the turning velocity), white angular acceleration on yaw as in
    `kalman.process_noise_covariance`."""
    Q = np.zeros((NUM_STATES, NUM_STATES))
    block = params.acceleration_psd * np.array(
        [[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]
    )
    for p, v in ((_X, _VX), (_Y, _VY)):
        Q[np.ix_([p, v], [p, v])] = block
    Q[_YAW:, _YAW:] = params.yaw_acceleration_psd * np.array(
        [[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]
    )
    return Q


def linear_matrices(model: str, dt: float, params: EstimatorParams):
    """(F(dt), Q(dt)) of a model: the transition (for ctrv the
    constant-velocity one, `ctrv_step` replaces it) and the process noise."""
    if model == "constant_acceleration":
        return transition_matrix(dt), process_noise_covariance(dt, params)
    if model in ("constant_velocity", "ctrv"):
        return cv_transition_matrix(dt), white_acceleration_noise(dt, params)
    raise ValueError(f"linear_matrices: no single-filter matrices for {model!r}")


def model_initial_covariance(model: str, params: EstimatorParams) -> np.ndarray:
    """P0 of a model's filter: `kalman.initial_covariance`, with zero
    acceleration variance for the models that pin the acceleration."""
    P0 = initial_covariance(params)
    if not accelerates(model) and model != "imm":
        P0[_AX, _AX] = P0[_AY, _AY] = 0.0
    return P0


def ctrv_step(mean: np.ndarray, dt: np.ndarray):
    """The CTRV transition of the stacked means (n, 8) over dt (n,) [s]:
    (means at +dt (n, 8), Jacobians d mean' / d mean (n, 8, 8))."""
    mean = np.asarray(mean, float)
    if not (
        isinstance(dt, np.ndarray)
        and dt.dtype == np.float64
        and dt.shape == (len(mean),)
    ):
        # (The bank passes (n,) arrays: broadcast_to costs ~5 us a call.)
        dt = np.broadcast_to(np.asarray(dt, float), (len(mean),))
    vx, vy, w = mean[:, _VX], mean[:, _VY], mean[:, _YAW_RATE]
    S, C, dS, dC = arc_terms(w, dt)
    c, s = np.cos(w * dt), np.sin(w * dt)
    out = np.zeros_like(mean)
    out[:, _X] = mean[:, _X] + S * vx - C * vy
    out[:, _Y] = mean[:, _Y] + C * vx + S * vy
    out[:, _VX] = c * vx - s * vy
    out[:, _VY] = s * vx + c * vy
    out[:, _YAW] = mean[:, _YAW] + w * dt
    out[:, _YAW_RATE] = w
    F = np.zeros((len(mean), NUM_STATES, NUM_STATES))
    F[:, _X, _X] = F[:, _Y, _Y] = 1.0
    F[:, _X, _VX], F[:, _X, _VY] = S, -C
    F[:, _Y, _VX], F[:, _Y, _VY] = C, S
    F[:, _X, _YAW_RATE] = dS * vx - dC * vy
    F[:, _Y, _YAW_RATE] = dC * vx + dS * vy
    F[:, _VX, _VX], F[:, _VX, _VY] = c, -s
    F[:, _VY, _VX], F[:, _VY, _VY] = s, c
    F[:, _VX, _YAW_RATE] = dt * (-s * vx - c * vy)
    F[:, _VY, _YAW_RATE] = dt * (c * vx - s * vy)
    F[:, _YAW, _YAW] = F[:, _YAW_RATE, _YAW_RATE] = 1.0
    F[:, _YAW, _YAW_RATE] = dt
    return out, F


def propagate(model: str, mean, cov, dt, params: EstimatorParams, matrices=None):
    """One filter's prediction of stacked means (n, 8) and covariances
    (n, 8, 8) (or None: the means only) over dt (n,) [s]:
    mean' = f(mean), P' = F P F^T + Q with F the (Jacobian of the)
    transition. `matrices(dt_array)`: a cache returning stacked (F, Q) of
    `linear_matrices` (default: computed here)."""
    if not (
        isinstance(dt, np.ndarray)
        and dt.dtype == np.float64
        and dt.shape == (len(mean),)
    ):
        # (The bank passes (n,) arrays: broadcast_to costs ~5 us a call.)
        dt = np.broadcast_to(np.asarray(dt, float), (len(mean),))
    if matrices is None:
        F = np.stack([linear_matrices(model, float(d), params)[0] for d in dt])
        Q = np.stack([linear_matrices(model, float(d), params)[1] for d in dt])
    else:
        F, Q = matrices(dt)
    if model == "ctrv":
        mean, F = ctrv_step(mean, dt)
    else:
        mean = (F @ mean[:, :, None])[:, :, 0]
    if cov is None:
        return mean, None
    return mean, F @ cov @ np.swapaxes(F, 1, 2) + Q


def _predicted_acceleration(model: str, m: np.ndarray):
    """The acceleration a prediction extrapolates, (2,) [m/s^2], and its
    Jacobian in the estimate (2, 8). constant_acceleration: (ax, ay). imm:
    its component along the velocity, a_t = (a . v) v / |v|^2: the arc
    already turns the velocity at the mixed yaw rate, and the normal part of
    the mixed acceleration (the constant-acceleration filter's estimate of
    the same turn) would bend the path twice (measured: 2.4 m median error
    at 4 s on a 10 m circle at 2 m/s with it, against 0.8 m for ctrv); at
    rest (|v| < `_REST_SPEED`) the whole acceleration."""
    a = m[[_AX, _AY]]
    J = np.zeros((2, NUM_STATES))
    v = m[[_VX, _VY]]
    vv = float(v @ v)
    if model == "constant_acceleration" or vv < _REST_SPEED**2:
        J[0, _AX] = J[1, _AY] = 1.0
        return a, J
    av = float(a @ v)
    J[:, [_AX, _AY]] = np.outer(v, v) / vv
    J[:, [_VX, _VY]] = (av * np.eye(2) + np.outer(v, a)) / vv - 2.0 * av * np.outer(
        v, v
    ) / (vv * vv)
    return av / vv * v, J


def predict_states(model: str, estimate, covariance, times):
    """The predicted positions and yaws of an obstacle over `times` and
    their position covariance.

    Args:
        model: a motion model (`MOTION_MODELS`).
        estimate: the 8-vector at the prediction's start (SI).
        covariance: its 8x8 covariance (or a 64-vector).
        times: (n_t,) times from the estimate's instant [s], >= 0.

    Returns:
        poses (n_t, 3) [x, y (m), yaw (rad)]: p + A(w t) v + a t^2 / 2 with the
        arc A only for the turning models (ctrv, imm; else A = t I) and the
        acceleration only for the accelerating ones (constant_acceleration;
        imm: its component along v, `_predicted_acceleration`); yaw + w t.
        position covariance (n_t, 2, 2) [m^2]: J(t) P J(t)^T with J the
        Jacobian of the positions in the estimate (no process noise, as
        `occupancy.predict_poses`).
    """
    check_model(model)
    m = np.asarray(estimate, dtype=float).reshape(NUM_STATES)
    P = np.asarray(covariance, dtype=float).reshape(NUM_STATES, NUM_STATES)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    vx, vy, w = m[_VX], m[_VY], m[_YAW_RATE]
    J = np.zeros((len(t), 2, NUM_STATES))
    J[:, 0, _X] = J[:, 1, _Y] = 1.0
    if turns(model):
        S, C, dS, dC = arc_terms(np.full_like(t, w), t)
        x = m[_X] + S * vx - C * vy
        y = m[_Y] + C * vx + S * vy
        J[:, 0, _VX], J[:, 0, _VY] = S, -C
        J[:, 1, _VX], J[:, 1, _VY] = C, S
        J[:, 0, _YAW_RATE] = dS * vx - dC * vy
        J[:, 1, _YAW_RATE] = dC * vx + dS * vy
    else:
        x, y = m[_X] + vx * t, m[_Y] + vy * t
        J[:, 0, _VX] = J[:, 1, _VY] = t
    if accelerates(model):
        half = 0.5 * t * t
        a, Ja = _predicted_acceleration(model, m)
        x, y = x + a[0] * half, y + a[1] * half
        J += half[:, None, None] * Ja[None]
    poses = np.column_stack([x, y, m[_YAW] + w * t])
    if np.all(np.isfinite(P)):
        cov = J @ P @ J.transpose(0, 2, 1)
    else:
        cov = np.full((len(t), 2, 2), np.inf)
    return poses, cov


def worst_axis_sigma(cov) -> np.ndarray:
    """sqrt of the largest eigenvalue of each 2x2 covariance (n, 2, 2) [m];
    inf for a covariance with a non-finite entry (an unbounded spread, as
    the constant-acceleration `predict_poses` gives: inf - inf in the
    eigenvalue would be NaN, and NaN compares false, so a NaN radius would
    make an inflated set empty)."""
    cov = np.asarray(cov, dtype=float)
    finite = np.isfinite(cov).all(axis=(1, 2))
    out = np.full(len(cov), np.inf)
    c = cov[finite]
    tr = 0.5 * (c[:, 0, 0] + c[:, 1, 1])
    det = c[:, 0, 0] * c[:, 1, 1] - c[:, 0, 1] * c[:, 1, 0]
    lam = tr + np.sqrt(np.maximum(tr * tr - det, 0.0))
    out[finite] = np.sqrt(np.maximum(lam, 0.0))
    return out


__all__ = [
    "IMM_MODELS",
    "accelerates",
    "arc_terms",
    "check_model",
    "ctrv_step",
    "cv_transition_matrix",
    "linear_matrices",
    "model_initial_covariance",
    "predict_states",
    "propagate",
    "turns",
    "white_acceleration_noise",
    "worst_axis_sigma",
]
