"""Riding through the dips of v_max(s) (`st_planner.dip_budget`, issue 23).

The time-optimal plan brakes into every dip of the band's v_max(s) (a turn's
skid limit) and accelerates out of it again: two sign changes of the input
per dip. A profile that instead holds the dip's lowest speed from where its
acceleration first reaches it (`fill`) does not brake there (a = 0: the
input is the resistances, u = a(s) v^2 + m g z') and loses the time of the
faster stretch before the dip. `filled` fills the cheapest dips first while
the added time stays within a budget, and `filled_plan` turns the result into
a `NominalPlan` on the same grid (its own constant force per interval from
`SigmaSteps.interval_force`, the time-optimal plan's construction), which the
planner then uses in place of the time-optimal plan. `capped_band` caps the
band's v_max(s) at the held speeds where the filled plan holds, so that the
planner's own profiles (the DP's and the QP's, bounded by v_max(s)) ride
through the same dips instead of braking into them.

Profiles are sigma = v^2 [m^2/s^2] at the plan's grid points, spaced h [m].
Units: m, s, N.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from pfs_drake.offline.band import SigmaSteps, VelocityBand
from pfs_drake.offline.planner import NominalPlan

# Speeds equal within this [m/s] are one level (the square root of the
# plan's sigma round-off is ~1e-8 m/s).
_EQ = 1e-7


def profile_time(h, sigma) -> float:
    """T [s] of a profile sigma at grid points spaced h [m] (constant
    acceleration per interval: dt = 2 h / (v_i + v_{i+1}))."""
    v = np.sqrt(np.maximum(np.asarray(sigma, float), 0.0))
    return float(np.sum(2.0 * np.asarray(h, float) / (v[:-1] + v[1:])))


def dips(sigma) -> list[tuple[int, int]]:
    """(x, m) per dip of the profile sigma: m the first point of an interior
    local minimum (a plateau counts as one) that the profile rises from
    afterwards, x the last point before m at or below sigma[m] (where a
    filled profile starts holding)."""
    v = np.sqrt(np.maximum(np.asarray(sigma, float), 0.0))
    out = []
    n = len(v)
    i = 1
    while i < n - 1:
        if v[i] < v[i - 1] - _EQ:
            j = i
            while j + 1 < n and abs(v[j + 1] - v[i]) <= _EQ:
                j += 1  # a plateau at the minimum
            if j + 1 < n and v[j + 1] > v[i] + _EQ:
                below = np.flatnonzero(v[:i] <= v[i] + _EQ)
                if len(below):
                    out.append((int(below[-1]), i))
            i = j + 1
        else:
            i += 1
    return out


def fill(sigma, x: int, m: int, margin: float = 0.0, forward=None) -> np.ndarray:
    """sigma with the dip (x, m) held on [x, m] at its lowest speed minus
    `margin` [m/s] (never above sigma: inside the band wherever sigma is).
    With a margin the hold starts at the last point before m at or below
    that speed, and after m the profile accelerates from it along
    `forward` = (gain, offset), the per-interval map sigma_{i+1} = gain_i
    sigma_i + offset_i of full thrust (`SigmaSteps`), until it meets sigma."""
    out = np.array(sigma, float)
    if not margin > 0:
        out[x : m + 1] = np.minimum(out[x : m + 1], out[m])
        return out
    level = max(float(np.sqrt(out[m])) - float(margin), 0.0) ** 2
    below = np.flatnonzero(out[:m] <= level)
    x = int(below[-1]) if len(below) else 0
    out[x : m + 1] = np.minimum(out[x : m + 1], level)
    gain, offset = forward
    for i in range(m, len(out) - 1):
        nxt = gain[i] * out[i] + offset[i]
        if nxt >= out[i + 1]:
            break
        out[i + 1] = max(nxt, 0.0)
    return out


def filled(h, sigma, budget: float, margin: float = 0.0, forward=None) -> np.ndarray:
    """sigma with its cheapest dips filled (`fill`, with `margin` [m/s] and
    `forward`), one at a time (the dips found again on the filled profile),
    while the total added time stays within budget x T [-] (inf: every
    dip; 0: sigma)."""
    t0 = profile_time(h, sigma)
    current = np.array(sigma, float)
    if not budget > 0:
        return current
    while True:
        best = None
        for x, m in dips(current):
            cand = fill(current, x, m, margin, forward)
            t = profile_time(h, cand)
            if best is None or t < best[0]:
                best = (t, cand)
        if best is None or best[0] - t0 > budget * t0 + 1e-12:
            return current
        current = best[1]


def filled_plan(plan: NominalPlan, budget: float, margin: float = 0.0) -> NominalPlan:
    """The time-optimal `plan` with its dips filled within `budget` x its
    final time [-], each held `margin` [m/s] below its lowest speed and
    left at full thrust U1 (`filled`), as a `NominalPlan` on the same grid
    whose time-optimal time is its own final time; `plan` itself when
    nothing is filled."""
    steps = SigmaSteps(plan.profile)
    sigma = np.asarray(plan.v_grid, float) ** 2
    forward = (steps.forward_gain, steps.forward_offset(plan.profile.U1))
    new = filled(steps.h, sigma, budget, margin, forward)
    if np.array_equal(new, sigma):
        return plan
    v = np.sqrt(new)
    t_grid = np.concatenate(([0.0], np.cumsum(2.0 * steps.h / (v[:-1] + v[1:]))))
    return plan_of_profile(plan, t_grid, v, steps, new)


def plan_of_profile(
    plan: NominalPlan, t_grid, v, steps: SigmaSteps, sigma
) -> NominalPlan:
    """A `NominalPlan` of the profile (t_grid [s], v [m/s], sigma = v^2) on
    `plan`'s grid, whose time-optimal time is its own final time, built as
    `time_optimal_plan` builds its own (a constant force per interval)."""
    s = np.asarray(plan.profile.s, float)
    return NominalPlan(
        profile=plan.profile,
        band=plan.band,
        t_grid=t_grid,
        v_grid=v,
        interval_force=steps.interval_force(sigma[:-1], sigma[1:]),
        time_optimal_time=float(t_grid[-1]),
        # Constant acceleration per interval: the cubic Hermite through (t,
        # s, v) is that quadratic exactly (as `time_optimal_plan` builds it).
        trajectory=PiecewisePolynomial.CubicHermite(t_grid, s[None, :], v[None, :]),
    )


def capped_band(band: VelocityBand, plan: NominalPlan, new: NominalPlan):
    """`band` with v_max(s) capped by the filled plan `new`'s speed where it
    holds below the plan `plan` it was filled from (both on the band's grid):
    the band itself where nothing was filled."""
    s = np.asarray(band.s, float)
    if len(s) != len(plan.profile.s) or not np.allclose(s, plan.profile.s):
        raise ValueError("capped_band: the plan is not on the band's grid")
    held = new.v_grid < plan.v_grid - _EQ
    if not np.any(held):
        return band
    v_max = np.where(held, np.minimum(band.v_max, new.v_grid), band.v_max)
    # A dip held dip_margin below its lowest speed can lie under v_min where
    # v_min > 0: the cap yields to v_min there, so the band is never empty.
    v_max = np.maximum(v_max, band.v_min)
    return dataclasses.replace(band, v_max=v_max)
