"""Trajectories the checks run on: the PFS diagram's run and runs of one law
(forced mode, unsaturated, true obstacle states) on the same diagram
(`MakePfsDiagram` with `DiagramOptions`), as `TrajectoryRecord`s built from
the controller's stamped tick log (`pfs_drake.sim.logs`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfs_drake.control.controller import ControllerState
from pfs_drake.estimation.estimator import transition_matrix, wrap_angle
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.scenario import (
    Scenario,
)
from pfs_drake.sim.diagram import DiagramOptions
from pfs_drake.sim.simulate import (
    DiagramRun,
    logged_true_distances,
    run_diagram,
    simulate,
    tick_rows,
)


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
        true_d = logged_true_distances(run, inputs)[0]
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
