"""A predictive speed planner on the s-t graph (beyond the paper; issue 12).

The robot's path is fixed; only s(t) is free. Every replan:

1. **Occupancy.** Each obstacle's estimate is extrapolated with constant
   acceleration over `horizon` at `dt_plan` (`predict_poses`), and the s-t
   cells where the robot footprint at s would be closer than
   `clearance + inflation(t)` to the predicted footprint are marked
   (`occupancy_from_posed`). The inflation is `k_sigma * sigma(t)` (capped
   at `inflation_max`), sigma(t) the position standard deviation of the
   extrapolated estimate, growing with the prediction time.
2. **Nominal check.** If the nominal plan, re-timed to the controller's
   time shift, runs clear of every occupied cell over the horizon, nothing
   is planned (status `nominal`): the robot keeps its plan, which is what a
   near miss needs (no slow-down).
3. **Decision by dynamic programming** over states (t_k, s, v) on a grid
   (layers every `dp_substeps * dt_plan`; s every `ds`; v every `dv`), with
   the path dynamics `M vdot + a v^2 + m g z' = u`, the actuator (or
   friction) limits on u at each (s, v), and `v <= v_max(s)` of the band.
   From each state `num_accelerations` accelerations between the state's
   braking and accelerating limits (including 0) are tried. Stage cost per
   second: `w_time` while not arrived + `w_nominal * |s - s_ref(t)|` (the
   nominal's progress, the paper's criterion of closeness to T) +
   `w_acc * a^2`; terminal cost: the time-optimal time to go. A transition
   is blocked when its end cell, or its start position at a later fine time,
   or its end position at an earlier fine time, is occupied (so a passage
   cannot slip between two time layers; occupied blobs are longer in s than
   one layer's travel). The backward recursion is vectorised (one sparse
   interpolation matrix, built once); the forward pass from the exact
   current state adds the jerk term `w_jerk * jdot^2` when choosing
   actions. The profile fixes per obstacle: pass (the obstacle's cells lie
   behind the profile at most of its times), yield (ahead) or none (no
   cell), and the corridor: at each time the free s-interval containing it.
4. **Smoothing by a piecewise-jerk QP** (`PiecewiseJerkQp`, one
   MathematicalProgram built once, coefficients updated) inside the
   corridor, with `v <= v_max(s)` and the force limits linearised about the
   DP profile, from the current (s, v, acceleration).
5. **Fallbacks.** QP infeasible (or its solution outside the corridor):
   the DP profile (status `dp`); DP blocked (no collision-free profile on
   its grid): the last plan's fail-safe stop profile where it still fits
   (status `failsafe`), else maximum braking (status `brake`).
6. **Sticky decisions** (issue 23, `sticky`): a switch of an obstacle's
   side waits until the other side has won for `yield_on_delay` /
   `pass_on_delay` (the DP is re-run with `w_hold` on the other side
   meanwhile), passing is kept once stopping before the obstacle is
   impossible (`commit_pass`), every plan keeps a fail-safe stop profile
   (`failsafe`); the controller plans from the tracked profile's state
   (`stitch_ds`, `stitch_dv`), bounds the tracked reference's jerk
   (`jerk_max`) and, after a braking input, drives again only once the law
   asks for `drive_on_force` (coasting below it); optionally a replan from
   rest that would move the robot less than `depart_distance` keeps it at
   rest (`standstill`).

Units: m, s, kg, N.

Modules (each imports its siblings, never this package): `params`
(`StPlannerParams`, status codes, cost constants), `limits` (`ForceLimits`),
`profile` (`Plan`, `evaluate_profile`), `sticky` (step 6's rules),
`occupancy` (steps 1-3's occupancy,
decisions, corridor), `dp` (step 3), `qp` (step 4), `planner` (`StPlanner`,
steps 2 and 5), `dp_loops` (the DP in Python loops, a test's and the
benchmark's baseline).
"""

from pfs_drake.control.st_planner.dp import _cell_cost
from pfs_drake.control.st_planner.limits import ForceLimits
from pfs_drake.control.st_planner.params import (
    _BLOCKED,
    _CLEAR,
    _KEEP_AGE,
    _KEEP_DS,
    _KEEP_DV,
    _LOOKAHEAD,
    _QP_CHECK_TOL,
    _SOFT,
    NONE,
    PASS,
    PLAN_BRAKE,
    PLAN_DP,
    PLAN_FAILSAFE,
    PLAN_NOMINAL,
    PLAN_QP,
    PLAN_STATUS_NAMES,
    YIELD,
    StPlannerParams,
)
from pfs_drake.control.st_planner.planner import StPlanner
from pfs_drake.control.st_planner.profile import Plan, _step, evaluate_profile
from pfs_drake.control.st_planner.qp import PiecewiseJerkQp
from pfs_drake.control.st_planner.sticky import SideTimers

__all__ = [
    "NONE",
    "PASS",
    "PLAN_BRAKE",
    "PLAN_DP",
    "PLAN_FAILSAFE",
    "PLAN_NOMINAL",
    "PLAN_QP",
    "PLAN_STATUS_NAMES",
    "YIELD",
    "ForceLimits",
    "PiecewiseJerkQp",
    "Plan",
    "StPlanner",
    "SideTimers",
    "StPlannerParams",
    "evaluate_profile",
    # Private, kept importable from here as before the split (tests use
    # _LOOKAHEAD and _SOFT).
    "_BLOCKED",
    "_CLEAR",
    "_KEEP_AGE",
    "_KEEP_DS",
    "_KEEP_DV",
    "_LOOKAHEAD",
    "_QP_CHECK_TOL",
    "_SOFT",
    "_cell_cost",
    "_step",
]
