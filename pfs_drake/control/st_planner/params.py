"""The s-t planner's parameters (`StPlannerParams`, checked on construction),
its status and decision codes, and the cost and keep constants the DP, the QP
and the replan share (see the package docstring, steps 3-5).

Units: m, s, kg, N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfs_drake.config import StPlannerConfig
from pfs_drake.declarations import default_of
from pfs_drake.estimator_config import MOTION_MODELS, EstimatorConfig
from pfs_drake.prediction.calibration import SCORE_SOURCES, WARMUPS

PLAN_NOMINAL, PLAN_QP, PLAN_DP, PLAN_BRAKE, PLAN_FAILSAFE = 0, 1, 2, 3, 4
PLAN_STATUS_NAMES = {
    PLAN_NOMINAL: "nominal",
    PLAN_QP: "qp",
    PLAN_DP: "dp",
    PLAN_BRAKE: "brake",
    PLAN_FAILSAFE: "failsafe",
}
PASS, YIELD, NONE = 1, -1, 0

# A blocked (occupied) cell costs this much [s-equivalent]: far above any
# real cost (horizon 8 s, deviations of metres), so any profile that avoids
# every occupied cell beats any that does not.
_BLOCKED = 1.0e8
# A transition touching a cell closer than the clearance (but not in contact)
# costs this much: above any number of inflation-ring transitions (at most
# 2 per layer x 40 layers x _SOFT), far below _BLOCKED, so without a profile
# keeping the clearance the DP still avoids contact (on head-on obstacles
# grazing the path the clearance could not be kept; braking then stopped
# the robot where the obstacle came through, 0.37 m deep: measured).
_CLEAR = 1.0e5
# Beyond the horizon the occupancy is checked at these times for the DP's
# terminal states [s after the horizon]: a state at the horizon's end from
# which braking, coasting and accelerating all run into it costs _SOFT
# (`StPlanner.doomed_states`). Without it an obstacle slow enough to reach
# the robot's waiting spot after the horizon (a head-on one at 0.5 m/s) was
# met at rest (measured). The first version priced only slow states (below
# 2 dv) in cells occupied later: a robot still moving at the horizon's end
# into a head-on obstacle's future sweep was free, and stopped inside it
# when the horizon showed the obstacle (5 head-on collisions of the shipped
# campaign with perfect sensing, all avoided with the escape check).
# Every 0.2 s (the DP's layers): an obstacle grazing the path occupies a
# cell for a few tenths of a second only; sampled every 0.4 s the look-ahead
# missed such passes and three head-on scenarios of a subset collided again.
_LOOKAHEAD = np.arange(1, 41) * 0.2
# A QP/DP plan is kept for at most _KEEP_AGE [s] while it clears the new
# occupancy and the robot is within _KEEP_DS [m] and _KEEP_DV [m/s] of it
# (`StPlanner.plan`'s `previous`).
_KEEP_AGE = 0.5
_KEEP_DS = 0.05
_KEEP_DV = 0.1
# A transition touching a cell occupied only through the inflation (closer
# than clearance + k_sigma sigma(t), not closer than the clearance to the
# predicted footprint) costs this much: above any real cost, far below
# _BLOCKED, so the DP leaves the inflation ring only when no profile avoids
# it, and then for as few transitions as it can, instead of braking where
# the obstacle will be (measured on head-on crossings).
_SOFT = 1.0e3
# The hold penalty over a whole horizon stays below a quarter of _SOFT
# [s-equivalent]: keeping a side never outweighs keeping out of the
# inflation ring, and a held plan's cost keeps below the 0.5 _SOFT that
# marks a plan that crossed the ring (`StPlanner._kept`).
_HOLD_MAX = 0.25 * _SOFT
# The QP's solution may leave its bounds by the solver's tolerance (OSQP
# eps 1e-6, polished); beyond this [m, m/s, m/s^2] it is rejected.
_QP_CHECK_TOL = 1e-3
# `lookahead_levels: graded`: the price [s-equivalent] of a terminal state
# doomed in the look-ahead's set with half the inflation (ten doomed
# inflation rings: a robot that can no longer stop short of the inflated
# set's lower end, which moves by metres between replans on a grazing line,
# stops short of the half ring's; measured, docs/results/st_planner_robust.md),
# in its clearance occupancy (above any number of inflation-ring
# transitions, as _CLEAR) and in its contact occupancy (above any number of
# clearance transitions, at most 2 per layer x 40 layers x _CLEAR = 8e6, and
# below 0.5 _BLOCKED, which would make the replan brake: the look-ahead is a
# prediction 8-16 s out, not a blocked cell).
_DOOMED_HALF = 10.0 * _SOFT
_DOOMED_CLEAR = _CLEAR
_DOOMED_CONTACT = 1.0e7
# A transition touching a cell of the reachability guard (`st_planner.reach`:
# within a_max t^2 / 2 of a predicted footprint, t <= reach_horizon) costs
# this much: ten clearance transitions, so the DP gives up the clearance
# before the guard; and the guard's own transitions (at most 2 per 0.2 s
# layer up to reach_horizon) plus every clearance one (2 per layer over the
# horizon, 8e6 for 8 s) stay below the 0.5 _BLOCKED that makes a replan
# brake (checked in `StPlannerParams`: reach_horizon up to 4.2 s with the
# default 8 s horizon).
_REACH = 1.0e6


@dataclass(frozen=True)
class StPlannerParams:
    """Options of the s-t speed planner (see the module docstring).

    Attributes:
        horizon: prediction and planning horizon [s].
        dt_plan: time step of the occupancy and the QP knots [s].
        replan_period: replanning period of the controller [s].
        ds: arc-length step of the occupancy / DP grid [m].
        dv: speed step of the DP grid [m/s].
        dp_substeps: DP layers every dp_substeps * dt_plan [-] (occupancy is
            still checked at every dt_plan in between).
        num_accelerations: accelerations tried per DP state (odd, >= 3).
        clearance: required distance [m]; None: the scenario's
            safety_distance.
        k_sigma: inflation per standard deviation of the predicted position [-].
        inflation_max: cap on the inflation [m].
        occupancy: "inflated" (k_sigma sigma(t) capped at inflation_max) or
            "calibrated" (the radius per horizon calibrated on-line,
            `pfs_drake.prediction.calibration.ConformalRadius`).
        occupancy_alpha: calibrated: the miscoverage target [-].
        occupancy_acceleration: calibrated: the acceleration bound [m/s^2]
            of the radius before a horizon has residuals.
        occupancy_scores: calibrated: "estimate" (the later estimate) or
            "measurement" (the later measurement) scores a prediction.
        occupancy_warmup: calibrated: "bound" (the bounded-acceleration
            radius before a step has scores), "pooled" (at least the
            calibrated radii of the shorter steps) or "scaled" (also the
            largest of a step's few scores and the longest calibrated
            step's radius grown in proportion to the horizon).
        prediction_model: the estimator's motion model (the scenario's
            `estimator.model`).
        prediction: "estimator" (the poses predicted with
            `prediction_model`) or "constant_velocity" (p + v t of the
            estimate, its acceleration left out).
        acceleration_bound: the obstacles' acceleration bound a_max
            [m/s^2]: the predicted set's radius grows by a_max t^2 / 2.
        w_time: weight of the time not yet arrived [-].
        w_nominal: weight of |s - s_ref(t)| [1/m].
        w_acc: weight of a^2 [s^4/m^2].
        w_jerk: weight of the jerk^2 in the DP's forward pass [s^6/m^2].
        w_keep: decision hysteresis: cost rate [1/s] of being on the other
            side of an obstacle than the last replan decided.
        resume_speed_tol: how close [m/s] the robot's speed must be to the
            re-timed nominal's before the nominal is resumed.
        qp_w_s, qp_w_v, qp_w_a, qp_w_jerk: QP weights of (s - s_dp)^2,
            (v - v_dp)^2, a^2 and jerk^2.
        qp_jerk_max: bound on the QP profile's |jerk| [m/s^3].
        final_braking: the controller's final braking arc decelerates at this
            fraction (0, 1] of the band's own deceleration into the goal [-]
            (`pfs_drake.control.st_controller.FinalArc`).
        final_speed_gain: the speed gain [1/s] along the final arc: the
            controller tracks it with K_v = final_speed_gain * M(s).
        qp_solver: "osqp" or "clarabel".
        yield_on_delay, pass_on_delay: a pass -> yield (yield -> pass) switch
            of an obstacle's side only after the other side has won on every
            replan for this long [s] (`sticky.SideTimers`).
        w_hold: cost rate [1/s] of the other side of an obstacle while its
            switch waits or passing it is committed.
        decision_rule: "majority" (pass when more of the obstacle's occupied
            knots lie behind the profile than ahead) or "first" (the side at
            its first occupied knot wholly on one side,
            `sticky.first_side_decisions`).
        commit_pass: keep passing once stopping before the obstacle's
            occupancy is impossible at the braking limit
            (`sticky.must_pass`).
        failsafe: keep a stop profile clear of the occupancy with every plan
            (`sticky.failsafe_profile`), used when the DP finds nothing.
        stitch_ds, stitch_dv: plan from the tracked profile's state when the
            robot is within these [m, m/s] of it (0: from the measured state).
        jerk_max: bound on the tracked reference's acceleration rate
            [m/s^3] (0: none; braking and the fail-safe exempt).
        drive_on_force: [N] after a braking input, the applied input turns
            to driving only once the law asks for at least this much; below
            it u = 0 (coasting; `sticky.drive_hysteresis`; 0: off).
        depart_distance: [m] a replan from rest whose plan travels less
            than this over the horizon brakes to rest instead, where that is
            clear of the occupancy (`sticky.standstill`; 0: off).
        occupancy_floor: calibrated: every radius at least k_sigma
            sigma(t), the model's propagated position spread.
        lookahead_levels: "inflated" (a terminal state doomed in the
            look-ahead's inflated occupancy costs _SOFT) or "graded" (also
            _DOOMED_HALF / _DOOMED_CLEAR / _DOOMED_CONTACT when doomed in
            its set with half the inflation / its clearance / its contact
            occupancy).
        velocity_cover: the inflated set's radius is min(k_sigma sigma_p,
            inflation_max) + k_sigma sigma_v t (+ k_sigma sigma_a t^2 / 2
            with the constant-acceleration prediction): it covers every
            state inside the estimate's k_sigma ellipses
            (`pfs_drake.prediction.covering`).
        settle_sigma_v: a track is young while its velocity sigma is above
            this [m/s]; the cells from the lowest one ahead that a young
            track's set touches count as clearance-occupied
            (`settle.wall_cell`; 0: no such rule).
        obstacle_speed_max: [m/s] with velocity_cover, a stated bound V on
            every obstacle's speed: the covering radius is at most r_p +
            |c(t) - p| + V t (`pfs_drake.prediction.covering`; 0: none).
        unmeasured_velocity: "cover" or "confirm": with velocity_cover, a
            track whose velocity sigma is at least `velocity_prior` (nothing
            of its velocity measured) gets the covering radius ("cover") or
            its position term only ("confirm").
        velocity_prior: [m/s] the estimator's `initial_velocity_sigma`
            (from the scenario's estimator section, not a planner setting).
        stitch_da: [m/s^2] a replan's QP/DP plan whose acceleration over its
            first segment (the first dp_substeps knots) is within this of
            the tracked plan's is replaced by the tracked plan's remainder
            (its status, made_at and jerk form; qp_result "stitched") when
            the robot is on that remainder, it is at most half the horizon
            old, takes every obstacle's side the new plan takes and is clear
            of the occupancy level the new plan was made against
            (`StPlanner._stitched`; 0: off).
        dip_budget: [-] the planner re-times and tracks the time-optimal
            plan with its dips of v_max(s) filled (held at the dip's lowest
            speed, cheapest first) while they add at most this fraction of
            its final time (`dips.filled_plan`; 0: off, the time-optimal
            plan).
        side_memory: [s] an obstacle's committed side (the timers' and
            `w_keep`'s previous decision) is the last one it had (pass or
            yield) while that is at most this old, through replans whose
            decision for it is none (`StPlannerController`; 0: the last
            replan's decision, none included).
        dip_margin: [m/s] with `dip_budget`, a dip is held this far below
            its lowest speed (clear of the controller's near-edge
            saturation) and left at full thrust U1 (`dips.fill`).
        stop_sigma_v: a young track whose velocity sigma is below this
            [m/s] (its velocity measured, not the estimator's prior) holds
            the robot to its wall: a replan whose plan reaches the wall
            brakes at the limit instead, when braking stops short of it
            (`settle.stops_at_wall`; 0: off).
        settle_factor: [-] > 0: a track is young while its velocity sigma
            is above settle_factor x `settled_sigma_v` (instead of
            settle_sigma_v), and the stop's "velocity measured" is at least
            `settle.STOP_UPDATES` updates since the track's birth or
            re-initialization (instead of sigma_v below stop_sigma_v, which
            then only turns the stop on or off).
        settled_sigma_v: [m/s] the estimator's settled velocity sigma
            (`estimation.process_noise.steady_velocity_sigma`; from the
            scenario's sensor and estimator, not a planner setting; needed
            with settle_factor > 0).
        qp_w_a1: the smoothing QP's L1 weight on |a_k| per knot [s^2/m]
            (`PiecewiseJerkQp`; 0: off): a small acceleration whose gain in
            the quadratic terms is below it is exactly 0 (the plan coasts).
        arc_entry: "any" (the controller's final arc takes over any
            finishing reference slower than it at the robot) or "braking"
            (only a reference that is not accelerating, or is at the goal;
            `pfs_drake.control.st_controller.FinalArc.takes_over`).
        reach_acceleration: [m/s^2] the reachability guard's bound a_max on
            the obstacles' acceleration: at the knots t <= reach_horizon a
            cell whose robot footprint is closer than a_max t^2 / 2 to an
            obstacle's predicted footprint is a clearance cell priced
            `_REACH` (`reach.guard_mask`; 0: off).
        side_clearance: [cells] with decision_rule "first", a knot takes a
            side of an obstacle only where the profile clears its occupied
            cells by at least this many cells of ds; a profile with no such
            knot keeps the committed side, the majority side without one
            (`sticky.first_side_decisions`; 0: any clearance, the majority).
        occupancy_prior: calibrated: prior radii [m] of the horizon steps
            h = 1, 2, ... learned on other recordings, the least warm-up
            radius of a step without its own scores (a list is stored as a
            tuple; `OccupancyPredictor`).
        occupancy_prior_step: [s] the horizon step the prior's radii were
            learned on; must equal dt_plan when a prior is given.
        retime: "warp" (the re-timed nominal is the time-optimal plan slowed
            uniformly to arrive at the nominal's final time) or "cruise" (the
            time-optimal plan under the lowest speed cap that arrives by
            then; `pfs_drake.control.st_planner.cruise`).
        reach_horizon: [s] how far ahead the guard holds (> 0); it holds to
            `reach_held`: at most the horizon and the longest guard whose
            price cannot add up to a brake.
        return_set: a track that has moved and stops within the horizon (or
            is at rest) keeps its "may return" set, its footprint swept
            along its heading by u t +- a_m t^2 / 2, as a clearance level
            (`returns.ReturnSets`).
        reach_bound: "fixed" (the guard's a_max is reach_acceleration) or
            "estimate" (per track |a| + sigma_a of its estimate, at least
            reach_acceleration: the guard is then on).
        brake_sides: "committed" (a brake or fail-safe fallback plan keeps
            each obstacle's committed side; one without takes the braking
            profile's) or "profile" (every side read from the braking
            profile; `sticky.fallback_sides`).
        occupancy_envelope: calibrated: every step's radius at least each
            shorter calibrated step's times t_h / t_h' (`OccupancyPredictor`).
        crossed_sides: "committed" (decision_rule first: a profile with the
            set behind it at one sided knot and ahead at another keeps the
            committed side) or "first" (the first sided knot's side).
    """

    @property
    def guard_on(self) -> bool:
        """Whether the reachability guard runs (`reach`)."""
        return self.reach_acceleration > 0 or self.reach_bound == "estimate"

    horizon: float = default_of(StPlannerConfig, "horizon")
    dt_plan: float = default_of(StPlannerConfig, "dt_plan")
    replan_period: float = default_of(StPlannerConfig, "replan_period")
    ds: float = default_of(StPlannerConfig, "ds")
    dv: float = default_of(StPlannerConfig, "dv")
    dp_substeps: int = default_of(StPlannerConfig, "dp_substeps")
    num_accelerations: int = default_of(StPlannerConfig, "num_accelerations")
    clearance: float | None = None
    k_sigma: float = default_of(StPlannerConfig, "k_sigma")
    inflation_max: float = default_of(StPlannerConfig, "inflation_max")
    occupancy: str = default_of(StPlannerConfig, "occupancy")
    occupancy_alpha: float = default_of(StPlannerConfig, "occupancy_alpha")
    occupancy_acceleration: float = default_of(
        StPlannerConfig, "occupancy_acceleration"
    )
    occupancy_scores: str = default_of(StPlannerConfig, "occupancy_scores")
    occupancy_warmup: str = default_of(StPlannerConfig, "occupancy_warmup")
    prediction_model: str = default_of(EstimatorConfig, "model")
    prediction: str = default_of(StPlannerConfig, "prediction")
    acceleration_bound: float = default_of(StPlannerConfig, "acceleration_bound")
    w_time: float = default_of(StPlannerConfig, "w_time")
    w_nominal: float = default_of(StPlannerConfig, "w_nominal")
    w_acc: float = default_of(StPlannerConfig, "w_acc")
    w_jerk: float = default_of(StPlannerConfig, "w_jerk")
    w_keep: float = default_of(StPlannerConfig, "w_keep")
    resume_speed_tol: float = default_of(StPlannerConfig, "resume_speed_tol")
    qp_w_s: float = 1.0
    qp_w_v: float = 0.5
    qp_w_a: float = 0.05
    qp_w_jerk: float = 0.005
    qp_jerk_max: float = default_of(StPlannerConfig, "qp_jerk_max")
    qp_solver: str = default_of(StPlannerConfig, "qp_solver")
    final_braking: float = default_of(StPlannerConfig, "final_braking")
    final_speed_gain: float = default_of(StPlannerConfig, "final_speed_gain")
    yield_on_delay: float = default_of(StPlannerConfig, "yield_on_delay")
    pass_on_delay: float = default_of(StPlannerConfig, "pass_on_delay")
    w_hold: float = default_of(StPlannerConfig, "w_hold")
    decision_rule: str = default_of(StPlannerConfig, "decision_rule")
    commit_pass: bool = default_of(StPlannerConfig, "commit_pass")
    failsafe: bool = default_of(StPlannerConfig, "failsafe")
    stitch_ds: float = default_of(StPlannerConfig, "stitch_ds")
    stitch_dv: float = default_of(StPlannerConfig, "stitch_dv")
    jerk_max: float = default_of(StPlannerConfig, "jerk_max")
    drive_on_force: float = default_of(StPlannerConfig, "drive_on_force")
    depart_distance: float = default_of(StPlannerConfig, "depart_distance")
    occupancy_floor: bool = default_of(StPlannerConfig, "occupancy_floor")
    lookahead_levels: str = default_of(StPlannerConfig, "lookahead_levels")
    velocity_cover: bool = default_of(StPlannerConfig, "velocity_cover")
    settle_sigma_v: float = default_of(StPlannerConfig, "settle_sigma_v")
    obstacle_speed_max: float = default_of(StPlannerConfig, "obstacle_speed_max")
    unmeasured_velocity: str = default_of(StPlannerConfig, "unmeasured_velocity")
    velocity_prior: float = default_of(EstimatorConfig, "initial_velocity_sigma")
    stitch_da: float = default_of(StPlannerConfig, "stitch_da")
    dip_budget: float = default_of(StPlannerConfig, "dip_budget")
    side_memory: float = default_of(StPlannerConfig, "side_memory")
    dip_margin: float = default_of(StPlannerConfig, "dip_margin")
    stop_sigma_v: float = default_of(StPlannerConfig, "stop_sigma_v")
    settle_factor: float = default_of(StPlannerConfig, "settle_factor")
    settled_sigma_v: float = 0.0
    qp_w_a1: float = default_of(StPlannerConfig, "qp_w_a1")
    arc_entry: str = default_of(StPlannerConfig, "arc_entry")
    reach_acceleration: float = default_of(StPlannerConfig, "reach_acceleration")
    reach_horizon: float = default_of(StPlannerConfig, "reach_horizon")
    side_clearance: float = default_of(StPlannerConfig, "side_clearance")
    occupancy_prior: tuple = ()
    retime: str = default_of(StPlannerConfig, "retime")
    occupancy_prior_step: float = default_of(StPlannerConfig, "occupancy_prior_step")
    return_set: bool = default_of(StPlannerConfig, "return_set")
    reach_bound: str = default_of(StPlannerConfig, "reach_bound")
    brake_sides: str = default_of(StPlannerConfig, "brake_sides")
    occupancy_envelope: bool = default_of(StPlannerConfig, "occupancy_envelope")
    crossed_sides: str = default_of(StPlannerConfig, "crossed_sides")

    @property
    def reach_held(self) -> float:
        """[s] How far ahead the reachability guard holds: reach_horizon, at
        most the horizon and the longest guard whose price cannot add up to
        a brake's 0.5 _BLOCKED with the clearance's (two transitions per DP
        layer at most): 3.8 s with a 12 s horizon, 1.7 s with 0.1 s layers,
        so the default 4 s loads on every planner (non-positive: none)."""
        layer = self.dt_plan * self.dp_substeps
        clear = 2 * (self.horizon / layer) * _CLEAR
        longest = (0.5 * _BLOCKED - clear) / (2 * _REACH) * layer
        return min(self.reach_horizon, self.horizon, longest)

    @property
    def settle_threshold(self) -> float:
        """The velocity sigma [m/s] above which a track is young:
        settle_factor x settled_sigma_v, or settle_sigma_v (0: no rule)."""
        if self.settle_factor > 0:
            return self.settle_factor * self.settled_sigma_v
        return self.settle_sigma_v

    def __post_init__(self):
        try:
            prior = np.asarray(self.occupancy_prior, float).reshape(-1)
        except (TypeError, ValueError):
            prior = np.array([np.nan])
        if not np.all(np.isfinite(prior) & (prior >= 0)):
            raise ValueError(
                "st_planner.occupancy_prior must be finite radii >= 0 [m], "
                f"got {self.occupancy_prior!r}"
            )
        # The prior's step h is at h occupancy_prior_step: a planner of
        # another dt_plan would read its radii at the wrong horizons.
        if len(prior) and not abs(self.occupancy_prior_step - self.dt_plan) <= 1e-9:
            raise ValueError(
                f"st_planner.occupancy_prior was learned on steps of "
                f"occupancy_prior_step = {self.occupancy_prior_step} s, but "
                f"dt_plan is {self.dt_plan} s: learn it at this dt_plan "
                f"(analysis/coverage.py --write-prior) or set the step it has"
            )
        # Hashable and immutable as the other fields (a config gives a list).
        object.__setattr__(self, "occupancy_prior", tuple(float(r) for r in prior))
        for name in (
            "horizon",
            "dt_plan",
            "replan_period",
            "ds",
            "dv",
            "inflation_max",
            "w_time",
            "resume_speed_tol",
            "qp_jerk_max",
            "final_speed_gain",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"st_planner.{name} must be positive, got {value}")
        for name in (
            "k_sigma",
            "w_nominal",
            "w_acc",
            "w_jerk",
            "w_keep",
            "qp_w_s",
            "qp_w_v",
            "qp_w_a",
            "qp_w_jerk",
            "yield_on_delay",
            "pass_on_delay",
            "w_hold",
            "stitch_ds",
            "stitch_dv",
            "jerk_max",
            "acceleration_bound",
            "drive_on_force",
            "depart_distance",
            "settle_sigma_v",
            "obstacle_speed_max",
            "stitch_da",
            "dip_budget",
            "side_memory",
            "dip_margin",
            "stop_sigma_v",
            "settle_factor",
            "settled_sigma_v",
            "qp_w_a1",
            "reach_acceleration",
            "side_clearance",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"st_planner.{name} must be >= 0, got {value}")
        if not (np.isfinite(self.velocity_prior) and self.velocity_prior > 0):
            raise ValueError(
                "estimator.initial_velocity_sigma must be positive, "
                f"got {self.velocity_prior}"
            )
        # Settings that would otherwise be dropped without a word: the
        # covering set's bounds act on the inflated set with velocity_cover.
        covering = self.occupancy == "inflated" and self.velocity_cover
        for name, active in (
            ("obstacle_speed_max", self.obstacle_speed_max > 0),
            ("unmeasured_velocity", self.unmeasured_velocity == "confirm"),
        ):
            if active and not covering:
                raise ValueError(
                    f"st_planner.{name} ({getattr(self, name)}) acts only on the "
                    f"covering set (occupancy: inflated with velocity_cover: true), "
                    f"got occupancy {self.occupancy!r}, velocity_cover "
                    f"{self.velocity_cover}"
                )
        # The stop holds young tracks (sigma_v above settle_sigma_v) whose
        # velocity is measured (below stop_sigma_v): an empty window, or one
        # that holds a newborn track at the estimator's prior, is a mistake
        # (settle_sigma_v 0 has no young tracks, so no stop either).
        if self.settle_factor > 0 and not self.settled_sigma_v > 0:
            raise ValueError(
                f"st_planner.settle_factor ({self.settle_factor}) needs the "
                "estimator's settled velocity sigma (settled_sigma_v > 0; "
                "build_st_planner_params computes it from the estimator)"
            )
        # With settle_factor the stop's window is the update count's.
        if self.stop_sigma_v > 0 and self.settle_sigma_v > 0 and not self.settle_factor:
            if not self.settle_sigma_v < self.stop_sigma_v < self.velocity_prior:
                raise ValueError(
                    f"st_planner.stop_sigma_v ({self.stop_sigma_v} m/s) must lie "
                    f"between settle_sigma_v ({self.settle_sigma_v} m/s) and the "
                    f"estimator's initial_velocity_sigma ({self.velocity_prior} "
                    f"m/s), or be 0"
                )
        if self.crossed_sides not in ("committed", "first"):
            raise ValueError(
                "st_planner.crossed_sides must be 'committed' or 'first', "
                f"got {self.crossed_sides!r}"
            )
        if self.brake_sides not in ("committed", "profile"):
            raise ValueError(
                "st_planner.brake_sides must be 'committed' or 'profile', "
                f"got {self.brake_sides!r}"
            )
        if self.reach_bound not in ("fixed", "estimate"):
            raise ValueError(
                "st_planner.reach_bound must be 'fixed' or 'estimate', "
                f"got {self.reach_bound!r}"
            )
        if self.guard_on and not (self.reach_horizon > 0 and self.reach_held > 0):
            raise ValueError(
                f"st_planner.reach_horizon ({self.reach_horizon} s) must be "
                f"positive, and the planner's horizon ({self.horizon} s) short "
                f"enough in DP layers ({self.dt_plan * self.dp_substeps} s) that "
                f"the guard's price stays below a brake's with the guard on "
                f"(longest guard here: {self.reach_held:.2f} s); or turn the "
                f"guard off (reach_bound: fixed, reach_acceleration: 0)"
            )
        if not (np.isfinite(self.final_braking) and 0 < self.final_braking <= 1):
            raise ValueError(
                f"st_planner.final_braking must be in (0, 1], got {self.final_braking}"
            )
        if self.clearance is not None and not (
            np.isfinite(self.clearance) and self.clearance >= 0
        ):
            raise ValueError(f"st_planner.clearance must be >= 0, got {self.clearance}")
        n = self.horizon / self.dt_plan
        if abs(n - round(n)) > 1e-9 or round(n) < 2:
            raise ValueError(
                f"st_planner.horizon ({self.horizon} s) must be a multiple (>= 2) of "
                f"dt_plan ({self.dt_plan} s)"
            )
        if (
            isinstance(self.dp_substeps, bool)
            or int(self.dp_substeps) != self.dp_substeps
            or self.dp_substeps < 1
            or round(n) % int(self.dp_substeps)
        ):
            raise ValueError(
                f"st_planner.dp_substeps must be a positive integer dividing "
                f"horizon / dt_plan = {round(n)}, got {self.dp_substeps}"
            )
        k = self.num_accelerations
        if isinstance(k, bool) or int(k) != k or k < 3 or k % 2 == 0:
            raise ValueError(
                f"st_planner.num_accelerations must be an odd integer >= 3, got {k}"
            )
        if self.w_hold * self.horizon > _HOLD_MAX:
            raise ValueError(
                f"st_planner.w_hold x horizon must be <= {_HOLD_MAX:g} "
                f"(a quarter of the inflation ring's cost), got "
                f"{self.w_hold} x {self.horizon}"
            )
        if self.occupancy not in ("inflated", "calibrated"):
            raise ValueError(
                "st_planner.occupancy must be 'inflated' or 'calibrated', "
                f"got {self.occupancy!r}"
            )
        for name, choices in (
            ("occupancy_scores", SCORE_SOURCES),
            ("occupancy_warmup", WARMUPS),
        ):
            if getattr(self, name) not in choices:
                raise ValueError(
                    f"st_planner.{name} must be one of {choices}, "
                    f"got {getattr(self, name)!r}"
                )
        if not (np.isfinite(self.occupancy_alpha) and 0 < self.occupancy_alpha < 1):
            raise ValueError(
                "st_planner.occupancy_alpha must be in (0, 1), "
                f"got {self.occupancy_alpha}"
            )
        if not (
            np.isfinite(self.occupancy_acceleration)
            and self.occupancy_acceleration >= 0
        ):
            raise ValueError(
                "st_planner.occupancy_acceleration must be >= 0, "
                f"got {self.occupancy_acceleration}"
            )
        for name, choices in (
            ("decision_rule", ("majority", "first")),
            ("arc_entry", ("any", "braking")),
            ("unmeasured_velocity", ("cover", "confirm")),
            ("lookahead_levels", ("inflated", "graded")),
            ("prediction", ("estimator", "constant_velocity")),
            ("retime", ("warp", "cruise")),
        ):
            value = getattr(self, name)
            if value not in choices:
                raise ValueError(
                    f"st_planner.{name} must be '{choices[0]}' or "
                    f"'{choices[1]}', got {value!r}"
                )
        if self.prediction_model not in MOTION_MODELS:
            raise ValueError(
                f"estimator.model must be one of {MOTION_MODELS}, "
                f"got {self.prediction_model!r}"
            )
        # The covering radius acts on the inflated set only (the calibrated
        # set learns its radius), and is derived for straight-line
        # extrapolations only.
        if (
            self.velocity_cover
            and self.occupancy == "inflated"
            and self.planner_model not in ("constant_velocity", "constant_acceleration")
        ):
            raise ValueError(
                "st_planner.velocity_cover covers straight-line extrapolations "
                "(prediction constant_velocity, or estimator with estimator.model "
                f"constant_acceleration), got the model {self.planner_model!r}; "
                "set st_planner.velocity_cover: false for the capped inflated set, "
                "or st_planner.occupancy: calibrated"
            )
        if self.qp_solver not in ("osqp", "clarabel"):
            raise ValueError(
                "st_planner.qp_solver must be 'osqp' or 'clarabel', "
                f"got {self.qp_solver!r}"
            )

    @property
    def planner_model(self) -> str:
        """The motion model the planner's prediction extrapolates with."""
        if self.prediction == "constant_velocity":
            return "constant_velocity"
        return self.prediction_model

    @property
    def num_intervals(self) -> int:
        """Number of dt_plan intervals over the horizon."""
        return int(round(self.horizon / self.dt_plan))
