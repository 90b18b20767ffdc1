"""`StPlannerController`: the s-t speed planner in the PFS diagram (issue 12).

A discrete LeafSystem with the controllers' common ports
(`pfs_drake.control.ports.ControllerPorts`, as `PfsController`: inputs `state`,
`nominal`, `obstacles`; outputs `u_cmd`, `mode`, `lyapunov`,
`sampled_state`, `time_shift`) plus, per obstacle j, the estimator's
`obstacle_{j}_estimate` (8), `obstacle_{j}_covariance` (64) and
`obstacle_{j}_status` (`EstimatorStatus`) inputs, which `MakePfsDiagram` connects when a
controller declares them (and, with the calibrated occupancy scored against
measurements, the sensor's `obstacle_{j}_measurement` (5)).

Every control tick it tracks a reference with the tracking law (57)
(whose `M vdot_n` term is the reference's acceleration as feed-forward):

* the nominal plan re-timed, s_n(t - tau), while the last replan found it
  clear of every predicted occupancy (status `nominal`; mode 0);
* otherwise the last replan's profile (QP, DP or braking; mode 1).

The reference's final segment is a braking arc (`FinalArc`): once the
tracked reference is finishing (at or above the arc v_arc(s) = sqrt(2 a_b
(s_f - s)) at its own position, or within half a DP cell of the goal) and
slower than the arc at the robot's position (it would hold the robot back:
a robot tracking a reference that brakes harder than a_b keeps it), the
law tracks the arc at the robot's position instead, s_ref = s, v_ref =
v_arc(s), vdot_ref = v dv_arc/ds = -a_b v / v_arc (the arc's deceleration on
it), with the speed gain K_v = `final_speed_gain` M(s). Without it the
law's spring (K_p, K_v with the path's mass M) finished
the approach: a reference that had reached s_f pulled a lagging robot in at
omega = sqrt(K_p / M), damping K_v / (2 sqrt(K_p M)) (0.41 rad/s and 0.41
with the defaults and M = 60 kg), and a time-optimal reference braking ahead
of the robot fed its deceleration M vdot_n forward where the robot still was
far from the goal, which stopped it short and rolled it back (issue 24;
docs/controllers.md). With `arc_entry: braking` (the default) the arc does
not take over a reference that is still accelerating (away from the goal):
a time-optimal nominal on its way up to its own braking point crosses the
arc with the robot just behind it, and the arc took over for a tick or two
there, braking the robot before the nominal's full thrust came back (two
sign changes of u; docs/results/st_planner_sticky.md). Every command is
then bounded below by the input that
brings v to 0 in one period (`baselines.braking_input`, the profiles' own
v >= 0): at rest below the goal the robot holds instead of reversing.

It replans every `replan_period` and at every alarm onset (an obstacle's
F_a of the alarm classifier rising to 1). When a plan ends because the
re-timed nominal is clear again, tau is re-set to `t - t_nom(s)` (the plan
resumes from where the robot is, as `resume: retime` does for PFS).

Sticky decisions (issue 23; `pfs_drake.control.st_planner.sticky`): the
state also holds each obstacle's side timer (challenger, since [s]) and the
last plan's fail-safe stop profile, both passed to every replan; a replan
starts from the tracked reference's state when the robot is within
(`stitch_ds`, `stitch_dv`) of it (stitching), its acceleration the last
applied one; and the tracked profile's acceleration moves at most
`jerk_max` x period per tick (not on braking, the fail-safe, the final arc
or the nominal plan). With `drive_on_force` > 0, after a braking input
the applied u turns to driving only once the law asks for at least that
force, and is 0 (coasting) below it (`sticky.drive_hysteresis`; braking is
never delayed; not on the final arc).

Extra outputs: `plan_info` [status, cost (s), solve time (ms), replan time
(s), decision per obstacle] and `plan` [t0, status, s, v, a, corridor lo,
corridor hi at the N+1 knots] for logs and the s-t figure.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector

from pfs_drake.control.baselines import braking_input
from pfs_drake.control.laws import PfsGains, tracking_law
from pfs_drake.control.ports import ControllerPorts, ControllerState, NominalInput
from pfs_drake.control.st_planner import (
    PLAN_BRAKE,
    PLAN_FAILSAFE,
    PLAN_NOMINAL,
    SideTimers,
    StPlanner,
    evaluate_profile,
)
from pfs_drake.control.st_planner.sticky import (
    drive_hysteresis,
    jerk_limited,
    stitched_start,
)
from pfs_drake.estimation.bank import MEASUREMENT_SIZE
from pfs_drake.estimation.estimator import EstimatorStatus, ObstacleEstimate
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.prediction.classifier import ALARM_SIZE

_CTRL = len(ControllerState.get_fields())
# Where the ControllerState keeps the tracked reference's acceleration (the
# last applied one, for the jerk limit).
_A_REF = ControllerState.get_fields().index("vdot_n")
_EST = len(ObstacleEstimate.get_fields())
_STATUS = len(EstimatorStatus.get_fields())
_UPDATES = EstimatorStatus.get_fields().index("updates")
_MEASUREMENT = MEASUREMENT_SIZE  # the sensor's [x, y, yaw, valid, stamp]
# Bookkeeping after the ControllerState: last replan time [s], previous
# alarm flag, plan start time [s], jerk-form flag, the nominal's re-timing
# (t0 [s], sigma0 [s], k [-]), whether it was re-timed, and when the tracked
# plan's DP and QP ran [s] (a kept plan keeps it).
_BOOK = 9
# Speeds [m/s] this close to the final arc are on it (the plans' speeds and
# the arc's square root differ by ~1e-14 m/s where a plan brakes along it).
_ON_ARC = 1e-9


class FinalArc:
    """The final braking arc to the goal of a band's path.

    v_arc(s) = sqrt(v_end^2 + 2 a_b (s_f - s)) [m/s] with a_b = `fraction`
    times the band's own deceleration into the goal, read off its last
    interval, (v_max(s_{n-1})^2 - v_max(s_f)^2) / (2 (s_f - s_{n-1}))
    [m/s^2] (the band ends on the braking arc the actuators allow: U2 / M on
    flat ground), and v_end = v_max(s_f). With fraction < 1 the arc lies
    inside the band near the goal. A band that does not fall into the goal
    has no arc (`a_b` 0: `finishing` is always False).

    Args:
        band: the `VelocityBand`.
        fraction: (0, 1], `st_planner.final_braking`.
        near: a reference within this distance of s_f [m] is at the goal
            (the DP's profiles stop up to half a speed cell's travel short).
        entry: "any" or "braking" (`st_planner.arc_entry`: the arc takes
            over only a reference that is not accelerating, or is at the
            goal; see `takes_over`).
    """

    def __init__(self, band, fraction: float, near: float, entry: str = "any"):
        s, sigma = np.asarray(band.s, float), np.asarray(band.v_max, float) ** 2
        self.s_f = float(s[-1])
        a_band = (sigma[-2] - sigma[-1]) / (2.0 * (s[-1] - s[-2]))
        self.a_band = float(a_band)
        self.a_b = float(fraction * a_band) if a_band > 0 else 0.0
        self.sigma_end = float(sigma[-1])
        self.near = float(near)
        if entry not in ("any", "braking"):
            raise ValueError(
                f"st_planner.arc_entry must be 'any' or 'braking', got {entry!r}"
            )
        self.entry = entry

    def speed(self, s: float) -> float:
        """v_arc(s) [m/s] (v_end beyond the goal)."""
        return math.sqrt(self.sigma_end + 2.0 * self.a_b * max(self.s_f - s, 0.0))

    def finishing(self, s_r: float, v_r: float) -> bool:
        """Whether a reference at (s_r [m], v_r [m/s]) is finishing: at or
        above the arc (braking at a_b from it cannot stop before s_f), or
        at the goal."""
        if self.a_b <= 0.0:
            return False
        # A reference on the arc up to rounding is on it: the capped plans of
        # `retime: cruise` brake into the goal along the arc itself, and a
        # strict test flipped between the arc and the plan every few ticks
        # (+-33 N: four sign changes of u in the last 0.2 s, measured).
        return s_r >= self.s_f - self.near or v_r >= self.speed(s_r) - _ON_ARC

    def takes_over(self, s: float, s_r: float, v_r: float, a_r: float = 0.0) -> bool:
        """Whether the robot at s [m] tracks the arc instead of the reference
        (s_r [m], v_r [m/s], a_r [m/s^2]): the reference is finishing and
        slower than the arc at the robot's position, and, with entry
        "braking", it is not accelerating (a_r <= 0) or is at the goal. A
        robot tracking a reference that brakes harder than a_b keeps it
        (with the arc regardless, 9 of the shipped campaign's 25 near misses
        arrived 1.3-3.8 % later). An accelerating reference crossing the arc
        with the robot just behind it is slower than the arc at the robot
        for a tick or two only, and the arc's braking there is undone at
        once (entry "any": two sign changes of u)."""
        if self.entry == "braking" and a_r > 0.0 and s_r < self.s_f - self.near:
            return False
        return self.finishing(s_r, v_r) and self.speed(s) > v_r

    def reference(self, s: float, v: float) -> tuple[float, float, float]:
        """(s_ref [m], v_ref [m/s], vdot_ref [m/s^2]) of the arc for the
        robot at (s, v): the arc at the robot's position and its rate along
        the motion, v dv_arc/ds = -a_b v / v_arc, capped at -a_b above the
        arc (the speed error's gain K_v does the rest) and 0 at rest, so a
        robot below the arc is driven up to it rather than braked."""
        v_ref = self.speed(s)
        if s >= self.s_f or v_ref <= 0.0:
            return min(s, self.s_f), v_ref, 0.0
        return s, v_ref, -self.a_b * min(1.0, max(v, 0.0) / v_ref)


class StPlannerController(ControllerPorts):
    """The s-t planner controller; see the module docstring.

    Args:
        planner: a `StPlanner` for the scenario.
        gains: `PfsGains` (K_p, K_v of the tracking law (57)).
        num_obstacles: number of obstacles (the planner's footprints).
        period: control period [s].
    """

    def __init__(
        self, planner: StPlanner, gains: PfsGains, num_obstacles: int, period: float
    ):
        super().__init__()
        if not np.isfinite(period) or period <= 0:
            raise ValueError(f"controller.period must be positive, got {period}")
        if num_obstacles != len(planner.obstacles):
            raise ValueError(
                f"num_obstacles ({num_obstacles}) differs from the planner's "
                f"{len(planner.obstacles)} obstacle footprints"
            )
        self.planner, self.gains = planner, gains
        self._path, self._robot = planner.path, planner.robot
        self._nominal_plan = planner.nominal
        self.num_obstacles, self.period = num_obstacles, period
        self.replan_period = planner.params.replan_period
        self._final_speed_gain = planner.params.final_speed_gain
        self.final_arc = FinalArc(
            planner.band,
            planner.params.final_braking,
            0.5 * planner.params.ds,
            planner.params.arc_entry,
        )
        n_k = planner.N + 1
        self._n_k = n_k
        self._info_size = 4 + num_obstacles
        self.DeclareControllerInputPorts(num_obstacles)
        self._estimates, self._covariances, self._statuses = [], [], []
        for j in range(num_obstacles):
            self._estimates.append(
                self.DeclareVectorInputPort(f"obstacle_{j}_estimate", _EST)
            )
            self._covariances.append(
                self.DeclareVectorInputPort(f"obstacle_{j}_covariance", _EST * _EST)
            )
            self._statuses.append(
                self.DeclareVectorInputPort(f"obstacle_{j}_status", _STATUS)
            )
        # The calibrated occupancy scored against measurements reads the
        # sensors' [x, y, yaw, valid, stamp] (`OccupancyPredictor.measure`).
        p = planner.params
        measured = p.occupancy == "calibrated" and p.occupancy_scores == "measurement"
        self._measurements = [
            self.DeclareVectorInputPort(f"obstacle_{j}_measurement", _MEASUREMENT)
            for j in range(num_obstacles if measured else 0)
        ]
        # Layout: ControllerState | alarm rows | bookkeeping | plan_info |
        # s | v | a | lo | hi | the side timers' challenger and since [s]
        # per obstacle | the fail-safe's t0 [s] (NaN: none) | its s | v | a |
        # the drive hysteresis' braking flag | per obstacle the last side it
        # had (pass / yield; 0 none) and when [s] (`side_memory`) | the
        # re-timing's speed cap [m/s] (`retime: cruise`; inf: none).
        self._o_rows = _CTRL
        self._o_book = _CTRL + ALARM_SIZE * num_obstacles
        self._o_info = self._o_book + _BOOK
        self._o_prof = self._o_info + self._info_size
        self._o_timers = self._o_prof + 5 * n_k
        self._o_fs = self._o_timers + 2 * num_obstacles
        self._o_braking = self._o_fs + 1 + 3 * n_k
        self._o_memory = self._o_braking + 1
        self._o_cap = self._o_memory + 2 * num_obstacles
        size = self._o_cap + 1
        initial = np.zeros(size)
        initial[self._o_timers + num_obstacles : self._o_fs + 1] = np.nan
        initial[self._o_memory + num_obstacles : self._o_cap] = np.nan
        initial[self._o_book] = -np.inf  # never replanned
        self._set_retiming(initial, planner.initial_retiming())
        if planner.params.dip_budget > 0 or np.isfinite(initial[self._o_cap]):
            # The planner's reference (the filled plan, or the capped one of
            # `retime: cruise`) from the start, not the nominal input the
            # other controllers track.
            initial[self._o_book + 7] = 1.0
        initial[self._o_info] = PLAN_NOMINAL
        initial[self._o_info + 1 : self._o_info + 4] = np.nan
        self._xd = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        self.DeclareForcedDiscreteUpdateEvent(self.Update)
        self.DeclareControllerOutputPorts()
        tickets = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "tick",
            _CTRL + ALARM_SIZE * num_obstacles,
            self.CalcTick,
            prerequisites_of_calc=tickets,
        )
        self.DeclareVectorOutputPort(
            "plan_info",
            self._info_size,
            self.CalcPlanInfo,
            prerequisites_of_calc=tickets,
        )
        self.DeclareVectorOutputPort(
            "plan", 2 + 5 * n_k, self.CalcPlan, prerequisites_of_calc=tickets
        )

    # ----------------------------------------------------------- outputs
    def CalcTick(self, context, output: BasicVector):
        x = context.get_discrete_state(self._xd).get_value()
        output.SetFromVector(x[: self._o_book])

    def CalcPlanInfo(self, context, output: BasicVector):
        x = context.get_discrete_state(self._xd).get_value()
        output.SetFromVector(x[self._o_info : self._o_info + self._info_size])

    def CalcPlan(self, context, output: BasicVector):
        x = context.get_discrete_state(self._xd).get_value()
        t0 = x[self._o_book + 2]
        status = x[self._o_info]
        profile = x[self._o_prof : self._o_timers]
        output.SetFromVector(np.concatenate([[t0, status], profile]))

    # ------------------------------------------------------------ update
    def _retiming(self, x) -> tuple[float, ...]:
        """The stored re-timing (t0, sigma0, k, cap) of the nominal."""
        ob = self._o_book
        return (*(float(c) for c in x[ob + 4 : ob + 7]), float(x[self._o_cap]))

    def _set_retiming(self, x, retiming) -> None:
        """Store a re-timing (t0, sigma0, k[, cap]) in the state x."""
        ob = self._o_book
        x[ob + 4 : ob + 7] = retiming[:3]
        x[self._o_cap] = retiming[3] if len(retiming) > 3 else np.inf

    def _profile(self, x):
        n = self._n_k
        o = self._o_prof
        return x[o : o + n], x[o + n : o + 2 * n], x[o + 2 * n : o + 3 * n]

    def _reference(self, x, t, nominal_in):
        """(s_ref, v_ref, a_ref) being tracked at t under the state x."""
        status = x[self._o_info]
        ob = self._o_book
        if status == PLAN_NOMINAL:
            if x[ob + 7] < 0.5:
                return tuple(float(c) for c in nominal_in)
            s, v, a = self.planner.reference_at(self._retiming(x), t)
            return float(s), float(v), float(a)
        s, v, a = self._profile(x)
        return evaluate_profile(
            self.planner.tau,
            s,
            v,
            a,
            bool(x[self._o_book + 3] > 0.5),
            t - x[self._o_book + 2],
        )

    def _committed(self, x, t: float) -> np.ndarray:
        """Per obstacle the side committed to at t [s]: the last replan's
        decision, or, where that is none, the last side the obstacle had if
        it is at most `side_memory` old."""
        n = self.num_obstacles
        last = x[self._o_info + 4 : self._o_info + 4 + n].astype(int)
        memory = self.planner.params.side_memory
        if memory <= 0:
            return last
        o_m = self._o_memory
        side, since = x[o_m : o_m + n], x[o_m + n : o_m + 2 * n]
        # 1e-9 s: replan times are sums of periods (rounding).
        recent = (last == 0) & np.isfinite(since) & (t - since <= memory + 1e-9)
        return np.where(recent, side, last).astype(int)

    def compute(
        self, t: float, state, nominal, obstacles, estimates, previous
    ) -> np.ndarray:
        """The new discrete state for inputs at time t [s] and the previous
        state vector (see the class for the layout). `estimates`: a callable
        returning per obstacle (estimate 8-vector, covariance 64-vector,
        status), called only when a replan is due (the covariance's
        prediction is then computed once per replan, not at every tick)."""
        x = np.array(previous, dtype=float)
        s, v = float(state[0]), float(state[1])
        alarm = any(obstacles[6 * j] > 0.5 for j in range(self.num_obstacles))
        ob = self._o_book
        last_replan = x[ob]
        onset = alarm and x[ob + 1] < 0.5
        due = t - last_replan >= self.replan_period - 1e-9
        params = self.planner.params
        if due or onset:
            s_now, v_now, a_now = self._reference(x, t, nominal)
            if params.jerk_max > 0 and np.isfinite(x[_A_REF]):
                # The reference's applied acceleration (jerk-limited).
                a_now = float(x[_A_REF])
            # Stitching: from the tracked profile's state where the robot is.
            s_plan, v_plan, _ = stitched_start(
                s, v, s_now, v_now, params.stitch_ds, params.stitch_dv
            )
            was_nominal = x[self._o_info] == PLAN_NOMINAL
            retiming = (
                self._retiming(x) if was_nominal else self.planner.retiming_from(t, s)
            )
            ests, covs, counts = [], [], []
            for est, cov, status in estimates():
                known = status[0] > 0.5 and np.all(np.isfinite(cov))
                ests.append(np.asarray(est) if known else None)
                covs.append(np.asarray(cov) if known else None)
                # A status without the count (a hand-made one): unknown.
                counted = known and len(status) > _UPDATES
                counts.append(float(status[_UPDATES]) if counted else None)
            previous_decisions = self._committed(x, t)
            s_p, v_p, a_p = self._profile(x)
            previous = (
                x[ob + 2],
                int(x[self._o_info]),
                s_p,
                v_p,
                a_p,
                bool(x[ob + 3] > 0.5),
                x[self._o_info + 1],
                x[ob + 8],
            )
            n_obs, o_t, n = self.num_obstacles, self._o_timers, self._n_k
            timers = SideTimers(
                params.yield_on_delay,
                params.pass_on_delay,
                x[o_t : o_t + n_obs],
                x[o_t + n_obs : o_t + 2 * n_obs],
            )
            failsafe = None
            if params.failsafe and np.isfinite(x[self._o_fs]):
                f = self._o_fs + 1
                failsafe = (
                    x[self._o_fs],
                    x[f : f + n],
                    x[f + n : f + 2 * n],
                    x[f + 2 * n : f + 3 * n],
                )
            plan = self.planner.plan(
                t,
                s_plan,
                v_plan,
                a_now,
                ests,
                covs,
                retiming=retiming,
                previous_decisions=previous_decisions,
                resuming=not was_nominal,
                previous=previous,
                timers=timers,
                failsafe=failsafe,
                updates=counts,
            )
            o_m = self._o_memory
            seen = plan.decisions != 0
            x[o_m : o_m + n_obs][seen] = plan.decisions[seen]
            x[o_m + n_obs : o_m + 2 * n_obs][seen] = t
            x[o_t : o_t + n_obs] = timers.challenger
            x[o_t + n_obs : o_t + 2 * n_obs] = timers.since
            if plan.failsafe is None:
                x[self._o_fs : self._o_braking] = np.nan
            else:
                x[self._o_fs] = t
                x[self._o_fs + 1 : self._o_braking] = np.concatenate(plan.failsafe)
            if plan.status == PLAN_NOMINAL and not was_nominal:
                self._set_retiming(x, retiming)
                x[ob + 7] = 1.0
            x[ob] = t
            x[ob + 2] = t
            x[ob + 8] = plan.made_at
            x[ob + 3] = 1.0 if plan.jerk_form else 0.0
            oi = self._o_info
            x[oi : oi + 4] = [plan.status, plan.cost, plan.solve_ms, t]
            x[oi + 4 : oi + 4 + self.num_obstacles] = plan.decisions
            n = self._n_k
            o = self._o_prof
            x[o : o + n] = plan.s
            x[o + n : o + 2 * n] = plan.v
            x[o + 2 * n : o + 3 * n] = plan.a
            x[o + 3 * n : o + 4 * n] = plan.corridor_lo
            x[o + 4 * n : o + 5 * n] = plan.corridor_hi
        x[ob + 1] = 1.0 if alarm else 0.0
        s_r, v_r, a_r = self._reference(x, t, nominal)
        M, a, gz = (float(c) for c in path_coefficients(self._path, self._robot, s))
        gains = self.gains
        on_arc = self.final_arc.takes_over(s, s_r, v_r, a_r)
        if on_arc:
            s_r, v_r, a_r = self.final_arc.reference(s, v)
            gains = dataclasses.replace(gains, K_v=self._final_speed_gain * M)
        elif x[self._o_info] not in (PLAN_BRAKE, PLAN_FAILSAFE, PLAN_NOMINAL):
            # The jerk limit: the planner's own profile's acceleration (the
            # law's feed-forward) moves at most jerk_max x period per tick
            # from the last applied one, also on the tick a plan takes over.
            # Not on braking to a stop (an emergency), the final arc (its
            # own speed loop) or the nominal plan, tracked as the other
            # controllers track it: limited there too, the robot lagged the
            # time-optimal nominal's acceleration steps and the case study
            # arrived at 12.30 s instead of 12.11 s (measured).
            a_r = jerk_limited(float(x[_A_REF]), a_r, params.jerk_max, self.period)
        nom = NominalInput([s_r, v_r, a_r])
        law = tracking_law(M, a, gz, s, v, nom.s_n, nom.v_n, nom.vdot_n, gains)
        V, Vdot = float(law.V), float(law.Vdot)
        # Never reverse: at least the input that stops within the period.
        guard = braking_input(M, a, gz, v, self.period)
        u = max(float(law.u), guard)
        if params.drive_on_force > 0:
            # Not on the final arc: its speed loop brings the robot to the
            # goal (issue 24), and a robot below the arc coasting there
            # would arrive later.
            threshold = 0.0 if on_arc else params.drive_on_force
            u, braking = drive_hysteresis(
                u, bool(x[self._o_braking] > 0.5), threshold, floor=guard
            )
            x[self._o_braking] = 1.0 if braking else 0.0
        mode = 0.0 if x[self._o_info] == PLAN_NOMINAL else 1.0
        # tau: how far the tracked reference lags the nominal plan [s].
        s_ref = min(max(s_r, 0.0), self._path.length)
        tau = 0.0 if x[ob + 7] < 0.5 else t - float(self._nominal_plan.t_of_s(s_ref))
        x[:_CTRL] = [u, mode, V, Vdot, s, v, t, tau, s_r, v_r, a_r]
        x[self._o_rows : self._o_book] = np.asarray(obstacles, float)
        return x

    def Update(self, context, discrete_state):
        previous = context.get_discrete_state(self._xd).get_value()
        if self._measurements:
            zs = [port.Eval(context) for port in self._measurements]
            self.planner.prediction.measure(
                [
                    (z[0], z[1], z[4])
                    if z[3] > 0.5 and np.all(np.isfinite(z))
                    else None
                    for z in zs
                ]
            )

        def estimates():
            return [
                (e.Eval(context), c.Eval(context), st.Eval(context))
                for e, c, st in zip(self._estimates, self._covariances, self._statuses)
            ]

        x = self.compute(
            context.get_time(),
            self._state.Eval(context),
            self._nominal.Eval(context),
            self._obstacles.Eval(context) if self.num_obstacles else [],
            estimates,
            previous,
        )
        discrete_state.get_mutable_vector(self._xd).SetFromVector(x)
