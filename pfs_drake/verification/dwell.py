"""Check 6, `dwell_time`: dwell times between mode switches and an average
dwell-time condition for the switched system, measured on the PFS run.

Multiple Lyapunov functions (Hespanha & Morse 1999): if each mode's V decays
at least at the rate lambda between switches (V(t) <= e^{-lambda (t - t_k)}
V(t_k)), V jumps by at most the factor mu at a switch (V_new <= mu V_old at the
switching state), and the number of switches in any interval [t0, t] is at
most N0 + (t - t0) / tau_a, then V along the run is bounded by mu^N0
e^{-(lambda - ln(mu) / tau_a)(t - t0)} V(t0): it decays if

    tau_a > ln(mu) / lambda.

Measured on the run (`dwell_report`): mu is the largest ratio of the new
mode's V to the old mode's at a switch (both at the switching state, as in
`switching_report`); lambda the smallest decay rate ln(V(t_k) / V(t_{k+1}^-))
/ (t_{k+1} - t_k) of the active V (the logged one) over the intervals between
two switches; tau_a the largest average dwell time the switch times admit with
the chatter bound N0 = `CHATTER_BOUND`. With at most N0 switches the condition
holds for any tau_a. A growing V between switches (lambda <= 0) or a jump from
a V of zero fails it: the run then gives no such certificate.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.verification.common import FAIL, PASS, CheckResult

# N0 of the average dwell-time definition: an off-delay hysteresis leaves the
# alarming law after a long dwell but may re-enter it one tick later (the
# alarm returns at once), so one short dwell per cycle is allowed: N0 = 2.
CHATTER_BOUND = 2
# V below this [J] is zero for the ratios (V is a sum of squares of errors of
# metres and m/s times gains of ~10; 1e-12 J is far below any state error).
V_FLOOR = 1e-12


def average_dwell_time(times, n0: int = CHATTER_BOUND) -> float:
    """The largest tau_a [s] with N(t_i, t_j) <= n0 + (t_j - t_i) / tau_a for
    all switch times t_i <= t_j (N counts the switches in [t_i, t_j]); inf
    with at most n0 switches. A window [s, t] holding switches i..j is
    tightest when s = t_i and t = t_j, so the pairs suffice."""
    times = np.asarray(times, float)
    best = np.inf
    for gap in range(n0, len(times)):  # windows of gap + 1 > n0 switches
        span = times[gap:] - times[:-gap]
        best = min(best, float(span.min()) / (gap + 1 - n0))
    return best


def dwell_report(t, mode, V, switches: list[dict]) -> dict:
    """Dwell times and the average dwell-time condition (module docstring)
    of a run: tick times t [s], modes, the logged active V [J] and the
    `switching_report` switches (V_old_mode, V_new_mode at each)."""
    t, mode, V = (np.asarray(x, float) for x in (t, mode, V))
    k_sw = np.flatnonzero(mode[1:] != mode[:-1]) + 1
    times = t[k_sw]
    dwell = np.diff(times)
    ratios = []
    for sw in switches:
        old, new = sw["V_old_mode"], sw["V_new_mode"]
        if old > V_FLOOR:
            ratios.append(new / old)
        else:
            ratios.append(np.inf if new > V_FLOOR else 1.0)
    rates = []
    for a, b in zip(k_sw[:-1], k_sw[1:]):
        start, end = V[a], V[b - 1]
        if start <= V_FLOOR and end <= V_FLOOR:
            continue  # V stayed zero: no decay to measure, none needed
        rate = (
            np.log(start / end)
            if start > V_FLOOR and end > V_FLOOR
            else (np.inf if end <= V_FLOOR else -np.inf)
        )
        # b - 1 is the last tick of the mode: the interval is t[b-1] - t[a]
        # (0 for a one-tick dwell, where no decay is measured).
        span = t[b - 1] - t[a]
        if span > 0:
            rates.append(rate / span)
    mu = max(ratios, default=1.0)
    lam = min(rates, default=np.inf)
    tau_a = average_dwell_time(times)
    if mu <= 1.0:
        required = 0.0  # no jump up: any dwell time will do
    elif lam <= 0 or not np.isfinite(mu):
        required = np.inf
    else:
        required = float(np.log(mu) / lam)
    # With at most N0 switches the bound holds whatever tau_a (inf).
    few = len(times) <= CHATTER_BOUND
    holds = bool(few or tau_a > required)
    return {
        "dwell_min": float(dwell.min()) if len(dwell) else None,
        "dwell_median": float(np.median(dwell)) if len(dwell) else None,
        "chatter_bound": CHATTER_BOUND,
        "average_dwell_time": tau_a,
        "jump_ratio_mu": float(mu),
        "decay_rate_lambda": float(lam),
        "required_dwell_time": required,
        "holds": holds,
    }


def check_dwell(record, switching: dict) -> CheckResult:
    """Check 6 on the PFS `record`, with check 5's data `switching`."""
    d = dwell_report(record.t, record.mode, record.V, switching["switches"])

    def f(x):
        return "n/a" if x is None else f"{x:.3g}"

    summary = (
        f"dwell min {f(d['dwell_min'])} s, median {f(d['dwell_median'])} s; "
        f"tau_a {f(d['average_dwell_time'])} s (N0 = {CHATTER_BOUND}) vs "
        f"ln(mu)/lambda {f(d['required_dwell_time'])} s "
        f"(mu {f(d['jump_ratio_mu'])}, lambda {f(d['decay_rate_lambda'])} 1/s)"
    )
    if d["average_dwell_time"] == np.inf:
        summary += f"; at most N0 = {CHATTER_BOUND} switches: holds for any tau_a"
    failures = [] if d["holds"] else [f"average dwell time: {summary}"]
    return CheckResult("dwell_time", PASS if d["holds"] else FAIL, summary, failures, d)
