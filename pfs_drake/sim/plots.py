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
from pfs_drake.sim.figure_style import (  # noqa: E402
    CONTACT_COLOUR,
    ROBOT_COLOUR,
    SHADE_COLOURS,
    controller_language,
    fit_title,
    legend_subset,
    nan_min,
    obstacle_colours,
    place_legend,
)
from pfs_drake.sim.trace_plots import traces, wheels  # noqa: E402, F401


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


def _finish(ax, title: str, xlabel: str, ylabel: str, loc=None, **legend):
    """Axis labels (with units), title (fitted to the figure), light grid and
    a legend of a one-axes figure where it covers no data (`loc` first, then
    the other corners, else outside the axes: `figure_style.place_legend`)."""
    from pfs_drake.sim.figure_style import INSIDE

    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    inside = (
        INSIDE if loc in (None, "best") else (loc, *[c for c in INSIDE if c != loc])
    )
    place_legend(ax, inside=inside, **legend)
    fit_title(ax.figure, ax.set_title(title))


def draw_polygon(ax, polygon: ConvexPolygon, **kwargs):
    """Draw a closed polygon outline (or filled patch with `fill=True`)."""
    v = np.vstack([polygon.vertices, polygon.vertices[:1]])
    if kwargs.pop("fill", False):
        ax.fill(v[:, 0], v[:, 1], **kwargs)
    else:
        ax.plot(v[:, 0], v[:, 1], **kwargs)


def time_label(ax, t: float, xy, colour, offset, priority: int):
    """A time label "t s" [s] at `xy` [m], `offset` [points] away; its
    `priority` (0 first and last snapshot, 1 the others) is kept for
    `declutter`."""
    text = ax.annotate(
        f"{t:.1f} s",
        xy,
        color=colour,
        fontsize=7,
        textcoords="offset points",
        xytext=offset,
    )
    text.priority = priority
    return text


def declutter(ax):
    """Hide the time labels of `ax` that overlap a label kept before them:
    first and last snapshots (priority 0) are kept, in drawing order, then
    the others; a hidden label is never data a legend must avoid."""
    renderer = ax.figure.canvas.get_renderer()
    ax.apply_aspect()
    labels = [a for a in ax.texts if hasattr(a, "priority")]
    kept = []
    for a in sorted(labels, key=lambda a: a.priority):
        box = a.get_window_extent(renderer)
        if a.priority > 0 and any(box.overlaps(k) for k in kept):
            a.set_visible(False)
        else:
            kept.append(box)


def draw_obstacle_snapshots(
    ax,
    obstacles,
    track_times,
    snapshot_times,
    track_label,
    lw,
    offset,
    labelled=None,
):
    """Each obstacle's track over `track_times` [s] (dashed) and its footprint
    at `snapshot_times` [s], labelled with the time, in its own colour
    (`figure_style.obstacle_colours`); `obstacles` are (ObstacleMotion,
    ConvexPolygon) pairs, `offset` the label offset [points]. `labelled`:
    the indices named in the legend and time-labelled (default all); the
    others are drawn thinner, and one legend entry says how many. A
    recorded obstacle is drawn only while present (`motion.present_at`)."""
    n = len(obstacles)
    labelled = list(range(n)) if labelled is None else list(labelled)
    colours = obstacle_colours(n)
    for j, (motion, polygon) in enumerate(obstacles):
        c, named = colours[j], j in labelled
        track = motion.pose_at(track_times)
        track = np.where(motion.present_at(track_times)[:, None], track, np.nan)
        ax.plot(
            track[:, 0],
            track[:, 1],
            "--",
            color=c,
            lw=1 if named else 0.6,
            label=f"obstacle {j} ({track_label})" if named else None,
        )
        shown = [t for t in snapshot_times if motion.present_at(t)]
        last = len(shown) - 1  # the first and last shown are always labelled
        for k, t in enumerate(shown):
            px, py, yaw = motion.pose_at(t)
            draw_polygon(
                ax, polygon.posed(yaw, [px, py]), color=c, lw=lw if named else 0.6
            )
            if named:
                time_label(ax, t, (px, py), c, offset, 0 if k in (0, last) else 1)
    if n > len(labelled):
        ax.plot(
            [],
            [],
            "--",
            color="0.5",
            lw=0.6,
            label=f"+{n - len(labelled)} more obstacles (unlabelled)",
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
            color=ROBOT_COLOUR,
            lw=1.0,
            label="robot (nominal)" if k == 0 else None,
        )
        edge = k in (0, len(times) - 1)
        time_label(
            ax, t, (float(x), float(y)), ROBOT_COLOUR, (4, -10), 0 if edge else 1
        )
    draw_obstacle_snapshots(
        ax, obstacles, np.linspace(0, T, 200), times, "track", 1.0, (4, 4)
    )
    ax.set_aspect("equal")
    ax.margins(0.06)
    declutter(ax)
    _finish(ax, title, "x [m]", "y [m]", fontsize=8)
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
    """Paper's Fig. 7: path, obstacle paths, footprints at labelled times, the
    nominal collision. Each obstacle has its own colour; the legend names the
    `MAX_LEGEND_OBSTACLES` closest ones (the log's obs{j}_d, NaN-tolerant)."""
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
            color=ROBOT_COLOUR,
            lw=1.2,
            label=f"robot ({result.summary['controller']})" if k == 0 else None,
        )
        edge = k in (0, len(snaps) - 1)
        time_label(ax, t[i], (q.x, q.y), ROBOT_COLOUR, (5, -10), 0 if edge else 1)
    closest = [
        nan_min(col(f"obs{j}_d")) if f"obs{j}_d" in result.columns else np.nan
        for j in range(len(obstacles))
    ]
    shown, _ = legend_subset(closest)
    draw_obstacle_snapshots(
        ax, obstacles, t, [t[i] for i in snaps], "path", 1.2, (5, 4), labelled=shown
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
            ax,
            polygon.posed(yaw, [px, py]),
            fill=True,
            color=obstacle_colours(len(obstacles))[j],
            alpha=0.4,
        )
    ax.set_aspect("equal")
    ax.margins(0.06)
    declutter(ax)
    _finish(ax, title, "x [m]", "y [m]", fontsize=8, loc="upper left")
    return fig


def fig8(result, title: str):
    """Paper's Fig. 8: speed against s: the run, the nominal v_n(s), v_max(s),
    and the ticks of each of the controller's non-default modes (alarming
    for PFS, filter active / fallback for cbf_filter, the planner status for
    st_planner: `figure_style.controller_language`)."""
    offline = result.handles.offline
    s_grid = offline.profile.s
    lang = controller_language(result.summary["controller"])
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    s_run, v_run = result.column("s"), result.column("v")
    ax.plot(s_run, v_run, "k-", lw=1.6, label=f"{lang.controller} (simulated)")
    ax.plot(
        s_grid, offline.nominal.v_of_s(s_grid), "k:", lw=1.4, label=r"nominal $v_n(s)$"
    )
    ax.plot(s_grid, offline.band.v_max, "k--", lw=1.0, label=r"$v_{max}(s)$")
    column = lang.mode_column if lang.mode_column in result.columns else "mode"
    codes = result.column(column)
    for m in lang.shaded:
        on = codes == m.code
        if np.any(on):
            ax.plot(
                s_run[on],
                v_run[on],
                ".",
                color=m.shade,
                ms=2,
                label=f"{lang.mode_axis}: {m.name} ({int(on.sum())} ticks)",
            )
    ax.set_xlim(0, s_grid[-1] * 1.02)
    # Below 0 when the run reverses (PFS in diagrams/two_obstacles.py).
    ax.set_ylim(
        min(0.0, nan_min(v_run) * 1.1),
        max(offline.band.v_max.max(), np.nanmax(v_run)) * 1.1,
    )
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


def st_planner_figure(result, obstacles, title: str, max_corridors: int = 8):
    """The s-t figure of an `st_planner` run: each obstacle's true occupancy
    of the path (robot footprint within the safety distance, in the
    obstacle's colour, and in contact), the replans' profiles (by planner
    status) and some of their corridors, the nominal plan and the simulated
    s(t). The legend names the closest `MAX_LEGEND_OBSTACLES` obstacles."""
    from matplotlib.patches import Patch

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
    colours = obstacle_colours(len(obstacles))
    closest = [
        nan_min(result.column(f"obs{j}_d")) if f"obs{j}_d" in result.columns else np.nan
        for j in range(len(obstacles))
    ]
    shown, more = legend_subset(closest)
    handles = []
    any_contact = False
    for j, (polygon, motion) in enumerate(obstacles):
        d = path_distance_grid(path, robot, polygon, motion.pose_at(times), s_grid)
        d = np.where(motion.present_at(times)[:, None], d, np.inf)  # absent
        if np.any(d < safety):
            ax.contourf(
                times,
                s_grid,
                (d < safety).T.astype(float),
                levels=[0.5, 1.5],
                colors=[colours[j]],
                alpha=0.35,
            )
        if np.any(d < 0):
            any_contact = True
            ax.contourf(
                times,
                s_grid,
                (d < 0).T.astype(float),
                levels=[0.5, 1.5],
                colors=[CONTACT_COLOUR],
            )
        if j in shown:
            handles.append(
                Patch(color=colours[j], alpha=0.5, label=f"obstacle {j}: d < d^0")
            )
    if more:
        handles.append(Patch(color="none", label=f"+{more} more obstacles"))
    if any_contact:
        handles.append(Patch(color=CONTACT_COLOUR, label="contact (d < 0)"))
    # Replans by planner status: qp in the robot's blue, the fallbacks in
    # the greys of their shading (`figure_style.LANGUAGES["st_planner"]`).
    styles = {
        1: (ROBOT_COLOUR, "-"),
        2: (SHADE_COLOURS[1], "--"),
        3: (SHADE_COLOURS[2], ":"),
        4: (SHADE_COLOURS[2], "-."),  # the fail-safe stop (a stop, as 3)
    }
    run = result.run
    if run is not None and run.has_log("plan"):
        _, data = run.log("plan")
        n_k = (data.shape[0] - 2) // 5
        tau = run.pfs.GetSubsystemByName("pfs_controller").planner.tau
        t0 = data[0]
        _, first = np.unique(t0, return_index=True)
        planned = [i for i in sorted(first) if np.isfinite(t0[i]) and data[1, i] > 0]
        shown_status = set()
        corridor_rows = (
            planned[:: max(1, len(planned) // max_corridors)] if planned else []
        )
        for k, i in enumerate(corridor_rows):
            lo = data[2 + 3 * n_k : 2 + 4 * n_k, i]
            hi = data[2 + 4 * n_k : 2 + 5 * n_k, i]
            ax.fill_between(
                t0[i] + tau,
                lo,
                hi,
                color="0.5",
                alpha=0.07,
                lw=0,
                label="corridors (some replans)" if k == 0 else None,
            )
        for i in planned:
            status = int(data[1, i])
            c, ls = styles[status]
            label = None
            if status not in shown_status:
                shown_status.add(status)
                count = sum(int(data[1, r]) == status for r in planned)
                label = f"replans: {PLAN_STATUS_NAMES[status]} ({count})"
            ax.plot(
                t0[i] + tau,
                data[2 : 2 + n_k, i],
                ls,
                color=c,
                lw=0.6,
                alpha=0.5,
                label=label,
            )
    ax.plot(times, offline.nominal.s_n(times), "k:", lw=1.3, label=r"nominal $s_n(t)$")
    ax.plot(t_run, result.column("s"), "k-", lw=2.0, label="simulated s(t)")
    line_handles, _ = ax.get_legend_handles_labels()
    ax.set_xlim(0.0, t_end + 0.5)
    ax.set_ylim(0.0, path.length * 1.02)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("arc length s [m]")
    ax.grid(alpha=0.3)
    place_legend(ax, handles=handles + line_handles, fontsize=7)
    fit_title(fig, ax.set_title(title))
    return fig
