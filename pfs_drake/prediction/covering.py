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

A stated speed bound V (`st_planner.obstacle_speed_max`, 0: none) bounds
the velocity term by physics: an obstacle whose speed never exceeds V is
at time t within V t of where it was, so its position lies in the disc of
radius r_p + V t around the estimate's position p (r_p the position term)
as well as in the covering disc around c(t). The smallest disc around c(t)
holding both holds the intersection:

    r_V(t) = min(r(t), r_p + |c(t) - p| + V t),

with |c(t) - p| = |v t (+ a t^2 / 2)|; for the constant-velocity
extrapolation r_V(t) = r_p + min(k sigma_v, |v| + V) t (+ the acceleration
term with the accelerating model, inside the minimum). It covers every
state inside the k-sigma ellipses whose motion keeps |v| <= V at every
instant up to t; where the bound is the smaller term, every motion from
inside the position disc whose speed stays <= V, whatever its velocity
now (the ellipses then need not hold it). A new track (the estimator's
velocity prior: 40 m/s on the imported road scenes,
`estimator.initial_velocity_sigma`) has measured nothing about its
velocity; its velocity term k sigma_v t is then the prior's, and the bound
replaces it by the obstacle's physics: V t around its measured position.

`unmeasured` [m/s] (`st_planner.unmeasured_velocity: confirm`, with the
estimator's prior sigma): a track whose velocity sigma is at least this
(no measurement has updated its velocity since it was born or
re-initialized: a Kalman update only lowers a variance, a prediction only
raises it) gets the position term alone, r(t) = r_p, until one does. Not a
covering set of such a track's states: a stated exception, the one field
trackers make when they pass only confirmed tracks to planning.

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
    estimate=None,
    speed_max: float = 0.0,
    unmeasured: float = np.inf,
    unconfirmed=None,
) -> np.ndarray:
    """r(t) = min(k sigma_p, position_cap) + k sigma_v t (+ k sigma_a t^2 / 2
    with `accelerating`) [m] at `times` (n_t,) [s] (module docstring): a disc
    of this radius around the extrapolated estimate holds every position the
    states inside the k-sigma ellipses reach (the position term: inside the
    ellipse capped at position_cap [m]). With speed_max V > 0 [m/s] (the
    estimate's 8-vector then needed) the radius is at most r_p + |c(t) - p|
    + V t (module docstring: the states whose speed stays <= V). A None
    covariance: zeros; a non-finite one: inf after t = 0 (r_p + |c(t) - p|
    + V t with a bound and a finite estimate). A velocity sigma of at least
    `unmeasured` [m/s] (with `unconfirmed`, (1,) bool: when it is True
    instead): r_p at every time (module docstring)."""
    if covariance is None:
        return np.zeros_like(np.atleast_1d(np.asarray(times, dtype=float)))
    return covering_radius_stack(
        [covariance],
        times,
        k_sigma,
        position_cap,
        accelerating,
        None if estimate is None else [estimate],
        speed_max,
        unmeasured,
        unconfirmed,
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
    estimates=None,
    speed_max: float = 0.0,
    unmeasured: float = np.inf,
    unconfirmed=None,
) -> np.ndarray:
    """`covering_radius` of k obstacles at once: covariances (k, 8, 8) or
    (k, 64) (none None), times (n_t,) [s], estimates (k, 8) (needed with
    speed_max > 0 [m/s]); (k, n_t) [m], row r equal to
    `covering_radius(covariances[r], ..., estimates[r], speed_max,
    unmeasured)` (the same operations per element: the planner's stacked
    prediction, one call per replan instead of one per obstacle).
    `unconfirmed` (k,) bool, with a finite `unmeasured`: the rows whose
    track has no update since its birth (the estimator's update count)
    get r_p, instead of the rows whose sigma_v is at least `unmeasured`."""
    if not (np.isfinite(speed_max) and speed_max >= 0):
        raise ValueError(f"speed_max must be finite and >= 0 [m/s], got {speed_max}")
    P = np.asarray(covariances, dtype=float).reshape(-1, 8, 8)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    r_p = np.minimum(k_sigma * _block_sigmas(P, "position"), position_cap)
    r = np.repeat(r_p[:, None], len(t), axis=1)
    # At t = 0 only the position term (an unbounded velocity spread: inf
    # from then on, not inf x 0).
    later = t > 0
    sigma_v = _block_sigmas(P, "velocity")
    r[:, later] += k_sigma * sigma_v[:, None] * t[later]
    if accelerating:
        sigma_a = _block_sigmas(P, "acceleration")
        r[:, later] += 0.5 * k_sigma * sigma_a[:, None] * t[later] ** 2
    if speed_max > 0:
        if estimates is None:
            raise ValueError("covering radius with speed_max > 0 needs the estimates")
        # fmin: a non-finite estimate (nan bound) keeps the covering radius.
        r = np.fmin(r, _speed_bound(r_p, estimates, t, accelerating, speed_max))
    # The relative margin absorbs the eigenvalue's rounding: a measured
    # track's sigma_v is far below the prior (0.3 against 40 m/s at its
    # second sample on the recorded scenes).
    if np.isfinite(unmeasured):
        if unconfirmed is not None:
            prior = np.asarray(unconfirmed, dtype=bool)
        else:
            prior = sigma_v >= unmeasured * (1.0 - 1e-9)
        r[prior] = r_p[prior, None]
    return r


def _speed_bound(r_p, estimates, t, accelerating: bool, speed_max: float):
    """r_p + |c(t) - p| + V t (k, n_t) [m] (module docstring): the disc
    around the extrapolation c(t) that holds every position within V t of
    the position ellipse's (capped) disc around p."""
    x = np.asarray(estimates, dtype=float).reshape(-1, 8)
    dx = x[:, 2, None] * t
    dy = x[:, 3, None] * t
    if accelerating:
        dx = dx + 0.5 * x[:, 4, None] * t * t
        dy = dy + 0.5 * x[:, 5, None] * t * t
    return r_p[:, None] + np.hypot(dx, dy) + speed_max * t


__all__ = ["block_sigma", "covering_radius", "covering_radius_stack"]
