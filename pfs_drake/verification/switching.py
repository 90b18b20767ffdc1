"""Check 5, `switching`: V at each mode switch, the number of switches, chattering."""

from __future__ import annotations

import numpy as np

from pfs_drake.control.laws import ALARMING
from pfs_drake.verification.common import (
    FAIL,
    MODE_NAMES,
    PASS,
    CheckResult,
    VerifyOptions,
)
from pfs_drake.verification.rates import LyapunovRates
from pfs_drake.verification.records import TrajectoryRecord


def switching_report(
    record: TrajectoryRecord, rates: LyapunovRates, chatter_rate: float
) -> dict:
    """V at each mode switch (both functions at the switching state), the
    number of switches, the largest number in any 1 s window, the values of
    each mode's V at its successive switch-on instants, t_0 included
    (Branicky's multiple-Lyapunov-function condition, sufficient for the
    stability of the switched system, asks them to be non-increasing; it is
    reported, not required: with finitely many switches the last mode's V
    decides)."""
    m = record.mode
    k_sw = np.flatnonzero(m[1:] != m[:-1]) + 1
    switches = []
    for k in k_sw:
        s, v = float(record.s[k]), float(record.v[k])
        _, V_old = rates.analytic(
            int(m[k - 1]),
            s,
            v,
            record.nominal[k],
            _forced(record.rows[k], int(m[k - 1]), record.rows[k - 1]),
        )
        _, V_new = rates.analytic(int(m[k]), s, v, record.nominal[k], record.rows[k])
        switches.append(
            {
                "t": float(record.t[k]),
                "from": MODE_NAMES[int(m[k - 1])],
                "to": MODE_NAMES[int(m[k])],
                "V_old_mode": V_old,
                "V_new_mode": V_new,
                "jump": V_new - V_old,
                "V_logged_before": float(record.V[k - 1]),
                "V_logged_after": float(record.V[k]),
            }
        )
    times = record.t[k_sw]
    window = int(
        max((np.sum((times >= x) & (times < x + 1.0)) for x in times), default=0)
    )
    dwell = np.diff(np.concatenate([[record.t[0]], times, [record.t[-1]]]))
    entries = {}
    for name in MODE_NAMES.values():
        # The initial mode is "switched on" at t_0 with the logged V there.
        values = (
            [float(record.V[0])]
            if len(record) and MODE_NAMES[int(m[0])] == name
            else []
        ) + [sw["V_new_mode"] for sw in switches if sw["to"] == name]
        entries[name] = {
            "V_at_entries": values,
            "non_increasing": bool(
                np.all(np.diff(values) <= 1e-9 * (1 + np.abs(values[:-1])))
                if len(values) > 1
                else True
            ),
        }
    chattering = window > chatter_rate
    return {
        "switches": switches,
        "count": int(len(k_sw)),
        "max_switches_in_1s": window,
        "chatter_rate": chatter_rate,
        "chattering": bool(chattering),
        "min_dwell_time": float(np.min(dwell)) if len(dwell) else None,
        "entries": entries,
        "hysteresis": (
            "needed: see docs/lyapunov.md (not applied here)"
            if chattering
            else "not needed: no chattering on this run"
        ),
    }


def _forced(rows_now, old_mode, rows_before):
    """Rows for evaluating the OLD mode's V at a switch: when leaving the
    alarming mode, the obstacles that were alarming just before."""
    if old_mode != ALARMING:
        return rows_now
    rows = np.array(rows_now, float).reshape(-1, 6).copy()
    rows[:, 0] = np.asarray(rows_before, float).reshape(-1, 6)[:, 0]
    return rows


def check_switching(
    record: TrajectoryRecord, rates: LyapunovRates, options: VerifyOptions
) -> CheckResult:
    """Check 5 on the PFS run `record`: fails on chattering."""
    sw = switching_report(record, rates, options.chatter_rate)
    return CheckResult(
        "switching",
        FAIL if sw["chattering"] else PASS,
        f"{sw['count']} switches, at most {sw['max_switches_in_1s']} in 1 s "
        f"(chattering above {options.chatter_rate:g}); "
        + (
            ", ".join(
                f"{x['from']}->{x['to']} at {x['t']:.2f} s: V {x['V_old_mode']:.4g} -> "
                f"{x['V_new_mode']:.4g} J"
                for x in sw["switches"][:4]
            )
            or "no switch"
        )
        + (" ..." if sw["count"] > 4 else ""),
        [f"chattering: {sw['max_switches_in_1s']} switches in 1 s"]
        if sw["chattering"]
        else [],
        sw,
    )
