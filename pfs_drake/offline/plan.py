"""The off-line stage on a built path and robot: skid bound, band and nominal
plan (`plan_path`; `pfs_drake.scenario.plan_offline` runs it on a scenario)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pfs_drake.config import PlanConfig
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.offline.band import PathProfile, VelocityBand, velocity_band
from pfs_drake.offline.planner import NominalPlan, time_optimal_plan
from pfs_drake.offline.skid import skid_bound_profile


@dataclass(frozen=True, eq=False)
class OfflinePlan:
    """Everything the on-line stage needs from planning (docs/equations.md section 1).

    Attributes:
        path, robot: the built path and robot.
        profile: the path dynamics and v_skid sampled on the grid.
        band: the feasible velocity band (scenario's `v_max_mode`; with
            `plan.band_limits: friction` the friction-consistent band).
        optimal: the time-optimal plan (final time T_opt).
        nominal: the nominal plan: `optimal` stretched to the scenario's
            nominal final time, or `optimal` itself if none is given.
        skid_time_s: wall time of the v_skid profile [s].
    """

    path: Path
    robot: Robot
    profile: PathProfile
    band: VelocityBand
    optimal: NominalPlan
    nominal: NominalPlan
    skid_time_s: float


def plan_path(path: Path, robot: Robot, cfg: PlanConfig) -> OfflinePlan:
    """The off-line stage on a built path and robot, with the plan's settings
    (the `plan:` section: grid, skid solver, band, boundary speeds, nominal
    final time).

    Raises ValueError (from the planner) if the requested nominal final time
    is below the time-optimal one, stating both.
    """
    s = np.linspace(0.0, path.length, cfg.grid_points)
    M, a, gravity_force = path_coefficients(path, robot, s)
    start = time.perf_counter()
    v_skid = skid_bound_profile(
        path, robot, s, solver=cfg.skid_solver, sdd_free=cfg.skid_sdd_free
    )
    skid_time = time.perf_counter() - start
    profile = PathProfile(
        s=s,
        M=M,
        a=a,
        gravity_force=gravity_force,
        v_skid=v_skid,
        U1=robot.U1,
        U2=robot.U2,
        v_0=cfg.v_start,
        v_f=cfg.v_goal,
    )
    if cfg.band_limits == "friction":
        # Beyond the paper: edges and the time-optimal plan with the forces
        # friction and the wheel actuators deliver at each (s, v).
        from pfs_drake.offline.friction_band import (
            friction_force_limits,
            friction_time_optimal_plan,
            friction_velocity_band,
        )

        limits = friction_force_limits(path, robot, cfg.friction_utilisation)
        band = friction_velocity_band(profile, limits)
        optimal = friction_time_optimal_plan(profile, band, limits)
    else:
        band = velocity_band(profile, v_max_mode=cfg.v_max_mode)
        optimal = time_optimal_plan(profile)
    if cfg.nominal_final_time is None:
        nominal = optimal
    else:
        try:
            nominal = optimal.stretched(cfg.nominal_final_time)
        except ValueError as e:
            raise ValueError(f"plan.nominal_final_time: {e}") from None
    return OfflinePlan(path, robot, profile, band, optimal, nominal, skid_time)
