"""Simulate a scenario's PFS diagram with the Drake `Simulator`, and collect its log.

`simulate(scenario, controller=...)` builds `MakePfsDiagram`, seeds the sensors,
runs until arrival (|s - s_f| and |v| within the scenario's tolerances) or the
time limit, and returns a `SimulationResult` whose `log` has one row per control
tick (columns `log_columns(n_obstacles)`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes, ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import EventStatus

from pfs_drake.diagram import MakePfsDiagram, PfsHandles
from pfs_drake.estimator import SeedObstacleSensor
from pfs_drake.offline import OfflinePlan
from pfs_drake.scenario import Scenario

BASE_COLUMNS = ["t", "s", "v", "s_n", "v_n", "vdot_n", "u_cmd", "u", "u_lo", "u_hi",
                "saturated", "mode", "F_a", "lambda_max", "mu_max", "d", "dd_ds", "dd_dt",
                "d_est", "V", "Vdot", "x", "y", "heading", "tau"]


def log_columns(num_obstacles: int) -> list[str]:
    """Column names of `log.csv` for `num_obstacles` obstacles."""
    cols = list(BASE_COLUMNS)
    for j in range(num_obstacles):
        cols += [f"obs{j}_x", f"obs{j}_y", f"obs{j}_yaw", f"obs{j}_x_est", f"obs{j}_y_est",
                 f"obs{j}_vx_est", f"obs{j}_vy_est", f"obs{j}_d", f"obs{j}_F_a"]
    return cols


@dataclass
class SimulationResult:
    """What one simulation produced.

    Attributes:
        log: (n_ticks, n_columns) array, columns `columns`, one row per tick.
        columns: the column names.
        summary: scalar results (see `summarize`).
        diagram: the simulated Drake diagram (for its Graphviz).
        handles: the diagram's named pieces.
    """

    log: np.ndarray
    columns: list
    summary: dict
    diagram: object
    handles: PfsHandles

    def column(self, name: str) -> np.ndarray:
        """One log column by name."""
        return self.log[:, self.columns.index(name)]


def simulate(scenario: Scenario, controller: str = "pfs",
             offline: OfflinePlan | None = None) -> SimulationResult:
    """Run the scenario's diagram; see the module docstring.

    Raises ValueError for an unknown integrator or controller name.
    """
    sim_cfg = scenario.simulator
    if sim_cfg.integrator not in GetIntegrationSchemes():
        raise ValueError(f"simulator.integrator must be one of {GetIntegrationSchemes()}, "
                         f"got {sim_cfg.integrator!r}")
    diagram, h = MakePfsDiagram(scenario, controller=controller, offline=offline)
    simulator = Simulator(diagram)
    ResetIntegratorFromFlags(simulator, sim_cfg.integrator, sim_cfg.max_step)
    # Error-controlled schemes use the accuracy; fixed-step ones ignore it.
    simulator.get_mutable_integrator().set_target_accuracy(sim_cfg.accuracy)
    context = simulator.get_mutable_context()
    for port in h.sensors:
        SeedObstacleSensor(port, context, scenario.sensor.seed)
    s_f = h.offline.path.length
    arrived = {"value": False}

    def monitor(root_context):
        x = h.plant.GetMyContextFromRoot(root_context).get_continuous_state_vector()
        if (abs(x.GetAtIndex(0) - s_f) <= sim_cfg.arrival_tolerance_s
                and abs(x.GetAtIndex(1)) <= sim_cfg.arrival_tolerance_v):
            arrived["value"] = True
            return EventStatus.ReachedTermination(diagram, "arrived at the goal")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(sim_cfg.time_limit)
    wall = time.perf_counter() - start
    log, columns = _collect(h, simulator.get_context())
    summary = summarize(log, columns, h, scenario, controller, arrived["value"],
                        simulator.get_context().get_time(), wall)
    return SimulationResult(log, columns, summary, diagram, h)


def _collect(h: PfsHandles, context) -> tuple[np.ndarray, list]:
    def data(name):
        return h.loggers[name].FindLog(context).data()[:, keep]

    # Drake publishes a tick's log before it runs that tick's discrete update,
    # so the controller's held outputs logged at t_k were computed at t_{k-1}.
    # Re-align them by the tick time the controller stored (sampled_state[2]):
    # row k then holds everything as of t_k, and u is the input applied on
    # [t_k, t_{k+1}). The last logged row has no controller update yet: dropped.
    times_all = h.loggers["state"].FindLog(context).sample_times()
    tick_time = h.loggers["sampled_state"].FindLog(context).data()[2]
    lookup = {round(t / 1e-9): i for i, t in enumerate(tick_time)}
    held_row = np.array([lookup.get(round(t / 1e-9), -1) for t in times_all])
    keep = held_row >= 0
    held_row = held_row[keep]
    times = times_all[keep]
    n = len(times)

    def held(name):
        return h.loggers[name].FindLog(context).data()[:, held_row]

    num_obstacles = len(h.obstacle_polygons)
    state, nominal, pose = data("state"), data("nominal"), data("pose")
    alarm = data("alarm").reshape(num_obstacles, 6, n) if num_obstacles else np.zeros((0, 6, n))
    true_d = data("true_distance")
    limits = held("limits")
    if num_obstacles:
        F_a = alarm[:, 0, :].max(axis=0)
        nearest = np.argmin(alarm[:, 3, :], axis=0)
        pick = lambda k: alarm[nearest, k, np.arange(n)]
        lam, mu = alarm[:, 1, :].min(axis=0), alarm[:, 2, :].min(axis=0)
        d_est, dd_ds, dd_dt = pick(3), pick(4), pick(5)
    else:
        F_a = lam = mu = d_est = dd_ds = dd_dt = np.full(n, np.nan)
    columns = log_columns(num_obstacles)
    lyapunov = held("lyapunov")
    cols = [times, state[0], state[1], nominal[0], nominal[1], nominal[2], held("u_cmd")[0],
            held("u")[0], limits[0], limits[1], held("saturated")[0], held("mode")[0], F_a,
            lam, mu, true_d[0], dd_ds, dd_dt, d_est, lyapunov[0], lyapunov[1],
            pose[0], pose[1], pose[2], held("time_shift")[0]]
    # Footprint centres: the body origin (r(s), the obstacle frame) plus the
    # rotated footprint centroid (zero for the centred boxes of the case study).
    cx, cy = _centre(pose[0], pose[1], pose[2], h.offline.robot.footprint_polygon.centroid)
    cols[-4:-2] = [cx, cy]
    for j in range(num_obstacles):
        truth, est = data(f"truth_{j}"), data(f"estimate_{j}")
        ox, oy = _centre(truth[0], truth[1], truth[2], h.obstacle_polygons[j].centroid)
        cols += [ox, oy, truth[2], est[0], est[1], est[2], est[3], true_d[1 + j], alarm[j, 0]]
    return np.column_stack(cols), columns


def _centre(x, y, yaw, centroid):
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * centroid[0] - s * centroid[1], y + s * centroid[0] + c * centroid[1]


def summarize(log, columns, h: PfsHandles, scenario: Scenario, controller: str,
              arrived: bool, final_time: float, wall: float) -> dict:
    """The `summary.json` fields of one run."""
    col = {name: log[:, i] for i, name in enumerate(columns)}
    d = col["d"]
    collided = bool(np.any(d < 0.0))
    first = float(col["t"][np.argmax(d < 0.0)]) if collided else None
    safety = scenario.controller.safety_distance
    band = h.offline.band
    inside = col["s"] <= band.s[-1]
    s_in = np.clip(col["s"], 0.0, band.s[-1])
    excess = np.where(inside, col["v"] - band.v_max_at(s_in), 0.0)
    below = np.where(inside, band.v_min_at(s_in) - col["v"], 0.0)
    return {
        "scenario": scenario.name,
        "controller": controller,
        "arrived": bool(arrived),
        "final_time": float(final_time),
        "nominal_final_time": h.offline.nominal.final_time,
        "time_optimal_final_time": h.offline.optimal.final_time,
        "collided": collided,
        "first_collision_time": first,
        "min_distance": float(np.min(d)) if len(d) else None,
        "min_distance_time": float(col["t"][np.argmin(d)]) if len(d) else None,
        "safety_distance": safety,
        "kept_safety_distance": bool(np.min(d) >= safety) if len(d) else None,
        "alarm_ticks": int(np.count_nonzero(col["mode"] > 0.5)),
        "saturated_ticks": int(np.count_nonzero(col["saturated"] > 0.5)),
        "ticks": int(len(d)),
        "mode_switches": int(np.count_nonzero(np.diff(col["mode"]) != 0)),
        # Band (38): ticks with v above v_max(s) or below v_min(s), and by how much.
        "band_violation_ticks": int(np.count_nonzero((excess > 1e-9) | (below > 1e-9))),
        "max_band_excess": float(max(excess.max(), below.max(), 0.0)),
        "sim_wall_time_s": wall,
        "real_time_factor": float(final_time / wall) if wall > 0 else None,
        "seed": scenario.sensor.seed,
    }
