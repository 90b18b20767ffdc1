"""Numerical verification of the paper's Lyapunov claims (spec 3.2, 3.3, 5; issue 6).

`verify(scenario)` runs five checks and returns a `VerificationReport`
(`pfs-drake verify SCENARIO --out DIR` writes it as `lyapunov.json` plus figures):

1. `trajectory_derivatives`: along the simulated PFS run (and along a run of the
   unsaturated alarming law with the true obstacle motion, because on a scenario
   like the case study every alarming tick of the PFS run is saturated), at every
   control tick, per mode:
     (a) the analytic derivative (58) or (66) at the logged state,
     (b) dV/dt by automatic differentiation (`AutoDiffXd`) of V(s, v, t) and the
         plant's `EvalTimeDerivatives` at the APPLIED input, by the chain rule
         dV/dt = V_s sdot + V_v vdot + V_t,
     (c) the forward difference of the logged V over the hold interval.
   (58)/(66) assume the law is the applied input; where it was saturated the
   claim does not apply, and those ticks are reported apart: there (a) is
   corrected for the applied input, dV/dt = (58)/(66) + (V_v / M) (u - u_cmd),
   and compared with (b).
2. `decrease_maps`: dV/dt of the closed loop (unsaturated law) on an (s, v) grid
   inside the band at one frozen time, by one `BatchEvalTimeDerivatives` call
   of the plant, one map per mode.
3. `gain_conditions`: (61), (67), a_0 (69), S_0 (69), Vbar (74), region (70) and
   the sufficient conditions for the decrease (76) derived from (66).
4. `stationary_equilibria`: the roots of (73) for the scenario's obstacle made
   stationary, and a run of the alarming law converging to one of them.
5. `switching`: V at each mode switch, the number of switches, chattering.

The derivations (the applied-input correction, the zero-order-hold tolerance of
the finite difference, the decrease conditions replacing the illegible
(77)-(79)) are in docs/lyapunov.md. Units: SI throughout (m, s, kg, N, J, W).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import Parallelism
from pydrake.systems.analysis import (
    BatchEvalTimeDerivatives,
)
from scipy.optimize import brentq

from pfs_drake.control import laws
from pfs_drake.control.controller import ControllerState
from pfs_drake.control.laws import ALARMING, TRACKING, PfsGains, c_upper_bound
from pfs_drake.estimation.estimator import transition_matrix, wrap_angle
from pfs_drake.model.dynamics import PathDynamics, path_coefficients
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.offline.plan import OfflinePlan, plan_offline
from pfs_drake.prediction.classifier import AlarmClassifier
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.scenario import (
    Scenario,
    build_alarm_params,
    build_gains,
    build_obstacle_motion,
    build_obstacle_polygon,
)
from pfs_drake.sim.diagram import DiagramOptions
from pfs_drake.sim.simulate import DiagramRun, run_diagram, simulate, tick_rows

MODE_NAMES = {TRACKING: "tracking", ALARMING: "alarming"}
CHECK_NAMES = (
    "trajectory_derivatives",
    "decrease_maps",
    "gain_conditions",
    "stationary_equilibria",
    "switching",
)
PASS, FAIL, NOT_APPLICABLE, SKIPPED = "pass", "fail", "not_applicable", "skipped"


@dataclass(frozen=True)
class VerifyOptions:
    """Tolerances and choices of the checks (see docs/lyapunov.md for why).

    Attributes:
        exact_rtol: largest relative disagreement [-] between (58)/(66) and the
            AutoDiff chain rule at the same state and input. Both are a dozen
            double-precision operations on the same numbers, so they agree to
            ~1e-15 of the summed terms; 1e-9 leaves six orders for cancellation
            and still catches an input error of one part in 1e9.
        zoh_ratio_tol: largest |FD - (b)| / (variation of dV/dt over the hold
            interval) [-]. The forward difference over a zero-order-hold interval
            is the interval mean of dV/dt, which lies within the range of dV/dt
            over the interval (ratio <= 1); 2 allows for the curvature estimate.
        map_time: time of the frozen obstacle pose for the decrease maps [s];
            None: the alarming tick with the smallest estimated distance (or of
            the smallest true distance when nothing alarmed).
        map_points: (n_s, n_v) grid of the decrease maps.
        decrease_samples: random states to test the derived decrease conditions.
        stationary_position: world (x, y) [m] of the stationary obstacle of
            check 4; None: where the scenario's first obstacle is when the robot
            on the nominal plan comes closest to it (the obstacle "stops there").
        stationary_duration: length of the stationary-obstacle run [s].
        stationary_start: (s0 [m], v0 [m/s]) of that run; None: the path start
            at the scenario's start speed.
        convergence_s, convergence_v: the run has converged to an equilibrium
            s_e when |s - s_e| <= convergence_s [m] and |v| <= convergence_v
            [m/s] at its end; None: the scenario's arrival tolerances.
        chatter_rate: more than this many mode switches within any 1 s window
            is chattering [1/s].
        strict: also fail check 3 when the derived decrease conditions do not
            cover every alarming state of the run (by default they are reported).
        seed: seed of the random samples [-].
    """

    exact_rtol: float = 1e-9
    zoh_ratio_tol: float = 2.0
    map_time: float | None = None
    map_points: tuple = (161, 121)
    decrease_samples: int = 20000
    stationary_position: tuple | None = None
    stationary_duration: float = 40.0
    stationary_start: tuple | None = None
    convergence_s: float | None = None
    convergence_v: float | None = None
    chatter_rate: float = 5.0
    strict: bool = False
    seed: int = 0

    def __post_init__(self):
        for name in (
            "exact_rtol",
            "zoh_ratio_tol",
            "stationary_duration",
            "chatter_rate",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(
                    f"verify.{name} must be positive and finite, got {value}"
                )
        for name in ("convergence_s", "convergence_v"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"verify.{name} must be positive, got {value}")
        if self.map_time is not None and not (
            np.isfinite(self.map_time) and self.map_time >= 0
        ):
            raise ValueError(f"verify.map_time must be >= 0 s, got {self.map_time}")
        if len(self.map_points) != 2 or min(self.map_points) < 5:
            raise ValueError(
                f"verify.map_points must be two sizes >= 5, got {self.map_points}"
            )
        if self.decrease_samples < 100:
            raise ValueError(
                f"verify.decrease_samples must be >= 100, got {self.decrease_samples}"
            )
        for name, size in (("stationary_position", 2), ("stationary_start", 2)):
            value = getattr(self, name)
            if value is not None and (
                len(value) != size or not np.all(np.isfinite(value))
            ):
                raise ValueError(
                    f"verify.{name} must be {size} finite numbers, got {value}"
                )


# ---------------------------------------------------------------------------
# Lyapunov functions (54), (60), their analytic derivatives (58), (66), and
# dV/dt by AutoDiffXd + the plant's EvalTimeDerivatives.


def active_rows(rows: np.ndarray) -> np.ndarray:
    """The alarming obstacles' rows (F_a > 1/2, the controller's rule), (k, 6)."""
    rows = np.asarray(rows, float).reshape(-1, 6)
    return rows[rows[:, 0] > 0.5]


def _lift(value: float, gradient) -> AutoDiffXd:
    return AutoDiffXd(float(value), np.asarray(gradient, dtype=float))


class LyapunovRates:
    """V, (58)/(66) and dV/dt by AutoDiffXd with the plant's EvalTimeDerivatives.

    The AutoDiff variables are (s, v, t). M(s) = m + I_c f(s)^2 enters with its
    path derivative M'(s) = 2 I_c f f' (from `Path.point`, I_c' = 0), the
    nominal with ds_n/dt = v_n and dv_n/dt = vdot_n, each alarming distance with
    (dd/ds, dd/dt); (sdot, vdot) come from `PathDynamics.EvalTimeDerivatives`
    at the given input, so the rate is the true one for that input.
    """

    def __init__(self, offline: OfflinePlan, gains: PfsGains):
        self.path, self.robot, self.gains = offline.path, offline.robot, gains
        self.s_f = offline.path.length
        self.plant = PathDynamics(offline.path, offline.robot)
        self.context = self.plant.CreateDefaultContext()
        self._u = self.plant.get_input_port(0)

    def coefficients(self, s: float) -> tuple[float, float, float]:
        """(M [kg], M' [kg/m], a [kg/m]) at s [m]."""
        q = self.path.point(s)
        I_c = self.robot.I_c
        M, a, _ = path_coefficients(self.path, self.robot, s)
        return float(M), 2.0 * I_c * q.f * q.f_prime, float(a)

    def lyapunov_ad(self, mode: int, s: float, v: float, nominal, rows) -> AutoDiffXd:
        """The active V at (s, v, t) as AutoDiffXd with gradient [V_s, V_v, V_t]:
        the law's own V (`control.laws`) evaluated on AutoDiffXd inputs."""
        M, dM, a = self.coefficients(s)
        S, Vel, Mad = _lift(s, [1, 0, 0]), _lift(v, [0, 1, 0]), _lift(M, [dM, 0, 0])
        if mode == TRACKING:
            s_n, v_n, vdot_n = (float(x) for x in nominal)
            return laws.tracking_law(
                Mad,
                a,
                0.0,
                S,
                Vel,
                _lift(s_n, [0, 0, v_n]),
                _lift(v_n, [0, 0, vdot_n]),
                vdot_n,
                self.gains,
            ).V
        act = active_rows(rows)
        d = np.array([_lift(r[3], [r[4], 0, r[5]]) for r in act], dtype=object)
        return laws.alarming_law(
            Mad, a, 0.0, S, Vel, self.s_f, d, act[:, 4], act[:, 5], self.gains
        ).V

    def state_rate(self, s: float, v: float, u: float) -> np.ndarray:
        """[sdot, vdot] of the plant at (s, v) and input u [N]."""
        self.context.SetContinuousState([s, v])
        self._u.FixValue(self.context, [float(u)])
        return self.plant.EvalTimeDerivatives(self.context).CopyToVector()

    def rate(self, mode: int, s: float, v: float, u: float, nominal, rows):
        """(dV/dt [W], sum of |chain-rule terms| [W], V [J]) at input u.

        The sum of absolute terms is the scale of the rounding error of dV/dt.
        """
        V = self.lyapunov_ad(mode, s, v, nominal, rows)
        grad = V.derivatives()
        xdot = self.state_rate(s, v, u)
        terms = np.array([grad[0] * xdot[0], grad[1] * xdot[1], grad[2]])
        return float(terms.sum()), float(np.abs(terms).sum()), V.value()

    def law(self, mode: int, s: float, v: float, nominal, rows) -> laws.LawValues:
        """The mode's law (`control.laws`) at the state (s [m], v [m/s]), the
        nominal [s_n, v_n, vdot_n] and the alarm rows (F_a > 1/2 alarming)."""
        M, dM, a = self.coefficients(s)
        gz = float(path_coefficients(self.path, self.robot, s)[2])
        if mode == TRACKING:
            s_n, v_n, vdot_n = (float(x) for x in nominal)
            return laws.tracking_law(
                M, a, gz, s, v, s_n, v_n, vdot_n, self.gains, M_s=dM
            )
        act = active_rows(rows)
        return laws.alarming_law(
            M,
            a,
            gz,
            s,
            v,
            self.s_f,
            act[:, 3],
            act[:, 4],
            act[:, 5],
            self.gains,
            M_s=dM,
        )

    def analytic(
        self, mode: int, s: float, v: float, nominal, rows
    ) -> tuple[float, float]:
        """((58) or (66) [W], V [J]) at the state (the law assumed applied)."""
        law = self.law(mode, s, v, nominal, rows)
        return float(law.Vdot), float(law.V)

    def input_sensitivity(self, mode: int, s: float, v: float, nominal, rows):
        """d(dV/dt)/du = V_v / M [m/s] at the state (`laws.input_sensitivity`)."""
        M = self.coefficients(s)[0]
        return float(laws.input_sensitivity(self.law(mode, s, v, nominal, rows), M))


# ---------------------------------------------------------------------------
# Trajectories: the PFS diagram's run, and runs of one law with the true obstacles.


@dataclass
class TrajectoryRecord:
    """One run, one row per control tick (row k: state at t_k, outputs of t_k).

    Attributes:
        label: what produced it.
        t, s, v: tick time [s], state [m, m/s].
        nominal: (n, 3) [s_n, v_n, vdot_n] the controller read.
        u_cmd, u: the law's command and the applied (held) input [N].
        mode: 0 tracking, 1 alarming.
        V, Vdot: the controller's reported V [J] and (58)/(66) [W].
        rows: (n, n_obstacles, 6) the alarm rows the controller read.
        jump: (n-1,) True where something V depends on jumps inside (t_k, t_k+1]
            (an estimator measurement update, a change of the alarming set).
        true_distance: (n,) true distance to the nearest obstacle [m] (or nan).
        tau: (n,) the plan's time shift the tracking law used [s]
            (`resume: retime`; 0 otherwise): its nominal is the plan at t - tau.
    """

    label: str
    t: np.ndarray
    s: np.ndarray
    v: np.ndarray
    nominal: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    mode: np.ndarray
    V: np.ndarray
    Vdot: np.ndarray
    rows: np.ndarray
    jump: np.ndarray
    true_distance: np.ndarray
    tau: np.ndarray | None = None

    def __post_init__(self):
        if self.tau is None:
            self.tau = np.zeros(len(self.t))

    @property
    def saturated(self) -> np.ndarray:
        """u != u_cmd: the law was not the applied input."""
        return self.u != self.u_cmd

    def __len__(self) -> int:
        return len(self.t)


def _estimate_jumps(estimates: list[np.ndarray], t: np.ndarray) -> np.ndarray:
    """(n-1,) True where an estimate is not the constant-acceleration prediction
    of the previous tick's (a measurement update or an initialization)."""
    jump = np.zeros(max(len(t) - 1, 0), bool)
    for est in estimates:  # (n, 8)
        for k in range(len(t) - 1):
            predicted = transition_matrix(t[k + 1] - t[k]) @ est[k]
            diff = est[k + 1] - predicted
            diff[6] = wrap_angle(diff[6])
            if np.max(np.abs(diff)) > 1e-9 * (1.0 + np.max(np.abs(est[k + 1]))):
                jump[k] = True
    return jump


def trajectory_record(run: DiagramRun, label: str) -> TrajectoryRecord:
    """The ticks of a `DiagramRun` as a `TrajectoryRecord` (row k: the tick at
    t_k), from the controller's stamped `tick` output (`sim.logs`): its
    sample, the nominal and the alarm rows the law used (F_a as forced), its
    outputs; the input applied on [t_k, t_k+1) (`u`, logged at t_k+1); and, at
    t_k, the estimates (for `jump`) and the true distance. With true obstacles
    (`DiagramOptions.true_obstacles`) the true distance is the one the law
    read (the classifier's, clipped at 0)."""
    t, inputs, held = tick_rows(run)
    n, n_obs = len(t), len(run.handles.obstacle_polygons)
    width = len(ControllerState.get_fields())
    tick = run.log("tick")[1][:, held]
    x = ControllerState(tick[:width])
    rows = tick[width:].T.reshape(n, n_obs, 6)
    active = rows[:, :, 0] > 0.5
    jump = np.any(active[1:] != active[:-1], axis=1)
    if run.handles.options.true_obstacles:
        true_d = np.min(rows[:, :, 3], axis=1) if n_obs else np.full(n, np.nan)
    else:
        estimates = [run.log(f"estimate_{j}")[1][:, inputs].T for j in range(n_obs)]
        jump |= _estimate_jumps(estimates, t)
        true_d = run.log("true_distance")[1][0, inputs]
    return TrajectoryRecord(
        label=label,
        t=t,
        s=x.s,
        v=x.v,
        nominal=np.column_stack([x.s_n, x.v_n, x.vdot_n]),
        u_cmd=x.u_cmd,
        u=run.log("u")[1][0, held],
        mode=np.rint(x.mode).astype(int),
        V=x.V,
        Vdot=x.Vdot,
        rows=rows,
        jump=jump,
        true_distance=true_d,
        tau=x.tau,
    )


def simulate_pfs(scenario: Scenario, offline: OfflinePlan, controller: str = "pfs"):
    """Run the scenario's PFS diagram as `simulate.simulate` does (same seeds,
    integrator, arrival monitor), keeping what the controller read per
    obstacle (the CSV log keeps the nearest obstacle only).

    Returns (TrajectoryRecord, PfsHandles).
    """
    result = simulate(scenario, controller=controller, offline=offline)
    return trajectory_record(result.run, f"{controller} diagram"), result.handles


def run_forced_law(
    scenario: Scenario,
    offline: OfflinePlan,
    *,
    mode: str,
    s0: float,
    v0: float,
    t0: float,
    t_end: float,
    label: str = "",
) -> TrajectoryRecord:
    """Simulate one PFS law on the scenario's diagram (`MakePfsDiagram` with
    `DiagramOptions`: forced `mode`, no saturation, true obstacle states, no
    wheels) from (s0 [m], v0 [m/s]) at t0 [s] (rounded to a control tick) to
    t_end [s], without the arrival stop."""
    period = scenario.controller.period
    t0 = round(t0 / period) * period  # ticks land on multiples of the period
    options = DiagramOptions(
        true_obstacles=True,
        saturation=False,
        forced_mode=mode,
        wheels=False,
        initial_state=(s0, v0),
        horizon=t_end + 1.0,
    )
    run = run_diagram(
        scenario, "pfs", offline, options, t0=t0, t_end=t_end, stop_at_goal=False
    )
    return trajectory_record(
        run, label or f"{mode} law (unsaturated, true obstacle motion)"
    )


# ---------------------------------------------------------------------------
# Check 1: derivatives along trajectories.


def _rel(x, y, floor):
    """|x - y| / max(|x|, |y|, floor), 0 where both are 0."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    den = np.maximum(np.maximum(np.abs(x), np.abs(y)), floor)
    diff = np.abs(x - y)
    return np.divide(diff, den, out=np.zeros_like(diff), where=den > 0)


def _max_at(values, t, mask):
    """(max over mask, t at the max) or (None, None) for an empty mask."""
    if not np.any(mask):
        return None, None
    i = np.flatnonzero(mask)[int(np.argmax(values[mask]))]
    return float(values[i]), float(t[i])


@dataclass
class DerivativeSeries:
    """Per-tick (a), (b), (c) of one record (check 1), for the JSON and figures.

    analytic: (58)/(66) at the tick [W]; corrected: the same plus the applied-
    input term [W]; autodiff: (b) at the applied input [W]; scale: sum of the
    absolute chain-rule terms [W]; V_recomputed [J]; overlap: ticks where an
    alarming obstacle overlaps the robot (d = 0 is clipped, so V_alarm is not
    differentiable and (66) is not its derivative); fd: (n-1,) forward
    difference of the logged V [W]; autodiff_end: (n-1,) (b) at t_k+1 with the
    input of t_k held [W]; fd_reason: (n-1,) 0 compared, else why not
    (`FD_EXCLUDED`); zoh_ratio: (n-1,) |fd - (b)| / ZOH allowance [-].
    """

    record: TrajectoryRecord
    analytic: np.ndarray
    corrected: np.ndarray
    autodiff: np.ndarray
    scale: np.ndarray
    V_recomputed: np.ndarray
    overlap: np.ndarray
    fd: np.ndarray
    autodiff_end: np.ndarray
    fd_reason: np.ndarray
    zoh_ratio: np.ndarray

    @property
    def fd_used(self) -> np.ndarray:
        """(n-1,) intervals whose forward difference is compared."""
        return self.fd_reason == 0


# Why an interval's forward difference is not compared (fd_reason codes).
FD_EXCLUDED = {
    1: "next to a mode switch",
    2: "estimator update or alarm-set change",
    3: "obstacle overlap (d clipped at 0)",
}


def _overlap(record: TrajectoryRecord) -> np.ndarray:
    if record.rows.shape[1] == 0:
        return np.zeros(len(record), bool)
    touching = np.any(
        (record.rows[:, :, 0] > 0.5) & (record.rows[:, :, 3] <= 0.0), axis=1
    )
    return touching & (record.mode == ALARMING)


def derivative_series(
    record: TrajectoryRecord, rates: LyapunovRates, nominal_plan=None
) -> DerivativeSeries:
    """Evaluate (a), (b), (c) at every tick of `record`.

    `nominal_plan` (a `NominalPlan`): the plan the record's nominal came from;
    its acceleration is piecewise constant and may change inside a hold
    interval, which moves V_track's derivative by M (v - v_n) times that change.
    """
    n = len(record)
    analytic, corrected, autodiff, scale, V_re, sens = (np.zeros(n) for _ in range(6))
    for k in range(n):
        m, s, v = int(record.mode[k]), float(record.s[k]), float(record.v[k])
        analytic[k], V_re[k] = rates.analytic(
            m, s, v, record.nominal[k], record.rows[k]
        )
        sens[k] = rates.input_sensitivity(m, s, v, record.nominal[k], record.rows[k])
        corrected[k] = analytic[k] + sens[k] * (record.u[k] - record.u_cmd[k])
        autodiff[k], scale[k], _ = rates.rate(
            m, s, v, record.u[k], record.nominal[k], record.rows[k]
        )
    overlap = _overlap(record)
    if n < 2:
        empty = np.zeros(0)
        return DerivativeSeries(
            record,
            analytic,
            corrected,
            autodiff,
            scale,
            V_re,
            overlap,
            empty,
            empty,
            np.zeros(0, int),
            empty,
        )
    fd = np.diff(record.V) / np.diff(record.t)
    end, sens_end = np.zeros(n - 1), np.zeros(n - 1)
    for k in range(n - 1):
        # (b) at the end of the hold interval: state and exogenous data of
        # t_k+1, the mode's V of t_k, the input of t_k.
        m, s, v = int(record.mode[k]), float(record.s[k + 1]), float(record.v[k + 1])
        end[k], _, _ = rates.rate(
            m, s, v, record.u[k], record.nominal[k + 1], record.rows[k + 1]
        )
        sens_end[k] = rates.input_sensitivity(
            m, s, v, record.nominal[k + 1], record.rows[k + 1]
        )
    switch = record.mode[1:] != record.mode[:-1]
    near_switch = switch.copy()
    near_switch[1:] |= switch[:-1]
    near_switch[:-1] |= switch[1:]
    alarming = record.mode[:-1] == ALARMING
    reason = np.zeros(n - 1, int)
    reason[alarming & (overlap[:-1] | overlap[1:])] = 3
    # Estimator updates and alarm-set changes move V_alarm (through d), not V_track.
    reason[alarming & record.jump] = 2
    reason[near_switch] = 1
    dt = np.diff(record.t)
    # The forward difference is the mean of dV/dt over the hold interval, so it
    # lies in the range of dV/dt there. dV/dt(t) = (58)/(66)(t) + (V_v/M)(t)
    # (u_k - u_law(t)): the end-point variation |end - (b)| ...
    allowance = np.abs(end - autodiff[:-1])
    # ... plus the input term inside the interval, which vanishes at t_k (u_k is
    # the law there) and can peak before t_k+1: max |V_v/M| times the change of
    # the law's command over the interval ...
    allowance += np.maximum(np.abs(sens[:-1]), np.abs(sens_end)) * np.abs(
        np.diff(record.u_cmd)
    )
    # ... plus, where dV/dt has an extremum inside, ~|second difference| / 8 ...
    allowance[1:] += np.abs(autodiff[2:] - 2 * autodiff[1:-1] + autodiff[:-2]) / 8.0
    # ... plus the nominal's acceleration changing inside the interval
    # (V_t = -M (v - v_n) vdot_n - K_p (s - s_n) v_n) ...
    if nominal_plan is not None:
        sub = (record.t[:-1] - record.tau[:-1])[:, None] + np.linspace(0.0, 1.0, 11)[
            None, :
        ] * dt[:, None]
        acc = np.asarray(nominal_plan.vdot_n(np.maximum(sub, 0.0)))
        acc = np.concatenate(
            [acc, record.nominal[:-1, 2:3], record.nominal[1:, 2:3]], axis=1
        )
        M = np.array([rates.coefficients(float(x))[0] for x in record.s[:-1]])
        allowance += np.where(
            record.mode[:-1] == TRACKING,
            np.abs(M * (record.v[:-1] - record.nominal[:-1, 1]))
            * (acc.max(axis=1) - acc.min(axis=1)),
            0.0,
        )
    # ... plus the rounding of the difference of two logged V values, at the
    # run's energy scale (V is ~1e-34 J where the state sits on the nominal).
    V_ref = float(np.max(np.abs(record.V)))
    allowance += 1e-12 * (np.abs(record.V[1:]) + np.abs(record.V[:-1]) + V_ref) / dt
    err = np.abs(fd - autodiff[:-1])
    zoh = np.divide(err, allowance, out=np.zeros_like(err), where=allowance > 0)
    zoh[(allowance == 0) & (err > 0)] = np.inf
    return DerivativeSeries(
        record,
        analytic,
        corrected,
        autodiff,
        scale,
        V_re,
        overlap,
        fd,
        end,
        reason,
        zoh,
    )


def summarize_derivatives(series: DerivativeSeries, options: VerifyOptions) -> dict:
    """Check 1's numbers for one record, per mode, with pass/fail."""
    r = series.record
    sat = r.saturated
    t = r.t
    out = {"label": r.label, "ticks": len(r), "modes": {}}
    failures = []
    # Relative to the summed absolute chain-rule terms: the rounding scale.
    exact_err = np.divide(
        np.abs(series.analytic - series.autodiff),
        series.scale,
        out=np.zeros(len(r)),
        where=series.scale > 0,
    )
    exact_err[(series.scale == 0) & (series.analytic != series.autodiff)] = np.inf
    corr_err = np.divide(
        np.abs(series.corrected - series.autodiff),
        series.scale,
        out=np.zeros(len(r)),
        where=series.scale > 0,
    )
    law_err_sat = _rel(series.analytic, series.autodiff, 0.0)
    for m in sorted(set(int(x) for x in r.mode)):
        name = MODE_NAMES[m]
        in_mode = r.mode == m
        floor_P = 1e-6 * max(float(np.max(np.abs(series.autodiff[in_mode]))), 1e-300)
        out_v = _rel(
            r.V,
            series.V_recomputed,
            1e-6 * max(float(np.max(np.abs(r.V[in_mode]))), 1e-300),
        )
        out_d = _rel(r.Vdot, series.analytic, floor_P)
        # Overlap ticks are neither: V_alarm is not differentiable there.
        unsat = in_mode & ~sat & ~series.overlap
        satm = in_mode & sat & ~series.overlap
        fd_mode = np.zeros(len(r) - 1, bool) if len(r) > 1 else np.zeros(0, bool)
        if len(r) > 1:
            fd_mode = series.fd_used & (r.mode[:-1] == m) & (r.mode[1:] == m)
        entry = {
            "ticks": int(np.count_nonzero(in_mode)),
            "unsaturated_ticks": int(np.count_nonzero(unsat)),
            "saturated_ticks": int(np.count_nonzero(satm)),
            "overlap_ticks": int(np.count_nonzero(in_mode & series.overlap)),
            "controller_outputs": {
                "max_rel_V_logged_vs_recomputed": _max_at(out_v, t, in_mode)[0],
                "max_rel_Vdot_logged_vs_analytic": _max_at(out_d, t, in_mode)[0],
            },
        }
        ok_out = all(
            x is None or x <= options.exact_rtol
            for x in entry["controller_outputs"].values()
        )
        if not ok_out:
            failures.append(
                f"{r.label}/{name}: the controller's V or Vdot output differs "
                f"from (54)/(60) or (58)/(66)"
            )

        def fd_block(mask_ticks):
            mask = fd_mode & mask_ticks[:-1] if len(r) > 1 else fd_mode
            if not np.any(mask):
                return {"intervals": 0}
            # Where dV/dt crosses zero inside the interval the O(dt) difference
            # is measured against a thousandth of the mode's largest |dV/dt|.
            fd_b = _rel(series.fd, series.autodiff[:-1], 1e3 * floor_P)
            fd_a = _rel(series.fd, series.analytic[:-1], 1e3 * floor_P)
            ratio, ratio_t = _max_at(series.zoh_ratio, t[:-1], mask)
            excluded = mask_ticks[:-1] & (r.mode[:-1] == m)
            return {
                "intervals": int(np.count_nonzero(mask)),
                "excluded_intervals": {
                    why: int(np.count_nonzero(excluded & (series.fd_reason == code)))
                    for code, why in FD_EXCLUDED.items()
                },
                "max_rel_fd_vs_autodiff": _max_at(fd_b, t[:-1], mask)[0],
                "max_rel_fd_vs_analytic": _max_at(fd_a, t[:-1], mask)[0],
                "median_zoh_ratio": float(np.median(series.zoh_ratio[mask])),
                "max_zoh_ratio": ratio,
                "max_zoh_ratio_at_t": ratio_t,
                "zoh_ratio_tol": options.zoh_ratio_tol,
                "holds": bool(ratio <= options.zoh_ratio_tol),
            }

        if np.any(unsat):
            worst, worst_t = _max_at(exact_err, t, unsat)
            block = {
                "max_rel_analytic_vs_autodiff": worst,
                "at_t": worst_t,
                "tolerance": options.exact_rtol,
                "holds": bool(worst <= options.exact_rtol),
                "max_Vdot_analytic": float(np.max(series.analytic[unsat])),
                "fd": fd_block(unsat),
            }
            if not block["holds"]:
                failures.append(
                    f"{r.label}/{name}: ({'58' if m == TRACKING else '66'}) "
                    "differs from "
                    f"dV/dt (AutoDiff) by {worst:.3g} (relative) at t = {worst_t:.2f} s"
                )
            if block["fd"].get("holds") is False:
                failures.append(
                    f"{r.label}/{name}: the finite difference of the logged V "
                    f"leaves the ZOH bound ({block['fd']['max_zoh_ratio']:.3g})"
                )
            entry["unsaturated"] = block
        else:
            entry["unsaturated"] = None
        if np.any(satm):
            worst, worst_t = _max_at(corr_err, t, satm)
            law, _ = _max_at(law_err_sat, t, satm)
            block = {
                "max_rel_input_corrected_vs_autodiff": worst,
                "at_t": worst_t,
                "tolerance": options.exact_rtol,
                "holds": bool(worst <= options.exact_rtol),
                "max_rel_law_formula_vs_autodiff": law,
                "max_Vdot_autodiff": float(np.max(series.autodiff[satm])),
                "fd": fd_block(satm),
            }
            if not block["holds"]:
                failures.append(
                    f"{r.label}/{name} (saturated ticks): (58)/(66) + "
                    f"(V_v/M)(u - u_cmd) differs from dV/dt by {worst:.3g} at "
                    f"t = {worst_t:.2f} s: u_cmd is "
                    "not the law"
                )
            if block["fd"].get("holds") is False:
                failures.append(
                    f"{r.label}/{name} (saturated ticks): the finite difference "
                    "of the logged V leaves the ZOH bound"
                )
            entry["saturated"] = block
        else:
            entry["saturated"] = None
        entry["status"] = NOT_APPLICABLE if entry["unsaturated"] is None else PASS
        if any(f.startswith(f"{r.label}/{name}") for f in failures):
            entry["status"] = FAIL
        out["modes"][name] = entry
    out["failures"] = failures
    return out


TICK_COLUMNS = [
    "t",
    "mode",
    "saturated",
    "s",
    "v",
    "u_cmd",
    "u",
    "V",
    "Vdot_analytic",
    "Vdot_input_corrected",
    "Vdot_autodiff",
    "chain_rule_scale",
    "Vdot_fd",
    "Vdot_autodiff_interval_end",
    "fd_reason",
    "zoh_ratio",
]


def tick_table(series: DerivativeSeries) -> np.ndarray:
    """Check 1's per-tick numbers as rows of `TICK_COLUMNS` (the last tick has
    no forward difference: nan; fd_reason 0: compared, else `FD_EXCLUDED`)."""
    r = series.record

    def pad(x):
        return np.append(np.asarray(x, float), np.nan)

    return np.column_stack(
        [
            r.t,
            r.mode,
            r.saturated,
            r.s,
            r.v,
            r.u_cmd,
            r.u,
            r.V,
            series.analytic,
            series.corrected,
            series.autodiff,
            series.scale,
            pad(series.fd),
            pad(series.autodiff_end),
            pad(series.fd_reason),
            pad(series.zoh_ratio),
        ]
    )


# ---------------------------------------------------------------------------
# Check 2: decrease maps.


@dataclass
class DecreaseMap:
    """dV/dt of one mode's closed loop (unsaturated law) on an (s, v) grid.

    s: (n_s,) [m]; v: (n_v,) [m/s]; Vdot: (n_v, n_s) chain rule with the batched
    plant derivative [W], nan outside the band; Vdot_formula: (58)/(66) [W];
    inside: (n_v, n_s) in the band; t: the frozen time [s]; obstacle_poses:
    (n_obs, 3) frozen [x, y, yaw]; distance: (n_s,) nearest d(s) [m] (alarming);
    D: the potential's range [m]; scale: (n_v, n_s) sum of the absolute
    chain-rule terms [W] (the rounding scale of Vdot).
    """

    mode: int
    t: float
    s: np.ndarray
    v: np.ndarray
    Vdot: np.ndarray
    Vdot_formula: np.ndarray
    inside: np.ndarray
    obstacle_poses: np.ndarray
    distance: np.ndarray | None = None
    D: float = np.inf
    scale: np.ndarray | None = None


def decrease_map(
    offline: OfflinePlan,
    gains: PfsGains,
    mode: int,
    t: float,
    motions: list[ObstacleMotion],
    alarm: AlarmClassifier,
    points: tuple = (161, 121),
) -> DecreaseMap:
    """The sign map of dV/dt for `mode` at time t [s] (obstacles frozen at t).

    The unsaturated law (57)/(65) is evaluated on the grid with numpy, the plant's
    derivatives for all grid points in one `BatchEvalTimeDerivatives` call, and
    dV/dt = V_s sdot + V_v vdot + V_t with the partial derivatives of (54)/(60).
    """
    path, robot, band = offline.path, offline.robot, offline.band
    s_f = path.length
    s = np.linspace(0.0, s_f, points[0])
    v_top = 1.05 * float(np.max(band.v_max))
    v = np.linspace(0.0, v_top, points[1])
    S, Vel = np.meshgrid(s, v)
    M, a, gz = path_coefficients(path, robot, s)
    dM = 2.0 * robot.I_c * path.f(s) * path.f_prime(s)
    M, a, gz, dM = (np.broadcast_to(x, S.shape) for x in (M, a, gz, dM))
    poses = np.array([m.pose_at(t) for m in motions]).reshape(-1, 3)
    distance = None
    if mode == TRACKING:
        s_n, v_n, vdot_n = (
            float(offline.nominal.s_n(t)),
            float(offline.nominal.v_n(t)),
            float(offline.nominal.vdot_n(t)),
        )
        law = laws.tracking_law(M, a, gz, S, Vel, s_n, v_n, vdot_n, gains, M_s=dM)
    else:
        # d(s) with the obstacles frozen at t: one distance per grid abscissa.
        states = [m.state_at(t) for m in motions]
        rows = np.array([alarm.evaluate(float(x), 0.0, states, t) for x in s]).reshape(
            len(s), len(motions), 6
        )
        d, dds, ddt = (
            np.broadcast_to(rows[None, :, :, k], S.shape + (len(motions),))
            for k in (3, 4, 5)
        )
        distance = np.min(rows[:, :, 3], axis=1)
        law = laws.alarming_law(M, a, gz, S, Vel, s_f, d, dds, ddt, gains, M_s=dM)
    u, V_s, V_v, V_t, formula = law.u, law.V_s, law.V_v, law.V_t, law.Vdot
    plant = PathDynamics(path, robot)
    context = plant.CreateDefaultContext()
    states = np.asfortranarray(np.vstack([S.ravel(), Vel.ravel()]))
    xdot = BatchEvalTimeDerivatives(
        plant,
        context,
        np.full((1, S.size), t),
        states,
        np.asfortranarray(u.reshape(1, -1)),
        parallelize=Parallelism(False),
    )
    terms = (
        V_s * xdot[0].reshape(S.shape),
        V_v * xdot[1].reshape(S.shape),
        np.broadcast_to(V_t, S.shape),
    )
    Vdot = terms[0] + terms[1] + terms[2]
    scale = np.abs(terms[0]) + np.abs(terms[1]) + np.abs(terms[2])
    lo = np.sqrt(np.interp(s, band.s, band.v_min**2))
    hi = np.sqrt(np.interp(s, band.s, band.v_max**2))
    inside = (Vel >= lo[None, :]) & (Vel <= hi[None, :])
    return DecreaseMap(
        mode,
        float(t),
        s,
        v,
        np.where(inside, Vdot, np.nan),
        np.where(inside, formula, np.nan),
        inside,
        poses,
        distance,
        gains.D,
        scale,
    )


# ---------------------------------------------------------------------------
# Check 3: gain conditions.


def robot_diameter(offline: OfflinePlan) -> float:
    """delta_r, the diameter of the robot's convex hull [m]."""
    p = offline.robot.footprint_polygon.vertices
    return float(np.max(np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)))


def speed_bound(scenario: Scenario, horizon: float) -> float:
    """Vbar (74) [m/s]: the largest obstacle point speed over [0, horizon] [s],
    |v_o(t)| + |omega_o| rho_o (rho_o the largest vertex radius about the centre),
    which bounds |dd/dt| = |n . (v_o + omega_o k x (y* - c_o))| for |n| = 1."""
    bound = 0.0
    for j, o in enumerate(scenario.obstacles):
        motion = build_obstacle_motion(o)
        # |v0 + a t| is convex in t: its maximum is at an end of the horizon.
        speed = max(np.linalg.norm(motion.velocity_at(x)) for x in (0.0, horizon))
        rho = float(np.max(np.linalg.norm(build_obstacle_polygon(o).vertices, axis=1)))
        bound = max(bound, speed + abs(o.yaw_rate) * rho)
    return float(bound)


@dataclass(frozen=True)
class AnalysisBounds:
    """The bounds of the paper's analysis (67)-(70), (74) for one scenario.

    M_min, M_bar [kg]; a_0 [kg/m] (69); S_0 [-] (69); Vbar [m/s] (74); V_max
    [m/s] (70) = max_s v_max(s); g0 = -G'(0) = k_G D / d_0 [N]; n: number of
    obstacles (the sums in (66) have at most n terms); s_f [m].
    """

    M_min: float
    M_bar: float
    a_0: float
    S_0: float
    Vbar: float
    V_max: float
    g0: float
    n: int
    s_f: float


def decrease_radii(gains: PfsGains, b: AnalysisBounds) -> dict:
    """Smallest |Delta_s_t| [m] for which (66) < 0 on all of region (70), by the
    two derivations in docs/lyapunov.md; None where a premise fails.

    "paper" (the reading of (77)): with (67), every indefinite term of (66)
    bounded by a constant on (70):
        (c K_p / 2) Ds_t^2 > (c/2) n g0 S_0 s_f + a_0 V_max^3 + n g0 Vbar.
    "sharp": with kappa_v = 2 K_v - c M_bar / 2 - a_0 V_max > 0 (the cubic term
    absorbed in the v^2 term), the cross term kept linear in |Delta_s|:
        (c K_p / 2) r^2 - (c/2) n g0 S_0 r - n g0 Vbar > 0.
    """
    c, K_p, K_v = gains.c, gains.K_p, gains.K_v
    G0 = b.n * b.g0
    out = {"kappa_v": 2 * K_v - c * b.M_bar / 2 - b.a_0 * b.V_max}
    if c <= 4 * K_v / b.M_bar:
        out["paper"] = math.sqrt(
            (0.5 * c * G0 * b.S_0 * b.s_f + b.a_0 * b.V_max**3 + G0 * b.Vbar)
            / (0.5 * c * K_p)
        )
    else:
        out["paper"] = None
    if out["kappa_v"] > 0:
        h = G0 * b.S_0 / (2 * K_p)
        out["sharp"] = h + math.sqrt(h * h + 2 * G0 * b.Vbar / (c * K_p))
    else:
        out["sharp"] = None
    valid = [r for r in (out["paper"], out["sharp"]) if r is not None]
    out["radius"] = min(valid) if valid else None
    return out


def sample_decrease(
    gains: PfsGains,
    b: AnalysisBounds,
    radius: float,
    num: int,
    rng: np.random.Generator,
    variant: str,
) -> dict:
    """(66) at random admissible states with |Delta_s| in (radius, s_f]: the
    derived conditions claim it is negative there. Returns the largest value.

    Admissible: M in [M_min, M_bar], |a| <= a_0, |v| <= V_max, d in [0, D],
    |dd/ds| <= S_0, |dd/dt| <= Vbar; a quarter of the samples sit on the worst
    corners (d = 0, the signs that make each term positive).
    """
    n = b.n
    ds = -rng.uniform(radius, b.s_f, num)
    ds[: num // 8] = -np.nextafter(radius, np.inf)  # the boundary itself
    M = rng.uniform(b.M_min, b.M_bar, num)
    a = rng.uniform(-b.a_0, b.a_0, num)
    v = rng.uniform(-b.V_max, b.V_max, num)
    d = rng.uniform(0.0, gains.D, (num, n))
    dds = rng.uniform(-b.S_0, b.S_0, (num, n))
    ddt = rng.uniform(-b.Vbar, b.Vbar, (num, n))
    worst = slice(num // 4, num // 2)
    d[worst] = 0.0
    dds[worst] = -b.S_0  # -(c/2) G' dd/ds Delta_s > 0 for G' < 0, Delta_s < 0
    ddt[worst] = -b.Vbar  # G' dd/dt > 0
    a[worst] = -b.a_0 * np.sign(v[worst])  # -a v^3 > 0
    M[worst] = b.M_bar
    if variant == "sharp":
        v[num // 4 : 3 * num // 8] = 0.0  # the sharp bound is tight at v = 0
    Vdot = laws.alarming_law(M, a, 0.0, ds + b.s_f, v, b.s_f, d, dds, ddt, gains).Vdot
    i = int(np.argmax(Vdot))
    return {
        "samples": int(num),
        "max_Vdot": float(Vdot[i]),
        "at": {"Delta_s": float(ds[i]), "v": float(v[i])},
        "holds": bool(Vdot[i] < 0),
    }


# ---------------------------------------------------------------------------
# Check 4: stationary-obstacle equilibria.


def equilibrium_residual(
    s, alarm: AlarmClassifier, states, gains: PfsGains, s_f: float
):
    """F(s) = K_p (s - s_f) + sum_j G'(d_j(s)) dd_j/ds [N]: zero at the equilibria
    (73); F = dP/ds of P(s) = K_p (s - s_f)^2 / 2 + sum_j G(d_j(s))
    (`laws.alarming_potential`), so a root where F increases is a local minimum
    of P (a stable equilibrium). The runs of check 4 apply the law's u: they
    converge to a root of F only if u = -F at rest."""
    rows = alarm.evaluate(float(s), 0.0, states, 0.0)
    return float(laws.alarming_potential(s, s_f, rows[:, 3], rows[:, 4], gains)[1])


def rest_input_mismatch(
    s: np.ndarray, alarm: AlarmClassifier, states, gains: PfsGains, s_f: float
) -> np.ndarray:
    """|F(s) + u(s, v = 0)| [N] on the grid s [m]: (73) is the alarming law (65)
    at rest on flat ground, so its roots are the closed loop's rest points only
    if the law's u at v = 0 is -F (u at rest depends on neither M nor a(s), and
    the gravity force m g z' it adds is balanced by gravity: left out)."""
    out = np.empty(len(s))
    for i, x in enumerate(s):
        rows = alarm.evaluate(float(x), 0.0, states, 0.0)
        F = laws.alarming_potential(x, s_f, rows[:, 3], rows[:, 4], gains)[1]
        u = laws.alarming_law(
            1.0, 0.0, 0.0, x, 0.0, s_f, rows[:, 3], rows[:, 4], rows[:, 5], gains
        ).u
        out[i] = abs(float(F) + float(u))
    return out


def find_equilibria(
    alarm: AlarmClassifier, states, gains: PfsGains, s_f: float, num: int = 2921
) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Roots of F (73) on [0, s_f]: a grid (5 mm steps on the case study) for sign
    changes, refined by Brent's method. A sign change across a jump of dd/ds
    (a change of the closest features) is reported as such, not as a root.

    Returns (s grid, F on it, [{s, F, dF_ds, stable, kind, d}]).
    """
    s = np.linspace(0.0, s_f, num)
    F = np.array([equilibrium_residual(x, alarm, states, gains, s_f) for x in s])
    found = []
    scale = gains.K_p * s_f
    for i in np.flatnonzero(np.sign(F[:-1]) * np.sign(F[1:]) <= 0):
        if F[i] == 0 and i > 0 and F[i - 1] == 0:
            continue
        lo, hi = s[i], s[i + 1]
        if F[i] == 0:
            root = lo
        elif F[i + 1] == 0:
            if i + 1 < len(F) - 1:
                continue  # found as the left end of the next interval
            root = hi
        else:
            root = brentq(
                equilibrium_residual,
                lo,
                hi,
                args=(alarm, states, gains, s_f),
                xtol=1e-12,
            )
        value = equilibrium_residual(root, alarm, states, gains, s_f)
        h = 1e-6
        slope = (
            equilibrium_residual(min(root + h, s_f), alarm, states, gains, s_f)
            - equilibrium_residual(max(root - h, 0.0), alarm, states, gains, s_f)
        ) / (min(root + h, s_f) - max(root - h, 0.0))
        rows = alarm.evaluate(float(root), 0.0, states, 0.0)
        found.append(
            {
                "s": float(root),
                "F": float(value),
                "dF_ds": float(slope),
                "stable": bool(slope > 0),
                "kind": "root" if abs(value) <= 1e-6 * scale else "jump",
                "d": float(np.min(rows[:, 3])),
            }
        )
    return s, F, found


def equilibrium_basin(
    s: np.ndarray, F: np.ndarray, s_e: float
) -> tuple[float, float] | None:
    """The well of P(s) = integral of F (73) around a stable root s_e [m]: the
    interval of s about s_e where P stays below the lower of its two neighbouring
    maxima, so that from rest there (dE/dt <= 0) the robot cannot leave it.
    Returns (s_left, s_right) [m] or None if s_e is not a minimum on the grid."""
    P = np.concatenate([[0.0], np.cumsum(0.5 * (F[1:] + F[:-1]) * np.diff(s))])
    i = int(np.argmin(np.abs(s - s_e)))
    right = i
    while right + 1 < len(P) and P[right + 1] >= P[right]:
        right += 1
    left = i
    while left - 1 >= 0 and P[left - 1] >= P[left]:
        left -= 1
    barrier = min(P[left], P[right])
    if not barrier > P[i]:
        return None
    lo, hi = i, i
    while lo - 1 >= 0 and P[lo - 1] < barrier:
        lo -= 1
    while hi + 1 < len(P) and P[hi + 1] < barrier:
        hi += 1
    return float(s[lo]), float(s[hi])


def stationary_obstacle_position(
    scenario: Scenario, offline: OfflinePlan
) -> np.ndarray:
    """Where the first obstacle is when the robot on the nominal plan comes
    closest to it [m] (the default position of check 4's stationary obstacle)."""
    o = scenario.obstacles[0]
    motion = build_obstacle_motion(o)
    polygon = build_obstacle_polygon(o)
    robot = offline.robot.footprint_polygon
    best = (np.inf, 0.0)
    for t in np.arange(0.0, offline.nominal.final_time, 0.02):
        q = offline.path.point(float(offline.nominal.s_n(t)))
        px, py, yaw = motion.pose_at(t)
        sd = polygon_distance(
            robot.posed(q.theta, [q.x, q.y]), polygon.posed(yaw, [px, py])
        ).signed_distance
        if sd < best[0]:
            best = (sd, t)
    return motion.pose_at(best[1])[:2]


# ---------------------------------------------------------------------------
# Check 5: switching.


def switching_report(
    record: TrajectoryRecord, rates: LyapunovRates, chatter_rate: float
) -> dict:
    """V at each mode switch (both functions at the switching state), the
    number of switches, the largest number in any 1 s window, the values of
    each mode's V at its successive switch-on instants, t_0 included
    (Branicky's multiple-Lyapunov-function condition, sufficient for the
    stability of the switched system, asks them to be non-increasing; it is
    reported, not required: with finitely many switches the last mode's V
    decides)."""
    m = record.mode
    k_sw = np.flatnonzero(m[1:] != m[:-1]) + 1
    switches = []
    for k in k_sw:
        s, v = float(record.s[k]), float(record.v[k])
        _, V_old = rates.analytic(
            int(m[k - 1]),
            s,
            v,
            record.nominal[k],
            _forced(record.rows[k], int(m[k - 1]), record.rows[k - 1]),
        )
        _, V_new = rates.analytic(int(m[k]), s, v, record.nominal[k], record.rows[k])
        switches.append(
            {
                "t": float(record.t[k]),
                "from": MODE_NAMES[int(m[k - 1])],
                "to": MODE_NAMES[int(m[k])],
                "V_old_mode": V_old,
                "V_new_mode": V_new,
                "jump": V_new - V_old,
                "V_logged_before": float(record.V[k - 1]),
                "V_logged_after": float(record.V[k]),
            }
        )
    times = record.t[k_sw]
    window = int(
        max((np.sum((times >= x) & (times < x + 1.0)) for x in times), default=0)
    )
    dwell = np.diff(np.concatenate([[record.t[0]], times, [record.t[-1]]]))
    entries = {}
    for name in MODE_NAMES.values():
        # The initial mode is "switched on" at t_0 with the logged V there.
        values = (
            [float(record.V[0])]
            if len(record) and MODE_NAMES[int(m[0])] == name
            else []
        ) + [sw["V_new_mode"] for sw in switches if sw["to"] == name]
        entries[name] = {
            "V_at_entries": values,
            "non_increasing": bool(
                np.all(np.diff(values) <= 1e-9 * (1 + np.abs(values[:-1])))
                if len(values) > 1
                else True
            ),
        }
    chattering = window > chatter_rate
    return {
        "switches": switches,
        "count": int(len(k_sw)),
        "max_switches_in_1s": window,
        "chatter_rate": chatter_rate,
        "chattering": bool(chattering),
        "min_dwell_time": float(np.min(dwell)) if len(dwell) else None,
        "entries": entries,
        "hysteresis": (
            "needed: see docs/lyapunov.md (not applied here)"
            if chattering
            else "not needed: no chattering on this run"
        ),
    }


def _forced(rows_now, old_mode, rows_before):
    """Rows for evaluating the OLD mode's V at a switch: when leaving the
    alarming mode, the obstacles that were alarming just before."""
    if old_mode != ALARMING:
        return rows_now
    rows = np.array(rows_now, float).reshape(-1, 6).copy()
    rows[:, 0] = np.asarray(rows_before, float).reshape(-1, 6)[:, 0]
    return rows


# ---------------------------------------------------------------------------
# All checks.


@dataclass
class CheckResult:
    """One check: status (pass, fail, not_applicable, skipped), a one-line
    summary, the failing items and the numbers."""

    name: str
    status: str
    summary: str
    failures: list = field(default_factory=list)
    data: dict = field(default_factory=dict)


@dataclass
class VerificationReport:
    """What `verify` found; `status` is "pass" when no check failed."""

    scenario: str
    checks: dict
    options: VerifyOptions
    artifacts: dict = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        """Names of the failed checks."""
        return [name for name, c in self.checks.items() if c.status == FAIL]

    @property
    def status(self) -> str:
        return FAIL if self.failed else PASS

    def to_json(self) -> dict:
        """A JSON-serialisable dict (non-finite numbers become null)."""
        return _jsonable(
            {
                "scenario": self.scenario,
                "status": self.status,
                "failed_checks": self.failed,
                "options": self.options.__dict__,
                "checks": {
                    name: {
                        "status": c.status,
                        "summary": c.summary,
                        "failures": c.failures,
                        **c.data,
                    }
                    for name, c in self.checks.items()
                },
            }
        )


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x


def analysis_bounds(
    scenario: Scenario, offline: OfflinePlan, gains: PfsGains, horizon: float
) -> tuple[AnalysisBounds, dict]:
    """The bounds (67)-(70), (74) and the path quantities behind them."""
    path, robot = offline.path, offline.robot
    s = np.linspace(0.0, path.length, 20001)
    M, a, _ = path_coefficients(path, robot, s)
    f_max, fp_max = (
        float(np.max(np.abs(path.f(s)))),
        float(np.max(np.abs(path.f_prime(s)))),
    )
    # (69) with I_c' = 0 (the body z axis is the surface normal, see Robot.I_c).
    a_0 = robot.I_c * f_max * fp_max
    delta_r = robot_diameter(offline)
    rho_r = float(np.max(np.linalg.norm(robot.footprint_polygon.vertices, axis=1)))
    b = AnalysisBounds(
        M_min=float(M.min()),
        M_bar=float(M.max()),
        a_0=a_0,
        S_0=1.0 + delta_r * f_max,
        Vbar=speed_bound(scenario, horizon),
        V_max=float(np.max(offline.band.v_max)),
        g0=gains.k_G * gains.D / gains.d_0,
        n=max(len(scenario.obstacles), 1),
        s_f=path.length,
    )
    extra = {
        "f_max": f_max,
        "f_prime_max": fp_max,
        "I_c": robot.I_c,
        "a_max_on_path": float(np.max(np.abs(a))),
        "delta_r": delta_r,
        "body_origin_radius": rho_r,
        "horizon": horizon,
    }
    return b, extra


def check_gains(
    scenario: Scenario,
    offline: OfflinePlan,
    gains: PfsGains,
    horizon: float,
    options: VerifyOptions,
    pfs: TrajectoryRecord | None = None,
    forced: TrajectoryRecord | None = None,
) -> CheckResult:
    """Check 3. The alarm rows of `pfs` (the PFS run, estimated obstacles) and
    `forced` (true obstacle motion) are tested against S_0 and Vbar; the
    alarming states of `pfs` against region (70) and the region where the
    derived conditions guarantee the decrease (76)."""
    records = [r for r in (pfs, forced) if r is not None]
    b, extra = analysis_bounds(scenario, offline, gains, horizon)
    c_max = c_upper_bound(gains.K_p, gains.K_v, b.M_bar)
    c_67 = 4 * gains.K_v / b.M_bar
    radii = decrease_radii(gains, b)
    conditions = []

    def cond(name, expression, value, bound, holds, required, note=""):
        conditions.append(
            {
                "name": name,
                "expression": expression,
                "value": value,
                "bound": bound,
                "holds": bool(holds),
                "required": required,
                "note": note,
            }
        )

    cond(
        "(61) V_alarm positive definite",
        "0 < c < 2 (K_v + sqrt(K_v^2 + M_bar K_p)) / M_bar",
        gains.c,
        c_max,
        0 < gains.c < c_max,
        True,
    )
    cond(
        "(67) v^2 coefficient non-positive",
        "c <= 4 K_v / M_bar",
        gains.c,
        c_67,
        gains.c <= c_67,
        True,
    )
    cond(
        "(69) |a(s)| <= a_0",
        "a_0 = I_c f_max f'_max (I_c' = 0)",
        extra["a_max_on_path"],
        b.a_0,
        extra["a_max_on_path"] <= b.a_0 * (1 + 1e-9),
        True,
    )
    rho_r = extra["body_origin_radius"]
    cond(
        "(69) S_0 covers the body",
        "max |x - r(s)| <= delta_r",
        rho_r,
        extra["delta_r"],
        rho_r <= extra["delta_r"],
        True,
        "dd/ds = n.(t + f k x (x* - r)) needs |x* - r| <= delta_r",
    )
    max_dds, max_ddt_est = 0.0, 0.0
    for rec in records:
        finite = np.isfinite(rec.rows[:, :, 3])
        if np.any(finite):
            max_dds = max(max_dds, float(np.max(np.abs(rec.rows[:, :, 4][finite]))))
    if pfs is not None and np.any(np.isfinite(pfs.rows[:, :, 3])):
        max_ddt_est = float(
            np.max(np.abs(pfs.rows[:, :, 5][np.isfinite(pfs.rows[:, :, 3])]))
        )
    on = pfs.mode == ALARMING if pfs is not None else np.zeros(0, bool)
    ds_all = pfs.s[on] - b.s_f if pfs is not None else np.zeros(0)
    v_all = pfs.v[on] if pfs is not None else np.zeros(0)
    cond(
        "(69) |dd/ds| <= S_0 along the runs",
        "S_0 = 1 + delta_r f_max",
        max_dds,
        b.S_0,
        max_dds <= b.S_0 * (1 + 1e-9),
        True,
    )
    if forced is not None:
        finite = np.isfinite(forced.rows[:, :, 3])
        max_ddt_true = (
            float(np.max(np.abs(forced.rows[:, :, 5][finite])))
            if np.any(finite)
            else 0.0
        )
        cond(
            "(74) |dd/dt| <= Vbar (true motion)",
            "Vbar = max_t |v_o| + |omega_o| rho_o",
            max_ddt_true,
            b.Vbar,
            max_ddt_true <= b.Vbar * (1 + 1e-9),
            True,
        )
    cond(
        "(74) |dd/dt| <= Vbar (controller's estimates)",
        "estimates include sensor noise",
        max_ddt_est,
        b.Vbar,
        max_ddt_est <= b.Vbar,
        False,
        "the analysis bounds the true motion; the controller reads estimates",
    )
    in70 = bool(np.all((ds_all >= -b.s_f) & (ds_all < 0) & (np.abs(v_all) <= b.V_max)))
    cond(
        "(70) alarming states in the analysis region",
        "-s_f <= Delta_s < 0, |v| <= V_max",
        float(np.max(ds_all)) if ds_all.size else None,
        0.0,
        in70,
        False,
        f"{ds_all.size} alarming ticks",
    )
    cond(
        "(76) paper-style bound: decrease on |Delta_s| > r_P",
        "(c K_p/2) r^2 > (c/2) n g0 S_0 s_f + a_0 V_max^3 + n g0 Vbar",
        radii["paper"],
        b.s_f,
        radii["paper"] is not None and radii["paper"] < b.s_f,
        False,
        "r_P < s_f: the guaranteed region in (70) is not empty",
    )
    cond(
        "(76) sharp bound, kappa_v > 0",
        "kappa_v = 2 K_v - c M_bar/2 - a_0 V_max",
        radii["kappa_v"],
        0.0,
        radii["kappa_v"] > 0,
        False,
    )
    cond(
        "(76) sharp bound: decrease on |Delta_s| > r_S",
        "r_S = n g0 S_0/(2 K_p) + sqrt((n g0 S_0/(2 K_p))^2 + 2 n g0 Vbar/(c K_p))",
        radii["sharp"],
        b.s_f,
        radii["sharp"] is not None and radii["sharp"] < b.s_f,
        False,
    )
    samples = {}
    rng = np.random.default_rng(options.seed)
    failures = []
    for variant in ("paper", "sharp"):
        r = radii[variant]
        if r is not None and r < b.s_f:
            samples[variant] = sample_decrease(
                gains, b, r, options.decrease_samples, rng, variant
            )
            if not samples[variant]["holds"]:
                failures.append(
                    f"(66) >= 0 at a sampled state where the {variant} conditions "
                    f"guarantee a decrease ({samples[variant]['max_Vdot']:.3g} W)"
                )
    radius = radii["radius"]
    covered = (
        (np.abs(ds_all) > radius)
        if (radius is not None and ds_all.size)
        else np.zeros(ds_all.size, bool)
    )
    coverage = float(np.mean(covered)) if ds_all.size else None
    for cnd in conditions:
        if cnd["required"] and not cnd["holds"]:
            failures.append(f"{cnd['name']}: {cnd['value']:.6g} vs {cnd['bound']:.6g}")
    if options.strict and ds_all.size and not np.all(covered):
        failures.append(
            f"strict: {np.count_nonzero(~covered)} of {ds_all.size} alarming ticks "
            "lie outside the region where the derived conditions guarantee (76)"
        )
    status = FAIL if failures else PASS
    legible = ", ".join(
        f"{c['name'].split()[0]} {'holds' if c['holds'] else 'FAILS'}"
        for c in conditions[:2]
    )
    if radius is None:
        where = "nowhere (the premises fail)"
    elif radius >= b.s_f:
        where = f"nowhere in (70) (|s - s_f| would need to exceed {radius:.3f} m > s_f)"
    else:
        where = f"for |s - s_f| > {radius:.3f} m"
    summary = f"{legible}; decrease (76) guaranteed {where}" + (
        f", covering {100 * coverage:.0f}% of the alarming ticks"
        if coverage is not None
        else ""
    )
    data = {
        "bounds": b.__dict__,
        "path": extra,
        "c_max_61": c_max,
        "c_max_67": c_67,
        "decrease_radii": radii,
        "conditions": conditions,
        "samples": samples,
        "alarm_ticks": int(ds_all.size),
        "alarm_ticks_with_guaranteed_decrease": coverage,
    }
    return CheckResult("gain_conditions", status, summary, failures, data)


def _map_time(record: TrajectoryRecord | None, options: VerifyOptions) -> float:
    if options.map_time is not None:
        return float(options.map_time)
    if record is None or record.rows.shape[1] == 0:
        return 0.0
    on = record.mode == ALARMING
    d = np.min(record.rows[:, :, 3], axis=1)
    if np.any(on):
        return float(record.t[np.flatnonzero(on)[np.argmin(d[on])]])
    return float(record.t[np.nanargmin(record.true_distance)])


def check_trajectories(
    records: list[TrajectoryRecord],
    rates: LyapunovRates,
    offline: OfflinePlan,
    options: VerifyOptions,
):
    """Check 1 on each record; returns (CheckResult, [DerivativeSeries])."""
    series = [derivative_series(r, rates, offline.nominal) for r in records]
    per_record = [summarize_derivatives(x, options) for x in series]
    failures = [f for p in per_record for f in p["failures"]]
    parts = []
    for p in per_record:
        for name, e in p["modes"].items():
            if e["unsaturated"] is None:
                parts.append(
                    f"{p['label']}/{name}: no unsaturated tick ({e['saturated_ticks']} "
                    "saturated)"
                )
            else:
                parts.append(
                    f"{p['label']}/{name}: max rel |(a)-(b)| "
                    f"{e['unsaturated']['max_rel_analytic_vs_autodiff']:.1e} on "
                    f"{e['unsaturated_ticks']} ticks"
                )
    applicable = any(
        e["unsaturated"] is not None for p in per_record for e in p["modes"].values()
    )
    status = FAIL if failures else (PASS if applicable else NOT_APPLICABLE)
    return (
        CheckResult(
            "trajectory_derivatives",
            status,
            "; ".join(parts),
            failures,
            {"records": per_record},
        ),
        series,
    )


def check_decrease_maps(
    offline: OfflinePlan,
    gains: PfsGains,
    t_map: float,
    motions: list[ObstacleMotion],
    alarm: AlarmClassifier,
    radius,
    options: VerifyOptions,
):
    """Check 2 at time t_map [s]; `radius` [m]: where the derived conditions
    guarantee (76) (|s - s_f| > radius), or None. Returns (CheckResult, maps)."""
    maps, map_data, failures = [], {}, []
    modes = [TRACKING] + ([ALARMING] if motions else [])
    for m in modes:
        dm = decrease_map(offline, gains, m, t_map, motions, alarm, options.map_points)
        maps.append(dm)
        inside = dm.inside
        # Relative to the summed chain-rule terms (the rounding scale), as in check 1.
        diff = np.abs(dm.Vdot[inside] - dm.Vdot_formula[inside])
        agree = np.divide(
            diff,
            dm.scale[inside],
            out=np.where(diff > 0, np.inf, 0.0),
            where=dm.scale[inside] > 0,
        )
        entry = {
            "t": t_map,
            "grid": list(dm.Vdot.shape),
            "points_in_band": int(inside.sum()),
            "max_rel_chain_rule_vs_formula": float(np.max(agree)),
            "fraction_negative": float(np.mean(dm.Vdot[inside] < 0)),
            "fraction_positive": float(np.mean(dm.Vdot[inside] > 0)),
            "max_Vdot": float(np.nanmax(dm.Vdot)),
            "min_Vdot": float(np.nanmin(dm.Vdot)),
        }
        if np.max(agree) > options.exact_rtol:
            failures.append(
                f"{MODE_NAMES[m]} map: the chain rule with the batched plant "
                f"derivatives differs from ({'58' if m == TRACKING else '66'}) by "
                f"{np.max(agree):.3g}"
            )
        if m == TRACKING:
            # (58) <= 0 everywhere, up to the rounding of the chain rule.
            entry["claim"] = "(58): dV/dt <= 0 everywhere"
            entry["holds"] = bool(
                np.all(dm.Vdot[inside] <= options.exact_rtol * dm.scale[inside])
            )
            if not entry["holds"]:
                failures.append(f"tracking map: dV/dt = {entry['max_Vdot']:.3g} W > 0")
        else:
            S = np.broadcast_to(dm.s[None, :], dm.Vdot.shape)
            region = inside & (
                np.abs(S - offline.path.length)
                > (radius if radius is not None else np.inf)
            )
            entry["guaranteed_radius"] = radius
            entry["points_in_guaranteed_region"] = int(region.sum())
            entry["claim"] = "(76): dV/dt < 0 where the derived conditions guarantee it"
            entry["holds"] = bool(np.all(dm.Vdot[region] < 0)) if region.any() else None
            if entry["holds"] is False:
                failures.append("alarming map: dV/dt >= 0 inside the guaranteed region")
        map_data[MODE_NAMES[m]] = entry
    summary = (
        "; ".join(
            f"{k}: {100 * v['fraction_negative']:.1f}% of the band has dV/dt < 0, "
            f"{100 * v['fraction_positive']:.1f}% > 0"
            for k, v in map_data.items()
        )
        + f" (t = {t_map:.2f} s)"
    )
    return (
        CheckResult(
            "decrease_maps",
            FAIL if failures else PASS,
            summary,
            failures,
            {"maps": map_data},
        ),
        maps,
    )


def verify(
    scenario: Scenario,
    offline: OfflinePlan | None = None,
    options: VerifyOptions = VerifyOptions(),
) -> VerificationReport:
    """Run the five checks on `scenario` (see the module docstring).

    Raises ValueError for inconsistent options (e.g. a map time outside the
    run). Gains violating (61) are a finding, not an error: check 3 fails and
    the checks that need a simulation are skipped (the controller refuses them).
    """
    offline = offline or plan_offline(scenario)
    gains = build_gains(scenario.controller)
    checks, artifacts = {}, {}
    b, _ = analysis_bounds(scenario, offline, gains, scenario.simulator.time_limit)
    if not 0 < gains.c < c_upper_bound(gains.K_p, gains.K_v, b.M_bar):
        checks["gain_conditions"] = check_gains(
            scenario, offline, gains, scenario.simulator.time_limit, options
        )
        reason = "skipped: the controller refuses gains that violate (61)"
        for name in CHECK_NAMES:
            checks.setdefault(name, CheckResult(name, SKIPPED, reason))
        return VerificationReport(
            scenario.name, {n: checks[n] for n in CHECK_NAMES}, options
        )

    record, h = simulate_pfs(scenario, offline)
    rates = LyapunovRates(offline, gains)
    horizon = float(record.t[-1])
    records = [record]
    forced = None
    if scenario.obstacles:
        # The unsaturated alarming law from the first alarm state, with the true
        # obstacle motion: where the PFS run's alarming ticks are all saturated
        # (the case study's), (66) is otherwise checked on no tick at all.
        on = np.flatnonzero(record.mode == ALARMING)
        k0 = on[0] if on.size else int(np.nanargmin(record.true_distance))
        k1 = on[-1] if on.size else k0
        t1 = max(record.t[k1], record.t[k0] + 1.0)
        forced = run_forced_law(
            scenario,
            offline,
            mode="alarming",
            s0=float(record.s[k0]),
            v0=float(record.v[k0]),
            t0=float(record.t[k0]),
            t_end=t1,
        )
        records.append(forced)
    artifacts.update(record=record, forced=forced, offline=offline)

    # 1. Along trajectories.
    checks["trajectory_derivatives"], artifacts["series"] = check_trajectories(
        records, rates, offline, options
    )
    # 2. Decrease maps.
    t_map = _map_time(record, options)
    if t_map > horizon + 1e-9 and options.map_time is not None:
        raise ValueError(
            f"verify.map_time = {t_map} s is after the run's end ({horizon:.2f} s)"
        )
    radius = decrease_radii(
        gains, analysis_bounds(scenario, offline, gains, horizon)[0]
    )["radius"]
    alarm = AlarmClassifier(
        offline.path,
        offline.robot.footprint_polygon,
        h.obstacle_polygons,
        build_alarm_params(scenario.controller),
    )
    checks["decrease_maps"], artifacts["maps"] = check_decrease_maps(
        offline, gains, t_map, h.motions, alarm, radius, options
    )
    # 3. Gain conditions.
    checks["gain_conditions"] = check_gains(
        scenario, offline, gains, horizon, options, record, forced
    )

    # 4. Stationary equilibria.
    checks["stationary_equilibria"] = check_stationary(
        scenario, offline, gains, options, artifacts
    )
    # 5. Switching.
    sw = switching_report(record, rates, options.chatter_rate)
    checks["switching"] = CheckResult(
        "switching",
        FAIL if sw["chattering"] else PASS,
        f"{sw['count']} switches, at most {sw['max_switches_in_1s']} in 1 s "
        f"(chattering above {options.chatter_rate:g}); "
        + (
            ", ".join(
                f"{x['from']}->{x['to']} at {x['t']:.2f} s: V {x['V_old_mode']:.4g} -> "
                f"{x['V_new_mode']:.4g} J"
                for x in sw["switches"][:4]
            )
            or "no switch"
        )
        + (" ..." if sw["count"] > 4 else ""),
        [f"chattering: {sw['max_switches_in_1s']} switches in 1 s"]
        if sw["chattering"]
        else [],
        sw,
    )
    return VerificationReport(
        scenario.name, {n: checks[n] for n in CHECK_NAMES}, options, artifacts
    )


def check_stationary(
    scenario: Scenario,
    offline: OfflinePlan,
    gains: PfsGains,
    options: VerifyOptions,
    artifacts: dict,
) -> CheckResult:
    """Check 4: equilibria of (73) for the first obstacle made stationary, and
    runs of the unsaturated alarming law converging to one of them.

    The alarm is forced on: the paper's alarm never fires for an obstacle at
    rest (V_o = 0 makes the LP unbounded, hence F_a = 0 by the spec's choice).
    Two starts: the path start (or `options.stationary_start`), and, if there is
    a stable equilibrium where the potential acts (d <= D), rest inside its
    well (`equilibrium_basin`): the first start may carry enough energy to cross
    the bounded potential G(d) <= G(0), so it passes at any root of (73); the
    second must end at the equilibrium of its well.
    """
    name = "stationary_equilibria"
    if not scenario.obstacles:
        return CheckResult(name, NOT_APPLICABLE, "no obstacle in the scenario")
    o = scenario.obstacles[0]
    xy = (
        np.asarray(options.stationary_position, float)
        if options.stationary_position is not None
        else stationary_obstacle_position(scenario, offline)
    )
    motion = ObstacleMotion(xy, (0.0, 0.0), (0.0, 0.0), o.yaw, 0.0)
    one = replace(
        scenario,
        obstacles=[
            replace(
                o,
                position=[float(xy[0]), float(xy[1])],
                velocity=[0.0, 0.0],
                acceleration=[0.0, 0.0],
                yaw_rate=0.0,
            )
        ],
    )
    alarm = AlarmClassifier(
        offline.path,
        offline.robot.footprint_polygon,
        [build_obstacle_polygon(o)],
        build_alarm_params(scenario.controller),
    )
    states = [motion.state_at(0.0)]
    s_f = offline.path.length
    grid, F, equilibria = find_equilibria(alarm, states, gains, s_f)
    roots = [e for e in equilibria if e["kind"] == "root"]
    tol_s = options.convergence_s or scenario.simulator.arrival_tolerance_s
    tol_v = options.convergence_v or scenario.simulator.arrival_tolerance_v
    # (s0, v0, the equilibrium the run must end at or None for the nearest).
    starts = [
        (*options.stationary_start, None)
        if options.stationary_start is not None
        else (0.0, scenario.plan.v_start, None)
    ]
    held = [e for e in roots if e["stable"] and e["d"] <= gains.D]
    basin = equilibrium_basin(grid, F, held[0]["s"]) if held else None
    if basin is not None:
        # Rest halfway between the basin's left edge and s_e: inside the well.
        # From rest in the well the energy cannot climb out (dE/dt <= 0): the
        # run must end at this equilibrium, not merely at some root.
        starts.append((0.5 * (basin[0] + held[0]["s"]), 0.0, held[0]))
    runs, summaries, failures = [], [], []
    mismatch = rest_input_mismatch(grid[::10], alarm, states, gains, s_f)
    rest = {
        "max_abs_F_plus_u_at_rest": float(np.max(mismatch)),
        "tolerance": options.exact_rtol * gains.K_p * s_f,
        "grid_points": int(len(mismatch)),
    }
    if rest["max_abs_F_plus_u_at_rest"] > rest["tolerance"]:
        failures.append(
            f"the alarming law at rest is not -(73): |F + u| = "
            f"{rest['max_abs_F_plus_u_at_rest']:.3g} N on the grid"
        )
    for s0, v0, expected in starts:
        run = run_forced_law(
            one,
            offline,
            mode="alarming",
            s0=float(s0),
            v0=float(v0),
            t0=0.0,
            t_end=options.stationary_duration,
            label=f"alarming law, stationary obstacle, start s = {s0:.2f} m",
        )
        s_end, v_end = float(run.s[-1]), float(run.v[-1])
        nearest = min(roots, key=lambda e: abs(e["s"] - s_end)) if roots else None
        converged = bool(
            nearest is not None
            and (expected is None or nearest is expected)
            and abs(nearest["s"] - s_end) <= tol_s
            and abs(v_end) <= tol_v
        )
        # The run is unsaturated, so the controller's (66) is dV/dt at each tick
        # (check 1 verifies that identity on the moving-obstacle run).
        rate = run.Vdot
        # The c = 0 energy E = M v^2/2 + K_p Delta_s^2/2 + G has dE/dt =
        # -(2 K_v + a v) v^2 for a stationary obstacle: the function LaSalle's
        # argument can use (V_alarm's cross term makes (71) indefinite).
        M, _, _ = path_coefficients(offline.path, offline.robot, run.s)
        P, _ = laws.alarming_potential(
            run.s, s_f, run.rows[:, :, 3], run.rows[:, :, 4], gains
        )
        energy = 0.5 * M * run.v**2 + P
        entry = {
            "start": {"s": float(s0), "v": float(v0)},
            "final": {"s": s_end, "v": v_end},
            "nearest_equilibrium": nearest,
            "converged": converged,
            "min_distance": float(np.min(run.true_distance)),
            "collides": bool(np.min(run.true_distance) <= 0.0),
            "V_alarm_increasing_ticks": int(np.count_nonzero(rate > 0)),
            "max_dV_alarm_dt": float(np.max(rate)),
            "energy_start": float(energy[0]),
            "energy_max_increase": float(
                np.max(energy - np.minimum.accumulate(energy))
            ),
        }
        runs.append((run, energy, entry))
        where = (
            "the goal"
            if nearest is not None and abs(nearest["s"] - s_f) < tol_s
            else (
                f"s_e = {nearest['s']:.3f} m (d = {nearest['d']:.3f} m)"
                if nearest
                else "none"
            )
        )
        text = (
            f"from s = {s0:.2f} m: "
            f"{'converged to ' + where if converged else 'NOT converged'}"
            f" (|v| = {abs(v_end):.1e} m/s at {options.stationary_duration:g} s"
            + (", overlapping the obstacle on the way" if entry["collides"] else "")
            + ")"
        )
        summaries.append(text)
        if not converged:
            failures.append(f"{text}: end state s = {s_end:.4f} m, v = {v_end:.3g} m/s")
    artifacts["stationary"] = {
        "grid": grid,
        "F": F,
        "runs": runs,
        "equilibria": equilibria,
        "position": xy,
    }
    data = {
        "obstacle_position": xy,
        "equilibria": equilibria,
        "duration": options.stationary_duration,
        "tolerances": {"s": tol_s, "v": tol_v},
        "runs": [r[2] for r in runs],
        "rest_input": rest,
    }
    summary = f"{len(roots)} equilibria of (73); " + "; ".join(summaries)
    return CheckResult(name, FAIL if failures else PASS, summary, failures, data)


def format_summary(report: VerificationReport) -> str:
    """The readable multi-line summary that `pfs-drake verify` prints."""
    lines = [f"{report.scenario}: Lyapunov verification {report.status.upper()}"]
    for i, (name, c) in enumerate(report.checks.items(), 1):
        lines.append(f"  {i}. {name:<23} {c.status.upper():<15} {c.summary}")
        for f in c.failures:
            lines.append(f"       - {f}")
    if report.failed:
        lines.append(f"failed: {', '.join(report.failed)}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# Figures.


def write_figures(report: VerificationReport, out_dir: str) -> list[str]:
    """The figures of a report into `out_dir` (PNG and SVG); returns the PNG paths.

    lyapunov_<run>_<mode>: V and dV/dt ((a), (b), (c)) against t per mode;
    decrease_map_<mode>: sign maps over (s, v); gain_conditions: the table;
    stationary_equilibria: F(s) of (73) and the runs; switching: V at switches.
    """
    from pfs_drake.app import plots

    art = report.artifacts
    name = report.scenario
    written = []

    def save(fig, stem):
        written.append(plots.save(fig, out_dir, stem)[0])

    for series in art.get("series", []):
        run = "pfs" if series.record.label.endswith("diagram") else "forced"
        for m in sorted(set(int(x) for x in series.record.mode)):
            save(
                _derivative_figure(
                    series, m, f"{name}: {series.record.label}, {MODE_NAMES[m]} mode"
                ),
                f"lyapunov_{run}_{MODE_NAMES[m]}",
            )
    for dm in art.get("maps", []):
        radius = (
            report.checks["decrease_maps"]
            .data["maps"]
            .get(MODE_NAMES[dm.mode], {})
            .get("guaranteed_radius")
        )
        save(
            _map_figure(
                dm,
                art["offline"],
                art["record"],
                radius,
                f"{name}: dV/dt of the {MODE_NAMES[dm.mode]} closed loop at "
                f"t = {dm.t:.2f} s",
            ),
            f"decrease_map_{MODE_NAMES[dm.mode]}",
        )
    save(
        _gain_table_figure(
            report.checks["gain_conditions"], f"{name}: gain conditions"
        ),
        "gain_conditions",
    )
    if "stationary" in art:
        save(
            _stationary_figure(
                art["stationary"],
                art["offline"],
                f"{name}: alarming law (forced on, unsaturated), "
                f"stationary obstacle at "
                f"({art['stationary']['position'][0]:.2f}, "
                f"{art['stationary']['position'][1]:.2f}) m",
            ),
            "stationary_equilibria",
        )
    if "record" in art:
        save(
            _switching_figure(
                art["record"],
                report.checks["switching"].data,
                f"{name}: active V and mode switches",
            ),
            "switching",
        )
    return written


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _derivative_figure(series: DerivativeSeries, mode: int, title: str):
    plt = _plt()
    r = series.record
    on = r.mode == mode
    sat = r.saturated

    def mask(x, m):
        return np.where(m, x, np.nan)

    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    ax0.plot(r.t, mask(r.V, on), "k-", lw=1.2, label="V (logged)")
    if np.any(on & sat):
        ax0.plot(
            r.t[on & sat],
            r.V[on & sat],
            ".",
            color="tab:orange",
            ms=3,
            label="saturated ticks (claims do not apply)",
        )
    ax0.set_ylabel("V [J]")
    ax0.set_title(title, fontsize=10)
    law = "(58)" if mode == TRACKING else "(66)"
    if np.any(on & ~sat):
        ax1.plot(
            r.t,
            mask(series.analytic, on & ~sat),
            "-",
            color="tab:blue",
            lw=1.4,
            label=f"(a) analytic {law}, unsaturated ticks",
        )
    if np.any(on & sat):
        ax1.plot(
            r.t,
            mask(series.analytic, on & sat),
            "--",
            color="tab:blue",
            lw=0.7,
            alpha=0.6,
            label=f"{law} at saturated ticks (does not apply)",
        )
        ax1.plot(
            r.t[on & sat],
            series.corrected[on & sat],
            "x",
            color="tab:orange",
            ms=3,
            label="(a) + (V_v/M)(u - u_cmd) at saturated ticks",
        )
    if len(r) > 1:
        used = series.fd_used & on[:-1] & on[1:]
        ax1.plot(
            0.5 * (r.t[1:] + r.t[:-1])[used],
            series.fd[used],
            "o",
            mfc="none",
            color="tab:green",
            ms=2.5,
            mew=0.6,
            label="(c) forward difference of logged V (interval midpoints)",
        )
    ax1.plot(
        r.t[on],
        series.autodiff[on],
        ".",
        color="k",
        ms=2,
        label="(b) AutoDiff + EvalTimeDerivatives at the applied u",
    )
    ax1.axhline(0.0, color="0.5", lw=0.6)
    ax1.set_ylabel("dV/dt [W]")
    ax1.set_xlabel("time t [s]")
    for ax in (ax0, ax1):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return fig


def _map_figure(
    dm: DecreaseMap, offline: OfflinePlan, record: TrajectoryRecord, radius, title: str
):
    plt = _plt()
    from matplotlib.colors import SymLogNorm

    fig, ax = plt.subplots(figsize=(8.5, 5))
    ax.set_facecolor("0.85")  # outside the band
    finite = dm.Vdot[np.isfinite(dm.Vdot)]
    top = float(np.max(np.abs(finite))) if finite.size else 1.0
    linthresh = max(top * 1e-3, 1e-9)
    norm = SymLogNorm(linthresh=linthresh, vmin=-top, vmax=top)
    mesh = ax.pcolormesh(
        dm.s, dm.v, dm.Vdot, cmap="RdBu_r", norm=norm, shading="auto", rasterized=True
    )
    decades = 10.0 ** np.arange(
        np.floor(np.log10(linthresh)) + 1, np.floor(np.log10(top)) + 1
    )
    bar = fig.colorbar(
        mesh,
        ax=ax,
        ticks=np.concatenate([-decades[::-1], [0.0], decades]),
        label="dV/dt [W] (blue < 0: V decreases; grey: outside the band)",
    )
    bar.ax.tick_params(labelsize=7)
    if finite.size and finite.min() < 0 < finite.max():
        ax.contour(dm.s, dm.v, dm.Vdot, levels=[0.0], colors="k", linewidths=1.0)
    band = offline.band
    ax.plot(band.s, band.v_max, "k--", lw=1.2, label="band $v_{max}(s)$, $v_{min}(s)$")
    ax.plot(band.s, band.v_min, "k--", lw=1.2)
    ax.plot(
        band.s,
        offline.nominal.v_of_s(band.s),
        "k:",
        lw=1.4,
        label="nominal plan $v_n(s)$",
    )
    on = record.mode == ALARMING
    ax.plot(
        record.s,
        np.where(~on, record.v, np.nan),
        "-",
        color="0.2",
        lw=1.0,
        label="simulated, tracking",
    )
    ax.plot(
        record.s,
        np.where(on, record.v, np.nan),
        "-",
        color="magenta",
        lw=1.6,
        label="simulated, alarming",
    )
    k = int(np.argmin(np.abs(record.t - dm.t)))
    ax.plot(
        record.s[k],
        record.v[k],
        "*",
        color="gold",
        mec="k",
        ms=12,
        label=f"state at t = {dm.t:.2f} s",
    )
    if dm.mode == TRACKING:
        ax.plot(
            offline.nominal.s_n(dm.t),
            offline.nominal.v_n(dm.t),
            "o",
            mfc="none",
            mec="k",
            ms=9,
            label="nominal state $(s_n, v_n)$ at t",
        )
    if dm.distance is not None:
        near = np.where(dm.distance <= dm.D, 0.0, np.nan)
        ax.plot(
            dm.s,
            near,
            "-",
            color="tab:red",
            lw=5,
            alpha=0.6,
            label="frozen obstacle within D (G' != 0)",
        )
    if dm.mode == ALARMING and radius is not None and radius < offline.path.length:
        ax.axvline(
            offline.path.length - radius,
            color="tab:green",
            lw=1.2,
            label=(
                f"decrease guaranteed left of s = {offline.path.length - radius:.2f} m"
            ),
        )
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel("speed v [m/s]")
    ax.set_xlim(dm.s[0], dm.s[-1])
    ax.set_ylim(dm.v[0], dm.v[-1])
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    return fig


def _gain_table_figure(check: CheckResult, title: str):
    plt = _plt()
    conditions = check.data.get("conditions", [])
    cells = []
    for c in conditions:
        value = "-" if c["value"] is None else f"{c['value']:.4g}"
        bound = "-" if c["bound"] is None else f"{c['bound']:.4g}"
        cells.append(
            [
                c["name"],
                value,
                bound,
                "yes" if c["holds"] else "NO",
                "required" if c["required"] else "reported",
            ]
        )
    fig, ax = plt.subplots(figsize=(11, 0.32 * len(cells) + 0.9))
    ax.axis("off")
    table = ax.table(
        cellText=cells or [["-"] * 5],
        colLabels=["condition", "value", "bound", "holds", "role"],
        loc="center",
        cellLoc="left",
        colWidths=[0.55, 0.11, 0.11, 0.08, 0.12],
    )
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.scale(1.0, 1.3)
    for i, c in enumerate(conditions, start=1):
        color = "#d8f0d8" if c["holds"] else ("#f4c7c3" if c["required"] else "#fbe9c8")
        table[i, 3].set_facecolor(color)
    ax.set_title(f"{title}: {check.status.upper()}", fontsize=10)
    return fig


def _stationary_figure(st: dict, offline: OfflinePlan, title: str):
    plt = _plt()
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 7))
    ax0.plot(
        st["grid"],
        st["F"],
        "k-",
        lw=1.0,
        label=r"$F(s) = K_p (s - s_f) + G'(d)\,\partial d/\partial s$",
    )
    ax0.axhline(0.0, color="0.5", lw=0.6)
    for e in st["equilibria"]:
        if e["kind"] == "root":
            ax0.plot(
                e["s"],
                0.0,
                "o" if e["stable"] else "s",
                ms=7,
                mfc="tab:green" if e["stable"] else "none",
                mec="tab:green",
                label=f"equilibrium s_e = {e['s']:.3f} m "
                f"({'stable' if e['stable'] else 'unstable'}, d = {e['d']:.3f} m)",
            )
        else:
            ax0.axvline(
                e["s"],
                color="tab:red",
                lw=0.8,
                ls=":",
                label=f"sign change across a jump of dd/ds at {e['s']:.3f} m",
            )
    ax0.set_xlabel("arc length s [m]")
    ax0.set_ylabel("F [N]")
    lo, hi = np.percentile(st["F"], [1, 99])
    ax0.set_ylim(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo))
    ax0.set_title(title, fontsize=10)
    for run, _, entry in st["runs"]:
        ax1.plot(
            run.t,
            run.s,
            lw=1.2,
            label=f"s(t) from s = {entry['start']['s']:.2f} m "
            f"({'converged' if entry['converged'] else 'not converged'})",
        )
    for e in st["equilibria"]:
        if e["kind"] == "root":
            ax1.axhline(e["s"], color="tab:green", lw=0.8, ls="--")
    ax1.set_xlabel("time t [s]")
    ax1.set_ylabel("s [m] (dashed: equilibria)")
    for ax in (ax0, ax1):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return fig


def _switching_figure(record: TrajectoryRecord, sw: dict, title: str):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for m, color in ((TRACKING, "k"), (ALARMING, "magenta")):
        ax.plot(
            record.t,
            np.where(record.mode == m, np.maximum(record.V, 1e-12), np.nan),
            "-",
            color=color,
            lw=1.3,
            label=f"V_{MODE_NAMES[m]}",
        )
    for x in sw["switches"]:
        ax.axvline(x["t"], color="0.5", lw=0.8, ls=":")
        ax.annotate(
            f"{x['V_old_mode']:.3g} -> {x['V_new_mode']:.3g} J",
            (x["t"], x["V_new_mode"]),
            fontsize=7,
            textcoords="offset points",
            xytext=(4, 4),
        )
    ax.set_yscale("log")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("V [J] (log)")
    ax.set_title(
        f"{title}: {sw['count']} switches, chattering: {sw['chattering']}", fontsize=10
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig
