"""The alarm function by an exact closed form for 2-D polygons (spec (39)-(51)):
the fast path the classifier uses at every control tick. The derivation is in
`alarm_function`'s docstring; `alarm_lp` holds the paper's LPs, the reference
the closed form is tested against.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.alarm_common import (
    PARALLEL_SINE_TOL,
    AlarmMode,
    AlarmResult,
    CollisionInterval,
    LpStatus,
    SweptMaxima,
    _check_horizon,
    _check_mode,
    _paper_alarm,
    _time_consistent_alarm,
    _velocity_2d,
)
from pfs_drake.validation import check_polygon

# Speeds below this [m/s] are rest. Without it a robot braked to a subnormal
# speed (1e-321 m/s, seen in a soak run of the cbf_filter baseline) passes the
# parallel test while `PARALLEL_SINE_TOL * speed_r * speed_o` underflows to 0,
# and 1 / cross overflows to inf: lambda_max came out NaN. 1e-12 m/s moves a
# footprint 3e-5 m in a year.
REST_SPEED = 1e-12

# Slack [m] in the half-plane tests of the Minkowski difference, so that exactly
# touching footprints (a measure-zero case) are not declared disjoint by rounding.
# Matches geometry's duplicate-vertex tolerance; far below any footprint size.
_CONTACT_TOL = 1e-12

# Up to this many vertex pairs m_r * m_o (measured crossover: 7 x 7) the O(m_r m_o)
# support computation of the time-consistent closed form runs in plain Python (4 us
# for two boxes against 8 us with numpy, whose per-call overhead dominates small
# arrays); above it, numpy.
_SMALL_PAIRS = 42

# ---------------------------------------------------------------------------
# Closed form (2-D).


def _overlap_times(
    robot: ConvexPolygon, obstacle: ConvexPolygon, wx: float, wy: float
) -> tuple[float, float] | None:
    """`{t : t w in D}` as `(lo, hi)` (possibly infinite), or None if empty.

    `D = P_o (+) (-P_r) = {d : N d <= h}` [m] with edge normals N the rows of A_o
    and of -A_r (in 2-D the edge normals of a Minkowski sum are the union of the
    summands') and offsets the support values h_D(a) = h_{P_o}(a) + h_{P_r}(-a):
    `b_o - min_j A_o r_j` and `b_r - min_i A_r o_i`. `w` [m per unit of t]. This is
    the separating-axis test of `P_r + t w` against `P_o`. A gap of at most
    `_CONTACT_TOL` metres still counts as contact, so that exactly touching
    footprints (a measure-zero case) are not declared disjoint by rounding.
    """
    if robot.num_vertices * obstacle.num_vertices <= _SMALL_PAIRS:
        rows = _face_rows_python(robot, obstacle, wx, wy)
    else:
        rows = _face_rows_numpy(robot, obstacle, wx, wy)
    lo, hi = -math.inf, math.inf
    for gk, hk in rows:
        if gk > 0.0:
            v = hk / gk
            if v < hi:
                hi = v
        elif gk < 0.0:
            v = hk / gk
            if v > lo:
                lo = v
        elif hk < -_CONTACT_TOL:
            return None
    if lo > hi:
        # At the midpoint every row is violated by at most (lo - hi) |w| / 2 metres.
        if (lo - hi) * math.hypot(wx, wy) > 2.0 * _CONTACT_TOL:
            return None
        lo = hi = 0.5 * (lo + hi)
    return lo, hi


def _face_rows_python(robot, obstacle, wx, wy) -> list[tuple[float, float]]:
    """`(N_k . w, h_k)` for every row of `D`'s half-planes, in plain Python."""
    rows = []
    for polygon, other, sign in ((obstacle, robot, 1.0), (robot, obstacle, -1.0)):
        points = other.vertices.tolist()
        for (ax, ay), bk in zip(polygon.A.tolist(), polygon.b.tolist()):
            low = math.inf
            for x, y in points:
                p = ax * x + ay * y
                if p < low:
                    low = p
            rows.append((sign * (ax * wx + ay * wy), bk - low))
    return rows


def _face_rows_numpy(robot, obstacle, wx, wy) -> list[tuple[float, float]]:
    """`(N_k . w, h_k)` for every row of `D`'s half-planes, with numpy."""
    A_o, A_r = obstacle.A, robot.A
    h_o = obstacle.b - (A_o @ robot.vertices.T).min(axis=1)
    h_r = robot.b - (A_r @ obstacle.vertices.T).min(axis=1)
    w = np.array((wx, wy))
    g = (A_o @ w).tolist() + (-(A_r @ w)).tolist()
    return list(zip(g, h_o.tolist() + h_r.tolist()))


def swept_maxima(
    robot: ConvexPolygon, v_robot, obstacle: ConvexPolygon, v_obstacle
) -> SweptMaxima:
    """Closed-form `lambda_max`, `mu_max` [s] of (46)-(47) for 2-D polygons.

    Args:
        robot: robot footprint posed in the world now [m].
        v_robot: robot world velocity V_r, shape (2,) [m/s].
        obstacle: obstacle footprint posed in the world now [m].
        v_obstacle: obstacle world velocity V_o, shape (2,) [m/s].

    Returns the maxima over the (sign-unconstrained) set S, classified like the LP:
    non-parallel velocities always give OPTIMAL; parallel or zero ones give
    INFEASIBLE (both `-inf`) when the strips miss, else UNBOUNDED with `+inf` for each
    maximum that has no bound (a maximum stays finite only for the moving body when
    the other is at rest). Raises ValueError naming a non-finite velocity.
    """
    check_polygon(robot, "robot")
    check_polygon(obstacle, "obstacle")
    rx, ry = _velocity_2d(v_robot, "v_robot")
    ox, oy = _velocity_2d(v_obstacle, "v_obstacle")
    return _swept_maxima(robot, rx, ry, obstacle, ox, oy)


def _swept_maxima(
    robot: ConvexPolygon, rx: float, ry: float, obstacle: ConvexPolygon, ox, oy
) -> SweptMaxima:
    """`swept_maxima` of checked inputs: the polygons and the velocities'
    finite float components (rx, ry), (ox, oy) [m/s]."""
    speed_r = math.hypot(rx, ry)
    speed_o = math.hypot(ox, oy)
    if speed_r < REST_SPEED:
        rx = ry = speed_r = 0.0
    if speed_o < REST_SPEED:
        ox = oy = speed_o = 0.0
    cross = rx * oy - ry * ox
    if abs(cross) > PARALLEL_SINE_TOL * speed_r * speed_o:
        # (lambda, mu) = M^{-1} d with M = [V_r, -V_o], det M = -cross; the rows of
        # M^{-1} are c_lambda = (-oy, ox) / det and c_mu = (-ry, rx) / det. Then
        # max c . d over D = max_i c . o_i - min_j c . r_j. Plain Python loops:
        # O(m_r + m_o) work, faster than numpy's per-call overhead up to ~20 vertices.
        inv_det = -1.0 / cross
        lx, ly, mx, my = -oy * inv_det, ox * inv_det, -ry * inv_det, rx * inv_det
        lam = mu = -math.inf
        for x, y in obstacle.vertices.tolist():
            p, q = lx * x + ly * y, mx * x + my * y
            if p > lam:
                lam = p
            if q > mu:
                mu = q
        lam_r = mu_r = math.inf
        for x, y in robot.vertices.tolist():
            p, q = lx * x + ly * y, mx * x + my * y
            if p < lam_r:
                lam_r = p
            if q < mu_r:
                mu_r = q
        return SweptMaxima(lam - lam_r, mu - mu_r, LpStatus.OPTIMAL)
    if speed_r == 0.0 and speed_o == 0.0:
        if _overlap_times(robot, obstacle, 0.0, 0.0) is None:
            return SweptMaxima(-math.inf, -math.inf, LpStatus.INFEASIBLE)
        return SweptMaxima(math.inf, math.inf, LpStatus.UNBOUNDED)
    # Parallel: lambda V_r - mu V_o = (lambda a - mu b) u must be s u with s in I.
    if speed_r > 0.0:
        interval = _overlap_times(robot, obstacle, rx / speed_r, ry / speed_r)
    else:
        interval = _overlap_times(robot, obstacle, ox / speed_o, oy / speed_o)
    if interval is None:
        return SweptMaxima(-math.inf, -math.inf, LpStatus.INFEASIBLE)
    lo, hi = interval
    lambda_max = mu_max = math.inf
    if speed_o == 0.0:  # obstacle at rest: lambda in I / a with a = |V_r| > 0
        lambda_max = hi / speed_r
    elif speed_r == 0.0:  # robot at rest: mu = -s / b, u = V_o / |V_o| so b = |V_o|
        mu_max = -lo / speed_o
    return SweptMaxima(lambda_max, mu_max, LpStatus.UNBOUNDED)


def collision_interval(
    robot: ConvexPolygon, v_robot, obstacle: ConvexPolygon, v_obstacle
) -> CollisionInterval:
    """Closed-form `[t_enter, t_exit]` [s] over which `P_r + t V_r` meets `P_o + t V_o`.

    Args as in `swept_maxima` (2-D polygons [m], velocities [m/s]). `t` ranges over
    all reals, so `t_enter < 0` means the bodies already overlapped in the past
    extrapolation. This is the max/min of `lambda` over `S` with `lambda = mu`.
    """
    check_polygon(robot, "robot")
    check_polygon(obstacle, "obstacle")
    rx, ry = _velocity_2d(v_robot, "v_robot")
    ox, oy = _velocity_2d(v_obstacle, "v_obstacle")
    return _collision_interval(robot, rx, ry, obstacle, ox, oy)


def _collision_interval(
    robot: ConvexPolygon, rx: float, ry: float, obstacle: ConvexPolygon, ox, oy
) -> CollisionInterval:
    """`collision_interval` of checked inputs (as `_swept_maxima`)."""
    interval = _overlap_times(robot, obstacle, rx - ox, ry - oy)
    if interval is None:
        return CollisionInterval(math.inf, -math.inf, LpStatus.INFEASIBLE)
    lo, hi = interval
    if math.isinf(lo) or math.isinf(hi):
        return CollisionInterval(lo, hi, LpStatus.UNBOUNDED)
    return CollisionInterval(lo, hi, LpStatus.OPTIMAL)


def alarm(
    robot: ConvexPolygon,
    v_robot,
    obstacle: ConvexPolygon,
    v_obstacle,
    *,
    lambda_alarm: float,
    mu_alarm: float,
    mode: AlarmMode | str = AlarmMode.PAPER,
) -> AlarmResult:
    """The alarm function F_a ((48)-(51)) by the closed form, for one obstacle.

    Args:
        robot: robot footprint posed in the world now [m].
        v_robot: robot world velocity, shape (2,) [m/s].
        obstacle: obstacle footprint posed in the world now [m].
        v_obstacle: obstacle world velocity, shape (2,) [m/s].
        lambda_alarm: robot horizon [s], >= 0 (`inf` allowed: no horizon).
        mu_alarm: obstacle horizon [s], >= 0. TIME_CONSISTENT uses
            `min(lambda_alarm, mu_alarm)` as its horizon.
        mode: `AlarmMode.PAPER` / "paper" or `AlarmMode.TIME_CONSISTENT` /
            "time_consistent".

    Raises ValueError naming the field for a non-finite velocity, a negative or NaN
    horizon or an unknown mode.
    """
    mode = _check_mode(mode)
    lambda_alarm = _check_horizon(lambda_alarm, "lambda_alarm")
    mu_alarm = _check_horizon(mu_alarm, "mu_alarm")
    check_polygon(robot, "robot")
    check_polygon(obstacle, "obstacle")
    rx, ry = _velocity_2d(v_robot, "v_robot")
    ox, oy = _velocity_2d(v_obstacle, "v_obstacle")
    return alarm_floats(robot, rx, ry, obstacle, ox, oy, lambda_alarm, mu_alarm, mode)


def alarm_floats(
    robot: ConvexPolygon,
    rx: float,
    ry: float,
    obstacle: ConvexPolygon,
    ox: float,
    oy: float,
    lambda_alarm: float,
    mu_alarm: float,
    mode: AlarmMode,
) -> AlarmResult:
    """`alarm` of inputs already checked, for a per-tick caller that checked
    them once (the classifier): the posed polygons [m], the velocities'
    finite float components (rx, ry), (ox, oy) [m/s], the horizons as floats
    >= 0 [s] and an `AlarmMode`. The same operations as `alarm`, which
    checks its arguments and calls this."""
    if mode is AlarmMode.PAPER:
        return _paper_alarm(
            _swept_maxima(robot, rx, ry, obstacle, ox, oy), lambda_alarm, mu_alarm
        )
    return _time_consistent_alarm(
        _collision_interval(robot, rx, ry, obstacle, ox, oy), lambda_alarm, mu_alarm
    )
