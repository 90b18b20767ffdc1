"""Check 1, `trajectory_derivatives`: along each run, per tick and per mode,
(a) the analytic (58)/(66), (b) AutoDiff + EvalTimeDerivatives at the applied
input, (c) the forward difference of the logged V with its zero-order-hold
allowance; saturated ticks apart, with the applied-input correction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfs_drake.control.laws import ALARMING, TRACKING
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.verification.common import (
    FAIL,
    MODE_NAMES,
    NOT_APPLICABLE,
    PASS,
    CheckResult,
    VerifyOptions,
    max_at,
    relative_difference,
)
from pfs_drake.verification.rates import LyapunovRates
from pfs_drake.verification.records import TrajectoryRecord


@dataclass
class DerivativeSeries:
    """Per-tick (a), (b), (c) of one record (check 1), for the JSON and figures.

    analytic: (58)/(66) at the tick [W]; corrected: the same plus the applied-
    input term [W]; autodiff: (b) at the applied input [W]; scale: sum of the
    absolute chain-rule terms [W]; V_recomputed [J]; overlap: ticks where an
    alarming obstacle overlaps the robot (d = 0 is clipped, so V_alarm is not
    differentiable and (66) is not its derivative); fd: (n-1,) forward
    difference of the logged V [W]; autodiff_end: (n-1,) (b) at t_k+1 with the
    input of t_k held [W]; fd_reason: (n-1,) 0 compared, else why not
    (`FD_EXCLUDED`); zoh_ratio: (n-1,) |fd - (b)| / ZOH allowance [-].
    """

    record: TrajectoryRecord
    analytic: np.ndarray
    corrected: np.ndarray
    autodiff: np.ndarray
    scale: np.ndarray
    V_recomputed: np.ndarray
    overlap: np.ndarray
    fd: np.ndarray
    autodiff_end: np.ndarray
    fd_reason: np.ndarray
    zoh_ratio: np.ndarray

    @property
    def fd_used(self) -> np.ndarray:
        """(n-1,) intervals whose forward difference is compared."""
        return self.fd_reason == 0


# Why an interval's forward difference is not compared (fd_reason codes).
FD_EXCLUDED = {
    1: "next to a mode switch",
    2: "estimator update or alarm-set change",
    3: "obstacle overlap (d clipped at 0)",
}


def _overlap(record: TrajectoryRecord) -> np.ndarray:
    if record.rows.shape[1] == 0:
        return np.zeros(len(record), bool)
    touching = np.any(
        (record.rows[:, :, 0] > 0.5) & (record.rows[:, :, 3] <= 0.0), axis=1
    )
    return touching & (record.mode == ALARMING)


def derivative_series(
    record: TrajectoryRecord, rates: LyapunovRates, nominal_plan=None
) -> DerivativeSeries:
    """Evaluate (a), (b), (c) at every tick of `record`.

    `nominal_plan` (a `NominalPlan`): the plan the record's nominal came from;
    its acceleration is piecewise constant and may change inside a hold
    interval, which moves V_track's derivative by M (v - v_n) times that change.
    """
    n = len(record)
    analytic, corrected, autodiff, scale, V_re, sens = (np.zeros(n) for _ in range(6))
    for k in range(n):
        m, s, v = int(record.mode[k]), float(record.s[k]), float(record.v[k])
        analytic[k], V_re[k] = rates.analytic(
            m, s, v, record.nominal[k], record.rows[k]
        )
        sens[k] = rates.input_sensitivity(m, s, v, record.nominal[k], record.rows[k])
        corrected[k] = analytic[k] + sens[k] * (record.u[k] - record.u_cmd[k])
        autodiff[k], scale[k], _ = rates.rate(
            m, s, v, record.u[k], record.nominal[k], record.rows[k]
        )
    overlap = _overlap(record)
    if n < 2:
        empty = np.zeros(0)
        return DerivativeSeries(
            record,
            analytic,
            corrected,
            autodiff,
            scale,
            V_re,
            overlap,
            empty,
            empty,
            np.zeros(0, int),
            empty,
        )
    fd = np.diff(record.V) / np.diff(record.t)
    end, sens_end = np.zeros(n - 1), np.zeros(n - 1)
    for k in range(n - 1):
        # (b) at the end of the hold interval: state and exogenous data of
        # t_k+1, the mode's V of t_k, the input of t_k.
        m, s, v = int(record.mode[k]), float(record.s[k + 1]), float(record.v[k + 1])
        end[k], _, _ = rates.rate(
            m, s, v, record.u[k], record.nominal[k + 1], record.rows[k + 1]
        )
        sens_end[k] = rates.input_sensitivity(
            m, s, v, record.nominal[k + 1], record.rows[k + 1]
        )
    switch = record.mode[1:] != record.mode[:-1]
    near_switch = switch.copy()
    near_switch[1:] |= switch[:-1]
    near_switch[:-1] |= switch[1:]
    alarming = record.mode[:-1] == ALARMING
    reason = np.zeros(n - 1, int)
    reason[alarming & (overlap[:-1] | overlap[1:])] = 3
    # Estimator updates and alarm-set changes move V_alarm (through d), not V_track.
    reason[alarming & record.jump] = 2
    reason[near_switch] = 1
    dt = np.diff(record.t)
    # The forward difference is the mean of dV/dt over the hold interval, so it
    # lies in the range of dV/dt there. dV/dt(t) = (58)/(66)(t) + (V_v/M)(t)
    # (u_k - u_law(t)): the end-point variation |end - (b)| ...
    allowance = np.abs(end - autodiff[:-1])
    # ... plus the input term inside the interval, which vanishes at t_k (u_k is
    # the law there) and can peak before t_k+1: max |V_v/M| times the change of
    # the law's command over the interval ...
    allowance += np.maximum(np.abs(sens[:-1]), np.abs(sens_end)) * np.abs(
        np.diff(record.u_cmd)
    )
    # ... plus, where dV/dt has an extremum inside, ~|second difference| / 8 ...
    allowance[1:] += np.abs(autodiff[2:] - 2 * autodiff[1:-1] + autodiff[:-2]) / 8.0
    # ... plus the nominal's acceleration changing inside the interval
    # (V_t = -M (v - v_n) vdot_n - K_p (s - s_n) v_n) ...
    if nominal_plan is not None:
        sub = (record.t[:-1] - record.tau[:-1])[:, None] + np.linspace(0.0, 1.0, 11)[
            None, :
        ] * dt[:, None]
        acc = np.asarray(nominal_plan.vdot_n(np.maximum(sub, 0.0)))
        acc = np.concatenate(
            [acc, record.nominal[:-1, 2:3], record.nominal[1:, 2:3]], axis=1
        )
        M = np.array([rates.coefficients(float(x))[0] for x in record.s[:-1]])
        allowance += np.where(
            record.mode[:-1] == TRACKING,
            np.abs(M * (record.v[:-1] - record.nominal[:-1, 1]))
            * (acc.max(axis=1) - acc.min(axis=1)),
            0.0,
        )
    # ... plus the rounding of the difference of two logged V values, at the
    # run's energy scale (V is ~1e-34 J where the state sits on the nominal).
    V_ref = float(np.max(np.abs(record.V)))
    allowance += 1e-12 * (np.abs(record.V[1:]) + np.abs(record.V[:-1]) + V_ref) / dt
    err = np.abs(fd - autodiff[:-1])
    zoh = np.divide(err, allowance, out=np.zeros_like(err), where=allowance > 0)
    zoh[(allowance == 0) & (err > 0)] = np.inf
    return DerivativeSeries(
        record,
        analytic,
        corrected,
        autodiff,
        scale,
        V_re,
        overlap,
        fd,
        end,
        reason,
        zoh,
    )


def summarize_derivatives(series: DerivativeSeries, options: VerifyOptions) -> dict:
    """Check 1's numbers for one record, per mode, with pass/fail."""
    r = series.record
    sat = r.saturated
    t = r.t
    out = {"label": r.label, "ticks": len(r), "modes": {}}
    failures = []
    # Relative to the summed absolute chain-rule terms: the rounding scale.
    exact_err = np.divide(
        np.abs(series.analytic - series.autodiff),
        series.scale,
        out=np.zeros(len(r)),
        where=series.scale > 0,
    )
    exact_err[(series.scale == 0) & (series.analytic != series.autodiff)] = np.inf
    corr_err = np.divide(
        np.abs(series.corrected - series.autodiff),
        series.scale,
        out=np.zeros(len(r)),
        where=series.scale > 0,
    )
    law_err_sat = relative_difference(series.analytic, series.autodiff, 0.0)
    for m in sorted(set(int(x) for x in r.mode)):
        name = MODE_NAMES[m]
        in_mode = r.mode == m
        floor_P = 1e-6 * max(float(np.max(np.abs(series.autodiff[in_mode]))), 1e-300)
        out_v = relative_difference(
            r.V,
            series.V_recomputed,
            1e-6 * max(float(np.max(np.abs(r.V[in_mode]))), 1e-300),
        )
        out_d = relative_difference(r.Vdot, series.analytic, floor_P)
        # Overlap ticks are neither: V_alarm is not differentiable there.
        unsat = in_mode & ~sat & ~series.overlap
        satm = in_mode & sat & ~series.overlap
        fd_mode = np.zeros(len(r) - 1, bool) if len(r) > 1 else np.zeros(0, bool)
        if len(r) > 1:
            fd_mode = series.fd_used & (r.mode[:-1] == m) & (r.mode[1:] == m)
        entry = {
            "ticks": int(np.count_nonzero(in_mode)),
            "unsaturated_ticks": int(np.count_nonzero(unsat)),
            "saturated_ticks": int(np.count_nonzero(satm)),
            "overlap_ticks": int(np.count_nonzero(in_mode & series.overlap)),
            "controller_outputs": {
                "max_rel_V_logged_vs_recomputed": max_at(out_v, t, in_mode)[0],
                "max_rel_Vdot_logged_vs_analytic": max_at(out_d, t, in_mode)[0],
            },
        }
        ok_out = all(
            x is None or x <= options.exact_rtol
            for x in entry["controller_outputs"].values()
        )
        if not ok_out:
            failures.append(
                f"{r.label}/{name}: the controller's V or Vdot output differs "
                f"from (54)/(60) or (58)/(66)"
            )

        def fd_block(mask_ticks):
            mask = fd_mode & mask_ticks[:-1] if len(r) > 1 else fd_mode
            if not np.any(mask):
                return {"intervals": 0}
            # Where dV/dt crosses zero inside the interval the O(dt) difference
            # is measured against a thousandth of the mode's largest |dV/dt|.
            fd_b = relative_difference(series.fd, series.autodiff[:-1], 1e3 * floor_P)
            fd_a = relative_difference(series.fd, series.analytic[:-1], 1e3 * floor_P)
            ratio, ratio_t = max_at(series.zoh_ratio, t[:-1], mask)
            excluded = mask_ticks[:-1] & (r.mode[:-1] == m)
            return {
                "intervals": int(np.count_nonzero(mask)),
                "excluded_intervals": {
                    why: int(np.count_nonzero(excluded & (series.fd_reason == code)))
                    for code, why in FD_EXCLUDED.items()
                },
                "max_rel_fd_vs_autodiff": max_at(fd_b, t[:-1], mask)[0],
                "max_rel_fd_vs_analytic": max_at(fd_a, t[:-1], mask)[0],
                "median_zoh_ratio": float(np.median(series.zoh_ratio[mask])),
                "max_zoh_ratio": ratio,
                "max_zoh_ratio_at_t": ratio_t,
                "zoh_ratio_tol": options.zoh_ratio_tol,
                "holds": bool(ratio <= options.zoh_ratio_tol),
            }

        if np.any(unsat):
            worst, worst_t = max_at(exact_err, t, unsat)
            block = {
                "max_rel_analytic_vs_autodiff": worst,
                "at_t": worst_t,
                "tolerance": options.exact_rtol,
                "holds": bool(worst <= options.exact_rtol),
                "max_Vdot_analytic": float(np.max(series.analytic[unsat])),
                "fd": fd_block(unsat),
            }
            if not block["holds"]:
                failures.append(
                    f"{r.label}/{name}: ({'58' if m == TRACKING else '66'}) "
                    "differs from "
                    f"dV/dt (AutoDiff) by {worst:.3g} (relative) at t = {worst_t:.2f} s"
                )
            if block["fd"].get("holds") is False:
                failures.append(
                    f"{r.label}/{name}: the finite difference of the logged V "
                    f"leaves the ZOH bound ({block['fd']['max_zoh_ratio']:.3g})"
                )
            entry["unsaturated"] = block
        else:
            entry["unsaturated"] = None
        if np.any(satm):
            worst, worst_t = max_at(corr_err, t, satm)
            law, _ = max_at(law_err_sat, t, satm)
            block = {
                "max_rel_input_corrected_vs_autodiff": worst,
                "at_t": worst_t,
                "tolerance": options.exact_rtol,
                "holds": bool(worst <= options.exact_rtol),
                "max_rel_law_formula_vs_autodiff": law,
                "max_Vdot_autodiff": float(np.max(series.autodiff[satm])),
                "fd": fd_block(satm),
            }
            if not block["holds"]:
                failures.append(
                    f"{r.label}/{name} (saturated ticks): (58)/(66) + "
                    f"(V_v/M)(u - u_cmd) differs from dV/dt by {worst:.3g} at "
                    f"t = {worst_t:.2f} s: u_cmd is "
                    "not the law"
                )
            if block["fd"].get("holds") is False:
                failures.append(
                    f"{r.label}/{name} (saturated ticks): the finite difference "
                    "of the logged V leaves the ZOH bound"
                )
            entry["saturated"] = block
        else:
            entry["saturated"] = None
        entry["status"] = NOT_APPLICABLE if entry["unsaturated"] is None else PASS
        if any(f.startswith(f"{r.label}/{name}") for f in failures):
            entry["status"] = FAIL
        out["modes"][name] = entry
    out["failures"] = failures
    return out


TICK_COLUMNS = [
    "t",
    "mode",
    "saturated",
    "s",
    "v",
    "u_cmd",
    "u",
    "V",
    "Vdot_analytic",
    "Vdot_input_corrected",
    "Vdot_autodiff",
    "chain_rule_scale",
    "Vdot_fd",
    "Vdot_autodiff_interval_end",
    "fd_reason",
    "zoh_ratio",
]


def tick_table(series: DerivativeSeries) -> np.ndarray:
    """Check 1's per-tick numbers as rows of `TICK_COLUMNS` (the last tick has
    no forward difference: nan; fd_reason 0: compared, else `FD_EXCLUDED`)."""
    r = series.record

    def pad(x):
        return np.append(np.asarray(x, float), np.nan)

    return np.column_stack(
        [
            r.t,
            r.mode,
            r.saturated,
            r.s,
            r.v,
            r.u_cmd,
            r.u,
            r.V,
            series.analytic,
            series.corrected,
            series.autodiff,
            series.scale,
            pad(series.fd),
            pad(series.autodiff_end),
            pad(series.fd_reason),
            pad(series.zoh_ratio),
        ]
    )


def check_trajectories(
    records: list[TrajectoryRecord],
    rates: LyapunovRates,
    offline: OfflinePlan,
    options: VerifyOptions,
):
    """Check 1 on each record; returns (CheckResult, [DerivativeSeries])."""
    series = [derivative_series(r, rates, offline.nominal) for r in records]
    per_record = [summarize_derivatives(x, options) for x in series]
    failures = [f for p in per_record for f in p["failures"]]
    parts = []
    for p in per_record:
        for name, e in p["modes"].items():
            if e["unsaturated"] is None:
                parts.append(
                    f"{p['label']}/{name}: no unsaturated tick ({e['saturated_ticks']} "
                    "saturated)"
                )
            else:
                parts.append(
                    f"{p['label']}/{name}: max rel |(a)-(b)| "
                    f"{e['unsaturated']['max_rel_analytic_vs_autodiff']:.1e} on "
                    f"{e['unsaturated_ticks']} ticks"
                )
    applicable = any(
        e["unsaturated"] is not None for p in per_record for e in p["modes"].values()
    )
    status = FAIL if failures else (PASS if applicable else NOT_APPLICABLE)
    return (
        CheckResult(
            "trajectory_derivatives",
            status,
            "; ".join(parts),
            failures,
            {"records": per_record},
        ),
        series,
    )
