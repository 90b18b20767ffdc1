"""The s-t graph of a run (`figures/st_graph.png/.svg`).

In the (t, s) plane, the path occupancy of obstacle j is the set of (t, s)
where the robot, posed at r(s) with yaw theta(s), would touch obstacle j at
its pose at time t: signed distance < 0 (`pfs_drake.prediction.occupancy`).
The figure shows, per obstacle,

* the true occupancy (the logged true poses),
* the occupancy predicted at each alarm onset (the obstacle's F_a rising):
  the obstacle extrapolated from the estimate the controller had at that
  tick with the estimated velocity (the alarm's motion model,
  docs/equations.md (41)-(42)) over [t_on, t_on + mu_alarm],
* the nominal plan s_n(t) and the simulated s(t), and the intervals of the
  controller's own non-default modes shaded (PFS alarming, the CBF filter
  active or falling back, the s-t planner's qp / dp / brake status:
  `sim.figure_style.controller_language`).

Obstacles' columns may be NaN (not present: also where a column
`obs{j}_present` is 0); such rows occupy nothing.

A curve crosses an occupancy region where that motion collides; passing
below a region is passing behind the obstacle, above it in front.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.path import Path
from pfs_drake.prediction.occupancy import pose_footprints, signed_distance_pairs
from pfs_drake.sim.figure_style import (
    CONTACT_COLOUR,
    ROBOT_COLOUR,
    controller_language,
    fit_title,
    legend_subset,
    mode_intervals,
    obstacle_colours,
    place_legend,
)

# Grid steps of the figure's occupancy: 0.02 s (a fifth of the sensor period,
# 2 control ticks) by 0.02 m (1/26 of the robot's length): the boundary drawn
# by the zero contour of the signed distance is interpolated within a cell.
ST_DT = 0.02
ST_DS = 0.02
# The most grid cells of the true occupancy, over all obstacles: a recorded
# scene (241 m of path, 16.6 s, 54 obstacles) at ST_DT x ST_DS is 5.4e8
# cells, ~4.3 GB of float64 and several times that in temporaries (measured:
# ~0.8 GB per simulated second, killed at 21 GB). Above the budget both steps
# grow by one factor (`grid_steps`), which keeps ~2.5e7 cells (200 MB): still
# finer than the figure's pixels. The case study is far below it (unchanged).
MAX_GRID_CELLS = 25_000_000

# Cells whose enclosing discs are farther apart than this [m] are not
# evaluated exactly: the disc gap (a lower bound of the distance) is stored.
# Only the sign matters to the figure; 0.25 m keeps the exact values in a
# band around every occupancy region.
NEAR = 0.25


def distance_grid_near(
    path: Path,
    robot_footprint: ConvexPolygon,
    obstacle_footprint: ConvexPolygon,
    poses,
    s,
    near: float = NEAR,
) -> np.ndarray:
    """`occupancy.path_distance_grid` (n_t, n_s) [m], evaluated exactly only
    where the footprints' enclosing discs are less than `near` [m] apart;
    elsewhere the disc gap, a lower bound > `near` (same sign as the
    distance). The full grid costs ~3 s on the case study, this ~0.1 s."""
    s = np.asarray(s, dtype=float)
    poses = np.asarray(poses, dtype=float)
    x, y, theta = path.pose_2d(s)
    robot = pose_footprints(robot_footprint, x, y, theta)
    obstacle = pose_footprints(
        obstacle_footprint, poses[:, 0], poses[:, 1], poses[:, 2]
    )
    diff = obstacle.centres[:, None, :] - robot.centres[None, :, :]
    gap = np.sqrt((diff**2).sum(axis=-1)) - (robot.radius + obstacle.radius)
    t_idx, s_idx = np.nonzero(gap < near)
    if len(t_idx):
        gap[t_idx, s_idx] = signed_distance_pairs(robot, obstacle, s_idx, t_idx)
    return gap


@dataclass
class PredictedOccupancy:
    """The occupancy predicted at one alarm onset.

    Attributes:
        obstacle: index j.
        t_onset: the onset tick [s].
        t: (n_t,) prediction times [s], t_onset .. t_onset + mu_alarm.
        poses: (n_t, 3) predicted obstacle poses [x, y, yaw].
        distance: (n_t, n_s) signed distance on `StGraphData.s` [m]
            (`distance_grid_near`).
    """

    obstacle: int
    t_onset: float
    t: np.ndarray
    poses: np.ndarray
    distance: np.ndarray


@dataclass
class StGraphData:
    """Everything the s-t figure draws.

    Attributes:
        t: (n_t,) grid times [s]; s: (n_s,) grid arc lengths [m].
        true_poses: per obstacle (n_t, 3) true poses [x, y, yaw] on `t`.
        true_distance: per obstacle (n_t, n_s) signed distance [m]
            (`distance_grid_near`: exact within `NEAR` of contact); the true
            occupancy is `true_distance < 0`.
        predicted: the `PredictedOccupancy` of every alarm onset.
        run_t, run_s, run_s_n, run_d: the log's t, s, s_n and the true
            distance d [s, m, m, m].
        alarm_intervals: [(t_start, t_end)] of the log's `mode` > 0.5 [s]
            (PFS: alarming).
        controller: the controller's name; mode_intervals: code ->
            [(t_start, t_end)] [s] of its mode column
            (`ControllerLanguage.mode_column`).
    """

    t: np.ndarray
    s: np.ndarray
    true_poses: list
    true_distance: list
    predicted: list = field(default_factory=list)
    run_t: np.ndarray | None = None
    run_s: np.ndarray | None = None
    run_s_n: np.ndarray | None = None
    run_d: np.ndarray | None = None
    alarm_intervals: list = field(default_factory=list)
    controller: str = "pfs"
    mode_intervals: dict = field(default_factory=dict)


def _origin(cx, cy, yaw, centroid):
    """Body origins [m] of footprints whose centroids are at (cx, cy)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return cx - (c * centroid[0] - s * centroid[1]), cy - (
        s * centroid[0] + c * centroid[1]
    )


def _intervals(t: np.ndarray, on: np.ndarray, dt: float) -> list:
    """[(start, end)] of the runs of `on` over the rows at times `t` [s]; a
    row counts for [t_k, t_k + dt)."""
    out, start = [], None
    for k, flag in enumerate(on):
        if flag and start is None:
            start = t[k]
        if not flag and start is not None:
            out.append((float(start), float(t[k])))
            start = None
    if start is not None:
        out.append((float(start), float(t[-1] + dt)))
    return out


def grid_steps(
    duration: float,
    length: float,
    obstacles: int,
    dt: float = ST_DT,
    ds: float = ST_DS,
    budget: int = MAX_GRID_CELLS,
) -> tuple[float, float]:
    """(dt [s], ds [m]) of the s-t grid: `dt`, `ds` unless the grids of
    `obstacles` obstacles over `duration` [s] and `length` [m] would exceed
    `budget` cells, then both times the factor that brings them within it."""
    a, b = duration / dt, length / ds
    per_obstacle = budget / max(obstacles, 1)
    if (a + 1.0) * (b + 1.0) <= per_obstacle:
        return dt, ds
    # (a u + 1)(b u + 1) = per_obstacle for u = 1 / factor (the grid's end
    # cells included): the positive root of a quadratic.
    if a * b == 0.0:
        u = (per_obstacle - 1.0) / max(a + b, 1e-12)
    else:
        root = (a + b) ** 2 - 4.0 * a * b * (1.0 - per_obstacle)
        u = (-(a + b) + float(np.sqrt(root))) / (2.0 * a * b)
    factor = 1.0 / max(u, 1e-12)
    return dt * factor, ds * factor


def st_graph_data(
    columns,
    log,
    path: Path,
    robot_footprint: ConvexPolygon,
    obstacle_footprints: list,
    mu_alarm: float,
    dt: float = ST_DT,
    ds: float = ST_DS,
    controller: str = "pfs",
) -> StGraphData:
    """The s-t data of a run from its `log.csv` (columns, rows).

    The true poses on the grid are the log's (interpolated linearly between
    its ticks); the log records footprint centroids, turned back into body
    origins here. The log has no estimated yaw: predictions hold the true yaw
    of the onset tick (constant, as the alarm's model has no rotation).
    The grid steps are `dt`, `ds` within the cell budget (`grid_steps`).
    """
    col = {name: np.asarray(log)[:, i] for i, name in enumerate(columns)}
    run_t = col["t"]
    dt, ds = grid_steps(run_t[-1], path.length, len(obstacle_footprints), dt, ds)
    t = np.arange(0.0, run_t[-1] + 0.5 * dt, dt)
    s = np.linspace(0.0, path.length, int(round(path.length / ds)) + 1)
    tick = float(np.median(np.diff(run_t))) if len(run_t) > 1 else dt
    alarming = col["mode"] > 0.5
    lang = controller_language(controller)
    mode_column = lang.mode_column if lang.mode_column in col else "mode"
    data = StGraphData(
        t=t,
        s=s,
        true_poses=[],
        true_distance=[],
        run_t=run_t,
        run_s=col["s"],
        run_s_n=col["s_n"],
        run_d=col["d"],
        alarm_intervals=_intervals(run_t, alarming, tick),
        controller=controller,
        mode_intervals=mode_intervals(run_t, col[mode_column], tick),
    )
    for j, polygon in enumerate(obstacle_footprints):
        present = np.ones(len(run_t), dtype=bool)
        if f"obs{j}_present" in col:
            present = np.nan_to_num(col[f"obs{j}_present"], nan=0.0) > 0.5
        pose_cols = [
            np.where(present, col[f"obs{j}_{c}"], np.nan) for c in ("x", "y", "yaw")
        ]
        # NaN (absent) rows stay NaN on the grid: np.interp would carry
        # them into the neighbouring cells, so interpolate the finite rows
        # and blank the grid times nearest to an absent row.
        cx, cy, yaw = (_interp_present(t, run_t, c) for c in pose_cols)
        x, y = _origin(cx, cy, yaw, polygon.centroid)
        poses = np.column_stack([x, y, yaw])
        f_a = np.nan_to_num(col[f"obs{j}_F_a"], nan=0.0) > 0.5
        onsets = np.flatnonzero(f_a & ~np.concatenate([[False], f_a[:-1]]))
        data.true_poses.append(poses)
        data.true_distance.append(
            distance_grid_near(path, robot_footprint, polygon, poses, s)
        )
        for k in onsets:
            est = np.array(
                [col[f"obs{j}_x_est"][k], col[f"obs{j}_y_est"][k]], dtype=float
            )
            vel = np.array(
                [col[f"obs{j}_vx_est"][k], col[f"obs{j}_vy_est"][k]], dtype=float
            )
            if not (np.all(np.isfinite(est)) and np.all(np.isfinite(vel))):
                continue
            tp = run_t[k] + np.arange(0.0, mu_alarm + 0.5 * dt, dt)
            xy = est + (tp - run_t[k])[:, None] * vel
            yaw_k = np.full(len(tp), col[f"obs{j}_yaw"][k])
            pred = np.column_stack([xy, yaw_k])
            data.predicted.append(
                PredictedOccupancy(
                    obstacle=j,
                    t_onset=float(run_t[k]),
                    t=tp,
                    poses=pred,
                    distance=distance_grid_near(
                        path, robot_footprint, polygon, pred, s
                    ),
                )
            )
    return data


def _interp_present(t, run_t, values) -> np.ndarray:
    """`values` at the rows' times `run_t` [s] interpolated onto `t` [s];
    NaN where the nearest row is NaN (an absent obstacle), and everywhere if
    no row is finite."""
    values = np.asarray(values, dtype=float)
    ok = np.isfinite(values)
    if not ok.any():
        return np.full(len(t), np.nan)
    out = np.interp(t, run_t[ok], values[ok])
    nearest = np.clip(np.searchsorted(run_t, t), 0, len(run_t) - 1)
    out[~ok[nearest]] = np.nan
    return out


def curve_distance(
    path: Path,
    robot_footprint: ConvexPolygon,
    obstacle_footprint: ConvexPolygon,
    poses,
    s_curve,
) -> np.ndarray:
    """Signed distance [m] along a curve (t_k, s_k) of the s-t plane: the
    robot at `s_curve[k]` against the obstacle at `poses[k]` (n, 3)."""
    s_curve = np.asarray(s_curve, dtype=float)
    x, y, theta = path.pose_2d(s_curve)
    robot = pose_footprints(robot_footprint, x, y, theta)
    poses = np.asarray(poses, dtype=float)
    obstacle = pose_footprints(
        obstacle_footprint, poses[:, 0], poses[:, 1], poses[:, 2]
    )
    k = np.arange(len(s_curve))
    return signed_distance_pairs(robot, obstacle, k, k)


def st_figure(data: StGraphData, title: str):
    """The s-t figure of `data` (matplotlib Figure): the controller's own
    modes shaded, each obstacle's occupancy in its colour (the legend names
    the closest `MAX_LEGEND_OBSTACLES`, then "+k more")."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    lang = controller_language(data.controller)
    fig, ax = plt.subplots(figsize=(8.0, 5.5))
    handles = []
    for m in lang.shaded:
        spans = data.mode_intervals.get(m.code, [])
        for t0, t1 in spans:
            ax.axvspan(t0, t1, color=m.shade, alpha=0.10, lw=0, gid="background")
        if spans:
            handles.append(
                Patch(color=m.shade, alpha=0.15, label=f"{lang.mode_axis}: {m.name}")
            )
    colours = obstacle_colours(len(data.true_distance))
    closest = [
        float(np.nanmin(d)) if np.any(np.isfinite(d)) else np.nan
        for d in data.true_distance
    ]
    shown, more = legend_subset(closest)
    for j, d in enumerate(data.true_distance):
        c = colours[j]
        if np.any(d < 0):
            ax.contourf(data.t, data.s, d.T, levels=[-1e9, 0.0], colors=[c], alpha=0.55)
            ax.contour(data.t, data.s, d.T, levels=[0.0], colors=[c], linewidths=1.0)
        if j in shown:
            handles.append(
                Patch(color=c, alpha=0.55, label=f"obstacle {j}: true occupancy")
            )
    if more:
        handles.append(Patch(color="none", label=f"+{more} more obstacles"))
    for p in data.predicted:
        c = colours[p.obstacle]
        if np.any(p.distance < 0):
            ax.contourf(
                p.t,
                data.s,
                p.distance.T,
                levels=[-1e9, 0.0],
                colors="none",
                hatches=["///"],
            )
            ax.contour(
                p.t, data.s, p.distance.T, levels=[0.0], colors=[c], linestyles="--"
            )
        ax.axvline(p.t_onset, color=c, ls=":", lw=0.8, gid="background")
    if data.predicted:
        handles.append(
            Patch(
                facecolor="none",
                edgecolor="0.2",
                hatch="///",
                label="occupancy predicted at alarm onset\n"
                "(estimate, constant velocity)",
            )
        )
    # The plan on top: a tracking run lies on it.
    (nominal,) = ax.plot(
        data.run_t,
        data.run_s_n,
        "k:",
        lw=1.5,
        zorder=4,
        label=r"nominal plan $s_n(t)$",
    )
    (run,) = ax.plot(
        data.run_t,
        data.run_s,
        "-",
        color=ROBOT_COLOUR,
        lw=2.4,
        zorder=3,
        label=f"simulated s(t) ({lang.controller})",
    )
    handles = [nominal, run] + handles
    hit_rows = np.nan_to_num(data.run_d, nan=1.0) < 0 if data.run_d is not None else []
    if np.any(hit_rows):
        contact = np.where(hit_rows, data.run_s, np.nan)
        first = data.run_t[np.argmax(hit_rows)]
        (hit,) = ax.plot(
            data.run_t,
            contact,
            "-",
            color=CONTACT_COLOUR,
            lw=3.0,
            zorder=3.5,
            label=f"simulated: in contact (from {first:.2f} s)",
        )
        handles.append(hit)
    ax.set_xlim(data.t[0], data.t[-1])
    ax.set_ylim(0.0, data.s[-1] * 1.02)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("arc length s [m]")
    ax.grid(alpha=0.3)
    place_legend(ax, handles=handles, fontsize=8)
    fit_title(fig, ax.set_title(title))
    return fig


def write_st_graph(
    out_dir: str, scenario, columns, log, title: str, controller: str = "pfs"
) -> StGraphData:
    """Compute the data of a run of `controller` and save `st_graph.png/.svg`
    in `out_dir`."""
    from pfs_drake.app import plots
    from pfs_drake.build import build_geometry

    geometry = build_geometry(scenario)
    data = st_graph_data(
        columns,
        log,
        geometry.path,
        geometry.robot_footprint,
        geometry.obstacle_footprints,
        scenario.controller.mu_alarm,
        controller=controller,
    )
    plots.save(st_figure(data, title), out_dir, "st_graph")
    return data


__all__ = [
    "PredictedOccupancy",
    "StGraphData",
    "curve_distance",
    "grid_steps",
    "st_figure",
    "st_graph_data",
    "write_st_graph",
]
