"""CommonRoad's vehicle parameter sets (commonroad-vehicle-models: 1 Ford
Escort, 2 BMW 320i, 3 VW Vanagon) mapped onto the scenario's `robot`
section.

The mapping (`robot_section`), all SI:
- the body frame's origin is the centre of mass G, x forward; CommonRoad
  gives the distances `a` (G to the front axle) and `b` (G to the rear
  axle), the track widths `T_f`, `T_r`, the length `l` and width `w`;
- footprint: the l x w rectangle centred between the axles, at x = (a - b) / 2
  (CommonRoad gives no overhangs; equal overhangs put the box's centre there);
- wheels: four, at (a, +-T_f / 2) and (-b, +-T_r / 2), radius `R_w`; all four
  driven and steered (the allocation spreads the path force over them; the
  real drivetrain is not modelled, and neither is a fixed rear axle: the
  body's yaw follows the heading of G's path, so every wheel steers to
  ideal rolling (1), as the case study's robot);
- mass `m`, inertia_zz `I_z`, cog_height `h_cg`;
- forces: CommonRoad's longitudinal limits are |a| <= a_max, and above
  v_switch a drive acceleration of at most a_max v_switch / v (the engine's
  power). Braking: U2 = m a_max. Driving: U1 = m a_max min(1, v_switch /
  top_speed), the largest constant force the car can deliver at every speed up to
  top_speed (the project's U1 does not depend on speed); the per-wheel
  limits are a quarter of these;
- friction: eta = a_max / g. CommonRoad's vehicle models bound the total
  acceleration by the friction circle sqrt(a_lon^2 + a_lat^2) <= a_max; on
  flat ground the project's friction cone |f_i| <= eta F_i bounds it by eta g,
  the same circle (1.17 for a_max = 11.5 m/s^2, dry asphalt);
- top_speed: given by the caller (the scene's traffic), at most the set's v_max.
"""

from __future__ import annotations

import math

from pfs_drake.model.robot import GRAVITY

VEHICLES = {1: "Ford Escort", 2: "BMW 320i", 3: "VW Vanagon"}


def vehicle_parameters(vehicle: int):
    """The commonroad-vehicle-models parameter set `vehicle` (1, 2 or 3)."""
    if vehicle not in VEHICLES:
        raise ValueError(f"--vehicle must be 1, 2 or 3 (of {VEHICLES}), got {vehicle}")
    from vehiclemodels import (
        parameters_vehicle1,
        parameters_vehicle2,
        parameters_vehicle3,
    )

    module = {1: parameters_vehicle1, 2: parameters_vehicle2, 3: parameters_vehicle3}
    return getattr(module[vehicle], f"parameters_vehicle{vehicle}")()


def robot_section(p, top_speed: float) -> dict:
    """The `robot:` section (a plain dict) of parameter set `p` with the
    speed limit `top_speed` [m/s] (clipped to the set's v_max); see the
    module docstring for each mapping."""
    lon = p.longitudinal
    top = float(min(top_speed, lon.v_max))
    a_max = float(lon.a_max)
    drive = a_max * min(1.0, float(lon.v_switch) / top)
    mass = float(p.m)
    U1, U2 = mass * drive, mass * a_max
    cx = (float(p.a) - float(p.b)) / 2.0
    half_l, half_w = float(p.l) / 2.0, float(p.w) / 2.0
    footprint = [
        [cx - half_l, -half_w],
        [cx + half_l, -half_w],
        [cx + half_l, half_w],
        [cx - half_l, half_w],
    ]
    wheels = []
    for x, track in ((float(p.a), float(p.T_f)), (-float(p.b), float(p.T_r))):
        for side in (1.0, -1.0):
            wheels.append(
                {
                    "position": [x, side * track / 2.0],
                    "radius": float(p.R_w),
                    "driven": True,
                    "steerable": True,
                }
            )
    return {
        "mass": mass,
        "inertia_zz": float(p.I_z),
        "footprint": footprint,
        "wheels": wheels,
        "cog_height": float(p.h_cg),
        "friction": a_max / GRAVITY,
        "wheel_force_max": U1 / 4.0,
        "wheel_brake_max": U2 / 4.0,
        "U1": U1,
        "U2": U2,
        "top_speed": top,
    }


def describe(vehicle: int, robot: dict) -> str:
    """One line: the set's name, size, mass and force limits."""
    fp = robot["footprint"]
    return (
        f"vehicle {vehicle} ({VEHICLES[vehicle]}): "
        f"{fp[1][0] - fp[0][0]:.3f} x {fp[2][1] - fp[1][1]:.3f} m, "
        f"{robot['mass']:.0f} kg, U1 = {robot['U1']:.0f} N "
        f"({robot['U1'] / robot['mass']:.2f} m/s^2), U2 = {robot['U2']:.0f} N, "
        f"eta = {robot['friction']:.3f}, top speed {robot['top_speed']:.1f} m/s "
        f"({math.floor(robot['top_speed'] * 3.6)} km/h)"
    )
