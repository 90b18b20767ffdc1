"""Simulate a scenario's PFS diagram with the Drake `Simulator`, and collect its log.

`simulate(scenario, controller=...)` builds `MakePfsDiagram`, seeds the sensors,
runs until arrival (|s - s_f| and |v| within the scenario's tolerances) or the
time limit, and returns a `SimulationResult` whose `log` has one row per control
tick (columns `log_columns(n_obstacles, n_wheels)`).

Wheel columns (after the obstacle columns): `margin_min`, the smallest friction
margin eta F_i - |f_i| [N] of the allocation (81) of the row's applied u at
the row's sampled (s, v) (negative: no allocation realises u without a wheel
sliding); per wheel i, `w{i}_u` (actuator force u_i [N]), `w{i}_F` (normal
force [N]), `w{i}_margin` [N], `w{i}_spin` (spin rate [rad/s]) and
`w{i}_steer` (steering angle [rad]) from the wheel kinematics of the row's
state; `alloc_status` (1 allocated; 0 infeasible: no wheel forces within
the actuators produce u; -1 the solver failed) and `alloc_t`, the sample
time [s] of the allocation shown. The allocation columns are NaN with
`allocation_formulation: none`, and on a row with no allocation of a sample
at or within one allocation period before it (only if the simulation stops
less than half a control period after the row's tick, before the
allocation's tick).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import (
    GetIntegrationSchemes,
    ResetIntegratorFromFlags,
    Simulator,
)
from pydrake.systems.framework import EventStatus

from pfs_drake.estimation.estimator import SeedObstacleSensor
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.prediction.classifier import summarize as summarize_alarms
from pfs_drake.scenario import Scenario
from pfs_drake.sim.diagram import MakePfsDiagram, PfsHandles

BASE_COLUMNS = [
    "t",
    "s",
    "v",
    "s_n",
    "v_n",
    "vdot_n",
    "u_cmd",
    "u",
    "u_lo",
    "u_hi",
    "saturated",
    "mode",
    "F_a",
    "lambda_max",
    "mu_max",
    "d",
    "dd_ds",
    "dd_dt",
    "d_est",
    "V",
    "Vdot",
    "x",
    "y",
    "heading",
    "tau",
]


# A tick "skids" when its allocation's optimum margin is below -SKID_TOLERANCE
# [N]. Not 0: where the friction saturation applies u = u_fric_max the optimum
# margin is exactly 0, and the SOCP's tie-breaking cost (allocation.TIE_BREAK)
# trades margin for less friction effort: on the case study with
# `saturation: friction` it returned margins down to -5.0e-3 N at such ticks,
# where the same program without the tie-break gives |margin| < 1e-7 N.
# 1e-2 N is twice that, and 0.06 % of a wheel's friction force (~17 N).
SKID_TOLERANCE = 1e-2


def log_columns(num_obstacles: int, num_wheels: int = 4) -> list[str]:
    """Column names of `log.csv` for `num_obstacles` obstacles and
    `num_wheels` wheels (default 4, the case-study robot's)."""
    cols = list(BASE_COLUMNS)
    for j in range(num_obstacles):
        cols += [
            f"obs{j}_x",
            f"obs{j}_y",
            f"obs{j}_yaw",
            f"obs{j}_x_est",
            f"obs{j}_y_est",
            f"obs{j}_vx_est",
            f"obs{j}_vy_est",
            f"obs{j}_d",
            f"obs{j}_F_a",
        ]
    cols.append("margin_min")
    for i in range(num_wheels):
        cols += [f"w{i}_u", f"w{i}_F", f"w{i}_margin", f"w{i}_spin", f"w{i}_steer"]
    return cols + ["alloc_status", "alloc_t"]


@dataclass
class SimulationResult:
    """What one simulation produced.

    Attributes:
        log: (n_ticks, n_columns) array, columns `columns`, one row per tick.
        columns: the column names.
        summary: scalar results (see `summarize`).
        diagram: the simulated Drake diagram (for its Graphviz).
        handles: the diagram's named pieces.
        simulator: the Drake `Simulator` after the run; its context holds the
            loggers (`handles.loggers[name].FindLog(simulator.get_context())`).
    """

    log: np.ndarray
    columns: list
    summary: dict
    diagram: object
    handles: PfsHandles
    simulator: object = None

    def column(self, name: str) -> np.ndarray:
        """One log column by name."""
        return self.log[:, self.columns.index(name)]


def simulate(
    scenario: Scenario,
    controller: str = "pfs",
    offline: OfflinePlan | None = None,
    meshcat=None,
    meshcat_period: float = 0.04,
    realtime_rate: float = 0.0,
) -> SimulationResult:
    """Run the scenario's diagram; see the module docstring.

    With a `meshcat` (pydrake `Meshcat`) the diagram also holds a
    `PfsMeshcatVisualizer` publishing every `meshcat_period` [s]; its
    recording is published to `meshcat` at the end. `realtime_rate` > 0 paces
    the simulation (1: real time, to watch it live); 0 runs it flat out.

    Raises ValueError for an unknown integrator or controller name.
    """
    sim_cfg = scenario.simulator
    if sim_cfg.integrator not in GetIntegrationSchemes():
        raise ValueError(
            f"simulator.integrator must be one of {GetIntegrationSchemes()}, "
            f"got {sim_cfg.integrator!r}"
        )
    diagram, h = MakePfsDiagram(
        scenario,
        controller=controller,
        offline=offline,
        meshcat=meshcat,
        meshcat_period=meshcat_period,
    )
    simulator = Simulator(diagram)
    if realtime_rate > 0:
        simulator.set_target_realtime_rate(realtime_rate)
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
        if (
            abs(x.GetAtIndex(0) - s_f) <= sim_cfg.arrival_tolerance_s
            and abs(x.GetAtIndex(1)) <= sim_cfg.arrival_tolerance_v
        ):
            arrived["value"] = True
            return EventStatus.ReachedTermination(diagram, "arrived at the goal")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(sim_cfg.time_limit)
    wall = time.perf_counter() - start
    if h.visualizer is not None:
        h.visualizer.finish()
    log, columns = _collect(h, simulator.get_context())
    summary = summarize(
        log,
        columns,
        h,
        scenario,
        controller,
        arrived["value"],
        simulator.get_context().get_time(),
        wall,
    )
    return SimulationResult(log, columns, summary, diagram, h, simulator)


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
    alarm = (
        data("alarm").reshape(num_obstacles, 6, n)
        if num_obstacles
        else np.zeros((0, 6, n))
    )
    true_d = data("true_distance")
    limits = held("limits")
    if num_obstacles:
        # The classifier's own reduction over obstacles, tick by tick.
        F_a, lam, mu, d_est, dd_ds, dd_dt = np.array(
            [summarize_alarms(alarm[:, :, k]) for k in range(n)]
        ).T
    else:
        F_a = lam = mu = d_est = dd_ds = dd_dt = np.full(n, np.nan)
    n_w = h.offline.robot.num_wheels
    columns = log_columns(num_obstacles, n_w)
    lyapunov = held("lyapunov")
    # Footprint centres: the body origin (r(s), the obstacle frame) plus the
    # rotated footprint centroid (zero for the centred boxes of the case study).
    cx, cy = _centre(
        pose[0], pose[1], pose[2], h.offline.robot.footprint_polygon.centroid
    )
    cols = [
        times,
        state[0],
        state[1],
        nominal[0],
        nominal[1],
        nominal[2],
        held("u_cmd")[0],
        held("u")[0],
        limits[0],
        limits[1],
        held("saturated")[0],
        held("mode")[0],
        F_a,
        lam,
        mu,
        true_d[0],
        dd_ds,
        dd_dt,
        d_est,
        lyapunov[0],
        lyapunov[1],
        cx,
        cy,
        pose[2],
        held("time_shift")[0],
    ]
    for j in range(num_obstacles):
        truth, est = data(f"truth_{j}"), data(f"estimate_{j}")
        ox, oy = _centre(truth[0], truth[1], truth[2], h.obstacle_polygons[j].centroid)
        cols += [
            ox,
            oy,
            truth[2],
            est[0],
            est[1],
            est[2],
            est[3],
            true_d[1 + j],
            alarm[j, 0],
        ]
    # Wheel kinematics are of the plant's state at the row's time: unshifted.
    spin, steer = data("wheel_spin"), data("wheel_steer")
    alloc = _allocation_rows(h, context, times)
    cols.append(alloc["margin_min"])
    for i in range(n_w):
        cols += [
            alloc["wheel_u"][i],
            alloc["wheel_F"][i],
            alloc["margin"][i],
            spin[i],
            steer[i],
        ]
    cols += [alloc["status"], alloc["t_sample"]]
    return np.column_stack(cols), columns


def _allocation_rows(h: PfsHandles, context, times: np.ndarray) -> dict:
    """The allocation's logged outputs re-aligned to the rows at `times` [s].

    The allocation ticks half a control period after the controller
    (`MakePfsDiagram`) and reads its held sample (s, v, t_k) and the
    saturated u of that sample, so sample t_k's allocation is logged from
    t_{k+1} on. Its `sample_time` output carries t_k: row k gets the
    allocation of the latest sample at or before t_k, held for one
    allocation period (zero-order hold for a slower allocation). For each
    stamp the last logged entry is used: the entry logged at t = 0 comes
    from the initialization event, which sees the controller's default
    state, also stamped t = 0.
    """
    n_w, n = h.offline.robot.num_wheels, len(times)
    out = {
        "wheel_u": np.full((n_w, n), np.nan),
        "wheel_F": np.full((n_w, n), np.nan),
        "margin": np.full((n_w, n), np.nan),
        "margin_min": np.full(n, np.nan),
        "status": np.full(n, np.nan),
        "t_sample": np.full(n, np.nan),
    }
    if h.allocation is None:
        return out
    logs = {
        name: h.loggers[f"allocation_{name}"].FindLog(context).data()
        for name in (
            "wheel_u",
            "wheel_F",
            "margin",
            "margin_min",
            "status",
            "sample_time",
        )
    }
    last = {}
    for i, t in enumerate(logs["sample_time"][0]):
        if np.isfinite(t):
            last[round(t / 1e-9)] = i
    if not last:
        return out
    keys = sorted(last)
    stamps = np.array(keys) * 1e-9
    entry = np.array([last[k] for k in keys])
    # Stamps are rounded to whole ns (the keys above): compare with 1 ns slack.
    j = np.searchsorted(stamps, times + 1e-9, side="right") - 1
    ok = (j >= 0) & (times < stamps[np.maximum(j, 0)] + h.allocation.period - 1e-9)
    rows, src = np.flatnonzero(ok), entry[j[ok]]
    for name in ("wheel_u", "wheel_F", "margin"):
        out[name][:, rows] = logs[name][:, src]
    out["margin_min"][rows] = logs["margin_min"][0, src]
    out["status"][rows] = logs["status"][0, src]
    out["t_sample"][rows] = stamps[j[ok]]
    return out


def _centre(x, y, yaw, centroid):
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * centroid[0] - s * centroid[1], y + s * centroid[0] + c * centroid[1]


def summarize(
    log,
    columns,
    h: PfsHandles,
    scenario: Scenario,
    controller: str,
    arrived: bool,
    final_time: float,
    wall: float,
) -> dict:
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
        # JSON has no infinity: with no obstacle the distance is reported as null.
        "min_distance": float(np.min(d)) if len(d) and np.isfinite(np.min(d)) else None,
        "min_distance_time": (
            float(col["t"][np.argmin(d)]) if len(d) and np.isfinite(np.min(d)) else None
        ),
        "safety_distance": safety,
        "kept_safety_distance": bool(np.min(d) >= safety) if len(d) else None,
        "alarm_ticks": int(np.count_nonzero(col["mode"] > 0.5)),
        "saturated_ticks": int(np.count_nonzero(col["saturated"] > 0.5)),
        "ticks": int(len(d)),
        "mode_switches": int(np.count_nonzero(np.diff(col["mode"]) != 0)),
        # Band (38): ticks with v above v_max(s) or below v_min(s), and by how much.
        "band_violation_ticks": int(np.count_nonzero((excess > 1e-9) | (below > 1e-9))),
        "max_band_excess": float(max(excess.max(), below.max(), 0.0)),
        # Friction (allocation (81) of the applied u; margins eta F_i - |f_i| [N]).
        # Counted over rows (control ticks); rows without an allocation are not counted.
        **_friction_summary(col, scenario, h),
        "sim_wall_time_s": wall,
        "real_time_factor": float(final_time / wall) if wall > 0 else None,
        "seed": scenario.sensor.seed,
    }


def _friction_summary(col: dict, scenario: Scenario, h: PfsHandles) -> dict:
    """Summary fields of the wheel-force allocation columns."""
    status = col["alloc_status"]
    computed = np.isfinite(status)
    feasible = computed & (status > 0.5)
    margin = col["margin_min"]
    skid = feasible & (margin < -SKID_TOLERANCE)
    any_ok = bool(np.any(feasible))
    worst = int(np.argmin(np.where(feasible, margin, np.inf))) if any_ok else None
    return {
        "saturation": scenario.controller.saturation,
        "allocation_formulation": scenario.controller.allocation_formulation,
        "allocation_ticks": int(np.count_nonzero(computed)),
        "allocation_infeasible_ticks": int(
            np.count_nonzero(computed & (status == 0.0))
        ),
        "allocation_failed_ticks": int(np.count_nonzero(computed & (status < -0.5))),
        "allocation_last_failure": h.allocation.last_failure if h.allocation else "",
        "min_friction_margin": float(margin[worst]) if any_ok else None,
        "min_friction_margin_time": float(col["t"][worst]) if any_ok else None,
        "skid_ticks": int(np.count_nonzero(skid)),
        "skid_tolerance": SKID_TOLERANCE,
    }
