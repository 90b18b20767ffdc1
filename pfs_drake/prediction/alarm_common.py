"""The alarm function's shared pieces (spec section 3.1): the alarm modes, the
programs' status, the result types, the input checks and the alarm rules
(46)-(51), used by both the closed form (`alarm_closed_form`) and the paper's
LPs (`alarm_lp`); see `alarm_function` for the theory.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from pfs_drake.validation import check_nonnegative, check_vector

# Velocities whose relative cross product |V_r x V_o| / (|V_r| |V_o|) (the sine of
# the angle between them) is at most this are treated as parallel. A rounding of the
# cross product of exactly parallel vectors is ~1e-16; the finite maxima of a
# non-parallel pair grow like (footprint size) / (speed * sine), so for a sine below
# 1e-12 they exceed 1e11 s for any footprint above 0.1 m and speed below 1 km/s:
# F_a = 0 either way, only the reported status depends on this choice.
PARALLEL_SINE_TOL = 1e-12


class AlarmMode(enum.Enum):
    """Which alarm rule to evaluate.

    PAPER: eqs. (46)-(51), `0 < lambda_max <= lambda_alarm, 0 < mu_max <= mu_alarm`.
    TIME_CONSISTENT: the straight-line extrapolations of both bodies (the constraint
        `lambda = mu = t`) overlap in the future (`t_exit > 0`) and start to by the
        horizon: `max(t_enter, 0) <= min(lambda_alarm, mu_alarm)`.
    """

    PAPER = "paper"
    TIME_CONSISTENT = "time_consistent"


class LpStatus(enum.Enum):
    """Outcome of the alarm's linear programs (the closed form is classified alike).

    OPTIMAL: every requested maximum/minimum is finite.
    INFEASIBLE: the feasible set is empty (the swept strips miss each other).
    UNBOUNDED: the set is nonempty and some requested extremum is infinite (parallel
        motion, a body at rest, or zero relative velocity in time-consistent mode).
    """

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"


@dataclass(frozen=True, slots=True)
class SweptMaxima:
    """`lambda_max`, `mu_max` of (46)-(47) over `S` [s].

    `+inf` marks an unbounded maximum, `-inf` (both) an empty `S`. `status` is
    INFEASIBLE for an empty `S`, UNBOUNDED if either maximum is `+inf`, else OPTIMAL.
    """

    lambda_max: float
    mu_max: float
    status: LpStatus


@dataclass(frozen=True, slots=True)
class CollisionInterval:
    """`[t_enter, t_exit]` [s]: the times t at which `P_r + t V_r` meets `P_o + t V_o`.

    That is `min`/`max` of `lambda` over `S` with `lambda = mu`. Empty (INFEASIBLE):
    `t_enter = +inf`, `t_exit = -inf`. UNBOUNDED (zero relative velocity while
    overlapping): `t_enter = -inf`, `t_exit = +inf`.
    """

    t_enter: float
    t_exit: float
    status: LpStatus


@dataclass(frozen=True, slots=True)
class AlarmResult:
    """The alarm function's value for one robot/obstacle pair.

    Attributes:
        alarm: F_a in {0, 1}.
        mode: the rule that produced `alarm`.
        status: classification of the programs (see `LpStatus`).
        lambda_max: [s] PAPER: max lambda over S (+inf unbounded, -inf empty).
            TIME_CONSISTENT: max over S with lambda = mu, i.e. `t_exit`.
        mu_max: [s] PAPER: max mu over S. TIME_CONSISTENT: `t_exit` as well.
        time_to_collision: [s] TIME_CONSISTENT: `max(t_enter, 0)` if a future overlap
            exists (`t_exit > 0`), else `+inf`. PAPER: `nan` (not predicted).
        t_enter: [s] TIME_CONSISTENT: first overlap time (may be negative); PAPER: nan.
        t_exit: [s] TIME_CONSISTENT: last overlap time; PAPER: nan.
    """

    alarm: int
    mode: AlarmMode
    status: LpStatus
    lambda_max: float
    mu_max: float
    time_to_collision: float = math.nan
    t_enter: float = math.nan
    t_exit: float = math.nan


# ---------------------------------------------------------------------------
# Input checks (ValueError naming the field).


def _check_mode(mode) -> AlarmMode:
    if isinstance(mode, AlarmMode):
        return mode
    try:
        return AlarmMode(mode)
    except ValueError:
        names = [m.value for m in AlarmMode]
        raise ValueError(f"mode: unknown alarm mode {mode!r}; expected one of {names}")


def _check_horizon(value, name: str) -> float:
    return check_nonnegative(value, name, "horizon", "s")


def _check_velocity(v, name: str, dim: int) -> np.ndarray:
    return check_vector(v, name, dim, "velocity", "m/s")


def _velocity_2d(v, name: str) -> tuple[float, float]:
    """The fast path's check: two finite floats (ValueError naming `name`)."""
    try:
        vx, vy = v
        vx, vy = float(vx), float(vy)
    except (TypeError, ValueError):
        _check_velocity(v, name, 2)  # raises with the precise reason
        raise  # pragma: no cover  (unreachable: the check above raises)
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise ValueError(f"{name}: velocity must be finite [m/s], got {[vx, vy]}")
    return vx, vy


# ---------------------------------------------------------------------------
# The alarm rules, shared by the closed form and the LPs.


def _paper_alarm(
    maxima: SweptMaxima, lambda_alarm: float, mu_alarm: float
) -> AlarmResult:
    fires = (
        maxima.status is LpStatus.OPTIMAL
        and 0.0 < maxima.lambda_max <= lambda_alarm
        and 0.0 < maxima.mu_max <= mu_alarm
    )
    return AlarmResult(
        alarm=int(fires),
        mode=AlarmMode.PAPER,
        status=maxima.status,
        lambda_max=maxima.lambda_max,
        mu_max=maxima.mu_max,
    )


def _time_consistent_alarm(
    interval: CollisionInterval, lambda_alarm: float, mu_alarm: float
) -> AlarmResult:
    if interval.status is LpStatus.INFEASIBLE or not interval.t_exit > 0.0:
        ttc = math.inf
    else:
        ttc = max(interval.t_enter, 0.0)
    fires = ttc <= min(lambda_alarm, mu_alarm)
    return AlarmResult(
        alarm=int(fires),
        mode=AlarmMode.TIME_CONSISTENT,
        status=interval.status,
        lambda_max=interval.t_exit,
        mu_max=interval.t_exit,
        time_to_collision=ttc,
        t_enter=interval.t_enter,
        t_exit=interval.t_exit,
    )
