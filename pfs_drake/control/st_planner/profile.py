"""A replan's result (`Plan`) and the profiles' kinematics: `evaluate_profile`
(a knot profile at any time, piecewise jerk or piecewise constant
acceleration) and `_step` (a constant-acceleration step that stops at rest).

Units: m, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Plan:
    """One replan's result.

    Attributes:
        status: PLAN_NOMINAL, PLAN_QP, PLAN_DP or PLAN_BRAKE.
        t0: the replan's time [s]; the profile's times are t0 + tau.
        tau: (N+1,) knot times from t0 [s].
        s, v, a: (N+1,) the profile at the knots [m, m/s, m/s^2].
        jerk_form: True for the QP's piecewise-jerk profile (a linear
            between knots), False for piecewise-constant acceleration.
        decisions: per obstacle PASS (1), YIELD (-1) or NONE (0).
        cost: the DP's cost-to-go of the profile [s]; 0 when nothing
            was planned (status nominal).
        solve_ms: wall time of the replan [ms].
        corridor_lo, corridor_hi: (N+1,) the s-t corridor [m] (NaN when
            not planned).
        occupied: (N+1, n_s) union occupancy of the replan (for figures).
        qp_result: the QP solver's SolutionResult name, "" if not run.
        timings: wall time per phase [ms]: "occupancy", "lookahead",
            "dp_backward", "dp_forward", "qp" (the phases that ran).
        made_at: when its DP and QP ran [s] (t0, or earlier for a kept
            plan).
        failsafe: the plan's fail-safe stop profile (s, v, a) at the same
            knots, piecewise-constant acceleration, clear of the replan's
            occupancy (`sticky.failsafe_profile`); None if none was found or
            `failsafe` is off.
        held: per obstacle whether the replan held its committed side
            against a free choice of the other (timer or pass commitment);
            None when nothing was tracked.
    """

    status: int
    t0: float
    tau: np.ndarray
    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    jerk_form: bool
    decisions: np.ndarray
    cost: float
    solve_ms: float
    corridor_lo: np.ndarray
    corridor_hi: np.ndarray
    occupied: np.ndarray | None = None
    qp_result: str = ""
    timings: dict | None = None
    made_at: float = math.nan
    failsafe: tuple | None = None
    held: np.ndarray | None = None


def evaluate_profile(tau_knots, s, v, a, jerk_form: bool, tau: float):
    """(s, v, a) of a knot profile at time tau [s] from its start.

    Piecewise jerk (a linear between knots) or piecewise constant
    acceleration (stopping at v = 0 instead of reversing); held after the
    last knot.
    """
    dt = tau_knots[1] - tau_knots[0]
    n = len(tau_knots) - 1
    if tau >= tau_knots[-1]:
        return float(s[-1]), float(v[-1]), 0.0
    k = min(max(int(tau / dt), 0), n - 1)
    h = tau - k * dt
    if jerk_form:
        j = (a[k + 1] - a[k]) / dt
        return (
            float(s[k] + v[k] * h + a[k] * h * h / 2 + j * h**3 / 6),
            float(v[k] + a[k] * h + j * h * h / 2),
            float(a[k] + j * h),
        )
    vk, ak = float(v[k]), float(a[k])
    if ak < 0 and vk + ak * h < 0:
        return float(s[k] + vk * vk / (-2 * ak)), 0.0, 0.0
    return float(s[k] + vk * h + ak * h * h / 2), vk + ak * h, ak


def _step(s, v, a, dt, s_f):
    """Constant-acceleration step from (s, v), stopping at v = 0 (arrays or floats)."""
    v1 = v + a * dt
    stop = v1 < 0.0
    safe_a = np.where(stop, a, -1.0)
    s_stop = s + v * v / (-2.0 * safe_a)
    s1 = np.where(stop, s_stop, s + 0.5 * (v + v1) * dt)
    return np.minimum(s1, s_f), np.maximum(v1, 0.0)
