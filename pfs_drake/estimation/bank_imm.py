"""The interacting multiple model (IMM) estimator (`estimator.model: imm`):
for every obstacle one filter per model of `models.IMM_MODELS`
(constant acceleration, constant velocity, CTRV), mixed every step by a
Markov chain over the models (docs/prediction.md):

1. mixing: with mu_i the models' probabilities and Pi_ij the probability of
   switching from model i to model j in one step, c_j = sum_i Pi_ij mu_i and
   each filter j starts from the moment-matched mixture of all filters with
   weights mu_{i|j} = Pi_ij mu_i / c_j (a filter of probability c_j = 0
   keeps its own state);
2. each filter predicts with its own model (`bank.ModelPropagator`);
3. a measurement that passes the gate (gated on the mixture's prediction,
   as the single-model bank gates) updates each filter (Kalman, Joseph
   form) and weighs it by its likelihood N(nu_j; 0, S_j):
   mu_j = c_j N_j / sum_k c_k N_k; without a measurement mu_j = c_j;
4. the output estimate and covariance are the moment-matched mixture
   x = sum_j mu_j x_j, P = sum_j mu_j (P_j + (x_j - x)(x_j - x)^T), with
   yaw differences taken the short way round.

Between updates the outputs are the mixture of the filters each predicted
with its model (probabilities held). With Pi = I and a prior concentrated
on one model the IMM is that model's filter (tests/test_models.py).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, EventStatus

from pfs_drake.estimation.bank import (
    _S,
    STATUS_SIZE,
    ModelPropagator,
    ObstacleEstimatorBank,
)
from pfs_drake.estimation.kalman import (
    _YAW,
    NUM_STATES,
    EstimatorParams,
    wrap_angle,
)
from pfs_drake.estimation.models import IMM_MODELS, model_initial_covariance

M = len(IMM_MODELS)
# A model whose predicted probability c_j is below this keeps its own state
# at the mixing (mu_{i|j} would divide by ~0).
_TINY = 1e-300


def markov_matrix(stay: float) -> np.ndarray:
    """Pi (M x M): `stay` on the diagonal, the rest shared evenly."""
    Pi = np.full((M, M), (1.0 - stay) / (M - 1))
    np.fill_diagonal(Pi, stay)
    return Pi


def mixture(x: np.ndarray, P: np.ndarray, w: np.ndarray):
    """The moment-matched mixture of (x (..., M, 8), P (..., M, 8, 8)) with
    weights w (..., M) summing to 1: (mean (..., 8), covariance (..., 8, 8)).
    Yaw differences are wrapped about the first component's yaw."""
    d = x - x[..., :1, :]
    d[..., _YAW] = wrap_angle(d[..., _YAW])
    mean_d = (w[..., None] * d).sum(axis=-2)
    spread = d - mean_d[..., None, :]
    cov = (w[..., None, None] * (P + spread[..., :, None] * spread[..., None, :])).sum(
        axis=-3
    )
    mean = x[..., 0, :] + mean_d
    mean[..., _YAW] = wrap_angle(mean[..., _YAW])
    return mean, cov


class ImmEstimatorBank(ObstacleEstimatorBank):
    """`ObstacleEstimatorBank` with an IMM over `IMM_MODELS` per obstacle
    (module docstring). Same ports; extra discrete state: the model filters'
    means (8 M N), covariances (64 M N) and probabilities (M N)."""

    def __init__(self, params: EstimatorParams, num_obstacles: int):
        if params.model != "imm":
            raise ValueError(
                f"model: ImmEstimatorBank needs 'imm', got {params.model!r}"
            )
        super().__init__(params, num_obstacles)
        n = self.num_obstacles
        self._Pi = markov_matrix(params.imm_stay_probability)
        self._prior = (
            np.full(M, 1.0 / M)
            if params.imm_prior is None
            else np.asarray(params.imm_prior, float)
        )
        self._models = [ModelPropagator(m, params) for m in IMM_MODELS]
        self._P0s = np.stack([model_initial_covariance(m, params) for m in IMM_MODELS])
        self._log_norm = 0.5 * 3 * math.log(2.0 * math.pi)
        self._mode_mean = self.DeclareDiscreteState(M * NUM_STATES * n)
        self._mode_cov = self.DeclareDiscreteState(M * NUM_STATES * NUM_STATES * n)
        self._mode_prob = self.DeclareDiscreteState(np.tile(self._prior, n))
        self._scratch = None

    # ------------------------------------------------------------ state
    def _modes(self, context: Context):
        n, xd = self.num_obstacles, context.get_discrete_state
        return (
            xd(self._mode_mean).CopyToVector().reshape(n, M, NUM_STATES),
            xd(self._mode_cov).CopyToVector().reshape(n, M, NUM_STATES, NUM_STATES),
            xd(self._mode_prob).CopyToVector().reshape(n, M),
        )

    def mode_probabilities(self, context: Context) -> np.ndarray:
        """(N, M) the models' probabilities after the last update."""
        return self._modes(context)[2]

    def _update(self, context: Context, discrete_state) -> EventStatus:
        self._scratch = self._modes(context)
        result = super()._update(context, discrete_state)
        x, P, mu = self._scratch
        self._scratch = None
        discrete_state.set_value(self._mode_mean, x.reshape(-1))
        discrete_state.set_value(self._mode_cov, P.reshape(-1))
        discrete_state.set_value(self._mode_prob, mu.reshape(-1))
        return result

    # ------------------------------------------------------------ hooks
    def _initialize_track(self, j: int, z):
        mean, _ = self._initialize(z)
        x, P, mu = self._scratch
        x[j], P[j], mu[j] = mean, self._P0s, self._prior
        return mixture(x[j], P[j], mu[j])

    def _predict_tracks(self, sel, mean, cov, dt) -> None:
        x, P, mu = self._scratch
        # Copies: with a slice `sel` the loop below writes the views.
        xs, Ps, mus = x[sel].copy(), P[sel].copy(), mu[sel].copy()
        c = mus @ self._Pi  # (k, M): c_j = sum_i Pi_ij mu_i
        for j, model in enumerate(self._models):
            w = mus * self._Pi[:, j] / np.maximum(c[:, j : j + 1], _TINY)
            own = c[:, j] < _TINY
            w[own] = np.eye(M)[j]
            x0, P0 = mixture(xs, Ps, w)
            x[sel, j], P[sel, j] = model.propagate(x0, P0, dt)
        mu[sel] = c / c.sum(axis=1, keepdims=True)
        mean[sel], cov[sel] = mixture(x[sel], P[sel], mu[sel])

    def _kalman_update(self, k, mean, P_mix, S_mix, innovation, z):
        H, R = self._H, self._R
        x, P, mu = self._scratch
        log_l = np.empty((len(z), M))
        for j in range(M):
            xj, Pj = x[k, j], P[k, j]
            nu = z - (H @ xj[:, :, None])[:, :, 0]
            nu[:, 2] = wrap_angle(nu[:, 2])
            S = H @ Pj @ H.T + R
            K = np.swapaxes(np.linalg.solve(S, H @ Pj), 1, 2)
            x[k, j] = xj + (K @ nu[:, :, None])[:, :, 0]
            I_KH = np.eye(NUM_STATES) - K @ H
            P[k, j] = I_KH @ Pj @ np.swapaxes(I_KH, 1, 2) + K @ R @ np.swapaxes(K, 1, 2)
            d2 = (nu[:, None, :] @ np.linalg.solve(S, nu[:, :, None]))[:, 0, 0]
            log_l[:, j] = -0.5 * d2 - 0.5 * np.linalg.slogdet(S)[1] - self._log_norm
        with np.errstate(divide="ignore"):
            log_w = np.log(mu[k]) + log_l
        log_w -= log_w.max(axis=1, keepdims=True)
        w = np.exp(log_w)
        mu[k] = w / w.sum(axis=1, keepdims=True)
        x[k, :, _YAW] = wrap_angle(x[k, :, _YAW])
        return mixture(x[k], P[k], mu[k])

    # ------------------------------------------------------------ outputs
    def _predicted_mixture(self, context: Context, with_cov: bool):
        """The mixture of the model filters predicted to the context time:
        (means (N, 8), covariances (N, 8, 8) or None, initialized (N,))."""
        n = self.num_obstacles
        status = context.get_discrete_state(self._status).get_value()
        status = status.reshape(n, STATUS_SIZE)
        on = status[:, _S["initialized"]] >= 0.5
        x, P, mu = self._modes(context)
        dt = context.get_time() - status[:, _S["time"]]
        ahead = on & (dt > 0)
        if ahead.any():
            for j, model in enumerate(self._models):
                xj, Pj = model.propagate(
                    x[ahead, j], P[ahead, j] if with_cov else None, dt[ahead]
                )
                x[ahead, j] = xj
                if with_cov:
                    P[ahead, j] = Pj
        mean, cov = mixture(x, P, mu)
        return mean, (cov if with_cov else None), on

    def _predicted_means(self, context: Context) -> np.ndarray:
        mean, _, on = self._predicted_mixture(context, with_cov=False)
        mean[~on] = 0.0
        return mean.reshape(-1)

    def _calc_covariances(self, context: Context, output: BasicVector) -> None:
        _, cov, on = self._predicted_mixture(context, with_cov=True)
        cov[~on] = np.diag(np.full(NUM_STATES, np.inf))
        output.SetFromVector(cov.reshape(-1))


def MakeObstacleEstimatorBank(params: EstimatorParams, num_obstacles: int):
    """The estimator bank of `params.model`: `ImmEstimatorBank` for imm,
    else `ObstacleEstimatorBank`."""
    cls = ImmEstimatorBank if params.model == "imm" else ObstacleEstimatorBank
    return cls(params, num_obstacles)


__all__ = ["ImmEstimatorBank", "MakeObstacleEstimatorBank", "markov_matrix", "mixture"]
