"""Figures for papers and reports: labelled axes with units, legends, titles.

Below the app layer (it imports model, prediction and control only), so that
campaign reports and verification figures can draw with it;
`pfs_drake.app.plots` re-exports its names for the CLI.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # files only; no display is assumed anywhere
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pfs_drake.model.geometry import ConvexPolygon  # noqa: E402


def save(fig, out_dir: str, name: str) -> list[str]:
    """Save `fig` as PNG and SVG in `out_dir`; return the paths written.

    The tight bounding box (what bbox_inches="tight" computes, padded by
    savefig.pad_inches) is computed once for both formats: each "tight"
    save lays the figure out an extra time, about a quarter of the cost of
    `pfs-drake profile`'s figures. The PNG is written with zlib level 1:
    the same pixels (PNG is lossless), files ~4% larger, a third of the
    encoding time (~10 ms per figure).
    """
    os.makedirs(out_dir, exist_ok=True)
    fig.set_dpi(150)
    bbox = fig.get_tightbbox(fig.canvas.get_renderer()).padded(
        matplotlib.rcParams["savefig.pad_inches"]
    )
    paths = []
    for ext, extra in (("png", {"pil_kwargs": {"compress_level": 1}}), ("svg", {})):
        p = os.path.join(out_dir, f"{name}.{ext}")
        fig.savefig(p, dpi=150, bbox_inches=bbox, **extra)
        paths.append(p)
    plt.close(fig)
    return paths


def _finish(ax, title: str, xlabel: str, ylabel: str, **legend):
    """Axis labels (with units), title, light grid and legend of a one-axes figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(**legend)


def draw_polygon(ax, polygon: ConvexPolygon, **kwargs):
    """Draw a closed polygon outline (or filled patch with `fill=True`)."""
    v = np.vstack([polygon.vertices, polygon.vertices[:1]])
    if kwargs.pop("fill", False):
        ax.fill(v[:, 0], v[:, 1], **kwargs)
    else:
        ax.plot(v[:, 0], v[:, 1], **kwargs)


def draw_obstacle_snapshots(
    ax, obstacles, track_times, snapshot_times, track_label, lw, offset
):
    """Each obstacle's track over `track_times` [s] (dashed) and its footprint
    at `snapshot_times` [s], labelled with the time; `obstacles` are
    (ObstacleMotion, ConvexPolygon) pairs, `offset` the label offset [points].
    A recorded obstacle is drawn only while present (`motion.present_at`)."""
    for j, (motion, polygon) in enumerate(obstacles):
        track = motion.pose_at(track_times)
        track = np.where(motion.present_at(track_times)[:, None], track, np.nan)
        ax.plot(
            track[:, 0],
            track[:, 1],
            "--",
            color="tab:red",
            lw=1,
            label=track_label if j == 0 else None,
        )
        shown = [t for t in snapshot_times if motion.present_at(t)]
        for k, t in enumerate(shown):
            px, py, yaw = motion.pose_at(t)
            draw_polygon(
                ax,
                polygon.posed(yaw, [px, py]),
                color="tab:red",
                lw=lw,
                label="obstacle" if (j == 0 and k == 0) else None,
            )
            ax.annotate(
                f"{t:.1f} s",
                (px, py),
                color="tab:red",
                fontsize=7,
                textcoords="offset points",
                xytext=offset,
            )


def path_figure(offline, obstacles, title: str, times=None):
    """The path with A and B, the robot on the nominal plan at `times` [s] and
    the obstacles' true motion over the nominal duration."""
    path, nominal = offline.path, offline.nominal
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    s = np.linspace(0, path.length, 600)
    xy = path.position(s)
    ax.plot(xy[:, 0], xy[:, 1], "k-", lw=1.5, label="path r(s)")
    ax.plot(*path.waypoints.T, "ko", ms=3, label="waypoints")
    ax.annotate("A", xy[0, :2], textcoords="offset points", xytext=(-12, -12))
    ax.annotate("B", xy[-1, :2], textcoords="offset points", xytext=(6, 4))
    T = nominal.final_time
    times = np.linspace(0, T, 7) if times is None else np.asarray(times)
    robot_poly = offline.robot.footprint_polygon
    for k, t in enumerate(times):
        x, y, th = path.pose_2d(float(nominal.s_n(t)))
        draw_polygon(
            ax,
            robot_poly.posed(float(th), [float(x), float(y)]),
            color="tab:blue",
            lw=1.0,
            label="robot (nominal)" if k == 0 else None,
        )
        ax.annotate(
            f"{t:.1f} s",
            (float(x), float(y)),
            color="tab:blue",
            fontsize=7,
            textcoords="offset points",
            xytext=(4, -10),
        )
    draw_obstacle_snapshots(
        ax, obstacles, np.linspace(0, T, 200), times, "obstacle track", 1.0, (4, 4)
    )
    ax.set_aspect("equal")
    _finish(ax, title, "x [m]", "y [m]", fontsize=8, loc="best")
    return fig


def velocity_band_figure(offline, title: str):
    """The paper's Fig. 4 for this path: v_skid, v_max, v_min, plans against s.

    The labels are plain text named like profiles.csv's columns (v_skid,
    v_max, v_min), not mathtext: the first mathtext string of a process
    builds matplotlib's TeX-subset parser and each is parsed again per
    output format, ~0.1 s of `pfs-drake profile` (analysis/bench_offline.py).
    """
    band, profile = offline.band, offline.profile
    s = profile.s
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.plot(
        s,
        profile.v_skid,
        color="0.5",
        lw=1.2,
        label="v_skid(s) (skid bound, capped by V_max)",
    )
    ax.plot(s, band.v_max, "r--", lw=1.5, label="v_max(s) (band upper edge)")
    ax.plot(s, band.v_min, "b--", lw=1.5, label="v_min(s) (band lower edge)")
    ax.plot(
        s,
        offline.optimal.v_of_s(s),
        "g-",
        lw=1.0,
        label=f"time-optimal plan (T_opt = {offline.optimal.final_time:.3f} s)",
    )
    ax.plot(
        s,
        offline.nominal.v_of_s(s),
        "k-",
        lw=1.5,
        label=f"nominal plan v_n(s) (T = {offline.nominal.final_time:.3f} s)",
    )
    top = min(
        max(band.v_max.max(), offline.optimal.v_grid.max()) * 1.15,
        profile.v_skid.max() * 1.05,
    )
    ax.set_ylim(0, top)
    ax.set_xlim(0, s[-1])
    _finish(
        ax, title, "arc length s [m]", "speed v [m/s]", fontsize=8, loc="upper right"
    )
    return fig


def nominal_collision(offline, obstacles, dt: float = 0.01):
    """Where the robot on the nominal plan overlaps a true obstacle (kinematics
    only, no simulation): (first contact time [s], deepest-overlap time [s],
    obstacle index), or None if it never does."""
    from pfs_drake.prediction.distance import polygon_distance

    robot = offline.robot.footprint_polygon
    first, deepest = None, (0.0, None, None)
    for t in np.arange(0.0, offline.nominal.final_time, dt):
        q = offline.path.point(float(offline.nominal.s_n(t)))
        posed = robot.posed(q.theta, [q.x, q.y])
        for j, (motion, polygon) in enumerate(obstacles):
            if not motion.present_at(t):
                continue
            px, py, yaw = motion.pose_at(t)
            sd = polygon_distance(posed, polygon.posed(yaw, [px, py])).signed_distance
            if sd < 0 and first is None:
                first = float(t)
            if sd < deepest[0]:
                deepest = (sd, float(t), j)
    return None if first is None else (first, deepest[1], deepest[2])


def fig7(result, obstacles, title: str, num_snapshots: int = 6):
    """Paper's Fig. 7: path, obstacle path, footprints at labelled times, the
    nominal collision."""
    offline = result.handles.offline
    path = offline.path
    col = result.column
    t = col("t")
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    s = np.linspace(0, path.length, 600)
    xy = path.position(s)
    ax.plot(xy[:, 0], xy[:, 1], "k-", lw=1.5, label="path r(s)")
    ax.annotate("A", xy[0, :2], textcoords="offset points", xytext=(-12, -12))
    ax.annotate("B", xy[-1, :2], textcoords="offset points", xytext=(6, 4))
    snaps = np.linspace(0, len(t) - 1, num_snapshots).astype(int)
    robot = offline.robot.footprint_polygon
    for k, i in enumerate(snaps):
        q = path.point(float(col("s")[i]))
        draw_polygon(
            ax,
            robot.posed(q.theta, [q.x, q.y]),
            color="tab:blue",
            lw=1.2,
            label=f"robot ({result.summary['controller']})" if k == 0 else None,
        )
        ax.annotate(
            f"{t[i]:.1f} s",
            (q.x, q.y),
            color="tab:blue",
            fontsize=7,
            textcoords="offset points",
            xytext=(5, -10),
        )
    draw_obstacle_snapshots(
        ax, obstacles, t, [t[i] for i in snaps], "obstacle path", 1.2, (5, 4)
    )
    hit = nominal_collision(offline, obstacles)
    if hit is not None:
        t_first, tc, j = hit
        q = path.point(float(offline.nominal.s_n(tc)))
        motion, polygon = obstacles[j]
        px, py, yaw = motion.pose_at(tc)
        draw_polygon(
            ax,
            robot.posed(q.theta, [q.x, q.y]),
            fill=True,
            color="0.3",
            alpha=0.5,
            label=f"nominal plan: contact from {t_first:.2f} s, deepest at {tc:.2f} s",
        )
        draw_polygon(
            ax, polygon.posed(yaw, [px, py]), fill=True, color="tab:red", alpha=0.4
        )
    ax.set_aspect("equal")
    _finish(ax, title, "x [m]", "y [m]", fontsize=8, loc="upper left")
    return fig


def fig8(result, title: str):
    """Paper's Fig. 8: speed against s: the run, the nominal v_n(s), v_max(s)."""
    offline = result.handles.offline
    s_grid = offline.profile.s
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.plot(
        result.column("s"),
        result.column("v"),
        "k-",
        lw=1.6,
        label=f"{result.summary['controller']} (simulated)",
    )
    ax.plot(
        s_grid, offline.nominal.v_of_s(s_grid), "k:", lw=1.4, label=r"nominal $v_n(s)$"
    )
    ax.plot(s_grid, offline.band.v_max, "k--", lw=1.0, label=r"$v_{max}(s)$")
    alarm = result.column("mode") > 0.5
    if np.any(alarm):
        ax.plot(
            result.column("s")[alarm],
            result.column("v")[alarm],
            ".",
            color="tab:red",
            ms=2,
            label="alarming ticks",
        )
    ax.set_xlim(0, s_grid[-1] * 1.02)
    ax.set_ylim(0, max(offline.band.v_max.max(), result.column("v").max()) * 1.1)
    _finish(ax, title, "arc length s [m]", "speed v [m/s]", fontsize=8)
    return fig


def fig9(result, title: str):
    """Paper's Fig. 9: time against s, the run and the nominal plan."""
    offline = result.handles.offline
    s_grid = offline.profile.s
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.plot(
        result.column("s"),
        result.column("t"),
        "k-",
        lw=1.6,
        label=f"$t_{{{result.summary['controller']}}}(s)$ (simulated)",
    )
    ax.plot(s_grid, offline.nominal.t_of_s(s_grid), "k:", lw=1.4, label=r"$t_{nom}(s)$")
    _finish(ax, title, "arc length s [m]", "time t [s]", fontsize=8)
    return fig


def traces(result, title: str):
    """d, F_a, u with its limits, and V against t."""
    col = result.column
    t = col("t")
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 9), sharex=True)
    axes[0].plot(t, col("d"), "k-", label="true distance d (min over obstacles)")
    axes[0].plot(t, col("d_est"), "b:", label="distance from estimates")
    axes[0].axhline(
        result.summary["safety_distance"],
        color="tab:red",
        ls="--",
        lw=1,
        label=r"safety distance $d^0$",
    )
    axes[0].axhline(0.0, color="0.5", lw=0.8)
    axes[0].set_ylabel("d [m]")
    finite = np.isfinite(col("d_est"))
    top = np.nanmax(np.concatenate([col("d"), col("d_est")[finite]]))
    axes[0].set_ylim(min(-0.1, col("d").min() * 1.1), min(top, 6.0))
    axes[1].step(t, col("F_a"), "r-", where="post", label=r"$F_a$ (any obstacle)")
    axes[1].step(t, col("mode"), "k--", where="post", lw=1, label="mode (1 = alarming)")
    axes[1].set_ylabel("alarm [-]")
    axes[1].set_ylim(-0.1, 1.1)
    axes[2].step(t, col("u_cmd"), "0.6", where="post", label=r"$u_{cmd}$ (unsaturated)")
    axes[2].step(t, col("u"), "k-", where="post", label="u (applied)")
    axes[2].step(t, col("u_hi"), "g--", where="post", lw=0.8, label="limits")
    axes[2].step(t, col("u_lo"), "g--", where="post", lw=0.8)
    lo, hi = col("u_lo").min(), col("u_hi").max()
    axes[2].set_ylim(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo))
    axes[2].set_ylabel("u [N]")
    axes[3].plot(t, col("V"), "k-", label="V (active Lyapunov function)")
    axes[3].set_ylabel("V [J]")
    axes[3].set_xlabel("time t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[0].set_title(title)
    return fig


def wheels(result, title: str):
    """Wheel actuator forces u_i, normal forces F_i and friction margins
    eta F_i - |f_i| against t (the allocation (81) of the applied u), with
    the actuator bounds, the static load m g / n_w, and the ticks where some
    margin is negative (u would make a wheel slide) shaded."""
    col = result.column
    t = col("t")
    robot = result.handles.offline.robot
    n_w = robot.num_wheels
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i in range(n_w):
        x, y = robot.wheel_positions[i]
        label = f"wheel {i} ({x:+.2f}, {y:+.2f}) m"
        c = colours[i % len(colours)]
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
                color="tab:red",
                alpha=0.12,
                transform=ax.get_xaxis_transform(),
                lw=0,
            )
        axes[2].plot(
            [],
            [],
            color="tab:red",
            alpha=0.3,
            lw=6,
            label=f"skidding ticks ({int(np.count_nonzero(skid))})",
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
        ax.legend(fontsize=7, loc="upper right")
    axes[0].set_title(title)
    return fig


def st_planner_figure(result, obstacles, title: str, max_corridors: int = 8):
    """The s-t figure of an `st_planner` run: each obstacle's true occupancy
    of the path (robot footprint within the safety distance, and in contact),
    the replans' profiles (coloured by status) and some of their corridors,
    the nominal plan and the simulated s(t)."""
    from pfs_drake.control.st_planner import PLAN_STATUS_NAMES
    from pfs_drake.prediction.occupancy import path_distance_grid

    h = result.handles
    offline = h.offline
    path = offline.path
    t_run = result.column("t")
    t_end = float(t_run[-1]) if len(t_run) else 1.0
    times = np.arange(0.0, t_end + 1.0, 0.05)
    s_grid = np.linspace(0.0, path.length, 300)
    safety = result.summary.get("safety_distance", 0.05)
    fig, ax = plt.subplots(figsize=(8.0, 5.5))
    robot = offline.robot.footprint_polygon
    for j, (polygon, motion) in enumerate(obstacles):
        d = path_distance_grid(path, robot, polygon, motion.pose_at(times), s_grid)
        d = np.where(motion.present_at(times)[:, None], d, np.inf)  # absent
        ax.contourf(
            times,
            s_grid,
            (d < safety).T.astype(float),
            levels=[0.5, 1.5],
            colors=["tab:red"],
            alpha=0.25,
        )
        ax.contourf(
            times,
            s_grid,
            (d < 0).T.astype(float),
            levels=[0.5, 1.5],
            colors=["darkred"],
        )
        ax.plot(
            [], [], color="tab:red", alpha=0.4, lw=6, label=f"obstacle {j}: d < d^0"
        )
    ax.plot([], [], color="darkred", lw=6, label="contact (d < 0)")
    colors = {1: "tab:blue", 2: "tab:orange", 3: "tab:purple"}
    run = result.run
    if run is not None and run.has_log("plan"):
        _, data = run.log("plan")
        n_k = (data.shape[0] - 2) // 5
        tau = run.pfs.GetSubsystemByName("pfs_controller").planner.tau
        t0 = data[0]
        _, first = np.unique(t0, return_index=True)
        planned = [i for i in sorted(first) if np.isfinite(t0[i]) and data[1, i] > 0]
        shown = set()
        corridor_rows = (
            planned[:: max(1, len(planned) // max_corridors)] if planned else []
        )
        for i in planned:
            status = int(data[1, i])
            s = data[2 : 2 + n_k, i]
            label = None
            if status not in shown:
                shown.add(status)
                label = f"replans: {PLAN_STATUS_NAMES[status]}"
            ax.plot(
                t0[i] + tau, s, color=colors[status], lw=0.6, alpha=0.5, label=label
            )
        for k, i in enumerate(corridor_rows):
            lo = data[2 + 3 * n_k : 2 + 4 * n_k, i]
            hi = data[2 + 4 * n_k : 2 + 5 * n_k, i]
            ax.fill_between(
                t0[i] + tau,
                lo,
                hi,
                color="tab:green",
                alpha=0.08,
                label="corridors (some replans)" if k == 0 else None,
            )
    ax.plot(times, offline.nominal.s_n(times), "k:", lw=1.3, label=r"nominal $s_n(t)$")
    ax.plot(t_run, result.column("s"), "k-", lw=2.0, label="simulated s(t)")
    ax.set_xlim(0.0, t_end + 0.5)
    ax.set_ylim(0.0, path.length * 1.02)
    _finish(ax, title, "time t [s]", "arc length s [m]", fontsize=7, loc="lower right")
    return fig
