"""Simulate a scenario's PFS diagram with the Drake `Simulator`, and collect its log.

`simulate(scenario, controller=...)` builds `MakePfsDiagram`, seeds its random
sources (`random_seed`), runs until arrival (|s - s_f| and |v| within the
scenario's tolerances) or the time limit, and returns a `SimulationResult`
whose `log` has one row per control tick (columns `log_columns(n_obstacles,
n_wheels)`).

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
    ApplySimulatorConfig,
    GetIntegrationSchemes,
    Simulator,
)
from pydrake.systems.framework import DiagramBuilder

from pfs_drake.control.allocation import allocation_output_slices, failure_message
from pfs_drake.control.controller import ControllerState
from pfs_drake.control.wheels import logged_wheel_kinematics
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.scenario import Scenario, effective_random_seed
from pfs_drake.sim.approach import motion_summary
from pfs_drake.sim.diagram import (
    ALLOCATION_OUTPUTS,
    STACKED_EXPORTS,
    DiagramOptions,
    MakePfsDiagram,
    PfsHandles,
    allocation_ticks_with_controller,
)
from pfs_drake.sim.logs import (  # noqa: F401 (the log's columns, re-exported)
    ABSENT_EMPTY,
    BASE_COLUMNS,
    PLAN_COLUMNS,
    LogOutputs,
    OutputLog,
    align_by_stamp,
    empty_columns,
    log_columns,
    plan_columns,
)
from pfs_drake.sim.metrics import run_metrics
from pfs_drake.sim.monitors import ArrivalMonitor, signed_distances
from pfs_drake.sim.multibody_diagram import multibody_summary
from pfs_drake.sim.obstacle_ports import seed_random_sources
from pfs_drake.sim.scoring import contact_summary

# A tick "skids" when its allocation's optimum margin is below -SKID_TOLERANCE
# [N]. Not 0: where the friction saturation applies u = u_fric_max the optimum
# margin is exactly 0, and the SOCP's tie-breaking cost (allocation.TIE_BREAK)
# trades margin for less friction effort: on the case study with
# `saturation: friction` it returned margins down to -5.0e-3 N at such ticks,
# where the same program without the tie-break gives |margin| < 1e-7 N.
# 1e-2 N is twice that, and 0.06 % of a wheel's friction force (~17 N).
SKID_TOLERANCE = 1e-2


# Exported outputs that `simulate` does not log: each is a slice of the
# controller's `tick` output, which is logged (a logger costs a publish event,
# and for a Python output a call, at every control tick).
UNLOGGED_OUTPUTS = frozenset(
    {
        "u_cmd",
        "mode",
        "lyapunov",
        "sampled_state",
        "time_shift",
        "pose",
        "true_distance",
    }
)
# The allocation's outputs are slices of its `record`, which is logged instead.
UNLOGGED_OUTPUTS |= {f"allocation_{name}" for name in ALLOCATION_OUTPUTS}
# `pose` and `true_distance` are functions of logged quantities (the path state
# and the obstacles' true poses): `logged_pose` and `logged_true_distances`
# compute them for the whole log after the run, with the same values, instead
# of a Python call per tick (and the collision monitor then never runs).


@dataclass
class DiagramRun:
    """One simulation of a PFS diagram with its loggers.

    Attributes:
        diagram: the simulated diagram: the PFS diagram (subsystem "pfs") and
            one logger (subsystem "log", `logs.LogOutputs`) of its exported
            outputs.
        pfs: the PFS diagram itself (`MakePfsDiagram`).
        handles: what it was built from.
        simulator: the Drake `Simulator` after the run.
        arrived: whether the arrival monitor stopped it.
        wall: wall-clock time of the run [s].
        logs: the logger's `OutputLog` (read by port name: `log`).
        final_allocation: with `allocation_timing: with_tick` at the control
            rate, the allocation's record of the last held sample (no tick
            after the run's end computes it), else None.
    """

    diagram: object
    pfs: object
    handles: PfsHandles
    simulator: object
    arrived: bool
    wall: float
    logs: OutputLog
    final_allocation: np.ndarray | None = None

    def log(self, name: str):
        """(sample times [s], data (size, n)) of the logger of output `name`
        (`{prefix}_{j}` of `STACKED_EXPORTS`: obstacle j's rows of the
        stacked output's log)."""
        stacked = _stacked_source(name)
        if stacked is not None and not self._has_logger(name):
            stacked_name, size, j = stacked
            times, data = self.log(stacked_name)
            return times, data[j * size : (j + 1) * size]
        if name not in self.logs:
            raise KeyError(f"no logged output {name!r}")
        return self.logs.read(name)

    def _has_logger(self, name: str) -> bool:
        return name in self.logs

    def has_log(self, name: str) -> bool:
        if self._has_logger(name):
            return True
        stacked = _stacked_source(name)
        return stacked is not None and self._has_logger(stacked[0])


def _stacked_source(name: str):
    """(stacked output, size per obstacle, j) of an output `{prefix}_{j}` of
    `STACKED_EXPORTS`, else None."""
    prefix, _, index = name.rpartition("_")
    if prefix in STACKED_EXPORTS and index.isdigit():
        return (*STACKED_EXPORTS[prefix], int(index))
    return None


def run_diagram(
    scenario: Scenario,
    controller: str = "pfs",
    offline: OfflinePlan | None = None,
    options: DiagramOptions = DiagramOptions(),
    *,
    t0: float = 0.0,
    t_end: float | None = None,
    stop_at_goal: bool = True,
    meshcat=None,
    meshcat_period: float = 0.04,
    realtime_rate: float | None = None,
) -> DiagramRun:
    """Build `MakePfsDiagram(scenario, controller, offline, options)`, log every
    exported output except `UNLOGGED_OUTPUTS` at the control period, seed its
    random sources with the scenario's `random_seed` (`SetRandomContext`), and
    simulate from
    time t0 [s] to t_end [s] (None: the scenario's time limit), stopping at
    the goal (the scenario's arrival tolerances) if `stop_at_goal`.

    With a `meshcat` (pydrake `Meshcat`) the diagram also holds a
    `PfsMeshcatVisualizer` publishing every `meshcat_period` [s]; its
    recording is published to `meshcat` at the end. `realtime_rate` > 0 paces
    the simulation (1: real time, to watch it live); 0 runs it flat out;
    None: the scenario's `simulator.target_realtime_rate`.

    Raises ValueError for an unknown integrator or controller name.
    """
    sim_cfg = scenario.simulator
    if sim_cfg.integration_scheme not in GetIntegrationSchemes():
        raise ValueError(
            f"simulator.integration_scheme must be one of {GetIntegrationSchemes()}, "
            f"got {sim_cfg.integration_scheme!r}"
        )
    pfs, h = MakePfsDiagram(
        scenario,
        controller=controller,
        offline=offline,
        options=options,
        meshcat=meshcat,
        meshcat_period=meshcat_period,
        # Obstacle j's rows are read from the stacked logs (`DiagramRun.log`).
        per_obstacle_exports=False,
        # Seeded below (`seed_random_sources`), with the same numbers.
        sensor_streams=True,
    )
    builder = DiagramBuilder()
    builder.AddNamedSystem("pfs", pfs)
    # The multibody body's pose is its own, not r(s): logged.
    unlogged = UNLOGGED_OUTPUTS - ({"pose"} if h.body is not None else set())
    ports = []
    for i in range(pfs.num_output_ports()):
        port = pfs.get_output_port(i)
        name = port.get_name()
        if name in unlogged:
            continue
        stacked = _stacked_source(name)
        if stacked is not None and pfs.HasOutputPort(stacked[0]):
            continue  # logged once for all obstacles (DiagramRun.log)
        ports.append(port)
    logger, rows = LogOutputs(builder, ports, scenario.controller.period)
    diagram = builder.Build()
    diagram.set_name(pfs.get_name())
    simulator = Simulator(diagram)
    ApplySimulatorConfig(sim_cfg.drake_config(realtime_rate), simulator)
    context = simulator.get_mutable_context()
    # Every random source (sensor noise, drops) from one seed. The sensors are
    # the first systems that draw from the generator, so with one obstacle its
    # sensor sees the same numbers as when it was seeded on its own.
    context.SetTime(t0)  # before the seeding: the sensor streams start here
    seed_random_sources(pfs, diagram, context, effective_random_seed(scenario))
    if h.body is not None:
        h.body.SetInitialState(context)

    def arrived() -> bool:
        return False

    if stop_at_goal:
        monitor, arrived = ArrivalMonitor(
            diagram,
            pfs.GetOutputPort("state")
            if h.body is not None
            else pfs.GetSubsystemByName("path_dynamics"),
            h.offline.path.length,
            sim_cfg.arrival_tolerance_s,
            sim_cfg.arrival_tolerance_v,
            scenario.controller.period if h.body is not None else None,
        )
        simulator.set_monitor(monitor)
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(sim_cfg.time_limit if t_end is None else t_end)
    wall = time.perf_counter() - start
    if h.visualizer is not None:
        h.visualizer.finish()
    final = None
    if pfs.HasSubsystemNamed("wheel_allocation") and allocation_ticks_with_controller(
        scenario.controller
    ):
        # The allocation of the controller's last held sample, which the next
        # tick would have computed (the same Update, on a copy of the state).
        # A slower allocation ticks half a period after its samples
        # (`diagram._allocation_offset`), within the run.
        allocation = pfs.GetSubsystemByName("wheel_allocation")
        values = allocation.AllocateDiscreteVariables()
        allocation.CalcForcedDiscreteVariableUpdate(
            allocation.GetMyContextFromRoot(simulator.get_context()), values
        )
        final = values.get_vector(0).CopyToVector()
    logs = OutputLog(logger, rows, simulator.get_context())
    return DiagramRun(
        diagram, pfs, h, simulator, arrived(), wall, logs, final_allocation=final
    )


@dataclass
class SimulationResult:
    """What one simulation produced.

    Attributes:
        log: (n_ticks, n_columns) array, columns `columns`, one row per tick.
        columns: the column names.
        summary: scalar results (see `summarize`).
        diagram: the simulated Drake diagram (for its Graphviz).
        handles: the diagram's named pieces.
        simulator: the Drake `Simulator` after the run.
        run: the `DiagramRun` (its loggers: `run.log(name)`).
    """

    log: np.ndarray
    columns: list
    summary: dict
    diagram: object
    handles: PfsHandles
    simulator: object = None
    run: DiagramRun | None = None

    def column(self, name: str) -> np.ndarray:
        """One log column by name."""
        return self.log[:, self.columns.index(name)]


def simulate(
    scenario: Scenario,
    controller: str = "pfs",
    offline: OfflinePlan | None = None,
    meshcat=None,
    meshcat_period: float = 0.04,
    realtime_rate: float | None = None,
) -> SimulationResult:
    """Run the scenario's diagram; see the module docstring and `run_diagram`
    (for `meshcat`, `meshcat_period`, `realtime_rate`).

    Raises ValueError for an unknown integrator or controller name.
    """
    run = run_diagram(
        scenario,
        controller=controller,
        offline=offline,
        meshcat=meshcat,
        meshcat_period=meshcat_period,
        realtime_rate=realtime_rate,
    )
    log, columns = _collect(run)
    summary = summarize(
        log,
        columns,
        run,
        scenario,
        controller,
        run.arrived,
        run.simulator.get_context().get_time(),
        run.wall,
    )
    return SimulationResult(
        log, columns, summary, run.diagram, run.handles, run.simulator, run
    )


def logged_pose(path, s) -> np.ndarray:
    """What the path dynamics' `pose` output is at each arc length s[k] [m]:
    (3, n) rows x, y [m], theta [rad] (the same scalar `Path.point`, so the
    same floats)."""
    points = [path.point(x) for x in np.asarray(s, dtype=float).reshape(-1)]
    return np.array([[q.x, q.y, q.theta] for q in points]).reshape(-1, 3).T


def logged_true_distances(
    run: DiagramRun, rows: np.ndarray, pose: np.ndarray | None = None
) -> np.ndarray:
    """What `CollisionMonitor`'s `distance` output is at the logged rows
    `rows` (indices into the loggers' samples): (1 + n_obs, n) signed
    distances [m], the least first (inf without obstacles), from the logged
    state and the obstacles' logged true poses (`monitors.signed_distances`,
    equal to the monitor's to rounding). `pose`: the rows' `logged_pose`
    (3, n), if already computed."""
    h = run.handles
    if pose is None:
        pose = logged_pose(h.offline.path, run.log("state")[1][0, rows])
    pose = pose.T
    robot = h.offline.robot.footprint_polygon
    d = [
        signed_distances(robot, polygon, pose, run.log(f"truth_{j}")[1][:3, rows].T)
        for j, polygon in enumerate(h.obstacle_polygons)
    ]
    if run.has_log("present_0"):
        # The distance to an absent obstacle is +inf (the monitor's rule).
        d = [
            np.where(run.log(f"present_{j}")[1][0, rows] > 0.5, dj, np.inf)
            for j, dj in enumerate(d)
        ]
    d_min = np.min(d, axis=0) if d else np.full(len(pose), np.inf)
    return np.vstack([d_min, *d]) if d else d_min[None, :]


def tick_rows(run: DiagramRun) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, inputs, held): the control ticks whose held outputs were logged.

    Row k is the tick at t[k]: the input-side loggers' column inputs[k] holds
    what the controller read then, the held outputs' column held[k] what it
    computed (stamped t[k] in its `tick` output, logged at the next tick). The
    last logged row has no controller update yet: dropped.
    """
    times, _ = run.log("state")
    _, tick = run.log("tick")
    stamp = tick[ControllerState.get_fields().index("t")]
    held = align_by_stamp(times, stamp)
    keep = held >= 0
    return times[keep], np.flatnonzero(keep), held[keep]


def _collect(run: DiagramRun) -> tuple[np.ndarray, list]:
    h = run.handles
    times, keep, held_row = tick_rows(run)
    n = len(times)

    def data(name):
        return run.log(name)[1][:, keep]

    def held(name):
        return run.log(name)[1][:, held_row]

    num_obstacles = len(h.obstacle_polygons)
    state, nominal = data("state"), data("nominal")
    multibody = run.has_log("projection")
    pose = data("pose") if multibody else logged_pose(h.offline.path, state[0])
    alarm = (
        data("alarm").reshape(num_obstacles, 6, n)
        if num_obstacles
        else np.zeros((0, 6, n))
    )
    true_d = logged_true_distances(run, keep, pose)
    limits = held("limits")
    if num_obstacles:
        # The classifier's reduction over obstacles (`classifier.summarize`),
        # for all ticks at once: max F_a, min lambda_max and mu_max, and d and
        # its partials of the nearest obstacle (the first on ties, as argmin).
        nearest = np.argmin(alarm[:, 3, :], axis=0)
        ticks = np.arange(n)
        F_a = alarm[:, 0, :].max(axis=0)
        lam = alarm[:, 1, :].min(axis=0)
        mu = alarm[:, 2, :].min(axis=0)
        d_est, dd_ds, dd_dt = (alarm[nearest, i, ticks] for i in (3, 4, 5))
    else:
        F_a = lam = mu = d_est = dd_ds = dd_dt = np.full(n, np.nan)
    n_w = h.offline.robot.num_wheels
    planner = run.has_log("plan_info")
    presence = run.has_log("present_0")
    columns = log_columns(
        num_obstacles, n_w, planner=planner, presence=presence, multibody=multibody
    )
    tick = ControllerState(held("tick")[: len(ControllerState.get_fields())])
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
        tick.u_cmd,
        held("u")[0],
        limits[0],
        limits[1],
        held("saturated")[0],
        tick.mode,
        F_a,
        lam,
        mu,
        true_d[0],
        dd_ds,
        dd_dt,
        d_est,
        tick.V,
        tick.Vdot,
        cx,
        cy,
        pose[2],
        tick.tau,
    ]
    for j in range(num_obstacles):
        truth, est = data(f"truth_{j}"), data(f"estimate_{j}")
        ox, oy = _centre(truth[0], truth[1], truth[2], h.obstacle_polygons[j].centroid)
        yaw, d_j = truth[2], true_d[1 + j]
        if presence:
            here = data(f"present_{j}")[0] > 0.5
            ox, oy, yaw, d_j = (np.where(here, c, np.nan) for c in (ox, oy, yaw, d_j))
        cols += [ox, oy, yaw, est[0], est[1], est[2], est[3], d_j, alarm[j, 0]]
        if presence:
            cols.append(here.astype(float))
    # Wheel kinematics are of the plant's state at the row's time: unshifted.
    if run.has_log("wheel_joints"):
        # The multibody body's own joints (spin rates, then steering angles).
        joints = data("wheel_joints")
        n_joint = len(joints) // 2
        spin, steer = joints[:n_joint], joints[n_joint:]
    elif run.has_log("wheel_spin"):
        spin, steer = data("wheel_spin"), data("wheel_steer")
    else:
        # The diagram carries no kinematics system (nothing reads it): the
        # same closed form from the logged state, bit-identical.
        spin, steer = logged_wheel_kinematics(
            h.offline.path, h.offline.robot, state[0], state[1]
        )
    alloc = _allocation_rows(run, times)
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
    if planner:
        info = held("plan_info")
        cols += [info[0], info[1], info[2]]
        cols += [info[4 + j] for j in range(num_obstacles)]
    if multibody:
        projection, slip = data("projection"), data("wheel_slip")
        cols += [projection[2], projection[3]]
        for i in range(n_w):
            cols += [slip[i], slip[n_w + i]]
    return np.column_stack(cols), columns


def _allocation_rows(run: DiagramRun, times: np.ndarray) -> dict:
    """The allocation's logged outputs re-aligned to the rows at `times` [s].

    The allocation reads the controller's held sample (s, v, t_k) and the
    saturated u of that sample, at the next control tick or half a period
    after t_k (`allocation_timing`, `MakePfsDiagram`), so sample t_k's
    allocation is logged from t_{k+2} or t_{k+1} on (the last sample's is
    `run.final_allocation`). Its `sample_time` output carries t_k: row k gets the
    allocation of the latest sample at or before t_k, held for one
    allocation period (zero-order hold for a slower allocation;
    `logs.align_by_stamp`). For each stamp the last logged entry is used: the
    entry logged at t = 0 comes from the initialization event, which sees
    the controller's default state, also stamped t = 0.
    """
    n_w, n = run.handles.offline.robot.num_wheels, len(times)
    out = {
        "wheel_u": np.full((n_w, n), np.nan),
        "wheel_F": np.full((n_w, n), np.nan),
        "margin": np.full((n_w, n), np.nan),
        "margin_min": np.full(n, np.nan),
        "status": np.full(n, np.nan),
        "t_sample": np.full(n, np.nan),
    }
    if not run.pfs.HasSubsystemNamed("wheel_allocation"):
        return out
    allocation = run.pfs.GetSubsystemByName("wheel_allocation")
    logs = _allocation_logs(run)
    stamps = logs["sample_time"][0]
    src = align_by_stamp(times, stamps, hold=allocation.period)
    rows = np.flatnonzero(src >= 0)
    src = src[rows]
    for name in ("wheel_u", "wheel_F", "margin"):
        out[name][:, rows] = logs[name][:, src]
    out["margin_min"][rows] = logs["margin_min"][0, src]
    out["status"][rows] = logs["status"][0, src]
    out["t_sample"][rows] = stamps[src]
    return out


def _centre(x, y, yaw, centroid):
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * centroid[0] - s * centroid[1], y + s * centroid[0] + c * centroid[1]


def summarize(
    log,
    columns,
    run: DiagramRun,
    scenario: Scenario,
    controller: str,
    arrived: bool,
    final_time: float,
    wall: float,
    context=None,
) -> dict:
    """The `summary.json` fields of one run."""
    h = run.handles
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
        # Mode switches, decision flips, input sign changes, jerk (sim/metrics.py).
        **run_metrics(col),
        # Band (38): ticks with v above v_max(s) or below v_min(s), and by how much.
        "band_violation_ticks": int(np.count_nonzero((excess > 1e-9) | (below > 1e-9))),
        "max_band_excess": float(max(excess.max(), below.max(), 0.0)),
        # Rolling back and the finish (sim/approach.py).
        **motion_summary(
            col["t"], col["s"], col["v"], h.offline.path.length, arrived, final_time
        ),
        # Friction (allocation (81) of the applied u; margins eta F_i - |f_i| [N]).
        # Counted over rows (control ticks); rows without an allocation are not counted.
        **_friction_summary(col, scenario, run),
        **(_plan_summary(run) if run.has_log("plan_info") else {}),
        **(multibody_summary(col, scenario) if "lateral_error" in col else {}),
        # Contacts by who drove into whom, and the progress (sim/scoring.py).
        **contact_summary(col, [o.name for o in scenario.obstacles]),
        "sim_wall_time_s": wall,
        "real_time_factor": float(final_time / wall) if wall > 0 else None,
        "seed": effective_random_seed(scenario),
    }


def _plan_summary(run: DiagramRun) -> dict:
    """Summary fields of the s-t planner: replans by status and their times."""
    from pfs_drake.control.st_planner import PLAN_STATUS_NAMES

    _, info = run.log("plan_info")
    replan_t = info[3]
    keep = np.flatnonzero(np.isfinite(replan_t))
    # One entry per replan (the outputs are held: keep the last row of each).
    _, last = np.unique(replan_t[keep][::-1], return_index=True)
    rows = keep[::-1][last]
    status = info[0, rows]
    solve_ms = info[2, rows]
    counts = {
        name: int(np.count_nonzero(status == code))
        for code, name in PLAN_STATUS_NAMES.items()
    }
    planned = status != 0
    return {
        "plan_replans": int(len(rows)),
        "plan_status_counts": counts,
        "plan_fallbacks": counts["dp"] + counts["brake"] + counts["failsafe"],
        "plan_solve_ms_median": float(np.median(solve_ms)) if len(rows) else None,
        "plan_solve_ms_p99": float(np.percentile(solve_ms, 99)) if len(rows) else None,
        "plan_solve_ms_median_planned": (
            float(np.median(solve_ms[planned])) if np.any(planned) else None
        ),
    }


def _allocation_logs(run: DiagramRun) -> dict:
    """The allocation's vector outputs (name -> (size, n_samples)), sliced
    from its logged `record`."""
    _, record = run.log("allocation_record")
    if run.final_allocation is not None:
        record = np.column_stack([record, run.final_allocation])
    n_w = run.handles.offline.robot.num_wheels
    return {name: record[sl] for name, sl in allocation_output_slices(n_w).items()}


def _last_failure(run: DiagramRun) -> str:
    """The error text of the run's last failed allocation tick ("" if none),
    from the allocation's logged `failure` output (code and inputs)."""
    if not run.has_log("allocation_record"):
        return ""
    failure = _allocation_logs(run)["failure"]
    failed = np.flatnonzero(np.isfinite(failure[0]))
    if not len(failed):
        return ""
    code, s, v, u = failure[:, failed[-1]]
    program = run.pfs.GetSubsystemByName("wheel_allocation").program
    return failure_message(program.formulation, program.solver_name, s, v, u, int(code))


def _friction_summary(col: dict, scenario: Scenario, run: DiagramRun) -> dict:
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
        "allocation_last_failure": _last_failure(run),
        "min_friction_margin": float(margin[worst]) if any_ok else None,
        "min_friction_margin_time": float(col["t"][worst]) if any_ok else None,
        "skid_ticks": int(np.count_nonzero(skid)),
        "skid_tolerance": SKID_TOLERANCE,
    }
