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
   its grid): maximum braking (status `brake`).

Units: m, s, kg, N.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    OsqpSolver,
    SolverOptions,
)

from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.offline.band import VelocityBand
from pfs_drake.prediction.occupancy import (
    occupancy_levels_from_posed,
    pose_footprints,
    predict_poses,
)

PLAN_NOMINAL, PLAN_QP, PLAN_DP, PLAN_BRAKE = 0, 1, 2, 3
PLAN_STATUS_NAMES = {
    PLAN_NOMINAL: "nominal",
    PLAN_QP: "qp",
    PLAN_DP: "dp",
    PLAN_BRAKE: "brake",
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
# The QP's solution may leave its bounds by the solver's tolerance (OSQP
# eps 1e-6, polished); beyond this [m, m/s, m/s^2] it is rejected.
_QP_CHECK_TOL = 1e-3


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
        qp_solver: "osqp" or "clarabel".
    """

    horizon: float = 8.0
    dt_plan: float = 0.1
    replan_period: float = 0.1
    ds: float = 0.1
    dv: float = 0.15
    dp_substeps: int = 2
    num_accelerations: int = 7
    clearance: float | None = None
    k_sigma: float = 2.0
    inflation_max: float = 0.5
    w_time: float = 1.0
    w_nominal: float = 1.0
    w_acc: float = 0.05
    w_jerk: float = 0.002
    w_keep: float = 2.0
    resume_speed_tol: float = 0.1
    qp_w_s: float = 1.0
    qp_w_v: float = 0.5
    qp_w_a: float = 0.05
    qp_w_jerk: float = 0.005
    qp_jerk_max: float = 30.0
    qp_solver: str = "clarabel"

    def __post_init__(self):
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
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"st_planner.{name} must be >= 0, got {value}")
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
        if self.qp_solver not in ("osqp", "clarabel"):
            raise ValueError(
                "st_planner.qp_solver must be 'osqp' or 'clarabel', "
                f"got {self.qp_solver!r}"
            )

    @property
    def num_intervals(self) -> int:
        """Number of dt_plan intervals over the horizon."""
        return int(round(self.horizon / self.dt_plan))


class ForceLimits:
    """Generalized-force limits [u_lo(s, v), u_hi(s, v)] [N] on an (s, v) grid.

    `actuator`: the paper's -U2 <= u <= U1 everywhere. `friction`: the same
    intersected with the range friction cones and wheel actuators deliver at
    each grid state (`pfs_drake.model.contact.FrictionLimits`, two SOCPs per
    state, computed once here); NaN where no wheel forces hold the path at
    that speed. Bilinear interpolation in between.
    """

    def __init__(self, s_grid, v_grid, lo, hi):
        self.s_grid = np.asarray(s_grid, float)
        self.v_grid = np.asarray(v_grid, float)
        self.lo = np.asarray(lo, float)
        self.hi = np.asarray(hi, float)
        self._ds = self.s_grid[1] - self.s_grid[0]
        self._dv = self.v_grid[1] - self.v_grid[0]

    @staticmethod
    def actuator(robot: Robot, s_grid, v_grid) -> ForceLimits:
        """The constant actuator range [-U2, U1]."""
        shape = (len(s_grid), len(v_grid))
        return ForceLimits(
            s_grid, v_grid, np.full(shape, -robot.U2), np.full(shape, robot.U1)
        )

    @staticmethod
    def friction(path: Path, robot: Robot, s_grid, v_grid) -> ForceLimits:
        """Actuator range clipped by what friction allows at each grid state."""
        from pfs_drake.offline.friction_band import friction_force_limits

        limits = friction_force_limits(path, robot)
        lo = np.full((len(s_grid), len(v_grid)), np.nan)
        hi = np.full_like(lo, np.nan)
        for i, s in enumerate(s_grid):
            for m, v in enumerate(v_grid):
                f_lo, f_hi = limits(float(s), float(v))
                if np.isnan(f_lo):
                    break  # faster speeds cannot be held either
                lo[i, m], hi[i, m] = f_lo, f_hi
        return ForceLimits(s_grid, v_grid, lo, hi)

    def at_array(self, s, v) -> tuple[np.ndarray, np.ndarray]:
        """`at` for arrays of states."""
        fi = np.clip(np.asarray(s, float) / self._ds, 0.0, len(self.s_grid) - 1.000001)
        fj = np.clip(np.asarray(v, float) / self._dv, 0.0, len(self.v_grid) - 1.000001)
        i, j = fi.astype(int), fj.astype(int)
        ws, wv = fi - i, fj - j
        out = []
        for table in (self.lo, self.hi):
            out.append(
                (1 - ws) * ((1 - wv) * table[i, j] + wv * table[i, j + 1])
                + ws * ((1 - wv) * table[i + 1, j] + wv * table[i + 1, j + 1])
            )
        return out[0], out[1]

    def at(self, s: float, v: float) -> tuple[float, float]:
        """(u_lo, u_hi) [N] at (s, v), bilinear; NaN beyond the friction limit."""
        fi = min(max(s / self._ds, 0.0), len(self.s_grid) - 1.000001)
        fj = min(max(v / self._dv, 0.0), len(self.v_grid) - 1.000001)
        i, j = int(fi), int(fj)
        ws, wv = fi - i, fj - j
        out = []
        for table in (self.lo, self.hi):
            out.append(
                (1 - ws) * ((1 - wv) * table[i, j] + wv * table[i, j + 1])
                + ws * ((1 - wv) * table[i + 1, j] + wv * table[i + 1, j + 1])
            )
        return out[0], out[1]


@dataclass
class Plan:
    """One replan's result.

    Attributes:
        status: PLAN_NOMINAL, PLAN_QP, PLAN_DP or PLAN_BRAKE.
        t0: the replan's time [s]; the profile's times are t0 + tau.
        tau: (N+1,) knot times from t0 [s].
        s, v, a: (N+1,) the profile at the knots [m, m/s, m/s^2].
        jerk_form: True for the QP's piecewise-jerk profile (a linear
            between knots), False for piecewise-constant acceleration.
        decisions: per obstacle PASS (1), YIELD (-1) or NONE (0).
        cost: the DP's cost-to-go of the profile [s]; 0 when nothing
            was planned (status nominal).
        solve_ms: wall time of the replan [ms].
        corridor_lo, corridor_hi: (N+1,) the s-t corridor [m] (NaN when
            not planned).
        occupied: (N+1, n_s) union occupancy of the replan (for figures).
        qp_result: the QP solver's SolutionResult name, "" if not run.
        timings: wall time per phase [ms]: "occupancy", "lookahead",
            "dp_backward", "dp_forward", "qp" (the phases that ran).
        made_at: when its DP and QP ran [s] (t0, or earlier for a kept
            plan).
    """

    status: int
    t0: float
    tau: np.ndarray
    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    jerk_form: bool
    decisions: np.ndarray
    cost: float
    solve_ms: float
    corridor_lo: np.ndarray
    corridor_hi: np.ndarray
    occupied: np.ndarray | None = None
    qp_result: str = ""
    timings: dict | None = None
    made_at: float = math.nan


def evaluate_profile(tau_knots, s, v, a, jerk_form: bool, tau: float):
    """(s, v, a) of a knot profile at time tau [s] from its start.

    Piecewise jerk (a linear between knots) or piecewise constant
    acceleration (stopping at v = 0 instead of reversing); held after the
    last knot.
    """
    dt = tau_knots[1] - tau_knots[0]
    n = len(tau_knots) - 1
    if tau >= tau_knots[-1]:
        return float(s[-1]), float(v[-1]), 0.0
    k = min(max(int(tau / dt), 0), n - 1)
    h = tau - k * dt
    if jerk_form:
        j = (a[k + 1] - a[k]) / dt
        return (
            float(s[k] + v[k] * h + a[k] * h * h / 2 + j * h**3 / 6),
            float(v[k] + a[k] * h + j * h * h / 2),
            float(a[k] + j * h),
        )
    vk, ak = float(v[k]), float(a[k])
    if ak < 0 and vk + ak * h < 0:
        return float(s[k] + vk * vk / (-2 * ak)), 0.0, 0.0
    return float(s[k] + vk * h + ak * h * h / 2), vk + ak * h, ak


def _cell_cost(occupied) -> np.ndarray:
    """Cost [s-equivalent] of a transition touching each cell: a bool
    occupancy costs _BLOCKED where occupied; a float array is taken as is."""
    occupied = np.asarray(occupied)
    if occupied.dtype == bool:
        return _BLOCKED * occupied
    return occupied.astype(float, copy=False)


def _step(s, v, a, dt, s_f):
    """Constant-acceleration step from (s, v), stopping at v = 0 (arrays or floats)."""
    v1 = v + a * dt
    stop = v1 < 0.0
    safe_a = np.where(stop, a, -1.0)
    s_stop = s + v * v / (-2.0 * safe_a)
    s1 = np.where(stop, s_stop, s + 0.5 * (v + v1) * dt)
    return np.minimum(s1, s_f), np.maximum(v1, 0.0)


class PiecewiseJerkQp:
    """The smoothing QP over N intervals of length dt, built once.

    Variables x = [s_0..s_N, v_0..v_N, a_0..a_N] at the knots; the jerk is
    constant on each interval, so (exactly)

        s_{k+1} = s_k + v_k dt + a_k dt^2 / 3 + a_{k+1} dt^2 / 6
        v_{k+1} = v_k + (a_k + a_{k+1}) dt / 2.

    The corridor lo <= s <= hi and 0 <= v <= v_top are imposed at `sub`
    evaluation points per interval (the knots and, for sub > 1, the points
    h = i dt / sub in between, where s, v and a are linear in x), the
    linearised band v - slope s <= c and force rows lo <= cv v + ca a <= hi
    at the knots; plus |jerk| <= qp_jerk_max and a box on a. Cost: sum over the knots
    w_s (s_k - s_ref_k)^2 + w_v (v_k - v_ref_k)^2 + w_a a_k^2 + w_j ((a_{k+1}
    - a_k) / dt)^2. Per solve only the bounds, the rows' coefficients and the
    cost's linear term change (UpdateCoefficients).
    """

    def __init__(self, N: int, dt: float, params: StPlannerParams, sub: int = 1):
        self.N, self.dt, self.sub = N, dt, int(sub)
        n = N + 1
        self.n = n
        m = N * self.sub + 1  # evaluation points
        self.m = m
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(3 * n, "x")
        self._x = x
        Aeq = np.zeros((2 * N, 3 * n))
        for k in range(N):
            # s row
            Aeq[2 * k, k + 1] = 1.0
            Aeq[2 * k, k] = -1.0
            Aeq[2 * k, n + k] = -dt
            Aeq[2 * k, 2 * n + k] = -dt * dt / 3.0
            Aeq[2 * k, 2 * n + k + 1] = -dt * dt / 6.0
            # v row
            Aeq[2 * k + 1, n + k + 1] = 1.0
            Aeq[2 * k + 1, n + k] = -1.0
            Aeq[2 * k + 1, 2 * n + k] = -dt / 2.0
            Aeq[2 * k + 1, 2 * n + k + 1] = -dt / 2.0
        prog.AddLinearEqualityConstraint(Aeq, np.zeros(2 * N), x)
        # (s, v, a) at the evaluation points as linear maps of x.
        E = np.zeros((3, m, 3 * n))
        for p in range(m):
            k = min(p // self.sub, N - 1)
            h = (p - k * self.sub) * dt / self.sub
            w1 = h * h / (2 * dt)  # weight of a_{k+1} - a_k in v
            w2 = h**3 / (6 * dt)  # in s
            E[0, p, k] = 1.0
            E[0, p, n + k] = h
            E[0, p, 2 * n + k] = h * h / 2 - w2
            E[0, p, 2 * n + k + 1] = w2
            E[1, p, n + k] = 1.0
            E[1, p, 2 * n + k] = h - w1
            E[1, p, 2 * n + k + 1] = w1
            E[2, p, 2 * n + k] = 1.0 - h / dt
            E[2, p, 2 * n + k + 1] = h / dt
        self.E = E
        self._bounds = prog.AddBoundingBoxConstraint(
            np.full(3 * n, -np.inf), np.full(3 * n, np.inf), x
        )
        # Rows: corridor and speed at the evaluation points (what keeps the
        # profile out of the occupancy), band and force at the knots (both
        # linearised anyway, and the controller saturates; half the rows).
        r = 2 * m + 2 * n
        self._rows = prog.AddLinearConstraint(
            np.zeros((r, 3 * n)), np.full(r, -np.inf), np.full(r, np.inf), x
        )
        D = (np.eye(n, k=1)[:N] - np.eye(n)[:N]) / dt  # jerk of each interval
        # |jerk| <= qp_jerk_max on every interval.
        A_jerk = np.zeros((N, 3 * n))
        A_jerk[:, 2 * n :] = D
        prog.AddLinearConstraint(
            A_jerk, np.full(N, -params.qp_jerk_max), np.full(N, params.qp_jerk_max), x
        )
        H = np.zeros((3 * n, 3 * n))
        H[:n, :n] = 2.0 * params.qp_w_s * np.eye(n)
        H[n : 2 * n, n : 2 * n] = 2.0 * params.qp_w_v * np.eye(n)
        H[2 * n :, 2 * n :] = 2.0 * (
            params.qp_w_a * np.eye(n) + params.qp_w_jerk * D.T @ D
        )
        self._H = H
        self._w = (params.qp_w_s, params.qp_w_v)
        self._cost = prog.AddQuadraticCost(H, np.zeros(3 * n), x, is_convex=True)
        self.prog = prog
        if params.qp_solver == "osqp":
            self._solver = OsqpSolver()
            self._options = SolverOptions()
            for key, value in (
                ("eps_abs", 1e-6),
                ("eps_rel", 1e-6),
                ("polishing", 1),
                ("max_iter", 20000),
            ):
                self._options.SetOption(OsqpSolver.id(), key, value)
        else:
            self._solver = ClarabelSolver()
            self._options = SolverOptions()

    def solve(
        self,
        s_ref,
        v_ref,
        lo,
        hi,
        v_top: float,
        a_box: tuple[float, float],
        initial: tuple[float, float, float],
        band_rows: tuple[np.ndarray, np.ndarray],
        force_rows: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ):
        """Solve with the given data; returns (ok, s, v, a, result name) with
        (s, v, a) at the evaluation points.

        s_ref, v_ref: (n,) at the knots; lo, hi and the rows: (m,) at the
        evaluation points (the rows are used at the knots only).
        band_rows = (slope, c): v - slope s <= c.
        force_rows = (cv, ca, lo, hi): lo <= cv v + ca a <= hi. Point 0 of
        the rows is relaxed (the initial state is given).
        """
        n, m = self.n, self.m
        lb = np.concatenate([np.full(2 * n, -np.inf), np.full(n, a_box[0])])
        ub = np.concatenate([np.full(2 * n, np.inf), np.full(n, a_box[1])])
        s0, v0, a0 = initial
        lb[0] = ub[0] = s0
        lb[n] = ub[n] = v0
        lb[2 * n] = ub[2 * n] = a0
        self._bounds.evaluator().UpdateLowerBound(lb)
        self._bounds.evaluator().UpdateUpperBound(ub)
        Es, Ev, Ea = self.E
        knots = slice(0, m, self.sub)
        slope, c = (np.asarray(r)[knots] for r in band_rows)
        cv, ca, f_lo, f_hi = (np.asarray(r)[knots] for r in force_rows)
        Ek_s, Ek_v, Ek_a = Es[knots], Ev[knots], Ea[knots]
        A = np.concatenate(
            [
                Es,
                Ev,
                Ek_v - slope[:, None] * Ek_s,
                cv[:, None] * Ek_v + ca[:, None] * Ek_a,
            ]
        )
        rlo = np.concatenate([lo, np.zeros(m), np.full(n, -np.inf), f_lo])
        rhi = np.concatenate([hi, np.full(m, v_top), c, f_hi])
        for r in (0, m, 2 * m, 2 * m + n):
            rlo[r], rhi[r] = -np.inf, np.inf
        self._rows.evaluator().UpdateCoefficients(A, rlo, rhi)
        w_s, w_v = self._w
        b = np.concatenate(
            [
                -2.0 * w_s * np.asarray(s_ref),
                -2.0 * w_v * np.asarray(v_ref),
                np.zeros(n),
            ]
        )
        self._cost.evaluator().UpdateCoefficients(self._H, b)
        # The DP profile as the initial guess (OSQP warm-starts from it).
        guess = np.concatenate([s_ref, np.maximum(v_ref, 0.0), np.zeros(n)])
        result = self._solver.Solve(self.prog, guess, self._options)
        name = result.get_solution_result().name
        if not result.is_success():
            return False, None, None, None, name
        x = result.GetSolution(self._x)
        s, v, a = Es @ x, Ev @ x, Ea @ x
        sk, vk, ak = s[knots][1:], v[knots][1:], a[knots][1:]
        tol = _QP_CHECK_TOL
        inside = (
            np.all(s >= lo - tol)
            and np.all(s <= hi + tol)
            and np.all(v >= -tol)
            and np.all(vk - slope[1:] * sk <= c[1:] + tol)
            and np.all(cv[1:] * vk + ca[1:] * ak >= f_lo[1:] - tol * 10)
            and np.all(cv[1:] * vk + ca[1:] * ak <= f_hi[1:] + tol * 10)
        )
        if not inside:
            return False, None, None, None, name + " (outside its constraints)"
        return True, s, v, a, name


class StPlanner:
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
        self.optimal, self.nominal = optimal, nominal
        self.params = params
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

    # ------------------------------------------------------------------ DP
    def _fractions(self) -> np.ndarray:
        h = self.params.num_accelerations // 2
        return np.concatenate(
            [-np.arange(h, 0, -1) / h, [0.0], np.arange(1, h + 1) / h]
        )

    def _accel_range(self, s_idx_or_s, v, lo, hi, M, a, gz):
        a_lo = (lo - a * v * v - gz) / M
        a_hi = (hi - a * v * v - gz) / M
        return a_lo, a_hi

    def _actions(self, a_lo, a_hi):
        """The tried accelerations (..., n_a): fractions of the braking and
        accelerating limits, with 0 (clipped into [a_lo, a_hi])."""
        f = self._fractions()
        a_lo, a_hi = np.asarray(a_lo)[..., None], np.asarray(a_hi)[..., None]
        acc = np.where(f < 0, -f * a_lo, f * a_hi)
        return np.clip(acc, a_lo, np.maximum(a_lo, a_hi))

    def _band_step(self, s, v, acc, dt):
        """A constant-acceleration step (`_step`) whose end speed is capped
        at v_max(s1): an action that would leave the band is the one that
        rides its edge instead (what the controller's saturation does, and
        the band is controllable: its edge can be followed from below).
        Returns (s1, v1, effective acceleration).

        Why not block such actions: a state one grid cell below the edge
        would then interpolate the blocked value of its neighbour above the
        edge, so the DP kept a cell (dv) away from v_max(s) and crept to the
        goal, where v_max falls to 0 (measured: ~4 s lost on a 7 s
        time-optimal nominal)."""
        s1, v1 = _step(s, v, acc, dt, self.s_f)
        cap = np.interp(s1, self.s_grid, self.v_max_grid)
        over = v1 > cap
        v1c = np.where(over, cap, v1)
        s1c = np.where(over, np.minimum(s + 0.5 * (v + v1c) * dt, self.s_f), s1)
        a_eff = np.where(over, (v1c - v) / dt, acc)
        return s1c, v1c, a_eff

    def _build_dp(self):
        p = self.params
        ns, nv = len(self.s_grid), len(self.v_grid)
        self.dp_dt = p.dp_substeps * p.dt_plan
        dt = self.dp_dt
        S = np.repeat(self.s_grid, nv)
        V = np.tile(self.v_grid, ns)
        i_of = np.repeat(np.arange(ns), nv)
        lo, hi = self.limits.lo.ravel(), self.limits.hi.ravel()
        a_lo, a_hi = self._accel_range(
            None, V, lo, hi, self.M[i_of], self.a_coef[i_of], self.gz[i_of]
        )
        finite = np.isfinite(a_lo) & np.isfinite(a_hi)
        a_lo, a_hi = np.where(finite, a_lo, 0.0), np.where(finite, a_hi, 0.0)
        self._state_a_range = (a_lo, a_hi)
        acc = self._actions(a_lo, a_hi)  # (n_states, n_a)
        n_a = acc.shape[1]
        s1, v1, acc = self._band_step(S[:, None], V[:, None], acc, dt)
        ok = np.broadcast_to(finite[:, None], acc.shape)
        self._C = dt * p.w_acc * acc**2 + _BLOCKED * ~ok
        self._C_T = np.ascontiguousarray(self._C.T)
        fi = s1 / self._ds
        # s1 >= s: the successor's cell is never before the state's (also
        # where s1 / ds rounds below an exact grid value).
        i0 = np.clip(np.floor(fi).astype(int), i_of[:, None], ns - 2)
        ws = np.clip(fi - i0, 0.0, 1.0)
        fj = v1 / p.dv
        m0 = np.clip(np.floor(fj).astype(int), 0, nv - 2)
        wv = np.clip(fj - m0, 0.0, 1.0)
        # Rows action-major (row j * n_states + q): the min over actions is
        # then a reduction over the outer axis of a (n_a, n_states) array
        # (measured 1.5x faster than state-major rows and a min over the
        # inner axis).
        rows = np.arange(n_a)[None, :] * len(S) + np.arange(len(S))[:, None]
        cols = [
            i0 * nv + m0,
            (i0 + 1) * nv + m0,
            i0 * nv + m0 + 1,
            (i0 + 1) * nv + m0 + 1,
        ]
        weights = [(1 - ws) * (1 - wv), ws * (1 - wv), (1 - ws) * wv, ws * wv]
        self._P = scipy.sparse.csr_matrix(
            (
                np.concatenate([w.ravel() for w in weights]),
                (np.tile(rows.ravel(), 4), np.concatenate([c.ravel() for c in cols])),
            ),
            shape=(len(S) * n_a, len(S)),
        )
        self._n_a = n_a
        self._S, self._V, self._i_of = S, V, i_of
        arrived = i_of == ns - 1
        self._stage_time = dt * p.w_time * ~arrived
        self._stage_time_cell = dt * p.w_time * (np.arange(ns) != ns - 1)
        togo = self.optimal.final_time - self.optimal.t_of_s(self.s_grid)
        self._terminal = p.w_time * togo[i_of]
        self.num_states = len(S)
        self._escapes = self._escape_cells()

    def _escape_cells(self) -> np.ndarray:
        """(n_states, 3, n_look) flat indices into an (n_look, n_s + 1)
        look-ahead occupancy of the grid cells of the three escape profiles
        of every DP state (`doomed_states`): full braking, coasting (a = 0)
        and full acceleration (riding the band's edge, as `_band_step`),
        stepped every look-ahead interval with the acceleration limits of
        the grid state nearest to the state reached. Cell i is the lower of
        the two cells bracketing the position (the DP's interpolation cells;
        `doomed_states` marks i when i or i + 1 is occupied); n_s, a free
        column, once the profile has reached the goal."""
        ns, nv = len(self.s_grid), len(self.v_grid)
        a_lo, a_hi = self._state_a_range
        steps = np.diff(np.concatenate([[0.0], _LOOKAHEAD]))
        flat = np.empty((self.num_states, 3, len(_LOOKAHEAD)), dtype=np.intp)
        for c, fraction in enumerate((-1.0, 0.0, 1.0)):
            s, v = self._S.copy(), self._V.copy()
            for j, dt in enumerate(steps):
                q = np.clip(np.rint(s / self._ds), 0, ns - 1).astype(int) * nv + (
                    np.clip(np.rint(v / self.params.dv), 0, nv - 1).astype(int)
                )
                acc = np.where(fraction < 0, -fraction * a_lo[q], fraction * a_hi[q])
                s, v, _ = self._band_step(s, v, acc, dt)
                i0 = np.clip(np.floor(s / self._ds).astype(int), 0, ns - 2)
                flat[:, c, j] = j * (ns + 1) + np.where(s >= self.s_f - 1e-9, ns, i0)
        return flat

    def doomed_states(self, later_occ: np.ndarray, q_lo: int = 0) -> np.ndarray:
        """(n_states - q_lo,) bool: the DP states from q_lo on from which none
        of the three escape profiles (`_escape_cells`) keeps out of
        `later_occ` ((n_look, n_s) bool, the occupancy at the look-ahead
        times after the horizon) until the look-ahead's end.

        The horizon's terminal cost: a state at the horizon's end that will
        be run into after it, whatever it does (a head-on obstacle sweeping
        the path down to below it, or one crossing where it must stop), is
        not a place to end the horizon in. Speed alone does not tell (the
        earlier rule penalised only slow states): a robot still moving into
        a head-on obstacle's future sweep is as lost as one waiting in it."""
        n_look, ns = later_occ.shape
        pad = np.zeros((n_look, ns + 1), dtype=bool)
        # Cell i is touched when the position lies in [s_i, s_{i+1}].
        pad[:, :ns] = later_occ
        pad[:, : ns - 1] |= later_occ[:, 1:]
        hit = pad.ravel().take(self._escapes[q_lo:]).any(axis=2)  # (n, 3)
        return hit.all(axis=1)

    def dp_backward(
        self,
        occupied: np.ndarray,
        s_ref_layers: np.ndarray,
        penalty=None,
        s_min: float = 0.0,
        later=None,
    ) -> list:
        """The backward recursion; returns W_k (cost-to-go at layer k+1 with
        the transition k -> k+1's blocked cells added) for k = 0..K-1.

        Only the states from the grid cell holding s_min [m] on are computed
        (the others are +inf in W_k): the profiles start at s0 >= s_min and
        never go back, and a successor's interpolation cell starts at or
        after its predecessor's, so nothing below that cell is ever read.

        occupied: (N+1, n_s) union occupancy (bool: occupied cells cost
        _BLOCKED) or the cost of touching each cell [s-equivalent]
        (`_cell_cost`); s_ref_layers: (K+1,) the reference progress at the
        DP layers [m]; penalty: optional (N+1, n_s) extra cost rate [1/s]
        per knot and cell (`_keep_penalty`); later: optional (n_look, n_s)
        bool, the occupancy at the look-ahead times after the horizon
        (`_LOOKAHEAD`): doomed terminal states (`doomed_states`) cost _SOFT.
        """
        p = self.params
        sub, K = p.dp_substeps, self.N // p.dp_substeps
        nv, n_a = len(self.v_grid), self._n_a
        i_lo = min(max(int(s_min / self._ds), 0), len(self.s_grid) - 2)
        q_lo = i_lo * nv
        ns = len(self.s_grid)
        cost = _cell_cost(occupied)
        # Blocked cells of every transition at once: (K, sub + 1, n_s) windows
        # of the knots k*sub .. (k+1)*sub. Everything but the transition
        # costs depends on the cell only: per cell, broadcast over the speeds.
        windows = np.lib.stride_tricks.sliding_window_view(
            cost[: K * sub + 1], sub + 1, axis=0
        )[::sub]  # (K, n_s, sub + 1)
        end_cost = windows.max(axis=2)[:, i_lo:, None]  # end cell, any knot
        block_stay = windows[:, :, 1:].max(axis=2)  # start cell at later knots
        s_cells = self.s_grid[i_lo:]
        stage = (
            self._stage_time_cell[i_lo:]
            + self.dp_dt * p.w_nominal * np.abs(s_cells - s_ref_layers[:K, None])
            + block_stay[:, i_lo:]
        )
        if penalty is not None:
            stage += self.dp_dt * penalty[: K * sub : sub][:, i_lo:]
        stage = stage[:, :, None]  # (K, cells, 1)
        P, C_T = self._P, self._C_T[:, q_lo:]
        if q_lo:
            # The rows of the states from q_lo on, for every action (one copy
            # per replan; the columns stay global, all >= q_lo).
            n = self.num_states
            rows = (np.arange(n_a)[:, None] * n + np.arange(q_lo, n)[None, :]).ravel()
            P = P[rows]
        n_cells = ns - i_lo
        V = self._terminal[q_lo:].reshape(n_cells, nv)
        if later is not None and np.any(later[:, i_lo:]):
            V = V + _SOFT * self.doomed_states(later, q_lo).reshape(n_cells, nv)
        W_layers = [None] * K
        for k in range(K - 1, -1, -1):
            W = np.empty(self.num_states)
            W[:q_lo] = np.inf
            np.add(V, end_cost[k], out=W[q_lo:].reshape(n_cells, nv))
            W_layers[k] = W
            V = (P @ W).reshape(n_a, -1)
            V += C_T
            V = V.min(axis=0).reshape(n_cells, nv) + stage[k]
        return W_layers

    def dp_backward_loops(
        self, occupied: np.ndarray, s_ref_layers: np.ndarray, s_min: float = 0.0
    ) -> list:
        """The same recursion as `dp_backward` (without its penalty),
        state by state and action by action in plain Python (the benchmark's
        unvectorised baseline)."""
        p = self.params
        i_lo = min(max(int(s_min / self._ds), 0), len(self.s_grid) - 2)
        q_lo = i_lo * len(self.v_grid)
        sub, K = p.dp_substeps, self.N // p.dp_substeps
        i_of = self._i_of.tolist()
        S = self._S.tolist()
        P = self._P.tocsr()
        indptr, indices, data = P.indptr.tolist(), P.indices.tolist(), P.data.tolist()
        C = self._C.tolist()
        stage = self._stage_time.tolist()
        dev = self.dp_dt * p.w_nominal
        n_a = self._n_a
        V = self._terminal.tolist()
        W_layers = [None] * K
        cost = _cell_cost(occupied)
        for k in range(K - 1, -1, -1):
            f = k * sub
            block_end = cost[f : f + sub + 1].max(axis=0).tolist()
            block_stay = cost[f + 1 : f + sub + 1].max(axis=0).tolist()
            W = [math.inf] * q_lo + [
                V[q] + block_end[i_of[q]] for q in range(q_lo, len(V))
            ]
            W_layers[k] = np.array(W)
            V_new = [0.0] * len(V)
            for q in range(q_lo, len(V)):
                best = math.inf
                for j in range(n_a):
                    r = j * len(V) + q
                    val = C[q][j]
                    for z in range(indptr[r], indptr[r + 1]):
                        val += data[z] * W[indices[z]]
                    if val < best:
                        best = val
                V_new[q] = (
                    best
                    + stage[q]
                    + dev * abs(S[q] - s_ref_layers[k])
                    + block_stay[i_of[q]]
                )
            V = V_new
        return W_layers

    def _interp_state(self, W: np.ndarray, s: float, v: float) -> float:
        nv = len(self.v_grid)
        fi = min(max(s / self._ds, 0.0), len(self.s_grid) - 1.000001)
        fj = min(max(v / self.params.dv, 0.0), nv - 1.000001)
        i, j = int(fi), int(fj)
        ws, wv = fi - i, fj - j
        q = i * nv + j
        return float(
            (1 - ws) * ((1 - wv) * W[q] + wv * W[q + 1])
            + ws * ((1 - wv) * W[q + nv] + wv * W[q + nv + 1])
        )

    def _lists(self):
        """Plain-Python copies of the grid data for the scalar forward pass."""
        if not hasattr(self, "_py"):
            self._py = (
                self.M.tolist(),
                self.a_coef.tolist(),
                self.gz.tolist(),
                self.v_max_grid.tolist(),
                self._fractions().tolist(),
            )
        return self._py

    def _uniform(self, values: list, x: float) -> float:
        fi = min(max(x / self._ds, 0.0), len(values) - 1.000001)
        i = int(fi)
        w = fi - i
        return (1.0 - w) * values[i] + w * values[i + 1]

    def _state_accel_range(self, s: float, v: float) -> tuple[float, float]:
        lo, hi = self.limits.at(s, v)
        M_l, a_l, gz_l, _, _ = self._lists()
        M, a, gz = self._uniform(M_l, s), self._uniform(a_l, s), self._uniform(gz_l, s)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            # Beyond the friction limit at this speed: brake as the actuators allow.
            lo, hi = -self.robot.U2, -self.robot.U2
        return (lo - a * v * v - gz) / M, (hi - a * v * v - gz) / M

    def dp_forward(self, W_layers, s0: float, v0: float, a0: float):
        """Forward pass from the exact state; returns (s, v, a) at the DP
        layers (a per layer interval) and the cost-to-go [s] of the first
        choice (>= the blocked cost when no profile avoids the occupancy).

        Scalar Python (7 candidates per layer): cheaper than numpy calls on
        such short arrays."""
        p = self.params
        dt = self.dp_dt
        s_f = self.s_f
        w_acc, w_jerk = dt * p.w_acc, dt * p.w_jerk
        _, _, _, vmax_l, fractions = self._lists()
        # A robot rolling back by the tracking law's overshoot plans from rest.
        v0 = max(v0, 0.0)
        s_out, v_out, a_out = [s0], [v0], []
        s, v, a_prev = s0, v0, a0
        cost0 = None
        for W in W_layers:
            a_lo, a_hi = self._state_accel_range(s, v)
            top = max(a_lo, a_hi)
            best, best_step = math.inf, None
            for f in fractions:
                acc = -f * a_lo if f < 0 else f * a_hi
                acc = min(max(acc, a_lo), top)
                v1 = v + acc * dt
                if v1 < 0.0:
                    # Stops within the layer (acc < 0 here: v >= 0).
                    s1, v1 = s + v * v / (-2.0 * acc), 0.0
                else:
                    s1 = s + 0.5 * (v + v1) * dt
                s1 = min(s1, s_f)
                cap = self._uniform(vmax_l, s1)
                if v1 > cap:
                    # Ride the band's edge (`_band_step`).
                    v1 = cap
                    s1 = min(s + 0.5 * (v + v1) * dt, s_f)
                    acc = (v1 - v) / dt
                jerk = (acc - a_prev) / dt
                val = (
                    w_acc * acc * acc
                    + w_jerk * jerk * jerk
                    + self._interp_state(W, s1, v1)
                )
                if val < best:
                    best, best_step = val, (acc, s1, v1)
            if best_step is None:
                # Above the band already: brake hardest.
                acc = a_lo
                s1, v1 = _step(s, v, acc, dt, s_f)
                best, best_step = _BLOCKED, (acc, float(s1), float(v1))
            if cost0 is None:
                cost0 = best
            acc, s, v = best_step
            a_out.append(acc)
            s_out.append(s)
            v_out.append(v)
            a_prev = acc
        return np.array(s_out), np.array(v_out), np.array(a_out), float(cost0)

    def _fine_profile(self, s_l, v_l, a_l):
        """The DP layers' constant-acceleration profile at the dt_plan knots."""
        p = self.params
        sub = p.dp_substeps
        k = np.arange(self.N + 1) // sub
        k = np.minimum(k, len(a_l) - 1)
        h = self.tau - k * self.dp_dt
        a = a_l[k]
        s, v = _step(s_l[k], v_l[k], a, h, self.s_f)
        # Stopped within the interval: acceleration 0 from there on.
        a = np.where((v <= 0.0) & (a < 0.0), 0.0, a)
        s[-1], v[-1] = s_l[-1], v_l[-1]
        return s, v, a

    def brake_profile(self, s0: float, v0: float):
        """Maximum braking from (s0, v0) at the dt_plan knots, then rest."""
        dt = self.params.dt_plan
        s, v = [s0], [v0]
        a = []
        for _ in range(self.N):
            a_lo, _ = self._state_accel_range(s[-1], v[-1])
            acc = min(a_lo, 0.0) if v[-1] > 0 else 0.0
            s1, v1 = _step(s[-1], v[-1], acc, dt, self.s_f)
            a.append(acc)
            s.append(float(s1))
            v.append(float(v1))
        a.append(0.0)
        return np.array(s), np.array(v), np.array(a)

    # ------------------------------------------------------------ occupancy
    def occupancy(self, estimates, covariances) -> list:
        """Per obstacle (N+1, n_s) occupancy from the estimates (None for an
        unknown obstacle: no cells), inflation included."""
        return self.occupancy_levels(estimates, covariances)[0]

    def occupancy_levels(
        self, estimates, covariances, times=None, s_min: float = 0.0
    ) -> tuple[list, list, list]:
        """Per obstacle the (n_t, n_s) occupancies (inflated, hard, contact):
        closer than `clearance + min(k_sigma sigma(t), inflation_max)`, closer
        than `clearance`, and overlapping, to the predicted footprint, at
        `times` [s] from now
        (default the N+1 knots). Only the cells from the one holding s_min
        [m] on are evaluated (the others are left free): a robot at s_min
        never goes back."""
        p = self.params
        times = self.tau if times is None else np.asarray(times, float)
        n_s = len(self.s_grid)
        i_lo = min(max(int(s_min / self._ds), 0), n_s - 2)
        robot = self.robot_grid
        if i_lo:
            robot = robot.take(np.arange(i_lo, n_s))
        soft, hard, contact = [], [], []
        for polygon, est, cov in zip(self.obstacles, estimates, covariances):
            if est is None:
                soft.append(np.zeros((len(times), n_s), dtype=bool))
                hard.append(soft[-1])
                contact.append(soft[-1])
                continue
            poses, sigma = predict_poses(est, cov, times)
            inflation = np.minimum(p.k_sigma * sigma, p.inflation_max)
            posed = pose_footprints(polygon, poses[:, 0], poses[:, 1], poses[:, 2])
            c, h, s = occupancy_levels_from_posed(
                robot, posed, self.clearance, self.clearance + inflation, core=0.0
            )
            if i_lo:
                pad = np.zeros((len(times), i_lo), bool)
                c, h, s = (np.concatenate([pad, x], axis=1) for x in (c, h, s))
            contact.append(c)
            hard.append(h)
            soft.append(s)
        return soft, hard, contact

    def profile_blocked(self, occupied: np.ndarray, s_prof: np.ndarray) -> bool:
        """Whether a profile at the knots touches an occupied cell (the
        cells bracketing s_k at knots k and k+1, and s_{k+1} at knot k)."""
        fi = np.clip(s_prof / self._ds, 0.0, len(self.s_grid) - 1.000001)
        i0 = fi.astype(int)
        k = np.arange(len(s_prof))
        occ = occupied
        here = occ[k, i0] | occ[k, i0 + 1]
        later = occ[k[1:], i0[:-1]] | occ[k[1:], i0[:-1] + 1]
        earlier = occ[k[:-1], i0[1:]] | occ[k[:-1], i0[1:] + 1]
        return bool(here[1:].any() or later.any() or earlier.any())

    def decisions(self, occupancies, s_prof) -> np.ndarray:
        """Per obstacle PASS / YIELD / NONE for a profile at the knots."""
        out = np.zeros(len(occupancies), dtype=int)
        s = self.s_grid
        for j, occ in enumerate(occupancies):
            rows = np.flatnonzero(occ.any(axis=1))
            if len(rows) == 0:
                continue
            front = behind = 0
            for k in rows:
                cells = s[occ[k]]
                if cells.max() <= s_prof[k]:
                    front += 1
                elif cells.min() >= s_prof[k]:
                    behind += 1
            out[j] = PASS if front > behind else YIELD
        return out

    def corridor(self, occupied: np.ndarray, s_prof: np.ndarray):
        """At each knot, the free s-interval containing the profile [m],
        tightened between knots (the robot moves forward, so the lower bound
        of knot k+1 and the upper bound of knot k-1 also hold at knot k)."""
        ns = len(self.s_grid)
        idx = np.arange(ns)
        last = np.maximum.accumulate(np.where(occupied, idx, -1), axis=1)
        first = np.minimum.accumulate(np.where(occupied, idx, ns)[:, ::-1], axis=1)[
            :, ::-1
        ]
        i0 = np.clip((s_prof / self._ds).astype(int), 0, ns - 2)
        k = np.arange(len(s_prof))
        lo_i = last[k, i0]
        hi_i = first[k, i0 + 1]
        lo = np.where(lo_i < 0, 0.0, self.s_grid[np.minimum(lo_i + 1, ns - 1)])
        hi = np.where(hi_i >= ns, self.s_f, self.s_grid[np.maximum(hi_i - 1, 0)])
        lo_t = lo.copy()
        lo_t[:-1] = np.maximum(lo[:-1], lo[1:])
        hi_t = hi.copy()
        hi_t[1:] = np.minimum(hi[1:], hi[:-1])
        lo_t = np.minimum(lo_t, s_prof)
        hi_t = np.maximum(hi_t, s_prof)
        return lo_t, hi_t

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
        tail = np.arange(1, m + 1) * dt
        s = np.concatenate([s_p[m:], np.minimum(s_p[-1] + v_p[-1] * tail, self.s_f)])
        v = np.concatenate([v_p[m:], np.full(m, v_p[-1])])
        a = np.concatenate([a_p[m:], np.zeros(m)])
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

    def initial_retiming(self) -> tuple[float, float, float]:
        """The re-timing (t0, sigma0, k) that reproduces the nominal plan."""
        return 0.0, 0.0, self.optimal.final_time / self.nominal.final_time

    def retiming_from(self, t: float, s: float) -> tuple[float, float, float]:
        """The nominal re-timed from (t [s], s [m]) to arrive at the nominal
        final time T if the time-optimal remainder allows, else as early as
        it allows: (t0, sigma0, k) with reference s_opt(sigma0 + k (t' - t0))."""
        sigma0 = float(self.optimal.t_of_s(min(max(s, 0.0), self.s_f)))
        remaining_opt = self.optimal.final_time - sigma0
        remaining_nom = self.nominal.final_time - t
        k = 1.0 if remaining_nom <= remaining_opt else remaining_opt / remaining_nom
        return float(t), sigma0, float(max(k, 1e-3))

    def reference_at(self, retiming, times):
        """(s, v, a) of the re-timed nominal at absolute times [s]:
        s_opt(sigma0 + k (t - t0)), k s_opt', k^2 s_opt''."""
        t0, sigma0, k = retiming
        sig = np.maximum(sigma0 + k * (np.asarray(times, float) - t0), 0.0)
        opt = self.optimal
        return (
            np.asarray(opt.s_n(sig), float),
            k * np.asarray(opt.v_n(sig), float),
            k * k * np.asarray(opt.vdot_n(sig), float),
        )

    def reference(self, t: float, retiming):
        """The re-timed nominal at the knots t + tau: (s, v, a)."""
        return self.reference_at(retiming, t + self.tau)

    def _keep_penalty(self, occs, previous) -> np.ndarray | None:
        """Per knot and cell, w_keep for being on the other side of an obstacle
        than the previous replan decided (decision hysteresis)."""
        w = self.params.w_keep
        if previous is None or w == 0:
            return None
        pen = np.zeros((self.N + 1, len(self.s_grid)))
        s = self.s_grid
        for occ, dec in zip(occs, previous):
            if dec == NONE:
                continue
            rows = np.flatnonzero(occ.any(axis=1))
            for k in rows:
                cells = s[occ[k]]
                if dec == PASS:
                    pen[k, s < cells.min()] += w
                else:
                    pen[k, s > cells.max()] += w
        return pen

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
    ) -> Plan:
        """Replan at time t [s] from (s0 [m], v0 [m/s], a0 [m/s^2]).

        estimates / covariances: per obstacle the estimator's 8-vector and
        8x8 covariance (None for an unknown obstacle). retiming: the
        reference (t0, sigma0, k) (`retiming_from`; None: the nominal plan).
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
        """
        if retiming is None:
            retiming = self.initial_retiming()
        # The profiles never reverse: a robot rolling back (the tracking law's
        # overshoot) is planned from rest.
        v0 = max(float(v0), 0.0)
        start = time.perf_counter()
        timings = {}
        occs, hards, contacts = self.occupancy_levels(estimates, covariances, s_min=s0)
        timings["occupancy"] = (time.perf_counter() - start) * 1e3
        n_s = len(self.s_grid)
        union = np.zeros((self.N + 1, n_s), dtype=bool)
        hard = np.zeros((self.N + 1, n_s), dtype=bool)
        contact = np.zeros((self.N + 1, n_s), dtype=bool)
        for occ, h, c in zip(occs, hards, contacts):
            union |= occ
            hard |= h
            contact |= c
        s_ref, v_ref, a_ref = self.reference(t, retiming)
        nan = np.full(self.N + 1, np.nan)

        def finish(status, s, v, a, jerk_form, cost, lo, hi, qp_result="", made_at=t):
            return Plan(
                status=status,
                t0=t,
                tau=self.tau,
                s=s,
                v=v,
                a=a,
                jerk_form=jerk_form,
                decisions=self.decisions(occs, s),
                cost=cost,
                solve_ms=(time.perf_counter() - start) * 1e3,
                corridor_lo=lo,
                corridor_hi=hi,
                occupied=union if keep_occupancy else None,
                qp_result=qp_result,
                timings=timings,
                made_at=made_at,
            )

        close = not resuming or abs(v0 - v_ref[0]) <= self.params.resume_speed_tol
        if close and not self.profile_blocked(union, s_ref):
            # Nothing planned: cost 0 (a defined value for the log; status 0
            # says the reference is the nominal).
            return finish(PLAN_NOMINAL, s_ref, v_ref, a_ref, False, 0.0, nan, nan)
        kept = self._kept(t, s0, v0, previous, union, hard, contact)
        if kept is not None:
            status, s_k, v_k, a_k, jerk_k, cost_k, made_at = kept
            return finish(
                status, s_k, v_k, a_k, jerk_k, cost_k, nan, nan, "kept", made_at
            )
        sub = self.params.dp_substeps
        t1 = time.perf_counter()
        later_soft, _, _ = self.occupancy_levels(
            estimates, covariances, self.tau[-1] + _LOOKAHEAD, s_min=s0
        )
        later = np.zeros((len(_LOOKAHEAD), n_s), dtype=bool)
        for occ in later_soft:
            later |= occ
        timings["lookahead"] = (time.perf_counter() - t1) * 1e3
        t1 = time.perf_counter()
        cell_cost = _SOFT * union
        cell_cost[hard] = _CLEAR
        cell_cost[contact] = _BLOCKED
        W = self.dp_backward(
            cell_cost,
            s_ref[::sub],
            self._keep_penalty(occs, previous_decisions),
            s_min=s0,
            later=later,
        )
        t2 = time.perf_counter()
        s_l, v_l, a_l, cost = self.dp_forward(W, s0, v0, a0)
        t3 = time.perf_counter()
        timings["dp_backward"] = (t2 - t1) * 1e3
        timings["dp_forward"] = (t3 - t2) * 1e3
        s_dp, v_dp, a_dp = self._fine_profile(s_l, v_l, a_l)
        if cost >= 0.5 * _BLOCKED or self.profile_blocked(contact, s_dp):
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
        if ok:
            return finish(PLAN_QP, s_q, v_q, a_q, True, cost, lo, hi, name)
        return finish(PLAN_DP, s_dp, v_dp, a_dp, False, cost, lo, hi, name)
