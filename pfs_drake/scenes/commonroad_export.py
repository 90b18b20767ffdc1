"""A run of an imported CommonRoad scene as a CommonRoad solution
(`pfs-drake export RUN_DIR --format commonroad --out FILE.xml`).

What the import recorded in the scenario's `source:` section
(`pfs_drake.source_config`) maps the run back into the scene:

- time: the run's t = n dt is the scene's time step k0 + n (dt the scene's
  `time_step`, k0 its `initial_time_step`); the states are the run at
  n = 0 .. floor(t_end / dt), t_end the run's last logged row;
- s(t) and v(t) at those times: linear interpolation of the log's s and v
  (its rows are the controller's ticks, h = 10 ms apart for the imported
  scenes: the chord misses s by at most |a| h^2 / 8, 0.15 mm at 12 m/s^2);
- pose: the path's pose r(s), theta(s) in the scene's frame (the import's
  `shift` undone); the state's position is the centre of the robot's
  footprint (the vehicle's l x w box), which is where CommonRoad's
  collision checks put the vehicle's rectangle (commonroad-drivability-
  checker: `TrajectoryPrediction(trajectory, shape)` centres the shape on
  the state's position), so the exported ego occupies what the robot did;
- the state: the kinematic single-track model's (KS: position, steering
  angle, velocity, orientation), the steering angle atan(l_wb kappa(s)) of
  the path's curvature kappa and the parameter set's wheelbase l_wb = a + b
  (the project's body follows the path's heading; CommonRoad's KS would
  need that steering to do so);
- the solution: planning problem `planning_problem`, vehicle type
  `vehicle` (1 Ford Escort, 2 BMW 320i, 3 VW Vanagon), model KS, cost
  function WX1 (the solution's cost function is a label the file needs; the
  run was not optimised for it), the benchmark ID of the source.

Refused with one line (ScenarioError): a run whose scenario has no `source:`
section (not imported), whose source file is missing or changed (SHA-256),
an unknown format.
"""

from __future__ import annotations

import datetime
import hashlib
import math
import os

import numpy as np

from pfs_drake.scenario import Scenario, ScenarioError


def file_sha256(filename: str) -> str:
    """The SHA-256 (hex) of a file's bytes."""
    digest = hashlib.sha256()
    with open(filename, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_source(scenario: Scenario, where: str) -> None:
    """ScenarioError unless the scenario was imported from a CommonRoad file
    that is still there, unchanged."""
    src = scenario.source
    if src is None:
        raise ScenarioError(
            f"{where}: the scenario has no source: section (only scenes imported "
            "with pfs-drake import can be exported)"
        )
    if src.format != "commonroad":
        raise ScenarioError(f"{where}: source.format {src.format!r} is not commonroad")
    if not os.path.isfile(src.file):
        raise ScenarioError(f"{where}: source.file {src.file} does not exist")
    if src.sha256 and file_sha256(src.file) != src.sha256:
        raise ScenarioError(
            f"{where}: source.file {src.file} changed since the import (SHA-256 "
            f"differs from source.sha256 {src.sha256[:12]}...)"
        )


def ego_states(scenario: Scenario, path, robot, t, s, v) -> np.ndarray:
    """(N + 1, 6) rows [time_step, x, y, steering_angle, velocity,
    orientation] (-, m, m, rad, m/s, rad) of the run (log columns t, s, v)
    at the scene's time steps; see the module docstring."""
    src = scenario.source
    dt = float(src.time_step)
    n = int(math.floor(float(t[-1]) / dt + 1e-9))
    times = np.arange(n + 1) * dt
    s_k = np.clip(np.interp(times, t, s), 0.0, path.length)
    v_k = np.interp(times, t, v)
    x, y, theta = path.pose_2d(s_k)
    c = robot.footprint_polygon.centroid
    cx = x + np.cos(theta) * c[0] - np.sin(theta) * c[1] - src.shift[0]
    cy = y + np.sin(theta) * c[0] + np.cos(theta) * c[1] - src.shift[1]
    wheels = [w.position[0] for w in robot.wheels] if robot.wheels else [0.0]
    wheelbase = max(wheels) - min(wheels)
    steer = np.arctan(wheelbase * path.curvature(s_k))
    steps = src.initial_time_step + np.arange(n + 1)
    return np.column_stack([steps, cx, cy, steer, v_k, theta])


def write_solution(scenario: Scenario, states: np.ndarray, filename: str, date):
    """Write `states` (`ego_states`) as a CommonRoad solution file."""
    from commonroad.common.solution import (
        CommonRoadSolutionWriter,
        CostFunction,
        PlanningProblemSolution,
        Solution,
        VehicleModel,
        VehicleType,
    )
    from commonroad.scenario.scenario import ScenarioID
    from commonroad.scenario.state import KSState
    from commonroad.scenario.trajectory import Trajectory

    src = scenario.source
    ks = [
        KSState(
            time_step=int(k),
            position=np.array([x, y]),
            steering_angle=float(d),
            velocity=float(v),
            orientation=float(th),
        )
        for k, x, y, d, v, th in states
    ]
    solution = Solution(
        ScenarioID.from_benchmark_id(src.benchmark_id, "2020a"),
        [
            PlanningProblemSolution(
                planning_problem_id=int(src.planning_problem),
                vehicle_model=VehicleModel.KS,
                vehicle_type=VehicleType(int(src.vehicle)),
                cost_function=CostFunction.WX1,
                trajectory=Trajectory(int(states[0, 0]), ks),
            )
        ],
        date=date,
    )
    folder, name = os.path.split(os.path.abspath(filename))
    CommonRoadSolutionWriter(solution).write_to_file(
        output_path=folder, filename=name, overwrite=True
    )


def run_date(log_file: str) -> datetime.datetime:
    """The solution's date: the run's log.csv modification time (so that
    exporting one run twice writes the same file)."""
    return datetime.datetime.fromtimestamp(int(os.path.getmtime(log_file)))
