"""The decision-stability metrics (sim/metrics.py, campaign/stability.py)
against hand-made logs whose counts are known by construction."""

import numpy as np
import pytest

from pfs_drake.campaign.stability import stability_stats, stability_table
from pfs_drake.sim import metrics as M

PERIOD = 0.01


def _log(n, **columns):
    t = np.arange(n) * PERIOD
    col = {"t": t, "v": np.ones(n), "u": np.full(n, 5.0), "mode": np.zeros(n)}
    col.update({k: np.asarray(v, float) for k, v in columns.items()})
    return col


def test_mode_switches_and_the_1s_window():
    # Switches at rows 100, 110, ..., 190 (10 in 0.9 s), then one at 400.
    mode = np.zeros(500)
    for k in range(100, 200, 10):
        mode[k:] = 1 - mode[k - 1]
    mode[400:] = 1 - mode[399]
    out = M.run_metrics(_log(500, mode=mode))
    assert out["mode_switches"] == 11
    assert out["max_switches_1s"] == 10
    # Not a planner run: its metrics are absent, not zero.
    assert out["decision_flips"] is None and out["brake_ticks"] is None


def test_window_is_half_open_at_one_second():
    # Events exactly 1 s apart (100 ticks, computed as k * 0.01) are never
    # in one window; 0.99 s apart they are.
    t = np.arange(300) * PERIOD
    assert M.max_in_window(t[[0, 100, 200]]) == 1
    assert M.max_in_window(t[[0, 99, 198]]) == 2
    assert M.max_in_window([]) == 0


def test_decision_flips_skip_rows_without_a_decision():
    # obstacle 0: NaN, pass, none, yield, yield, pass, none, pass: 2 flips.
    d0 = [np.nan, 1, 0, -1, -1, 1, 0, 1]
    # obstacle 1: yield throughout: 0 flips.
    d1 = [-1] * 8
    status = [0, 1, 3, 3, 1, 2, 3, 0]
    col = _log(8, plan_status=status, obs0_plan_decision=d0, obs1_plan_decision=d1)
    out = M.run_metrics(col)
    assert out["decision_flips"] == 2
    assert out["max_flips_1s"] == 2
    assert out["brake_ticks"] == 3


def test_u_sign_changes_ignore_the_deadband():
    # +5, +0.5, -0.5, +0.3, -5, -4, +2: inside the 1 N deadband the small
    # values do not count; +5 -> -5 -> +2 are 2 changes.
    u = [5, 0.5, -0.5, 0.3, -5, -4, 2]
    assert M.sign_changes(u) == 2
    assert M.sign_changes(u, deadband=0.1) == 4  # + + - + - - +


def test_rms_jerk_closed_forms():
    t = np.arange(1000) * PERIOD
    # v = t^2 / 2: acceleration t, jerk 1 m/s^3; the second difference of a
    # quadratic is exact (to rounding: v ~ 50, h^2 = 1e-4, so ~1e-10).
    assert M.rms_jerk(t, t**2 / 2) == pytest.approx(1.0, rel=1e-6)
    # A force step: v' jumps from 0 to 2 m/s^2 at row 500, so one second
    # difference is 2 h / h^2 = 2 / h, the other 997 are 0.
    v = 2.0 * np.maximum(t - t[500], 0.0)
    assert M.rms_jerk(t, v) == pytest.approx((2 / PERIOD) / np.sqrt(998), rel=1e-6)
    assert M.rms_jerk(t[:2], t[:2]) is None


def test_stability_table_medians_and_maxima():
    rows = [
        {
            "mode_switches": "2",
            "max_switches_1s": "1",
            "u_sign_changes": "3",
            "rms_jerk": "10.0",
            "ticks": "100",
            "error": "",
        },
        {
            "mode_switches": "30",
            "max_switches_1s": "16",
            "u_sign_changes": "7",
            "rms_jerk": "30.0",
            "ticks": "100",
            "error": "",
        },
        {"mode_switches": "", "max_switches_1s": "", "ticks": "", "error": "boom"},
    ]
    for r in rows:
        for name in ("decision_flips", "max_flips_1s", "brake_ticks"):
            r[name] = ""
    g = stability_stats(rows)
    assert g["mode_switches"] == {"median": 16.0, "max": 30.0, "runs": 2}
    assert g["runs_switches_1s_ge4"] == 1
    assert g["runs_flips_1s_ge4"] is None and g["brake_tick_share"] is None
    line = stability_table({"pfs": g})[-1]
    assert line.startswith("| pfs | 16 / 30 | 8 / 16 | 1 | - |")
    # A planner's brake share: 5 of 200 ticks.
    for r, b in zip(rows[:2], ("2", "3")):
        r.update(brake_ticks=b, decision_flips="0", max_flips_1s="0")
    g = stability_stats(rows)
    assert g["brake_tick_share"] == pytest.approx(5 / 200)
    assert "(2.5 %)" in stability_table({"st": g})[-1]
