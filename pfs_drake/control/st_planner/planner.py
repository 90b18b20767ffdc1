"""`StPlanner`, the s-t speed planner of one scenario (package docstring):
its grids and force limits, the QP's data about the DP profile (`smooth`),
the nominal's re-timing, keeping a recent plan, and the replan (`plan`)
tying the occupancy, the DP, the QP and the fallbacks together.

Units: m, s, kg, N.
"""

from __future__ import annotations

import math
import time

import numpy as np

from pfs_drake.control.st_planner.cruise import CruisePlans, _Retiming
from pfs_drake.control.st_planner.dips import capped_band, filled_plan
from pfs_drake.control.st_planner.dp import _DynamicProgram
from pfs_drake.control.st_planner.dp_loops import _DpLoops
from pfs_drake.control.st_planner.limits import ForceLimits
from pfs_drake.control.st_planner.occupancy import _StOccupancy, keep_penalty
from pfs_drake.control.st_planner.params import (
    _BLOCKED,
    _CLEAR,
    _DOOMED_CLEAR,
    _DOOMED_CONTACT,
    _DOOMED_HALF,
    _KEEP_AGE,
    _KEEP_DS,
    _KEEP_DV,
    _LOOKAHEAD,
    _REACH,
    _SOFT,
    NONE,
    PASS,
    PLAN_BRAKE,
    PLAN_DP,
    PLAN_FAILSAFE,
    PLAN_NOMINAL,
    PLAN_QP,
    StPlannerParams,
)
from pfs_drake.control.st_planner.profile import Plan, evaluate_profile
from pfs_drake.control.st_planner.qp import PiecewiseJerkQp
from pfs_drake.control.st_planner.reach import held_guard
from pfs_drake.control.st_planner.returns import ReturnSets
from pfs_drake.control.st_planner.settle import (
    measured,
    stops_at_wall,
    wall_cell,
    young,
)
from pfs_drake.control.st_planner.sticky import (
    failsafe_profile,
    fallback_sides,
    first_side_decisions,
    hold_penalty,
    must_pass,
    nearest_occupied_ahead,
    shifted_profile,
    standstill,
    stitch_agrees,
)
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.offline.band import VelocityBand
from pfs_drake.prediction.calibration import OccupancyPredictor
from pfs_drake.prediction.occupancy import pose_footprints


class StPlanner(_StOccupancy, _DynamicProgram, _DpLoops, _Retiming):
    """The s-t planner of one scenario (see the module docstring).

    Args:
        path, robot: the path and the robot.
        band: the velocity band whose v_max(s) bounds the plans.
        optimal: the time-optimal `NominalPlan` (terminal cost: time to go).
        nominal: the nominal `NominalPlan` (the reference progress s_n(t)).
        obstacle_footprints: one `ConvexPolygon` per obstacle (body frame).
        params: `StPlannerParams`.
        clearance: required distance [m] when params.clearance is None.
        limits: "actuator" or "friction" (the force limits on u), or a
            prepared `ForceLimits` on this planner's grid.
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        band: VelocityBand,
        optimal,
        nominal,
        obstacle_footprints: list[ConvexPolygon],
        params: StPlannerParams,
        clearance: float = 0.05,
        limits="actuator",
    ):
        self.path, self.robot, self.band = path, robot, band
        if params.dip_budget > 0:
            # The reference re-timed and tracked: the dips filled (the
            # nominal's arrival time stays the target), and the band capped
            # at its held speeds there for the planner's own profiles.
            filled = filled_plan(optimal, params.dip_budget, params.dip_margin)
            band = capped_band(band, optimal, filled)
            self.band, optimal = band, filled
        self.optimal, self.nominal = optimal, nominal
        self.params = params
        # `retime: cruise` (issue 23): a nominal with slack is ridden at a
        # capped speed instead of uniformly slowed (`cruise.CruisePlans`).
        self.cruise = (
            CruisePlans(optimal, params.final_braking)
            if params.retime == "cruise"
            else None
        )
        self.clearance = float(
            params.clearance if params.clearance is not None else clearance
        )
        self.s_f = float(path.length)
        n_s = max(int(math.ceil(self.s_f / params.ds)) + 1, 3)
        self.s_grid = np.linspace(0.0, self.s_f, n_s)
        self._ds = self.s_grid[1]
        v_top = float(np.max(band.v_max))
        n_v = max(int(math.ceil(v_top / params.dv)) + 2, 3)
        self.v_grid = np.arange(n_v) * params.dv
        self.v_top = v_top
        self.M, self.a_coef, self.gz = path_coefficients(path, robot, self.s_grid)
        self.v_max_grid = band.v_max_at(self.s_grid)
        if isinstance(limits, ForceLimits):
            self.limits = limits
        elif limits == "actuator":
            self.limits = ForceLimits.actuator(robot, self.s_grid, self.v_grid)
        elif limits == "friction":
            self.limits = ForceLimits.friction(path, robot, self.s_grid, self.v_grid)
        else:
            raise ValueError(f"limits must be 'actuator' or 'friction', got {limits!r}")
        x, y, theta = path.pose_2d(self.s_grid)
        self.robot_grid = pose_footprints(robot.footprint_polygon, x, y, theta)
        self.obstacles = list(obstacle_footprints)
        # Each footprint's enclosing disc about its body origin [m] (the
        # `PosedFootprints.radius` of the occupancy), for the broad phase.
        self._obstacle_radii = np.array(
            [np.sqrt((p.vertices**2).sum(axis=1)).max() for p in self.obstacles]
        )
        self._blocks = None
        # The narrow phase's footprint constants (`_narrow_constants`).
        self._narrow_consts = None
        self._sub = None
        # `row_extents`' memo while a replan runs (None between replans).
        self._extents = None
        # The predicted set of each obstacle (poses and inflation).
        self.prediction = OccupancyPredictor(params)
        self.returns = ReturnSets()
        self.N = params.num_intervals
        self.tau = np.arange(self.N + 1) * params.dt_plan
        self._build_dp()
        # The QP's knots are the DP's layers (every dp_substeps * dt_plan),
        # its constraints hold at every dt_plan knot (where s, v, a are
        # linear in the knot values): half the variables of a QP with a knot
        # per dt_plan, the same constraints.
        # (made_at, union occupancy) of the last DP run (`_kept`).
        self._memo = None
        self.qp = PiecewiseJerkQp(
            self.N // params.dp_substeps, self.dp_dt, params, params.dp_substeps
        )

    # ------------------------------------------------------------------ QP
    def smooth(self, s_dp, v_dp, lo, hi, s0, v0, a0):
        """The QP about the DP profile; returns (ok, s, v, a, result name)."""
        ds = 1e-3
        s_bar = np.clip(s_dp, 0.0, self.s_f)
        vm = self.band.v_max_at(s_bar)
        vm_plus = self.band.v_max_at(np.clip(s_bar + ds, 0.0, self.s_f))
        vm_minus = self.band.v_max_at(np.clip(s_bar - ds, 0.0, self.s_f))
        span = np.clip(s_bar + ds, 0.0, self.s_f) - np.clip(s_bar - ds, 0.0, self.s_f)
        slope = np.clip((vm_plus - vm_minus) / np.maximum(span, 1e-9), -20.0, 20.0)
        c = vm - slope * s_bar
        M = np.interp(s_bar, self.s_grid, self.M)
        acoef = np.interp(s_bar, self.s_grid, self.a_coef)
        gz = np.interp(s_bar, self.s_grid, self.gz)
        v_bar = np.maximum(v_dp, 0.0)
        lim_lo, lim_hi = self.limits.at_array(s_bar, v_bar)
        f_lo = np.where(np.isfinite(lim_lo), lim_lo, -self.robot.U2)
        f_hi = np.where(np.isfinite(lim_hi), lim_hi, -self.robot.U2)
        f_hi = np.maximum(f_hi, f_lo)
        # u ~ M a + acoef (2 v_bar v - v_bar^2) + gz about the DP profile.
        cv = 2.0 * acoef * v_bar
        rlo = f_lo - gz + acoef * v_bar**2
        rhi = f_hi - gz + acoef * v_bar**2
        a_box = (
            -self.robot.U2 / float(np.min(self.M)) * 2.0,
            self.robot.U1 / float(np.min(self.M)) * 2.0,
        )
        a0 = float(
            np.clip(
                a0, rlo[0] / M[0] - cv[0] * v0 / M[0], rhi[0] / M[0] - cv[0] * v0 / M[0]
            )
        )
        sub = self.params.dp_substeps
        return self.qp.solve(
            s_bar[::sub],
            v_dp[::sub],
            lo,
            hi,
            self.v_top,
            a_box,
            (s0, v0, a0),
            (slope, c),
            (cv, M, rlo, rhi),
        )

    # ---------------------------------------------------------------- plan
    def _lookahead(self, estimates, covariances, s0):
        """The look-ahead's occupancy (`_LOOKAHEAD` after the horizon) for
        the DP's terminal cost: the inflated union, or with
        `lookahead_levels: graded` the (union, price) of each level: the
        inflated set, the set with half its inflation, the clearance and
        the contact sets."""
        times = self.tau[-1] + _LOOKAHEAD
        # Only the unions over the obstacles (`occupancy_graded`'s unions).
        if self.params.lookahead_levels != "graded":
            return self.occupancy_graded(
                estimates, covariances, times, s0, (1.0,), unions=True
            )[0]
        # The half ring from the same pass (`occupancy_graded`: the masks of
        # a second call with inflation_scale=0.5).
        soft, hard, contact, (half,) = self.occupancy_graded(
            estimates, covariances, times, s0, (1.0, 0.5), unions=True
        )
        levels = (soft, half, hard, contact)
        prices = (_SOFT, _DOOMED_HALF, _DOOMED_CLEAR, _DOOMED_CONTACT)
        return list(zip(levels, prices))

    def _kept(self, t, s0, v0, previous, union, hard, contact):
        """The previous QP/DP plan shifted to t if it may be kept (see
        `plan`), as (status, s, v, a, jerk_form, cost); else None."""
        if previous is None:
            return None
        t_p, status, s_p, v_p, a_p, jerk_form, cost, made_at = previous
        if status not in (PLAN_QP, PLAN_DP) or not np.isfinite(cost):
            return None
        dt = self.params.dt_plan
        m = int(round((t - t_p) / dt))
        if t - made_at > _KEEP_AGE + 1e-9:
            return None
        # Only while no predicted cell was freed since the plan was made:
        # then it is still (up to the horizon's new end) the best plan, while
        # a plan made with a wider occupancy (larger inflation before the
        # obstacle came closer) would keep the robot waiting for nothing
        # (measured: T/T* 1.13 -> 1.20 on a crossing when kept regardless).
        memo = self._memo
        if memo is None or abs(memo[0] - made_at) > 1e-9:
            return None
        # Cells freed next to still occupied ones (the estimate's jitter,
        # +-1 cell) do not count.
        age = int(round((t - made_at) / self.params.dt_plan))
        near = union[: self.N + 1 - age].copy()
        near[:, 1:] |= union[: self.N + 1 - age, :-1]
        near[:, :-1] |= union[: self.N + 1 - age, 1:]
        if np.any(memo[1][age:] & ~near):
            return None
        if m < 1 or abs(t - t_p - m * dt) > 1e-6 or m > self.N // 2:
            return None
        s_p, v_p, a_p = (np.asarray(x, float) for x in (s_p, v_p, a_p))
        if abs(s_p[m] - s0) > _KEEP_DS or abs(v_p[m] - v0) > _KEEP_DV:
            return None
        # Shifted by m knots (the replans fall on the knots), the tail
        # continued at the last speed (replaced by a new plan before use).
        s, v, a = shifted_profile(s_p, v_p, a_p, m, dt, self.s_f)
        # A plan that had to cross the inflation ring is checked against the
        # hard occupancy, as it was made.
        avoid = union
        if cost >= 0.5 * _CLEAR:
            avoid = contact
        elif cost >= 0.5 * _SOFT:
            avoid = hard
        if self.profile_blocked(avoid[: self.N + 1 - m], s[: self.N + 1 - m]):
            return None
        return status, s, v, a, bool(jerk_form), float(cost), float(made_at)

    def _stitched(self, t, s0, v0, previous, new, avoid, occs):
        """The tracked plan's remainder in place of the new plan `new` (s, v,
        a) if it is to be kept (`stitch_da`, see `StPlannerParams`), as
        (status, s, v, a, jerk_form, made_at); else None. `avoid`: the
        occupancy the new plan's corridor kept out of."""
        p = self.params
        if p.stitch_da <= 0 or previous is None:
            return None
        t_p, status, s_p, v_p, a_p, jerk_form, _, made_at = previous
        if status not in (PLAN_QP, PLAN_DP) or not math.isfinite(made_at):
            return None
        dt = p.dt_plan
        m = int(round((t - t_p) / dt))
        # The tracked part stays within the plan's own knots (its tail
        # continued at the last speed is never reached while kept).
        if m < 1 or abs(t - t_p - m * dt) > 1e-6 or t - made_at > 0.5 * p.horizon:
            return None
        s, v, a = shifted_profile(s_p, v_p, a_p, m, dt, self.s_f)
        tol_s = p.stitch_ds if p.stitch_ds > 0 else _KEEP_DS
        tol_v = p.stitch_dv if p.stitch_dv > 0 else _KEEP_DV
        if abs(s[0] - s0) > tol_s or abs(v[0] - v0) > tol_v:
            return None
        if not stitch_agrees(new[2], a, p.dp_substeps, p.stitch_da):
            return None
        if self.profile_blocked(avoid, s):
            return None
        if np.any(self.decisions(occs, s) != self.decisions(occs, new[0])):
            return None
        return status, s, v, a, bool(jerk_form), float(made_at)

    def _keep_penalty(self, occs, previous) -> np.ndarray | None:
        """Per knot and cell, w_keep for being on the other side of an obstacle
        than the previous replan decided (decision hysteresis)."""
        w = self.params.w_keep
        if previous is None or w == 0:
            return None
        return keep_penalty(
            [self.row_extents(occ) for occ, dec in zip(occs, previous) if dec != NONE],
            [dec for dec in previous if dec != NONE],
            w,
            self.N + 1,
            len(self.s_grid),
        )

    # ------------------------------------------------------------ sticky
    def decisions(self, occupancies, s_prof, committed=None) -> np.ndarray:
        """Per obstacle PASS / YIELD / NONE for a profile at the knots, by
        `decision_rule` (majority: `_StOccupancy.decisions`; first:
        `sticky.first_side_decisions` with `side_clearance` cells and the
        `committed` sides, per obstacle or None)."""
        if self.params.decision_rule != "first":
            return super().decisions(occupancies, s_prof)
        return first_side_decisions(
            occupancies,
            s_prof,
            self.s_grid,
            self.row_extents,
            lambda occ, s: int(super(StPlanner, self).decisions([occ], s)[0]),
            clearance=self.params.side_clearance * self._ds,
            committed=committed,
            keep_crossed=self.params.crossed_sides == "committed",
        )

    def _level(self, s_prof, union, hard, contact) -> int:
        """0: clear of the inflated occupancy, 1: of the hard one, 2: of the
        contact one, 3: in contact."""
        for level, occ in enumerate((union, hard, contact)):
            if not self.profile_blocked(occ, s_prof):
                return level
        return 3

    def _holds(self, t, s0, v0, occs, committed, winner, timers) -> np.ndarray:
        """Per obstacle whether its committed side is held against the
        replan's free choice `winner`: its timer still runs
        (`SideTimers.hold`), or it is passed and stopping before its
        occupancy is no longer possible (`must_pass`)."""
        held = timers.hold(t, committed, winner)
        if self.params.commit_pass:
            a_lo, _ = self._state_accel_range(s0, v0)
            for j, (occ, c, w) in enumerate(zip(occs, committed, winner)):
                if c == PASS and w != PASS and w != NONE and not held[j]:
                    s_occ = nearest_occupied_ahead(occ, self.s_grid, s0)
                    held[j] = must_pass(s0, v0, -a_lo, s_occ)
        return held

    def _failsafe_of(self, s, v, a, union, hard):
        """The fail-safe of a plan (`sticky.failsafe_profile`): clear of the
        inflated occupancy if a branch is, else of the hard one."""
        r = max(int(round(self.params.replan_period / self.params.dt_plan)), 1)
        # Branches every r knots, at least every N / 16 (a few ms per replan).
        step = max(r, self.N // 16)
        for occ in (union, hard):
            fs = failsafe_profile(
                s, v, a, self.brake_profile, occ, self.profile_blocked, step
            )
            if fs is not None:
                return fs
        return None

    def _failsafe_now(self, t, s0, v0, failsafe, hard, contact):
        """The last plan's fail-safe (t_f [s], s, v, a) at the knots from t,
        if it still fits: the robot within the stitching tolerances (or the
        keep tolerances) of it and clear of the hard occupancy, or, when
        plain braking would touch the contact occupancy, clear of that."""
        t_f, s_f, v_f, a_f = failsafe
        if not (0.0 <= t - t_f <= self.tau[-1]):
            return None
        prof = [
            evaluate_profile(self.tau, s_f, v_f, a_f, False, t - t_f + h)
            for h in self.tau
        ]
        s, v, a = (np.array(c) for c in zip(*prof))
        p = self.params
        tol_s = p.stitch_ds if p.stitch_ds > 0 else _KEEP_DS
        tol_v = p.stitch_dv if p.stitch_dv > 0 else _KEEP_DV
        if abs(s[0] - s0) > tol_s or abs(v[0] - v0) > tol_v:
            return None
        if not self.profile_blocked(hard, s):
            return s, v, a
        s_b, _, _ = self.brake_profile(s0, v0)
        if self.profile_blocked(contact, s_b) and not self.profile_blocked(contact, s):
            return s, v, a
        return None

    def plan(
        self,
        t: float,
        s0: float,
        v0: float,
        a0: float,
        estimates,
        covariances,
        retiming=None,
        keep_occupancy: bool = False,
        previous_decisions=None,
        resuming: bool = False,
        previous=None,
        timers=None,
        failsafe=None,
        updates=None,
    ) -> Plan:
        """Replan at time t [s] from (s0 [m], v0 [m/s], a0 [m/s^2]).

        estimates / covariances: per obstacle the estimator's 8-vector and
        8x8 covariance (None for an unknown obstacle). retiming: the
        reference (t0, sigma0, k[, cap]) (`retiming_from`; None: the nominal plan).
        previous_decisions: the last replan's decisions, kept unless the
        other side is better by more than `w_keep` per second on it.
        resuming: the robot follows a plan and `retiming` starts at its
            position: the nominal is resumed only once the speeds agree
            within `resume_speed_tol` (before that the DP plans towards it),
            so that the tracking law does not start with a speed step.
        previous: the plan being tracked, (t0 [s], status, s, v, a,
            jerk_form, cost [s], made_at [s]) with the profile at its N+1
            knots from t0, or None. A QP or DP plan made at most `_KEEP_AGE`
            ago is kept
            (shifted to t, status and cost unchanged, qp_result "kept")
            when the nominal cannot be resumed, the robot is within
            (`_KEEP_DS`, `_KEEP_DV`) of it and it still clears the new
            occupancy: the DP and the QP then run every `_KEEP_AGE` instead
            of every replan while the predictions agree, the occupancy
            check still every replan.
        timers: the obstacles' `sticky.SideTimers` (updated in place), with
            previous_decisions the committed sides: a free choice of the
            other side is held (the nominal not resumed, a kept plan not
            kept, the DP re-run with `w_hold` on the other side) until it
            has won for its delay, and a passed obstacle is kept passed once
            stopping before it is impossible (`commit_pass`). None: no
            timers (a switch at once, as with zero delays).
        failsafe: the last plan's fail-safe (t0 [s], s, v, a) or None: when
            the DP finds no collision-free profile, it is used (status
            `failsafe`) where it still fits (`_failsafe_now`) instead of
            maximum braking.
        updates: per obstacle the estimator's update count
            (`EstimatorStatus.updates`, None where unknown), or None: what
            `unmeasured_velocity: confirm` and, with `settle_factor`, the
            stop at the wall read (`settle`).
        """
        if retiming is None:
            retiming = self.initial_retiming()
        # The profiles never reverse: a robot rolling back (the tracking law's
        # overshoot) is planned from rest.
        v0 = max(float(v0), 0.0)
        p = self.params
        start = time.perf_counter()
        timings = {}
        self._extents = {}
        self.prediction.observe(t, estimates, covariances)
        self.prediction.set_updates(updates)
        # The hard and contact levels serve only as unions (`occupancy_graded`).
        occs, hard, contact, _ = self.occupancy_graded(
            estimates, covariances, None, s0, (1.0,), unions=("hard", "contact")
        )
        timings["occupancy"] = (time.perf_counter() - start) * 1e3
        n_s = len(self.s_grid)
        union = np.zeros((self.N + 1, n_s), dtype=bool)
        for occ in occs:
            union |= occ
        # Young tracks: keep able to stop short of what they may sweep.
        is_young = young(covariances, p.settle_threshold)
        wall = wall_cell(occs, is_young, self.s_grid, s0)
        stop_at = None
        if wall is not None:
            union[:, wall:] = True
            hard[:, wall:] = True
            # The walls of the young tracks whose velocity is measured hold.
            counts = updates if p.settle_factor > 0 else None
            held = is_young & measured(covariances, p.stop_sigma_v, counts)
            stop = wall_cell(occs, held, self.s_grid, s0) if held.any() else None
            stop_at = None if stop is None else float(self.s_grid[stop])
        # The reachability guard (priced _REACH below) while braking keeps
        # out of it, and the "may return" set of stopping tracks: both
        # held as the clearance (`reach`, `returns`).
        reach = held_guard(self, estimates, covariances, s0, v0)
        back = self.returns.mask(self, estimates, covariances, s0)
        for extra in (reach, back):
            if extra is not None:
                union |= extra
                hard |= extra
        s_ref, v_ref, a_ref = self.reference(t, retiming)
        nan = np.full(self.N + 1, np.nan)
        sticky = timers is not None and previous_decisions is not None
        committed = (
            np.asarray(previous_decisions, int)
            if previous_decisions is not None
            else None
        )
        holds = np.zeros(len(occs), dtype=bool)

        def finish(status, s, v, a, jerk_form, cost, lo, hi, qp_result="", made_at=t):
            if stop_at is not None and status not in (PLAN_BRAKE, PLAN_FAILSAFE):
                s_b, v_b, a_b = self.brake_profile(s0, v0)
                if stops_at_wall(s, s_b, stop_at):
                    status, s, v, a, jerk_form = PLAN_BRAKE, s_b, v_b, a_b, False
                    lo, hi, qp_result, made_at = nan, nan, "", t
            decisions = self.decisions(occs, s, committed)
            if status in (PLAN_BRAKE, PLAN_FAILSAFE) and p.brake_sides == "committed":
                decisions = fallback_sides(decisions, committed)
            fs = None
            if p.failsafe:
                if status in (PLAN_FAILSAFE, PLAN_BRAKE):
                    fs = (s, v, a) if not self.profile_blocked(hard, s) else None
                else:
                    fs = self._failsafe_of(s, v, a, union, hard)
            if sticky:
                timers.settle(committed, decisions)
            self._extents = None
            return Plan(
                status=status,
                t0=t,
                tau=self.tau,
                s=s,
                v=v,
                a=a,
                jerk_form=jerk_form,
                decisions=decisions,
                cost=cost,
                solve_ms=(time.perf_counter() - start) * 1e3,
                corridor_lo=lo,
                corridor_hi=hi,
                occupied=union if keep_occupancy else None,
                qp_result=qp_result,
                timings=timings,
                made_at=made_at,
                failsafe=fs,
                held=(holds & (decisions == committed)) if sticky else None,
            )

        close = not resuming or abs(v0 - v_ref[0]) <= p.resume_speed_tol
        # Holds decided before the DP: the nominal is clear but takes the
        # other side of an obstacle whose switch waits (then the DP plans
        # with the hold at once, and the nominal is resumed only if the
        # held plan leaves the clear occupancy level).
        pre = None
        nominal_clear = close and not self.profile_blocked(union, s_ref)
        if nominal_clear:
            if sticky:
                d_nom = self.decisions(occs, s_ref, committed)
                pre = self._holds(t, s0, v0, occs, committed, d_nom, timers)
            if pre is None or not np.any(pre):
                # Nothing planned: cost 0 (a defined value for the log;
                # status 0 says the reference is the nominal).
                return finish(PLAN_NOMINAL, s_ref, v_ref, a_ref, False, 0.0, nan, nan)
        kept = self._kept(t, s0, v0, previous, union, hard, contact)
        if kept is not None and sticky and pre is None:
            d_kept = self.decisions(occs, kept[1], committed)
            if np.any(self._holds(t, s0, v0, occs, committed, d_kept, timers)):
                kept = None
        if kept is not None:
            status, s_k, v_k, a_k, jerk_k, cost_k, made_at = kept
            return finish(
                status, s_k, v_k, a_k, jerk_k, cost_k, nan, nan, "kept", made_at
            )
        sub = p.dp_substeps
        t1 = time.perf_counter()
        later = self._lookahead(estimates, covariances, s0)
        timings["lookahead"] = (time.perf_counter() - t1) * 1e3
        t1 = time.perf_counter()
        cell_cost = _SOFT * union
        cell_cost[hard] = _CLEAR
        if reach is not None:
            cell_cost[reach] = _REACH
        cell_cost[contact] = _BLOCKED
        keep = self._keep_penalty(occs, previous_decisions)
        if pre is not None:
            holds = pre
            pen = hold_penalty(occs, committed, holds, p.w_hold, self.row_extents, n_s)
            keep = pen if keep is None else keep + pen
        W = self.dp_backward(
            cell_cost, s_ref[::sub], keep, s_min=s0, later=later, v0=v0
        )
        t2 = time.perf_counter()
        s_l, v_l, a_l, cost = self.dp_forward(W, s0, v0, a0)
        t3 = time.perf_counter()
        timings["dp_backward"] = (t2 - t1) * 1e3
        timings["dp_forward"] = (t3 - t2) * 1e3
        s_dp, v_dp, a_dp = self._fine_profile(s_l, v_l, a_l)
        if pre is not None and self._level(s_dp, union, hard, contact) > 0:
            # Holding costs clearance the nominal has: resume it.
            holds = np.zeros(len(occs), dtype=bool)
            return finish(PLAN_NOMINAL, s_ref, v_ref, a_ref, False, 0.0, nan, nan)
        if sticky and pre is None:
            d_free = self.decisions(occs, s_dp, committed)
            holds = self._holds(t, s0, v0, occs, committed, d_free, timers)
            pen = hold_penalty(occs, committed, holds, p.w_hold, self.row_extents, n_s)
            if pen is not None:
                # The DP again with the other side of the held obstacles
                # priced: its plan replaces the free one unless it runs
                # into a worse occupancy level (a side is a preference,
                # the occupancy is not).
                total = pen if keep is None else keep + pen
                W = self.dp_backward(
                    cell_cost, s_ref[::sub], total, s_min=s0, later=later, v0=v0
                )
                held = self.dp_forward(W, s0, v0, a0)
                fine = self._fine_profile(*held[:3])
                if self._level(fine[0], union, hard, contact) <= self._level(
                    s_dp, union, hard, contact
                ):
                    cost = held[3]
                    s_dp, v_dp, a_dp = fine
                else:
                    holds = np.zeros(len(occs), dtype=bool)
                timings["dp_hold"] = (time.perf_counter() - t3) * 1e3
        if cost >= 0.5 * _BLOCKED or self.profile_blocked(contact, s_dp):
            if p.failsafe and failsafe is not None:
                fs = self._failsafe_now(t, s0, v0, failsafe, hard, contact)
                if fs is not None:
                    return finish(PLAN_FAILSAFE, *fs, False, cost, nan, nan)
            s_b, v_b, a_b = self.brake_profile(s0, v0)
            return finish(PLAN_BRAKE, s_b, v_b, a_b, False, cost, nan, nan)
        # No profile clears the inflation: keep the corridor out of the hard
        # occupancy only (the DP crossed as few inflated cells as it could).
        avoid = union
        if self.profile_blocked(avoid, s_dp):
            avoid = hard if not self.profile_blocked(hard, s_dp) else contact
        self._memo = (t, union)
        lo, hi = self.corridor(avoid, s_dp)
        t4 = time.perf_counter()
        ok, s_q, v_q, a_q, name = self.smooth(s_dp, v_dp, lo, hi, s0, v0, a0)
        timings["qp"] = (time.perf_counter() - t4) * 1e3
        status, prof = (
            (PLAN_QP, (s_q, v_q, a_q)) if ok else (PLAN_DP, (s_dp, v_dp, a_dp))
        )
        rest = standstill(
            prof[0],
            s0,
            v0,
            p.depart_distance,
            self.brake_profile,
            lambda s: self.profile_blocked(union, s),
        )
        if rest is not None:
            return finish(status, *rest, False, cost, lo, hi, name)
        kept = self._stitched(t, s0, v0, previous, prof, avoid, occs)
        if kept is not None:
            status, s_k, v_k, a_k, jerk_k, made_at = kept
            return finish(
                status, s_k, v_k, a_k, jerk_k, cost, lo, hi, "stitched", made_at
            )
        return finish(status, *prof, ok, cost, lo, hi, name)
