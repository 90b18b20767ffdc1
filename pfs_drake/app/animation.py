"""`figures/fig7.gif`: the paper's Fig. 7 over time, with the distance and
alarm traces beneath (matplotlib animation, Pillow's GIF writer: no external
encoder).

One frame every 1 / `GIF_FPS` s of simulated time, played at `GIF_FPS`
frames per second: the GIF runs in real time.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.sim.meshcat_view import MODE_COLOURS, OBSTACLE_COLOUR, mode_names

GIF_FPS = 10.0  # frames per second of fig7.gif [Hz], = 1 frame per 0.1 s simulated
GIF_DPI = 90  # 6.4 x 6.4 in -> 576 x 576 px; the case study's GIF is ~1 MB (< 5 MB)


def _closed(vertices: np.ndarray) -> np.ndarray:
    return np.vstack([vertices, vertices[:1]])


def write_fig7_gif(
    filename: str,
    scenario,
    columns,
    log,
    title: str,
    fps: float = GIF_FPS,
    controller: str | None = None,
) -> int:
    """Animate the run (`log.csv` columns and rows) of `controller` (its mode
    names colour the robot) into `filename`; returns the number of frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    from pfs_drake.build import build_geometry

    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    col = {name: np.asarray(log)[:, i] for i, name in enumerate(columns)}
    geometry = build_geometry(scenario)
    path, robot = geometry.path, geometry.robot_footprint
    polygons = geometry.obstacle_footprints
    t = col["t"]
    times = np.arange(0.0, t[-1] + 0.5 / fps, 1.0 / fps)
    rows = np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)

    fig = plt.figure(figsize=(6.4, 6.4))
    grid = fig.add_gridspec(3, 1, height_ratios=[3.2, 1, 0.8], hspace=0.35)
    ax = fig.add_subplot(grid[0])
    ax_d = fig.add_subplot(grid[1])
    ax_a = fig.add_subplot(grid[2], sharex=ax_d)
    xy = path.position(np.linspace(0.0, path.length, 400))
    ax.plot(xy[:, 0], xy[:, 1], "k-", lw=1.2, label="path r(s)")
    tracks = []
    for j in range(len(polygons)):
        ax.plot(
            col[f"obs{j}_x"],
            col[f"obs{j}_y"],
            "--",
            color=OBSTACLE_COLOUR,
            lw=0.8,
            label="obstacle path" if j == 0 else None,
        )
        (body,) = ax.fill([], [], color=OBSTACLE_COLOUR, alpha=0.8)
        tracks.append(body)
    (trail,) = ax.plot([], [], "-", color="0.5", lw=2.0, alpha=0.6, label="robot")
    modes = mode_names(controller)
    (robot_patch,) = ax.fill([], [], color=MODE_COLOURS[modes[0]])
    for name in modes:
        ax.fill([], [], color=MODE_COLOURS[name], label=f"robot: {name}")
    ax.set_aspect("equal")
    ax.set_xlim(
        *_padded(
            np.concatenate(
                [xy[:, 0]] + [col[f"obs{j}_x"] for j in range(len(polygons))]
            )
        )
    )
    ax.set_ylim(
        *_padded(
            np.concatenate(
                [xy[:, 1]] + [col[f"obs{j}_y"] for j in range(len(polygons))]
            )
        )
    )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=6, loc="lower right")
    heading = ax.set_title(title, fontsize=9)

    d = col["d"]
    ax_d.plot(t, d, color="0.8", lw=1.0)
    (d_now,) = ax_d.plot([], [], "k-", lw=1.2, label="true distance d")
    ax_d.axhline(
        scenario.controller.safety_distance,
        color="tab:red",
        ls="--",
        lw=0.8,
        label=r"$d^0$",
    )
    ax_d.axhline(0.0, color="0.5", lw=0.6)
    finite = d[np.isfinite(d)]
    # Capped at 2.5 m: the approach, not the start far away, is of interest.
    top = min(float(finite.max()) if len(finite) else 1.0, 2.5)
    ax_d.set_ylim(min(-0.1, float(finite.min()) * 1.1 if len(finite) else 0.0), top)
    ax_d.set_ylabel("d [m]", fontsize=8)
    ax_d.legend(fontsize=6, loc="upper right")
    ax_a.step(t, col["F_a"], color="0.8", where="post", lw=1.0)
    (fa_now,) = ax_a.step([], [], "r-", where="post", lw=1.2, label=r"$F_a$")
    (mode_now,) = ax_a.step([], [], "k--", where="post", lw=1.0, label="mode")
    ax_a.set_ylim(-0.1, max(2.1, float(np.nanmax(col["mode"])) + 0.1))
    ax_a.set_ylabel("alarm", fontsize=8)
    ax_a.set_xlabel("time t [s]", fontsize=8)
    ax_a.set_xlim(0.0, t[-1])
    ax_a.legend(fontsize=6, loc="upper right")
    for a in (ax, ax_d, ax_a):
        a.tick_params(labelsize=7)
        a.grid(alpha=0.3)
    cursor = [a.axvline(0.0, color="tab:blue", lw=0.8) for a in (ax_d, ax_a)]

    def draw(k):
        i = rows[k]
        c, s = np.cos(col["heading"][i]), np.sin(col["heading"][i])
        # The log holds footprint centroids; the footprints are drawn about them.
        v = robot.vertices - robot.centroid
        pts = v @ np.array([[c, s], [-s, c]]) + [col["x"][i], col["y"][i]]
        robot_patch.set_xy(_closed(pts))
        mode = int(round(col["mode"][i]))
        name = modes[mode] if 0 <= mode < len(modes) else f"mode {mode}"
        robot_patch.set_color(MODE_COLOURS.get(name, (0.0, 0.0, 0.0)))
        trail.set_data(col["x"][: i + 1], col["y"][: i + 1])
        for j, polygon in enumerate(polygons):
            yaw = col[f"obs{j}_yaw"][i]
            c, s = np.cos(yaw), np.sin(yaw)
            w = polygon.vertices - polygon.centroid
            tracks[j].set_xy(
                _closed(
                    w @ np.array([[c, s], [-s, c]])
                    + [col[f"obs{j}_x"][i], col[f"obs{j}_y"][i]]
                )
            )
        d_now.set_data(t[: i + 1], d[: i + 1])
        fa_now.set_data(t[: i + 1], col["F_a"][: i + 1])
        mode_now.set_data(t[: i + 1], col["mode"][: i + 1])
        for line in cursor:
            line.set_xdata([t[i], t[i]])
        heading.set_text(f"{title}\nt = {times[k]:5.2f} s, {name}, d = {d[i]:.3f} m")
        return []

    anim = FuncAnimation(fig, draw, frames=len(times), blit=False)
    anim.save(filename, writer=PillowWriter(fps=fps), dpi=GIF_DPI)
    plt.close(fig)
    return len(times)


def _padded(values: np.ndarray, margin: float = 0.5) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    return float(finite.min()) - margin, float(finite.max()) + margin
