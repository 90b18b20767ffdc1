"""The time traces of a run: `traces.png` (distance, the controller's modes,
the input, its Lyapunov function or what it has instead) and `wheels.png`
(wheel forces and friction margins), in each controller's own words
(`figure_style.controller_language`). `pfs_drake.sim.plots` re-exports them.

Distance cells may be NaN (no obstacle yet, or one that is not present):
every extremum here is taken over the finite values.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only; no display is assumed anywhere
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from pfs_drake.sim.figure_style import (  # noqa: E402
    DECISION_NAMES,
    SKID_COLOUR,
    clip_markers,
    controller_language,
    data_colours,
    fit_title,
    legend_subset,
    mode_intervals,
    nan_min,
    obstacle_colours,
    place_legend,
)

# The distance panel shows at most this much [m]: the approach, not the
# far field (the case study starts 10 m away).
D_TOP = 6.0
# The input panel spans the actuator range plus this fraction above and below;
# commands beyond it are clipped to its edge and marked.
U_MARGIN = 0.2
# Lyapunov values spanning more than this ratio are drawn on a symlog axis
# (the alarming V of the case study is ~5e3 J, its tracking V ~1e-3 J).
V_RANGE = 1e3
V_DECADES = 5
LEGEND = dict(fontsize=7)


def _tick(t) -> float:
    """The control period [s] of a log (its median row spacing)."""
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.01


def _distance_panel(ax, col, summary):
    t = col("t")
    d, d_est = col("d"), col("d_est")
    ax.plot(t, d, "k-", label="true distance d (min over obstacles)")
    ax.plot(t, d_est, "b:", label="distance from estimates d_est")
    d0 = summary["safety_distance"]
    ax.axhline(
        d0, color="tab:red", ls="--", lw=1, label=f"safety distance d^0 = {d0:g} m"
    )
    ax.axhline(0.0, color="0.5", lw=0.8)
    low, top = nan_min(d), -nan_min(-np.concatenate([d, d_est]))
    if np.isfinite(low):
        ax.set_ylim(min(-0.1, low * 1.1), min(max(top, d0 + 0.1), D_TOP))
    else:
        ax.set_ylim(-0.1, 1.0)
        ax.text(0.5, 0.5, "no obstacle present", transform=ax.transAxes, ha="center")
    ax.set_ylabel("d [m]")


def _mode_panel(ax, col, columns, lang):
    """One row per state: the alarm F_a, then each mode of the controller,
    a bar where it holds (tick counts in the row names)."""
    t = col("t")
    dt = _tick(t)
    rows = []
    alarm = np.nan_to_num(col("F_a"), nan=0.0) > 0.5
    used = "" if lang.alarm_used else ", not used"
    rows.append(
        (
            f"alarm F_a{used} ({int(alarm.sum())})",
            mode_intervals(t, alarm, dt).get(1, []),
            "tab:red",
        )
    )
    column = lang.mode_column if lang.mode_column in columns else "mode"
    spans = mode_intervals(t, col(column), dt)
    codes = col(column)
    for m in lang.modes:
        n = int(np.count_nonzero(codes == m.code))
        rows.append((f"{m.name} ({n})", spans.get(m.code, []), m.shade or "0.6"))
    for y, (_, spans_y, colour) in enumerate(rows):
        if spans_y:
            ax.broken_barh(
                [(a, b - a) for a, b in spans_y], (y - 0.35, 0.7), facecolors=colour
            )
    ax.set_yticks(range(len(rows)), [r[0] for r in rows], fontsize=7)
    ax.set_ylim(len(rows) - 0.5, -0.5)
    ax.set_ylabel(f"{lang.mode_axis}\n(ticks)")


def _input_panel(ax, col, lang):
    t = col("t")
    u_lo, u_hi = col("u_lo"), col("u_hi")
    lo, hi = nan_min(u_lo), -nan_min(-u_hi)
    span = hi - lo if hi > lo else 1.0
    y_lo, y_hi = lo - U_MARGIN * span, hi + U_MARGIN * span
    # The allowed input as a filled band: where the band limits chatter
    # (v at v_max(s) near the goal: u_hi jumps between U1 and -U2 tick by
    # tick) the band shows which ticks allowed what, instead of a block of
    # overdrawn dashed lines.
    ax.fill_between(
        t,
        u_lo,
        u_hi,
        step="post",
        color="tab:green",
        alpha=0.18,
        lw=0,
        label="allowed [u_lo, u_hi] (saturation)",
    )
    u_cmd = col("u_cmd")
    ax.step(
        t, np.clip(u_cmd, y_lo, y_hi), "0.55", where="post", lw=1, label=lang.command
    )
    ax.step(t, col("u"), "k-", where="post", lw=1.2, label="u (applied)")
    above, below = clip_markers(u_cmd, y_lo, y_hi)
    for idx, y, marker, word in (
        (above, y_hi, "^", "above"),
        (below, y_lo, "v", "below"),
    ):
        if len(idx):
            peak = np.max(u_cmd[idx]) if word == "above" else np.min(u_cmd[idx])
            ax.plot(
                t[idx],
                np.full(len(idx), y),
                marker,
                color="0.35",
                ms=5,
                ls="none",
                clip_on=False,
                label=f"u_cmd {word} the axes ({len(idx)}x, to {peak:.0f} N)",
            )
    ax.set_ylim(y_lo, y_hi)
    ax.set_ylabel("u [N]")


def _lyapunov_panel(ax, col, lang):
    t, V, mode = col("t"), col("V"), col("mode")
    colours = ["k", "tab:purple", "tab:orange"]
    for k, (code, name) in enumerate(lang.lyapunov.items()):
        on = mode == code
        if np.any(on):
            ax.plot(
                t,
                np.where(on, V, np.nan),
                "-",
                color=colours[k % len(colours)],
                label=f"{name} while {lang.name(code)}",
            )
    top = nan_min(-V)
    if np.isfinite(top) and -top > 0:
        top = -top
        positive = V[np.isfinite(V) & (V > 0)]
        if top / np.min(positive) > V_RANGE:
            # Linear below V_DECADES decades under the largest V (tracking
            # errors of 1e-12 J are round-off, not information), a tick every
            # other decade.
            from matplotlib.ticker import SymmetricalLogLocator

            lin = float(10 ** np.floor(np.log10(top) - V_DECADES))
            ax.set_yscale("symlog", linthresh=lin)
            ax.yaxis.set_major_locator(SymmetricalLogLocator(linthresh=lin, base=100))
    ax.set_ylabel("V [J]")


def _barrier_panel(ax, col, summary, alpha_1=None):
    """The CBF filter's barrier h = d_est - d^0 of the nearest obstacle and,
    with the filter's alpha_1 [1/s], psi_1 = dh/dt + alpha_1 h (dh/dt =
    dd/ds v + dd/dt): the filter keeps psi_1 >= 0 (`CbfFilterController`)."""
    t = col("t")
    d0 = summary["safety_distance"]
    h = col("d_est") - d0
    ax.plot(t, h, "k-", label="h = d_est - d^0 (nearest obstacle)")
    shown = [h]
    if alpha_1 is not None:
        psi = col("dd_ds") * col("v") + col("dd_dt") + alpha_1 * h
        ax.plot(
            t,
            psi,
            "-",
            color="tab:purple",
            lw=1,
            label=f"psi_1 = dh/dt + alpha_1 h (alpha_1 = {alpha_1:g} 1/s)",
        )
        shown.append(psi)
    ax.axhline(0.0, color="tab:red", lw=0.8, ls="--", label="0 (barrier boundary)")
    values = np.concatenate(shown)
    low = nan_min(values)
    if np.isfinite(low):
        ax.set_ylim(max(min(-0.1, low * 1.1), -D_TOP), min(-nan_min(-values), D_TOP))
    ax.set_ylabel("h [m], psi_1 [m/s]")


def _decision_panel(ax, col, columns):
    t = col("t")
    n = sum(1 for c in columns if c.endswith("_plan_decision"))
    shown, more = legend_subset([nan_min(col(f"obs{j}_d")) for j in range(n)])
    colours = obstacle_colours(n)
    # Small offsets keep coinciding decisions of several obstacles apart.
    step = 0.25 / max(1, len(shown))
    for k, j in enumerate(shown):
        ax.step(
            t,
            col(f"obs{j}_plan_decision") + (k - (len(shown) - 1) / 2) * step,
            where="post",
            color=colours[j],
            lw=1.2,
            label=f"obstacle {j}",
        )
    if more:
        ax.plot([], [], " ", label=f"+{more} more obstacles (not drawn)")
    ax.set_yticks(
        sorted(DECISION_NAMES), [DECISION_NAMES[c] for c in sorted(DECISION_NAMES)]
    )
    ax.set_ylim(-1.5, 1.5)
    ax.set_ylabel("planner decision")


def _controller_attribute(result, name: str):
    """The attribute `name` of the run's controller system, None without a
    run (a result rebuilt from a log) or attribute."""
    run = getattr(result, "run", None)
    if run is None:
        return None
    return getattr(run.pfs.GetSubsystemByName("pfs_controller"), name, None)


def traces(result, title: str):
    """d, the controller's modes, u with its limits, and its Lyapunov
    function V (PFS, nominal, stop-and-go), CBF barrier (cbf_filter) or
    pass/yield decisions (st_planner) against t."""
    col = result.column
    summary = result.summary
    lang = controller_language(summary["controller"])
    fig, axes = plt.subplots(
        4, 1, figsize=(8.0, 10.0), sharex=True, height_ratios=[1.1, 0.9, 1.1, 1.0]
    )
    _distance_panel(axes[0], col, summary)
    _mode_panel(axes[1], col, result.columns, lang)
    _input_panel(axes[2], col, lang)
    if lang.extra == "barrier":
        _barrier_panel(axes[3], col, summary, _controller_attribute(result, "alpha_1"))
    elif lang.extra == "decisions":
        _decision_panel(axes[3], col, result.columns)
    else:
        _lyapunov_panel(axes[3], col, lang)
    axes[3].set_xlabel("time t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    for ax in axes:
        place_legend(ax, **LEGEND)
    fit_title(fig, axes[0].set_title(title))
    return fig


def wheels(result, title: str):
    """Wheel actuator forces u_i, normal forces F_i and friction margins
    eta F_i - |f_i| against t (the allocation (81) of the applied u), with
    the actuator bounds, the static load m g / n_w, and the ticks where some
    margin is negative (u would make a wheel slide) shaded in red, a colour
    no wheel has."""
    col = result.column
    t = col("t")
    robot = result.handles.offline.robot
    n_w = robot.num_wheels
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 8), sharex=True)
    colours = data_colours(n_w)
    for i in range(n_w):
        x, y = robot.wheel_positions[i]
        label = f"wheel {i} ({x:+.2f}, {y:+.2f}) m"
        c = colours[i]
        # Wheel labels once (top panel); the others label their references.
        axes[0].step(t, col(f"w{i}_u"), where="post", color=c, lw=1, label=label)
        axes[1].step(t, col(f"w{i}_F"), where="post", color=c, lw=1)
        axes[2].step(t, col(f"w{i}_margin"), where="post", color=c, lw=1)
    axes[0].axhline(
        robot.wheel_force_max,
        color="0.4",
        ls="--",
        lw=0.8,
        label=r"actuator bounds $\bar U_1$, $-\bar U_2$",
    )
    axes[0].axhline(-robot.wheel_brake_max, color="0.4", ls="--", lw=0.8)
    axes[0].set_ylabel("actuator force $u_i$ [N]")
    axes[1].axhline(
        robot.mass * robot.gravity / n_w,
        color="0.4",
        ls=":",
        lw=0.8,
        label=r"static load $m g / n_w$",
    )
    axes[1].set_ylabel("normal force $F_i$ [N]")
    axes[2].axhline(0.0, color="k", lw=0.8, label="sliding threshold")
    axes[2].set_ylabel(r"margin $\eta F_i - |f_i|$ [N]")
    axes[2].set_xlabel("time t [s]")
    summary = result.summary
    skid = np.nan_to_num(col("margin_min"), nan=0.0) < -summary.get(
        "skid_tolerance", 0.0
    )
    if np.any(skid):
        for ax in axes:
            ax.fill_between(
                t,
                0,
                1,
                where=skid,
                step="post",
                color=SKID_COLOUR,
                alpha=0.12,
                transform=ax.get_xaxis_transform(),
                lw=0,
                gid="background",
            )
        axes[2].add_line(
            Line2D(
                [],
                [],
                color=SKID_COLOUR,
                alpha=0.3,
                lw=6,
                label=f"skidding ticks ({int(np.count_nonzero(skid))})",
            )
        )
    if not np.any(np.isfinite(col("alloc_status"))):
        axes[0].text(
            0.5,
            0.5,
            "allocation disabled (allocation_formulation: none)",
            transform=axes[0].transAxes,
            ha="center",
            va="center",
        )
    for ax in axes:
        ax.grid(alpha=0.3)
        place_legend(ax, **LEGEND)
    fit_title(fig, axes[0].set_title(title))
    return fig


__all__ = ["traces", "wheels"]
