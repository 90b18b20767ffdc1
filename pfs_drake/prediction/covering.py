"""The radius of a disc around the extrapolated estimate that covers every
state inside the estimate's own k-sigma ellipses (`st_planner.velocity_cover`,
issue 23's grazing head-on lines, docs/results/st_planner_robust.md).

The planner extrapolates an estimate (p, v, a) as c(t) = p + v t (+ a t^2 / 2
for an accelerating model). A true state (p + dp, v + dv, a + da) is then at
c(t) + dp + dv t (+ da t^2 / 2). If dp lies inside the position's k-sigma
ellipse {dp : dp^T P_p^-1 dp <= k^2}, its length is at most k sigma_p with
sigma_p the square root of P_p's largest eigenvalue (the ellipse's longest
semi-axis); likewise |dv| <= k sigma_v and |da| <= k sigma_a. By the
triangle inequality the true position is within

    r(t) = k sigma_p + k sigma_v t (+ k sigma_a t^2 / 2)

of c(t), whatever the correlations between the blocks. The bound is at
least k sigma(t), sigma(t) the worst-axis standard deviation of the
extrapolated position (`occupancy.predict_poses`): the standard deviation of
a sum along any axis is at most the sum of the standard deviations.

`inflated` (the planner's default set) caps k sigma(t) at inflation_max:
after a second or two of a track the cap, not the covariance, sets the
radius. A young track's velocity is still converging (sigma_v ~1 m/s at its
first replan, ~0.3 m/s at 0.2 s, ~0.04 m/s settled, on the shipped
campaign's sensor): its k-sigma set is metres wide over the horizon, and
the capped set did not show it. Here the cap applies to the position term
only; the velocity (and acceleration) terms grow uncapped.

Units: m, s.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.estimation.models import worst_axis_sigma

# The state layout of the estimator's 8-vector [x, y, vx, vy, ax, ay, yaw,
# yaw_rate]: the index of each 2-D block.
_BLOCKS = {"position": 0, "velocity": 2, "acceleration": 4}


def block_sigma(covariance, block: str) -> float:
    """The square root of the largest eigenvalue of the 2x2 `block`
    ("position" [m], "velocity" [m/s] or "acceleration" [m/s^2]) of an 8x8
    estimate covariance (or its 64-vector): the longest semi-axis of the
    block's 1-sigma ellipse. inf for a non-finite covariance."""
    P = np.asarray(covariance, dtype=float).reshape(1, 8, 8)
    return float(_block_sigmas(P, block)[0])


def covering_radius(
    covariance,
    times,
    k_sigma: float,
    position_cap: float = np.inf,
    accelerating: bool = False,
) -> np.ndarray:
    """r(t) = min(k sigma_p, position_cap) + k sigma_v t (+ k sigma_a t^2 / 2
    with `accelerating`) [m] at `times` (n_t,) [s] (module docstring): a disc
    of this radius around the extrapolated estimate holds every position the
    states inside the k-sigma ellipses reach (the position term: inside the
    ellipse capped at position_cap [m]). A None covariance: zeros; a
    non-finite one: inf after t = 0."""
    if covariance is None:
        return np.zeros_like(np.atleast_1d(np.asarray(times, dtype=float)))
    return covering_radius_stack(
        [covariance], times, k_sigma, position_cap, accelerating
    )[0]


def _block_sigmas(P, block: str) -> np.ndarray:
    """`block_sigma` of each of k covariances P (k, 8, 8): (k,) [m, m/s or
    m/s^2] (`worst_axis_sigma` of the blocks: inf where one is not finite)."""
    i = _BLOCKS[block]
    return worst_axis_sigma(P[:, i : i + 2, i : i + 2])


def covering_radius_stack(
    covariances,
    times,
    k_sigma: float,
    position_cap: float = np.inf,
    accelerating: bool = False,
) -> np.ndarray:
    """`covering_radius` of k obstacles at once: covariances (k, 8, 8) or
    (k, 64) (none None), times (n_t,) [s]; (k, n_t) [m], row r equal to
    `covering_radius(covariances[r], ...)` (the same operations per element:
    the planner's stacked prediction, one call per replan instead of one
    per obstacle)."""
    P = np.asarray(covariances, dtype=float).reshape(-1, 8, 8)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    r = np.repeat(
        np.minimum(k_sigma * _block_sigmas(P, "position"), position_cap)[:, None],
        len(t),
        axis=1,
    )
    # At t = 0 only the position term (an unbounded velocity spread: inf
    # from then on, not inf x 0).
    later = t > 0
    r[:, later] += k_sigma * _block_sigmas(P, "velocity")[:, None] * t[later]
    if accelerating:
        sigma_a = _block_sigmas(P, "acceleration")
        r[:, later] += 0.5 * k_sigma * sigma_a[:, None] * t[later] ** 2
    return r


__all__ = ["block_sigma", "covering_radius", "covering_radius_stack"]
