"""A nominal with slack ridden at a capped speed (`st_planner.retime: cruise`,
issue 23).

`st_planner` tracks the time-optimal plan re-timed to arrive at the nominal's
final time T: with `retime: warp` (the rule before) uniformly slowed,
s_opt(sigma0 + k (t - t0)) with k <= 1, which keeps every brake into a dip of
v_max(s) and every drive out of it (two sign changes of the input per dip, at
k^2 of the forces). With `retime: cruise` the remainder is instead the
time-optimal plan under a speed cap v_c, min(v_max(s), v_c), with the lowest
cap that still arrives by T: full thrust up to v_c, then v_c held (the input
is the resistances only) and braking only where v_max(s) falls below v_c
(the dips below the cap and the final stop). Where no cap arrives by T (the
robot is late) the cap is infinite: the time-optimal remainder, as with
`warp`.

`capped_sigma` is the forward pass of `offline.planner.time_optimal_plan`
(full thrust, clamped to the band) with the band's sigma_max capped at v_c^2:
the band is controllable (its v_max(s) already brakes into every later
point), and so is its cap (a constant lowered into it: from v_c every later
point is reachable by braking wherever it was from v_max(s)). `CruisePlans`
finds the cap by bisection on the remaining time (monotone: a higher cap is
never slower) and keeps the capped plans it hands out.

Profiles are sigma = v^2 [m^2/s^2] at the plan's grid points. Units: m, s.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from pfs_drake.control.st_planner.dips import plan_of_profile
from pfs_drake.offline.band import SigmaSteps
from pfs_drake.offline.planner import NominalPlan

# Bisection steps on the cap: the bracket [0, max v] halves each time, so 40
# steps resolve it to ~1e-12 of the plan's top speed, below any speed the
# plan's grid distinguishes.
_BISECTION_STEPS = 40
# Remaining times equal within this [s] are one (the plans' t_grid sums a
# few hundred intervals in floating point).
_TIME_TOL = 1e-9
# Capped plans kept per scenario (`CruisePlans.plan_for`).
_PLANS_KEPT = 16


def final_arc_sigma(band, fraction: float) -> np.ndarray:
    """sigma [m^2/s^2] of the controller's final braking arc on the band's
    grid: v_end^2 + 2 a_b (s_f - s), a_b = fraction x the band's own
    deceleration into the goal (its last interval; `st_controller.FinalArc`);
    inf everywhere where the band does not fall into the goal."""
    s, sigma = np.asarray(band.s, float), np.asarray(band.v_max, float) ** 2
    a_band = (sigma[-2] - sigma[-1]) / (2.0 * (s[-1] - s[-2]))
    if not a_band > 0:
        return np.full(len(s), np.inf)
    return sigma[-1] + 2.0 * fraction * a_band * (s[-1] - s)


def capped_sigma(plan: NominalPlan, cap: float, final=None) -> np.ndarray:
    """sigma [m^2/s^2] of the time-optimal profile of `plan`'s path under
    min(v_max(s), cap) (cap [m/s] > 0), from `plan`'s start speed: the forward
    pass of `time_optimal_plan` with the band's sigma_max capped; with
    `final` (sigma at the grid points, `final_arc_sigma`) also capped by
    it: a braking curve below the band's, so that the plan's stop is its
    own and the final arc's alike."""
    if not cap > 0:
        raise ValueError(f"cruise cap must be positive, got {cap}")
    steps = SigmaSteps(plan.profile)
    sigma_max = np.minimum(np.asarray(plan.band.v_max, float) ** 2, cap**2)
    if final is not None:
        sigma_max = np.minimum(sigma_max, final)
    gain = steps.forward_gain.tolist()
    offset = steps.forward_offset(plan.profile.U1).tolist()
    cap_list = sigma_max.tolist()
    sigma = [0.0] * len(cap_list)
    sigma[0] = min(float(plan.v_grid[0]) ** 2, cap_list[0])
    for i in range(len(cap_list) - 1):
        candidate = gain[i] * sigma[i] + offset[i]
        sigma[i + 1] = min(max(candidate, 0.0), cap_list[i + 1])
    return np.asarray(sigma)


def _times(h, sigma) -> np.ndarray:
    """t [s] at the grid points of the profile sigma (constant acceleration
    per interval, as `dips.profile_time`)."""
    v = np.sqrt(np.maximum(sigma, 0.0))
    return np.concatenate(([0.0], np.cumsum(2.0 * h / (v[:-1] + v[1:]))))


class CruisePlans:
    """The capped plans of a time-optimal `plan` (see the module docstring).

    Args:
        plan: the time-optimal `NominalPlan` the planner re-times (its
            `profile` and controllable `band` on the same grid).
        final_braking: the controller's final arc's fraction (0, 1] of the
            band's deceleration into the goal (`st_planner.final_braking`):
            a capped plan brakes into the goal along that arc, which the
            controller tracks there anyway (braking harder, along the band,
            the robot lagged it and the arc took over: measured, 1 % of T
            later on a stretched crossing).
    """

    def __init__(self, plan: NominalPlan, final_braking: float = 1.0):
        self.plan = plan
        self._final = final_arc_sigma(plan.band, final_braking)
        self._steps = SigmaSteps(plan.profile)
        self._s = np.asarray(plan.profile.s, float)
        self.v_top = float(np.max(plan.v_grid))
        # The capped plans of the latest caps: a retiming keeps its cap for
        # the ticks until the next replan, which may bisect a new one, so a
        # few recent entries serve every read and a long run stays bounded.
        self._plans: OrderedDict[float, NominalPlan] = OrderedDict()

    def _remaining(self, cap: float, s: float) -> float:
        """The time [s] the profile capped at `cap` [m/s] takes from arc
        length s [m] to the goal."""
        sigma = capped_sigma(self.plan, cap, self._final)
        t = _times(self._steps.h, sigma)
        return float(t[-1] - np.interp(s, self._s, t))

    def cap_for(self, s: float, remaining: float) -> float:
        """The lowest cap [m/s] whose profile's remainder from s [m] takes at
        most `remaining` [s]; inf where the plan's own remainder takes longer
        (no cap: the time-optimal remainder)."""
        own = float(self.plan.final_time - self.plan.t_of_s(s))
        if not remaining > own + _TIME_TOL:
            return math.inf
        # Never below the plan's start speed: a cap under it would start the
        # reference slower than the robot (v_start > 0).
        lo, hi = float(self.plan.v_grid[0]), self.v_top
        if lo > 0 and self._remaining(lo, s) <= remaining + _TIME_TOL:
            return lo
        for _ in range(_BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            if mid <= 0.0:
                break
            if self._remaining(mid, s) <= remaining + _TIME_TOL:
                hi = mid
            else:
                lo = mid
        # hi arrives in time; at the top speed the cap is the plan itself.
        return math.inf if hi >= self.v_top else float(hi)

    def plan_for(self, cap: float) -> NominalPlan:
        """The time-optimal plan under the speed cap [m/s] (inf: `plan`),
        as a `NominalPlan` on the same grid (the latest `_PLANS_KEPT` kept
        for later calls: a plan is a pure function of its cap)."""
        if not np.isfinite(cap) or cap >= self.v_top:
            return self.plan
        cap = float(cap)
        hit = self._plans.get(cap)
        if hit is not None:
            self._plans.move_to_end(cap)
            return hit
        sigma = capped_sigma(self.plan, cap, self._final)
        t_grid = _times(self._steps.h, sigma)
        v = np.sqrt(sigma)
        plan = self._plans[cap] = plan_of_profile(
            self.plan, t_grid, v, self._steps, sigma
        )
        if len(self._plans) > _PLANS_KEPT:
            self._plans.popitem(last=False)
        return plan


class _Retiming:
    """The nominal's re-timing, a mixin of `StPlanner` (it reads `optimal`,
    `nominal`, `cruise`, `s_f` and `tau` that `StPlanner.__init__` sets)."""

    def initial_retiming(self) -> tuple[float, ...]:
        """The re-timing (t0, sigma0, k) that reproduces the nominal plan (with
        `dip_budget`, the filled plan stretched to the nominal's final time
        if that is later, else itself); with `retime: cruise`
        (t0, sigma0, k, cap): the plan capped to arrive at that time."""
        if self.cruise is not None:
            return self.retiming_from(0.0, 0.0)
        return 0.0, 0.0, min(1.0, self.optimal.final_time / self.nominal.final_time)

    def retiming_from(self, t: float, s: float) -> tuple[float, ...]:
        """The nominal re-timed from (t [s], s [m]) to arrive at the nominal
        final time T if the time-optimal remainder allows, else as early as
        it allows: (t0, sigma0, k) with reference s_opt(sigma0 + k (t' - t0)).
        With `retime: cruise` (t0, sigma0, k, cap): s_opt is the plan under
        the lowest speed cap [m/s] whose remainder arrives by T (inf: none
        does, the time-optimal plan), k <= 1 takes up the bisection's rest."""
        s = min(max(s, 0.0), self.s_f)
        remaining_nom = self.nominal.final_time - t
        cap = math.inf
        plan = self.optimal
        if self.cruise is not None:
            cap = self.cruise.cap_for(s, remaining_nom)
            plan = self.cruise.plan_for(cap)
        sigma0 = float(plan.t_of_s(s))
        remaining_opt = plan.final_time - sigma0
        k = 1.0 if remaining_nom <= remaining_opt else remaining_opt / remaining_nom
        retiming = (float(t), sigma0, float(max(k, 1e-3)))
        return retiming if self.cruise is None else (*retiming, cap)

    def reference_at(self, retiming, times):
        """(s, v, a) of the re-timed nominal at absolute times [s]:
        s_opt(sigma0 + k (t - t0)), k s_opt', k^2 s_opt'' (s_opt the plan
        under the retiming's cap, if it has one)."""
        t0, sigma0, k = retiming[:3]
        sig = np.maximum(sigma0 + k * (np.asarray(times, float) - t0), 0.0)
        opt = self.optimal
        if len(retiming) > 3 and self.cruise is not None:
            opt = self.cruise.plan_for(float(retiming[3]))
        return (
            np.asarray(opt.s_n(sig), float),
            k * np.asarray(opt.v_n(sig), float),
            k * k * np.asarray(opt.vdot_n(sig), float),
        )

    def reference(self, t: float, retiming):
        """The re-timed nominal at the knots t + tau: (s, v, a)."""
        return self.reference_at(retiming, t + self.tau)
