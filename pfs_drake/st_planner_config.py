"""The `st_planner:` section of a scenario (`StPlannerConfig`), the s-t
speed planner's options: kept out of `pfs_drake.config` (which imports it)
so that neither module exceeds the package's size limit. The configuration
layer: imports the declarations only.

(No `from __future__ import annotations`: pydrake's typed YAML loader reads
the dataclass field types at run time.)
"""

from dataclasses import dataclass

from pfs_drake.declarations import Choice, Flag, Range, Size, setting


@dataclass
class StPlannerConfig:
    """The s-t speed planner (controller `st_planner`); see
    `pfs_drake.control.st_planner.StPlannerParams` for each option. The
    planner checks the combinations (horizon a multiple of dt_plan, odd
    num_accelerations)."""

    horizon: float = setting(
        8.0, Range("s", 0.0, 60.0, lo_open=True), "the planning horizon"
    )
    dt_plan: float = setting(0.1, Range("s", 0.01, 1.0), "the DP's layer duration")
    replan_period: float = setting(
        0.1, Range("s", 1e-3, 10.0), "the time between replans"
    )
    ds: float = setting(0.1, Range("m", 1e-3, 10.0), "the DP's arc-length cell")
    dv: float = setting(0.15, Range("m/s", 1e-3, 10.0), "the DP's speed cell")
    dp_substeps: int = setting(2, Range("", 1, 100), "collision checks per DP layer")
    num_accelerations: int = setting(
        7, Range("", 3, 101), "the DP's accelerations per layer (odd)"
    )
    clearance: float | None = setting(
        None,
        Range("m", 0.0, 100.0),
        "the clearance kept from the occupancy (null: controller.safety_distance)",
    )
    k_sigma: float = setting(
        2.0, Range("", 0.0, 100.0), "the occupancy's inflation in estimate sigmas"
    )
    inflation_max: float = setting(
        0.5, Range("m", 0.0, 100.0, lo_open=True), "the largest inflation"
    )
    occupancy: str = setting(
        "inflated",
        Choice(("inflated", "calibrated")),
        "the inflation: k_sigma sigmas capped at inflation_max, or calibrated "
        "on-line (adaptive conformal, docs/prediction.md)",
    )
    # The paper's constant-acceleration estimator differentiates noisy
    # positions twice: extrapolated over the 8 s horizon its acceleration
    # estimate moves the predicted line by metres (a median 1.7 m at 4 s on
    # the shipped campaign's head-on scenarios, against 0.15 m for p + v t:
    # docs/results/st_planner_robust.md), and the robot waits where the
    # obstacle comes through.
    prediction: str = setting(
        "constant_velocity",
        Choice(("estimator", "constant_velocity")),
        "the obstacles' motion the planner extrapolates: the estimator's "
        "model (estimator.model), or p + v t of the estimate, its acceleration "
        "estimate left out (an acceleration enters through acceleration_bound)",
    )
    acceleration_bound: float = setting(
        0.0,
        Range("m/s^2", 0.0, 100.0),
        "the obstacles' acceleration bound a_max: the predicted set grows by "
        "a_max t^2 / 2, which covers any acceleration up to it (0: none)",
    )
    occupancy_alpha: float = setting(
        0.05, Range("", 0.0, 0.5, lo_open=True), "calibrated: the miscoverage target"
    )
    occupancy_acceleration: float = setting(
        1.0,
        Range("m/s^2", 0.0, 100.0),
        "calibrated: the acceleration bound of the radius before calibration",
    )
    occupancy_scores: str = setting(
        "estimate",
        Choice(("estimate", "measurement")),
        "calibrated: score a prediction against the later estimate or the "
        "later measurement (docs/prediction.md)",
    )
    occupancy_warmup: str = setting(
        "bound",
        Choice(("bound", "pooled", "scaled")),
        "calibrated: before a horizon step has its own scores, the "
        "bounded-acceleration radius, or at least the calibrated radii of "
        "the shorter steps (pooled), or also at least the largest of its "
        "few scores and the longest calibrated step's radius grown in "
        "proportion to the horizon (scaled)",
    )
    w_time: float = setting(1.0, Range("", 0.0, 1e6, lo_open=True), "cost of time")
    w_nominal: float = setting(
        1.0, Range("1/m", 0.0, 1e6), "cost of leaving the nominal plan"
    )
    w_acc: float = setting(0.05, Range("s^3/m^2", 0.0, 1e6), "cost of acceleration")
    w_jerk: float = setting(0.002, Range("s^5/m^2", 0.0, 1e6), "cost of jerk")
    w_keep: float = setting(
        2.0, Range("1/s", 0.0, 1e6), "cost of changing the previous plan"
    )
    resume_speed_tol: float = setting(
        0.1,
        Range("m/s", 0.0, 10.0, lo_open=True),
        "the speed error below which the nominal plan is resumed",
    )
    qp_jerk_max: float = setting(
        30.0, Range("m/s^3", 0.0, 1e6, lo_open=True), "the QP's jerk bound"
    )
    # Below 1 so that the arc stays inside the band (whose v_max(s) ends on
    # the braking arc at the band's own deceleration into the goal) with a
    # margin; 0.8 takes sqrt(1 / 0.8) = 1.12 times the band's braking time.
    final_braking: float = setting(
        0.8,
        Range("", 0.0, 1.0, lo_open=True),
        "the final braking arc's deceleration, a fraction of the band's into the goal",
    )
    # The tracking law's own speed loop, K_v / M = 20 / 60 = 0.33 1/s with the
    # defaults, is slower than the arc: on its last 0.3 m (0.87 s at 0.8 m/s^2)
    # a speed error would decay by a quarter only, and the robot crept in
    # below the arc. 4 1/s: the error decays e-fold in 0.25 s; the step
    # k T = 0.04 of the 10 ms period keeps the discrete loop well damped.
    final_speed_gain: float = setting(
        4.0,
        Range("1/s", 0.0, 100.0, lo_open=True),
        "the speed gain along the final braking arc (per unit of the path's mass)",
    )
    qp_solver: str = setting(
        "clarabel", Choice(("clarabel", "osqp")), "the smoothing QP's solver"
    )
    # Sticky decisions (issue 23), Autoware's run_out module: a stop starts
    # after 0.3 s of predicted collision and is removed after 1.0 s without
    # one. Here: a replan's free choice of the other side of an obstacle than
    # the one committed to must win on every replan for this long before the
    # plan switches; meanwhile the DP is re-run with `w_hold` on the other
    # side (a preference: the side is still left at once when it is blocked).
    yield_on_delay: float = setting(
        0.3,
        Range("s", 0.0, 10.0),
        "a switch from passing an obstacle to yielding to it only after "
        "yielding has won for this long (0: at once)",
    )
    pass_on_delay: float = setting(
        1.0,
        Range("s", 0.0, 10.0),
        "a switch from yielding to an obstacle to passing it only after "
        "passing has won for this long (0: at once)",
    )
    # Above the time and deviation costs a side's choice turns on under
    # noise (a few s-equivalents), below the inflation ring's: the planner
    # checks w_hold x horizon <= 250 s-equivalents, a quarter of the ring's.
    w_hold: float = setting(
        20.0,
        Range("1/s", 0.0, 1e4),
        "cost rate of the other side of an obstacle while its switch waits "
        "for its delay (or passing is committed)",
    )
    # A robot waiting for a head-on obstacle has it ahead until it goes by
    # and behind after: the majority of the horizon's knots changes side with
    # the prediction's noise halfway through, and the logged decision flipped
    # pass <-> yield every 0.1-0.2 s while the plan stayed at rest (most of
    # the flips on the shipped campaign's head-on family: measured,
    # docs/results/st_planner_robust.md).
    decision_rule: str = setting(
        "first",
        Choice(("majority", "first")),
        "an obstacle's side of a profile: pass when more of its occupied knots "
        "lie behind the profile than ahead (majority), or the side at its first "
        "occupied knot wholly on one side (first)",
    )
    # Autoware's planners take no stop decision where stopping is no longer
    # possible at the stated deceleration.
    commit_pass: bool = setting(
        True,
        Flag(),
        "keep passing an obstacle once stopping before its occupancy is "
        "impossible at the braking limit",
    )
    # Fail-safe planning (SPOT): a verified emergency manoeuvre is kept.
    failsafe: bool = setting(
        True,
        Flag(),
        "every plan keeps a stop profile clear of the predicted occupancy; "
        "used instead of plain braking when the DP finds nothing",
    )
    # Apollo's trajectory stitcher plans from the previous trajectory's
    # point at the current time unless the vehicle has left it (there by
    # 0.5 m laterally / 2.5 m along, a car's scale; here a tenth of the
    # robot's 0.52 m length and two DP speed cells' worth).
    stitch_ds: float = setting(
        0.1,
        Range("m", 0.0, 10.0),
        "plan from the tracked profile's state when the robot is this close "
        "to it along the path (0: from the measured state)",
    )
    stitch_dv: float = setting(
        0.2,
        Range("m/s", 0.0, 10.0),
        "and this close in speed",
    )
    # The robot brakes at U2 / M = 1 m/s^2 and accelerates at up to 2.3
    # m/s^2: 10 m/s^3 swings the reference from full acceleration to full
    # braking in 0.33 s. Plain braking (status brake) and the fail-safe are
    # exempt: an emergency is not smoothed.
    jerk_max: float = setting(
        10.0,
        Range("m/s^3", 0.0, 1e6),
        "bound on the rate of the tracked reference's acceleration (0: none)",
    )
    # After a braking input the applied input turns to driving only once the
    # law asks for at least this force; below it the robot coasts (u = 0).
    # Following a slower obstacle, waiting at a stop or riding v_max(s) on a
    # curvature change needs u ~ 0, where each replan's new profile (its
    # acceleration moves by a few 0.01 m/s^2 with the noisy prediction: 1-4 N
    # on 60 kg) and the law's feedback on mm errors flip u between driving
    # and braking (docs/results/st_planner_sticky.md). Braking is never
    # delayed (the planner's stop profiles are its fail-safe). Autoware's
    # longitudinal controller likewise keeps a stopped state and smooths
    # the command instead of following every sign of the target.
    # 20 N (0.33 m/s^2 on the campaign's 60 kg robot, a third of U2): on 18
    # of the shipped campaign's scenarios 10 N took the median sign changes
    # from 10 to 8, 20 N to 6 and 30 N to 5, the stretched nominals' median
    # |T / T_nom - 1| from 0.8 % to 1.3 %, 1.3 % and 2.3 % (measured; the
    # results page).
    drive_on_force: float = setting(
        20.0,
        Range("N", 0.0, 1e6),
        "after braking, drive again only when the law asks for this much "
        "force; coast below it (0: off)",
    )
    # Autoware's longitudinal controller keeps a stopped vehicle stopped
    # unless the trajectory moves it on by more than a stop distance (0.5
    # m there, a car's scale). A waiting robot's noisy replans inch it on,
    # a drive and a brake each (71 of the 172 sign changes of u of 8
    # stationary-family runs were at rest). Off: tried with 0.2 m (two DP
    # cells), it did not separate creeping from departing, since those
    # plans move the robot on by 0.2-0.7 m in some replans and by mm in
    # others (docs/results/st_planner_sticky.md).
    depart_distance: float = setting(
        0.0,
        Range("m", 0.0, 100.0),
        "a robot at rest stays at rest (where that is clear of the occupancy) "
        "unless the plan moves it at least this far over the horizon (0: off)",
    )
    occupancy_floor: bool = setting(
        False,
        Flag(),
        "calibrated: every radius at least k_sigma sigmas of the position "
        "spread the model propagates from the estimate's covariance",
    )
    # A robot that can no longer stop short of a head-on obstacle's
    # predicted sweep beyond the horizon is doomed in its inflation ring
    # wherever it stops: with one price for every doomed state the DP took
    # the fastest profile, and the robot stopped deep inside the sweep
    # (docs/results/st_planner_robust.md, "grazing lines").
    lookahead_levels: str = setting(
        "graded",
        Choice(("inflated", "graded")),
        "the look-ahead's terminal cost: one price for a state doomed in the "
        "inflated occupancy (inflated), or a higher price per level it is "
        "doomed in (graded: inflated < half the inflation < clearance < contact)",
    )
    # A young track's velocity is still converging (sigma_v ~1 m/s at its
    # first replan, ~0.04 m/s settled, on the shipped sensor): capped at
    # inflation_max its k-sigma set did not show the metres it may sweep
    # over the horizon, and on grazing head-on lines the robot accelerated
    # on a clear-looking plan (docs/results/st_planner_robust.md).
    velocity_cover: bool = setting(
        True,
        Flag(),
        "the inflated set's radius is min(k_sigma sigma_p, inflation_max) + "
        "k_sigma sigma_v t: it covers every velocity inside the estimate's "
        "k_sigma ellipse (off: k_sigma sigma(t) capped at inflation_max)",
    )
    # The shipped sensor (20 Hz, 2 cm): a track's velocity sigma is ~1 m/s
    # at its first replan, 0.28 m/s at 0.2 s, 0.14 m/s at 0.5 s, 0.04 m/s
    # settled (docs/results/st_planner_robust.md).
    settle_sigma_v: float = setting(
        0.1,
        Range("m/s", 0.0, 100.0),
        "a track is young while its velocity sigma is above this: the robot "
        "keeps able to stop short of the lowest cell ahead that a young track's "
        "predicted set touches (0: no such rule)",
    )
    # The covering set's velocity term grows by k_sigma sigma_v t; a track
    # born from one measurement carries the estimator's velocity prior (40
    # m/s on the imported road scenes), and the set then spans hundreds of
    # metres over the horizon. An obstacle whose speed never exceeds V is
    # within V t of where it was (`pfs_drake.prediction.covering`). The
    # import writes the scene's recorded fastest obstacle speed x 1.1
    # (docs/real_scenes.md); the generated scenarios have none.
    obstacle_speed_max: float = setting(
        0.0,
        Range("m/s", 0.0, 1000.0),
        "velocity_cover: a stated bound on every obstacle's speed; the covering "
        "radius is then at most r_p + |c(t) - p| + obstacle_speed_max t (0: none)",
    )
    # A track born (or re-initialized after max_consecutive_gated
    # rejections) from one measurement has measured nothing of its velocity:
    # its velocity sigma is still the estimator's prior. Trackers in the
    # field publish a track only once it is confirmed by a few measurements
    # (Autoware's multi_object_tracker: confident_count_threshold).
    unmeasured_velocity: str = setting(
        "cover",
        Choice(("cover", "confirm")),
        "velocity_cover of a track the estimator has not yet updated (its update "
        "count 0; without counts, its velocity sigma still the prior): cover (the "
        "prior's ellipse, within obstacle_speed_max) or confirm (its position term "
        "only, until a measurement updates it)",
    )
    # Apollo's planner keeps the previous trajectory where a new one agrees
    # with it near the start. Under the shipped sensor noise each replan's
    # QP start moved by +-0.01-0.03 m/s^2 from the last (a following or
    # waiting robot; docs/results/st_planner_sticky.md), each a 1-2 N swing
    # of u on the campaign's 60 kg robot that the tracking law follows.
    stitch_da: float = setting(
        0.0,
        Range("m/s^2", 0.0, 100.0),
        "keep the tracked plan's remainder while a replan's first segment "
        "accelerates within this of it and the remainder is clear of the new "
        "occupancy (0: off; `sticky.stitch_agrees`)",
    )
    # The time-optimal nominal brakes into every dip of v_max(s) and
    # accelerates out of it: two sign changes of u per dip (the `nominal`
    # controller's median 7 on the shipped campaign). Holding a dip's lowest
    # speed from where the plan first reaches it costs the faster stretch
    # before it: on the shipped campaign's paths the cheapest dips cost
    # ~0.5 % of T each (analysis/st_dip_fill.py; docs/results/st_planner_sticky.md).
    dip_budget: float = setting(
        0.0,
        Range("", 0.0, 10.0),
        "ride through the time-optimal plan's dips of v_max(s), cheapest first, "
        "while they add at most this fraction of its final time (0: off; "
        "`st_planner.dips`)",
    )
    # The side timers hold the side of the last replan's decision; a replan
    # in which an obstacle's predicted set leaves the path (a slow obstacle
    # whose noisy set touches it only near the horizon's end) has no side
    # (none) and ended the commitment, so the next replan's side was free:
    # the shipped campaign's one run with 4 flips in 1 s (two_crossings-009,
    # pass, none, yield, none, pass, ...; docs/results/st_planner_sticky.md).
    # 1 s: Autoware run_out's removal time, which the timers already use
    # (`pass_on_delay`). On the shipped campaign it took the runs with >= 4
    # flips in 1 s from 1 to 0 and the flips from 48 to 36; 195 of the 200
    # runs kept their final time and sign changes, the other 5 moved by
    # -0.04 to +0.05 s (measured, the results page).
    side_memory: float = setting(
        1.0,
        Range("s", 0.0, 60.0),
        "an obstacle's committed side is kept through replans without its "
        "predicted set on the path for this long since it last had one (0: "
        "ended by the first such replan)",
    )
    # A dip held at its lowest speed v_max(s_m) puts the robot on the band's
    # edge there, where the near-edge saturation (controller.saturation_margin
    # 0.05 m/s) brakes it: -22 N and back at each held dip of near_miss-000
    # (docs/results/st_planner_sticky.md). Twice that margin leaves room for
    # the tracking's speed error.
    dip_margin: float = setting(
        0.1,
        Range("m/s", 0.0, 10.0),
        "dip_budget: a dip is held this far below its lowest speed and left at "
        "full thrust",
    )
    # The young-track wall is a clearance price: where no jerk-limited plan
    # stays short of it the DP planned through it, and on head_on-010 of the
    # shipped campaign the robot stopped inside the true sweep, where braking
    # at 0.2 s stopped short of it. A track's first estimate has the
    # estimator's prior velocity spread (1 m/s: one position seen), its
    # first update ~0.49 m/s, 0.28 m/s at the replan of 0.2 s
    # (docs/results/st_planner_robust.md); 0.4 lies clear of both.
    stop_sigma_v: float = setting(
        0.4,
        Range("m/s", 0.0, 100.0),
        "a young track whose velocity sigma is below this (its velocity "
        "measured) holds the robot to its wall: a plan reaching the wall "
        "brakes at the limit instead, where braking stops short of it (0: off)",
    )
    # settle_sigma_v is a fixed speed: a settled track's velocity sigma is
    # ~0.04 m/s on the shipped sensor (20 Hz, 2 cm, the paper's process
    # noise) but ~0.5 m/s on a recorded scene's (10 Hz, the recording's
    # process noise: docs/real_scenes.md), where every track stayed young
    # for its whole life. 2.6 x 0.0384 m/s is the shipped 0.1 m/s.
    settle_factor: float = setting(
        0.0,
        Range("", 0.0, 1000.0),
        "> 0: a track is young while its velocity sigma is above this multiple "
        "of the estimator's settled one (the steady state of its model, rate and "
        "noise), instead of settle_sigma_v, and the stop at its wall "
        "(stop_sigma_v > 0) holds it once the estimator has updated it twice "
        "(0: settle_sigma_v and stop_sigma_v as set)",
    )
    # The QP follows the DP profile's staircase of accelerations with small
    # ones of both signs (a few 0.01 m/s^2, 1-2 N on the campaign's 60 kg
    # robot) that change with every noisy replan: on 30 of the shipped
    # campaign's scenarios 46 of the 234 sign changes of u were such a plan's
    # own turn from driving to braking, and 46 more the drive hysteresis'
    # drive after it (docs/results/st_planner_sticky.md, "The sign changes by
    # cause"). An L1 cost on the acceleration makes a small one exactly 0
    # where its benefit to the tracking terms is below the weight.
    qp_w_a1: float = setting(
        0.0,
        Range("s^2/m", 0.0, 1e6),
        "the smoothing QP's L1 cost on |a| per knot: the profile coasts where a "
        "small acceleration would gain less (0: off)",
    )
    # The final arc took over a time-optimal nominal for one or two ticks
    # where the nominal, still accelerating, crosses the arc with the robot
    # just behind it (the arc's deceleration, then the nominal's full thrust
    # again): two sign changes of u per such run, 25 of the 234 on the 30
    # scenarios above; "braking" left 6 of them and moved no final time by
    # more than 0.35 % (measured; the results page).
    arc_entry: str = setting(
        "braking",
        Choice(("any", "braking")),
        "the final braking arc takes over a finishing reference: any, or only "
        "one that is not accelerating (or is at the goal)",
    )
    # The falsifier's worst crossing (budget 500): an obstacle that
    # decelerated at 0.094 m/s^2, stopped beside the path and came back
    # along its line into the robot waiting at rest beside it, outside the
    # constant-velocity prediction; acceleration_bound only prices the
    # reachable set (docs/results/st_planner_robust.md).
    reach_acceleration: float = setting(
        0.0,
        Range("m/s^2", 0.0, 100.0),
        "the reachability guard's obstacle acceleration bound a_max: up to "
        "reach_horizon, cells within a_max t^2 / 2 of an obstacle's predicted "
        "footprint are kept out of as the clearance is, at a higher price, "
        "while braking at the limit keeps out of them (`st_planner.reach`; 0: off)",
    )
    reach_horizon: float = setting(
        4.0,
        Range("s", 0.0, 60.0, lo_open=True),
        "how far ahead the guard holds: at most the horizon and the longest "
        "guard priced below a brake (4.2 s with the 8 s horizon of 0.2 s DP "
        "layers, 3.8 s with 12 s, 1.7 s with 0.1 s layers)",
    )
    # The falsifier's worst crossing with the guard on: the robot waited on
    # the line of an obstacle that stopped just past the path and came back
    # 3-4 s later (docs/results/st_planner_robust.md).
    return_set: bool = setting(
        True,
        Flag(),
        "a track that has moved and stops (or is at rest) keeps a hard set: "
        "its footprint swept along its heading by u t +- a_m t^2 / 2, a_m the "
        "size of its estimated acceleration along it plus one sigma "
        "(`st_planner.returns`)",
    )
    # Road traffic accelerates by metres per second squared, the generated
    # families by at most 0.1 m/s^2: a fixed bound fits one or the other.
    reach_bound: str = setting(
        "estimate",
        Choice(("fixed", "estimate")),
        "the guard's a_max: fixed (reach_acceleration) or estimate (per track "
        "the size of its estimated acceleration plus its worst-axis sigma, at "
        "least reach_acceleration; the guard then on)",
    )
    # Recorded traffic (docs/real_scenes.md): a robot waiting at rest behind
    # a lead car sat inside the covering sets of two neighbouring-lane cars
    # going by; at a set's first occupied knot its edge lay in the robot's
    # own DP cell (0.1 m behind it, or straddling it) by the noise of the
    # replan, so the side at the first sided knot read pass, then yield on
    # the next replan (47 flips on US101-4_1, 8 in 1 s) while the robot
    # stayed at rest. A side closer than the grid's own resolution is a tie:
    # a knot takes one only where the profile clears the occupied cells by
    # this many cells; a profile with no such knot keeps the committed side.
    side_clearance: float = setting(
        1.0,
        Range("cells", 0.0, 100.0),
        "decision_rule first: a knot takes a side of an obstacle only where the "
        "profile clears its occupied cells by at least this many DP cells (ds); a "
        "profile with no such knot keeps the committed side (the majority without "
        "one; 0: any clearance, and the majority)",
    )
    # Per-scene coverage on recorded traffic (docs/prediction.md): a short
    # recording's far horizon steps never collect their own scores, and its
    # first predictions are made before any; the radii of the other
    # recordings (leave-one-scene-out: `pfs_drake.prediction.calibration.
    # conformal_prior`, `analysis/coverage.py`) are the warm-up instead.
    occupancy_prior: list[float] = setting(
        list,
        Size(0, 10000, "radii"),
        "calibrated: a prior radius per horizon step h = 1, 2, ... (at h "
        "dt_plan; beyond the last grown in proportion to the horizon), learned "
        "on other recordings: a step without its own scores takes at least it "
        "(empty: none)",
        items=(Range("m", 0.0, 1e5),),
    )
    # The prior's radii are per horizon step; the step is the planner's
    # dt_plan it was learned at, checked against the planner's own.
    occupancy_prior_step: float = setting(
        0.1,
        Range("s", 0.0, 10.0, lo_open=True),
        "the horizon step [s] occupancy_prior was learned on (its h-th radius is "
        "at h times it); must equal dt_plan when a prior is given",
    )
    # A nominal with slack (stretched) re-timed by a uniform slow-down keeps
    # every brake into a dip of v_max(s) and every drive out of it (2 sign
    # changes of u per dip); under a speed cap chosen to arrive at the same
    # time it holds the cap instead (`control/st_planner/cruise.py`; issue 23, the
    # sticky results page, "Riding a nominal's slack at a capped speed").
    retime: str = setting(
        "warp",
        Choice(("warp", "cruise")),
        "how the tracked nominal uses its slack to arrive at the nominal's final "
        "time: warp (the time-optimal plan uniformly slowed) or cruise (the "
        "time-optimal plan under the lowest speed cap that arrives in time)",
    )
    # The 54-car recorded scene (docs/real_scenes.md, "Decision flips on
    # recorded traffic"): a robot almost at rest whose replans alternate
    # between the brake fallback and a creeping plan read a neighbouring
    # car's set behind the creeping plan (pass) and ahead of the braking one
    # (yield), 6 flips in 1 s. The fallback is no choice of a side (it brakes
    # because no profile is clear), so it keeps the committed sides.
    brake_sides: str = setting(
        "committed",
        Choice(("committed", "profile")),
        "the sides a brake or fail-safe fallback plan reports: committed (an "
        "obstacle with a committed side keeps it; one without takes the "
        "braking profile's) or profile (every side read from the braking "
        "profile, as before)",
    )
    # Per-scene coverage on recorded traffic (docs/prediction.md, "The
    # freshest scores"): a step h's own scores are of predictions made t_h
    # before, a shorter step's of later ones. On USA_Peach-4_8 the 2.2 s
    # step calibrated at 2.8 s on the scores of the first 0.6 s's
    # predictions and dropped its radius from 61 to 42 m as a young track's
    # errors grew to 43-62 m (constant acceleration: 94.4 %, missed).
    occupancy_envelope: bool = setting(
        False,
        Flag(),
        "calibrated: every step's radius at least each shorter calibrated "
        "step's grown in proportion to the horizon (r_h' t_h / t_h'), whose "
        "scores are fresher",
    )
    # The 54-car scene's flips at rest (docs/real_scenes.md): a creeping plan
    # reads pass at the first knot of a neighbouring car overtaking it from
    # behind (its set 1.5-3 m behind the plan), then lies inside the set for
    # 60 knots, then behind it; the next replan's plan reads yield. A profile
    # that has the set behind it at one knot and ahead at another runs
    # through it: it is on neither side.
    crossed_sides: str = setting(
        "committed",
        Choice(("committed", "first")),
        "decision_rule first: the side of a profile that has an obstacle's set "
        "behind it at one sided knot and ahead at another: committed (the "
        "committed side, where there is one) or first (the first sided knot's)",
    )
