"""A friction-consistent velocity band and time-optimal plan (issue 12, item 5).

The paper's band (`pfs_drake.offline.band.velocity_band`) is built with the
constant actuator range -U2 <= u <= U1; friction enters only through the
skid bound v_skid (steady cornering). On the case study U1 = 140 N is twice
what friction can deliver (eta m g = 70.6 N on a straight), so the band's
upper edge is not reachable without skidding. Here the edges are built with
the generalized forces that the friction cones and the wheel actuators can
deliver at each state, [u_lo(s, v), u_hi(s, v)] (`FrictionLimits`, also
clipped to [-U2, U1]):

* v_max: a backward sweep from (s_f, v_f) braking with the weakest braking
  force available at both ends of each interval, capped by v_skid (so the
  braking force, not just the cornering, is within friction), followed by
  a forward sweep that keeps each interval's speed gain within the weakest
  accelerating force at its ends. Each interval of the edge is then driven
  by one constant force that friction admits at both of its ends;
* v_min: the backward sweep accelerating with u_hi (zero on flat ground with
  v_f = 0, as the paper's);
* the time-optimal plan: the forward sweep from (0, v_0) accelerating with
  u_hi, capped by this v_max.

The per-interval model is the exact constant-force map of `SigmaSteps`
(sigma = v^2 linear in s); forces are re-evaluated at the interval's new end
state until they settle (a few fixed-point passes: friction limits change
slowly with v). Units: m, s, kg, N.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pfs_drake.offline.band import PathProfile, SigmaSteps, VelocityBand
from pfs_drake.offline.planner import NominalPlan, _trajectory

# Fixed-point passes per interval for the state-dependent force.
_PASSES = 4


def friction_force_limits(
    path, robot, utilisation: float = 1.0
) -> Callable[[float, float], tuple[float, float]]:
    """(s [m], v [m/s]) -> (u_lo, u_hi) [N]: what friction (its share
    `utilisation` of eta F_i) and the wheel actuators deliver
    (`FrictionLimits`), within the 1-D range [-U2, U1];
    (nan, nan) where no wheel forces hold the path at that speed, or where
    the solver cannot decide it."""
    from pfs_drake.model.contact import FrictionLimits, FrictionLimitsError

    program = FrictionLimits(path, robot, utilisation)

    def limits(s: float, v: float) -> tuple[float, float]:
        try:
            lo, hi = program.limits(s, v)
        except FrictionLimitsError:
            # Clarabel stalls (InsufficientProgress) only at the edge of
            # feasibility, where the cones are all but saturated: treat the
            # state as not holdable, which lowers the band there (safe side).
            return np.nan, np.nan
        if not np.isfinite(lo):
            return np.nan, np.nan
        return max(lo, -robot.U2), min(hi, robot.U1)

    return limits


def _backward(steps: SigmaSteps, i: int, sigma_end: float, u: float) -> float:
    return (
        steps.backward_gain[i] * sigma_end
        + (u - steps.gz_bar[i]) * (steps.backward_per_newton[i])
    )


def _forward(steps: SigmaSteps, i: int, sigma_start: float, u: float) -> float:
    return (
        steps.forward_gain[i] * sigma_start
        + (u - steps.gz_bar[i]) * (steps.forward_per_newton[i])
    )


def _limit(limits, s: float, sigma: float, which: int) -> float:
    lo_hi = limits(s, float(np.sqrt(max(sigma, 0.0))))
    return lo_hi[which]


def friction_velocity_band(
    profile: PathProfile, limits: Callable[[float, float], tuple[float, float]]
) -> VelocityBand:
    """The band of `profile` with the state-dependent force limits `limits`
    (see the module docstring); `v_max_mode` is "friction"."""
    steps = SigmaSteps(profile)
    s = profile.s
    n = profile.num_points
    cap = profile.v_skid**2
    sigma = np.empty(n)
    sigma[-1] = min(profile.v_f**2, cap[-1])
    for i in range(n - 2, -1, -1):
        u = _limit(limits, s[i + 1], sigma[i + 1], 0)
        if not np.isfinite(u):
            u = -profile.U2  # the end state is at rest or on the cap; see below
        cand = min(_backward(steps, i, sigma[i + 1], u), cap[i])
        for _ in range(_PASSES):
            u_start = _limit(limits, s[i], cand, 0)
            while not np.isfinite(u_start) and cand > 1e-12:
                cand *= 0.9  # friction cannot hold the path this fast here
                u_start = _limit(limits, s[i], cand, 0)
            if not np.isfinite(u_start) or u_start <= u:
                break
            # Less braking at the interval's start: use what both ends allow.
            u = u_start
            cand = min(_backward(steps, i, sigma[i + 1], u), cand)
        sigma[i] = max(cand, 0.0)
    # Forward: the edge may not rise faster than friction accelerates.
    for i in range(n - 1):
        u = _limit(limits, s[i], sigma[i], 1)
        if not np.isfinite(u):
            continue
        cand = _forward(steps, i, sigma[i], u)
        for _ in range(_PASSES):
            if cand >= sigma[i + 1]:
                break
            u_end = _limit(limits, s[i + 1], cand, 1)
            if not np.isfinite(u_end) or u_end >= u:
                break
            u = u_end
            cand = _forward(steps, i, sigma[i], u)
        sigma[i + 1] = max(min(sigma[i + 1], cand), 0.0)
    v_max = np.sqrt(sigma)
    # v_min: backward, accelerating as friction allows (clipped at rest).
    sigma_min = np.empty(n)
    sigma_min[-1] = profile.v_f**2
    for i in range(n - 2, -1, -1):
        u = _limit(limits, s[i + 1], sigma_min[i + 1], 1)
        u = profile.U1 if not np.isfinite(u) else u
        sigma_min[i] = max(_backward(steps, i, sigma_min[i + 1], u), 0.0)
    return VelocityBand(
        s=profile.s,
        v_min=np.sqrt(sigma_min),
        v_max=v_max,
        v_skid=profile.v_skid,
        cap_active=np.isclose(sigma, cap, rtol=1e-9, atol=1e-12),
        v_max_mode="friction",
    )


def friction_time_optimal_plan(
    profile: PathProfile,
    band: VelocityBand,
    limits: Callable[[float, float], tuple[float, float]],
) -> NominalPlan:
    """The fastest motion from (0, v_0) inside the friction band `band`,
    accelerating with the friction-limited u_hi (a `NominalPlan` whose
    `stretched` gives slower nominals)."""
    steps = SigmaSteps(profile)
    s, n = profile.s, profile.num_points
    cap = band.v_max**2
    sigma = np.empty(n)
    sigma[0] = min(profile.v_0**2, cap[0])
    for i in range(n - 1):
        u = _limit(limits, s[i], sigma[i], 1)
        u = profile.U1 if not np.isfinite(u) else u
        cand = _forward(steps, i, sigma[i], u)
        for _ in range(_PASSES):
            if cand >= cap[i + 1]:
                break
            u_end = _limit(limits, s[i + 1], cand, 1)
            if not np.isfinite(u_end) or u_end >= u:
                break
            u = u_end
            cand = _forward(steps, i, sigma[i], u)
        sigma[i + 1] = max(min(cand, cap[i + 1]), 0.0)
    v = np.sqrt(sigma)
    speed_sum = v[:-1] + v[1:]
    if np.any(speed_sum <= 0.0):
        i = int(np.argmax(speed_sum <= 0.0))
        raise ValueError(
            f"the friction-limited plan stalls between s = {s[i]:.3f} m and "
            f"{s[i + 1]:.3f} m (v_max = {band.v_max[i]:.4f}, "
            f"{band.v_max[i + 1]:.4f} m/s)"
        )
    t_grid = np.concatenate(([0.0], np.cumsum(2.0 * steps.h / speed_sum)))
    return NominalPlan(
        profile=profile,
        band=band,
        t_grid=t_grid,
        v_grid=v,
        interval_force=steps.interval_force(sigma[:-1], sigma[1:]),
        time_optimal_time=float(t_grid[-1]),
        trajectory=_trajectory(t_grid, s, v),
    )
