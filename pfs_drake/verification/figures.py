"""The figures of a `VerificationReport` (PNG and SVG)."""

from __future__ import annotations

import numpy as np

from pfs_drake.control.laws import ALARMING, TRACKING
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.sim.figure_style import fit_title, place_legend
from pfs_drake.verification.common import MODE_NAMES, CheckResult
from pfs_drake.verification.decrease_maps import DecreaseMap
from pfs_drake.verification.derivatives import DerivativeSeries
from pfs_drake.verification.records import TrajectoryRecord
from pfs_drake.verification.report import VerificationReport


def write_figures(report: VerificationReport, out_dir: str) -> list[str]:
    """The figures of a report into `out_dir` (PNG and SVG); returns the PNG paths.

    lyapunov_<run>_<mode>: V and dV/dt ((a), (b), (c)) against t per mode;
    decrease_map_<mode>: sign maps over (s, v); gain_conditions: the table;
    stationary_equilibria: F(s) of (73) and the runs; switching: V at switches.
    """
    from pfs_drake.sim import plots

    art = report.artifacts
    name = report.scenario
    written = []

    def save(fig, stem):
        written.append(plots.save(fig, out_dir, stem)[0])

    for series in art.get("series", []):
        run = "pfs" if series.record.label.endswith("diagram") else "forced"
        for m in sorted(set(int(x) for x in series.record.mode)):
            save(
                _derivative_figure(
                    series, m, f"{name}: {series.record.label}, {MODE_NAMES[m]} mode"
                ),
                f"lyapunov_{run}_{MODE_NAMES[m]}",
            )
    for dm in art.get("maps", []):
        radius = (
            report.checks["decrease_maps"]
            .data["maps"]
            .get(MODE_NAMES[dm.mode], {})
            .get("guaranteed_radius")
        )
        save(
            _map_figure(
                dm,
                art["offline"],
                art["record"],
                radius,
                f"{name}: dV/dt of the {MODE_NAMES[dm.mode]} closed loop at "
                f"t = {dm.t:.2f} s",
            ),
            f"decrease_map_{MODE_NAMES[dm.mode]}",
        )
    save(
        _gain_table_figure(
            report.checks["gain_conditions"], f"{name}: gain conditions"
        ),
        "gain_conditions",
    )
    if "stationary" in art:
        save(
            _stationary_figure(
                art["stationary"],
                art["offline"],
                f"{name}: alarming law (forced on, unsaturated), "
                f"stationary obstacle at "
                f"({art['stationary']['position'][0]:.2f}, "
                f"{art['stationary']['position'][1]:.2f}) m",
            ),
            "stationary_equilibria",
        )
    if "record" in art:
        save(
            _switching_figure(
                art["record"],
                report.checks["switching"].data,
                f"{name}: active V and mode switches",
            ),
            "switching",
        )
    return written


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _derivative_figure(series: DerivativeSeries, mode: int, title: str):
    plt = _plt()
    r = series.record
    on = r.mode == mode
    sat = r.saturated

    def mask(x, m):
        return np.where(m, x, np.nan)

    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    ax0.plot(r.t, mask(r.V, on), "k-", lw=1.2, label="V (logged)")
    if np.any(on & sat):
        ax0.plot(
            r.t[on & sat],
            r.V[on & sat],
            ".",
            color="tab:orange",
            ms=3,
            label="saturated ticks (claims do not apply)",
        )
    ax0.set_ylabel("V [J]")
    fit_title(fig, ax0.set_title(title, fontsize=10))
    law = "(58)" if mode == TRACKING else "(66)"
    if np.any(on & ~sat):
        ax1.plot(
            r.t,
            mask(series.analytic, on & ~sat),
            "-",
            color="tab:blue",
            lw=1.4,
            label=f"(a) analytic {law}, unsaturated ticks",
        )
    if np.any(on & sat):
        ax1.plot(
            r.t,
            mask(series.analytic, on & sat),
            "--",
            color="tab:blue",
            lw=0.7,
            alpha=0.6,
            label=f"{law} at saturated ticks (does not apply)",
        )
        ax1.plot(
            r.t[on & sat],
            series.corrected[on & sat],
            "x",
            color="tab:orange",
            ms=3,
            label="(a) + (V_v/M)(u - u_cmd) at saturated ticks",
        )
    if len(r) > 1:
        used = series.fd_used & on[:-1] & on[1:]
        ax1.plot(
            0.5 * (r.t[1:] + r.t[:-1])[used],
            series.fd[used],
            "o",
            mfc="none",
            color="tab:green",
            ms=2.5,
            mew=0.6,
            label="(c) forward difference of logged V (interval midpoints)",
        )
    ax1.plot(
        r.t[on],
        series.autodiff[on],
        ".",
        color="k",
        ms=2,
        label="(b) AutoDiff + EvalTimeDerivatives at the applied u",
    )
    ax1.axhline(0.0, color="0.5", lw=0.6)
    ax1.set_ylabel("dV/dt [W]")
    ax1.set_xlabel("time t [s]")
    for ax in (ax0, ax1):
        ax.grid(alpha=0.3)
        place_legend(ax, fontsize=7)
    return fig


def _map_figure(
    dm: DecreaseMap, offline: OfflinePlan, record: TrajectoryRecord, radius, title: str
):
    plt = _plt()
    from matplotlib.colors import SymLogNorm

    fig, ax = plt.subplots(figsize=(8.5, 5))
    ax.set_facecolor("0.85")  # outside the band
    finite = dm.Vdot[np.isfinite(dm.Vdot)]
    top = float(np.max(np.abs(finite))) if finite.size else 1.0
    linthresh = max(top * 1e-3, 1e-9)
    norm = SymLogNorm(linthresh=linthresh, vmin=-top, vmax=top)
    mesh = ax.pcolormesh(
        dm.s, dm.v, dm.Vdot, cmap="RdBu_r", norm=norm, shading="auto", rasterized=True
    )
    mesh.set_gid("background")  # the map fills the axes: legends go over it
    decades = 10.0 ** np.arange(
        np.floor(np.log10(linthresh)) + 1, np.floor(np.log10(top)) + 1
    )
    bar = fig.colorbar(
        mesh,
        ax=ax,
        ticks=np.concatenate([-decades[::-1], [0.0], decades]),
        label="dV/dt [W] (blue < 0: V decreases; grey: outside the band)",
    )
    bar.ax.tick_params(labelsize=7)
    if finite.size and finite.min() < 0 < finite.max():
        ax.contour(dm.s, dm.v, dm.Vdot, levels=[0.0], colors="k", linewidths=1.0)
    band = offline.band
    ax.plot(band.s, band.v_max, "k--", lw=1.2, label="band $v_{max}(s)$, $v_{min}(s)$")
    ax.plot(band.s, band.v_min, "k--", lw=1.2)
    ax.plot(
        band.s,
        offline.nominal.v_of_s(band.s),
        "k:",
        lw=1.4,
        label="nominal plan $v_n(s)$",
    )
    on = record.mode == ALARMING
    ax.plot(
        record.s,
        np.where(~on, record.v, np.nan),
        "-",
        color="0.2",
        lw=1.0,
        label="simulated, tracking",
    )
    ax.plot(
        record.s,
        np.where(on, record.v, np.nan),
        "-",
        color="magenta",
        lw=1.6,
        label="simulated, alarming",
    )
    k = int(np.argmin(np.abs(record.t - dm.t)))
    ax.plot(
        record.s[k],
        record.v[k],
        "*",
        color="gold",
        mec="k",
        ms=12,
        label=f"state at t = {dm.t:.2f} s",
    )
    if dm.mode == TRACKING:
        ax.plot(
            offline.nominal.s_n(dm.t),
            offline.nominal.v_n(dm.t),
            "o",
            mfc="none",
            mec="k",
            ms=9,
            label="nominal state $(s_n, v_n)$ at t",
        )
    if dm.distance is not None:
        near = np.where(dm.distance <= dm.D, 0.0, np.nan)
        ax.plot(
            dm.s,
            near,
            "-",
            color="tab:red",
            lw=5,
            alpha=0.6,
            label="frozen obstacle within D (G' != 0)",
        )
    if dm.mode == ALARMING and radius is not None and radius < offline.path.length:
        ax.axvline(
            offline.path.length - radius,
            color="tab:green",
            lw=1.2,
            label=(
                f"decrease guaranteed left of s = {offline.path.length - radius:.2f} m"
            ),
        )
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel("speed v [m/s]")
    ax.set_xlim(dm.s[0], dm.s[-1])
    ax.set_ylim(dm.v[0], dm.v[-1])
    fit_title(fig, ax.set_title(title, fontsize=10))
    place_legend(ax, outside="below", fontsize=7)
    return fig


def _gain_table_figure(check: CheckResult, title: str):
    plt = _plt()
    conditions = check.data.get("conditions", [])
    cells = []
    for c in conditions:
        value = "-" if c["value"] is None else f"{c['value']:.4g}"
        bound = "-" if c["bound"] is None else f"{c['bound']:.4g}"
        cells.append(
            [
                c["name"],
                value,
                bound,
                "yes" if c["holds"] else "NO",
                "required" if c["required"] else "reported",
            ]
        )
    fig, ax = plt.subplots(figsize=(11, 0.32 * len(cells) + 0.9))
    ax.axis("off")
    table = ax.table(
        cellText=cells or [["-"] * 5],
        colLabels=["condition", "value", "bound", "holds", "role"],
        loc="center",
        cellLoc="left",
        colWidths=[0.55, 0.11, 0.11, 0.08, 0.12],
    )
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.scale(1.0, 1.3)
    for i, c in enumerate(conditions, start=1):
        color = "#d8f0d8" if c["holds"] else ("#f4c7c3" if c["required"] else "#fbe9c8")
        table[i, 3].set_facecolor(color)
    fit_title(fig, ax.set_title(f"{title}: {check.status.upper()}", fontsize=10))
    return fig


def _stationary_figure(st: dict, offline: OfflinePlan, title: str):
    plt = _plt()
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 7))
    ax0.plot(
        st["grid"],
        st["F"],
        "k-",
        lw=1.0,
        label=r"$F(s) = K_p (s - s_f) + G'(d)\,\partial d/\partial s$",
    )
    ax0.axhline(0.0, color="0.5", lw=0.6)
    for e in st["equilibria"]:
        if e["kind"] == "root":
            ax0.plot(
                e["s"],
                0.0,
                "o" if e["stable"] else "s",
                ms=7,
                mfc="tab:green" if e["stable"] else "none",
                mec="tab:green",
                label=f"equilibrium s_e = {e['s']:.3f} m "
                f"({'stable' if e['stable'] else 'unstable'}, d = {e['d']:.3f} m)",
            )
        else:
            ax0.axvline(
                e["s"],
                color="tab:red",
                lw=0.8,
                ls=":",
                label=f"sign change across a jump of dd/ds at {e['s']:.3f} m",
            )
    ax0.set_xlabel("arc length s [m]")
    ax0.set_ylabel("F [N]")
    lo, hi = np.percentile(st["F"], [1, 99])
    ax0.set_ylim(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo))
    fit_title(fig, ax0.set_title(title, fontsize=10))
    for run, _, entry in st["runs"]:
        ax1.plot(
            run.t,
            run.s,
            lw=1.2,
            label=f"s(t) from s = {entry['start']['s']:.2f} m "
            f"({'converged' if entry['converged'] else 'not converged'})",
        )
    for e in st["equilibria"]:
        if e["kind"] == "root":
            ax1.axhline(e["s"], color="tab:green", lw=0.8, ls="--")
    ax1.set_xlabel("time t [s]")
    ax1.set_ylabel("s [m] (dashed: equilibria)")
    for ax in (ax0, ax1):
        ax.grid(alpha=0.3)
        place_legend(ax, fontsize=7)
    return fig


def _switching_figure(record: TrajectoryRecord, sw: dict, title: str):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for m, color in ((TRACKING, "k"), (ALARMING, "magenta")):
        ax.plot(
            record.t,
            np.where(record.mode == m, np.maximum(record.V, 1e-12), np.nan),
            "-",
            color=color,
            lw=1.3,
            label=f"V_{MODE_NAMES[m]}",
        )
    for x in sw["switches"]:
        ax.axvline(x["t"], color="0.5", lw=0.8, ls=":")
        ax.annotate(
            f"{x['V_old_mode']:.3g} -> {x['V_new_mode']:.3g} J",
            (x["t"], x["V_new_mode"]),
            fontsize=7,
            textcoords="offset points",
            xytext=(4, 4),
        )
    ax.set_yscale("log")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("V [J] (log)")
    fit_title(
        fig,
        ax.set_title(
            f"{title}: {sw['count']} switches, chattering: {sw['chattering']}",
            fontsize=10,
        ),
    )
    ax.grid(alpha=0.3)
    place_legend(ax, fontsize=8)
    return fig
