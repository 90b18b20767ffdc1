"""Fast collision prediction: the alarm function F_a (3.1, (39)-(51)).

The robot footprint `P_r = {x : A_r x <= B_r}` and an obstacle
`P_o = {x : A_o x <= B_o}`, posed at the current instant, translate with world
velocities `V_r`, `V_o` [m/s]; their swept regions meet in
`S = {[x, lambda, mu] : A_r (x - lambda V_r) <= B_r, A_o (x - mu V_o) <= B_o}`
(43)-(45), and the alarm (46)-(51) is

    F_a = 1  iff  0 < lambda_max <= lambda_alarm  and  0 < mu_max <= mu_alarm,

with `lambda_max`, `mu_max` the maxima over `S` [s]. Two ways to get them,
tested against each other: `AlarmLp`, the paper's two LPs (pydrake
`MathematicalProgram`, built once; the reference), and `swept_maxima` /
`collision_interval` / `alarm`, an exact closed form for 2-D polygons (the
per-tick fast path). `AlarmMode.TIME_CONSISTENT` adds `lambda = mu`.

The sign conventions of `S` (lambda, mu free), the unit-step convention at
the equality cases, empty and unbounded maxima, the time-consistent rule and
the derivation of the closed form: docs/alarm_function.md. The equations:
docs/equations.md.

The code is in three modules: `alarm_common` (modes, result types, checks and
the alarm rules), `alarm_closed_form` (the fast path) and `alarm_lp` (the
paper's LPs); this module re-exports their public names and holds `alarms`,
the alarm of several obstacles by either.
"""

from __future__ import annotations

from collections.abc import Sequence

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.alarm_closed_form import (
    REST_SPEED,
    alarm,
    collision_interval,
    swept_maxima,
)
from pfs_drake.prediction.alarm_common import (
    PARALLEL_SINE_TOL,
    AlarmMode,
    AlarmResult,
    CollisionInterval,
    LpStatus,
    SweptMaxima,
    _check_horizon,
    _check_mode,
    _velocity_2d,
)
from pfs_drake.prediction.alarm_lp import AlarmLp
from pfs_drake.validation import check_polygon

__all__ = [
    "PARALLEL_SINE_TOL",
    "REST_SPEED",
    "AlarmLp",
    "AlarmMode",
    "AlarmResult",
    "CollisionInterval",
    "LpStatus",
    "SweptMaxima",
    "alarm",
    "alarms",
    "collision_interval",
    "swept_maxima",
]


def alarms(
    robot: ConvexPolygon,
    v_robot,
    obstacles: Sequence[tuple[ConvexPolygon, object]],
    *,
    lambda_alarm: float,
    mu_alarm: float,
    mode: AlarmMode | str = AlarmMode.PAPER,
    lp: AlarmLp | None = None,
) -> list[AlarmResult]:
    """F_a for one robot against each of several obstacles, one result per obstacle.

    Args:
        robot: robot footprint posed in the world now [m].
        v_robot: robot world velocity, shape (2,) [m/s].
        obstacles: sequence of `(polygon [m], velocity (2,) [m/s])` pairs.
        lambda_alarm, mu_alarm, mode: as in `alarm`.
        lp: if given, evaluate with this `AlarmLp` (every obstacle must have its
            `num_obstacle_faces`); by default the closed form.

    Returns results in the order of `obstacles`. Errors name the obstacle index.
    """
    mode = _check_mode(mode)
    lambda_alarm = _check_horizon(lambda_alarm, "lambda_alarm")
    mu_alarm = _check_horizon(mu_alarm, "mu_alarm")
    check_polygon(robot, "robot")
    _velocity_2d(v_robot, "v_robot")
    evaluate = alarm if lp is None else lp.alarm
    results = []
    for i, item in enumerate(obstacles):
        try:
            polygon, velocity = item
        except (TypeError, ValueError):
            raise ValueError(
                f"obstacles[{i}]: expected a (ConvexPolygon, velocity) pair"
            )
        try:
            results.append(
                evaluate(
                    robot,
                    v_robot,
                    polygon,
                    velocity,
                    lambda_alarm=lambda_alarm,
                    mu_alarm=mu_alarm,
                    mode=mode,
                )
            )
        except (ValueError, TypeError) as error:
            raise type(error)(f"obstacles[{i}]: {error}") from error
    return results
