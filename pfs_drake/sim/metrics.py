"""Decision-stability metrics of one run, pure functions of its log (issue 23,
item 5): how often the controller changes its mind and how rough the applied
input is. `run_metrics` gives the `summary.json` fields `METRIC_COLUMNS`, which
the campaign's results.csv also carries.

- `mode_switches`: changes of the logged `mode` between consecutive rows;
  `max_switches_1s`: the most of them in any 1 s window (`max_in_window`).
- `decision_flips`: the s-t planner's per-obstacle pass <-> yield changes of
  `obs{j}_plan_decision` (1 pass, -1 yield, 0 none), summed over obstacles.
  Rows with no decision (0, or NaN before the first plan) are skipped: pass,
  none, yield is one flip (the obstacle changed side), pass, none, pass none.
  `max_flips_1s`: the most flips of one obstacle in any 1 s window, the
  largest over the obstacles. None without the planner's columns.
- `u_sign_changes`: sign changes of the applied `u` between consecutive rows
  with |u| >= `U_DEADBAND`; rows inside the deadband are skipped.
- `rms_jerk` [m/s^3]: the RMS of the path jerk d^2 v / dt^2, by second
  differences of the logged v at the rows' spacing (the control period).
- `brake_ticks`: rows whose `plan_status` is the planner's braking fallback.
  None without the planner's columns.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.control.st_planner import PLAN_BRAKE

METRIC_COLUMNS = (
    "mode_switches",
    "max_switches_1s",
    "decision_flips",
    "max_flips_1s",
    "u_sign_changes",
    "rms_jerk",
    "brake_ticks",
)
# |u| below this [N] is no push either way. Holding a speed on a flat path
# needs u ~ 0, where the tracking law's u is K_p ds + K_v dv of millimetre
# errors (~0.1 N with K_p = 10 N/m, K_v = 20 N s/m) and changes sign with
# every rounding: that is not a reversal of the actuator. 1 N is 0.7 % of the
# case-study robot's U1 = 140 N and 1.7 % of U2 = 60 N, and corresponds to a
# 10 cm position or 5 cm/s speed error of the tracking law.
U_DEADBAND = 1.0
# Events are counted in half-open windows [t, t + 1 s); the rows' times are
# multiples of the control period computed in floating point, so the window's
# end is moved in by 1 ns (the log's stamp resolution, sim/logs.py) to keep an
# event exactly 1 s later out of it.
_WINDOW_EPS = 1e-9


def max_in_window(times, window: float = 1.0) -> int:
    """The largest number of the event times `times` [s] (sorted) in any
    half-open window [t, t + window) [s]; 0 without events."""
    times = np.asarray(times, float)
    if not len(times):
        return 0
    ends = np.searchsorted(times, times + window - _WINDOW_EPS, side="left")
    return int(np.max(ends - np.arange(len(times))))


def change_times(t, values) -> np.ndarray:
    """Times [s] of the rows where `values` differs from the previous row."""
    values = np.asarray(values, float)
    return np.asarray(t, float)[1:][values[1:] != values[:-1]]


def flip_times(t, decisions) -> np.ndarray:
    """Times [s] of the pass <-> yield changes of one obstacle's decisions
    (the module docstring: rows without a decision are skipped)."""
    decisions = np.asarray(decisions, float)
    keep = np.flatnonzero(np.isfinite(decisions) & (decisions != 0))
    return change_times(np.asarray(t, float)[keep], np.sign(decisions[keep]))


def sign_changes(u, deadband: float = U_DEADBAND) -> int:
    """Sign changes of `u` [N] over the rows with |u| >= deadband [N]."""
    u = np.asarray(u, float)
    signs = np.sign(u[np.abs(u) >= deadband])
    return int(np.count_nonzero(signs[1:] != signs[:-1]))


def rms_jerk(t, v) -> float | None:
    """RMS [m/s^3] of d^2 v/dt^2 by the second difference of v [m/s] at the
    rows' times t [s] (uniform: the control period); None with fewer than 3
    rows."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    if len(t) < 3:
        return None
    h = np.diff(t)
    acc = np.diff(v) / h
    jerk = np.diff(acc) / (0.5 * (h[1:] + h[:-1]))
    return float(np.sqrt(np.mean(jerk**2)))


def run_metrics(col: dict) -> dict:
    """The `METRIC_COLUMNS` of a run's log columns `col` (name -> array):
    `t`, `v`, `u`, `mode`, and with the s-t planner `plan_status` and
    `obs{j}_plan_decision`."""
    t = col["t"]
    switches = change_times(t, col["mode"])
    planner = "plan_status" in col
    flips = [
        flip_times(t, values)
        for name, values in col.items()
        if name.startswith("obs") and name.endswith("_plan_decision")
    ]
    return {
        "mode_switches": int(len(switches)),
        "max_switches_1s": max_in_window(switches),
        "decision_flips": int(sum(len(f) for f in flips)) if planner else None,
        "max_flips_1s": max((max_in_window(f) for f in flips), default=0)
        if planner
        else None,
        "u_sign_changes": sign_changes(col["u"]),
        "rms_jerk": rms_jerk(t, col["v"]),
        "brake_ticks": int(np.count_nonzero(col["plan_status"] == PLAN_BRAKE))
        if planner
        else None,
    }
