"""Figures for papers and reports: labelled axes with units, legends, titles."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # files only; no display is assumed anywhere
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pfs_drake.geometry import ConvexPolygon  # noqa: E402


def save(fig, out_dir: str, name: str) -> list[str]:
    """Save `fig` as PNG and SVG in `out_dir`; return the paths written."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for ext in ("png", "svg"):
        p = os.path.join(out_dir, f"{name}.{ext}")
        fig.savefig(p, dpi=150, bbox_inches="tight")
        paths.append(p)
    plt.close(fig)
    return paths


def draw_polygon(ax, polygon: ConvexPolygon, **kwargs):
    """Draw a closed polygon outline (or filled patch with `fill=True`)."""
    v = np.vstack([polygon.vertices, polygon.vertices[:1]])
    if kwargs.pop("fill", False):
        ax.fill(v[:, 0], v[:, 1], **kwargs)
    else:
        ax.plot(v[:, 0], v[:, 1], **kwargs)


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
        draw_polygon(ax, robot_poly.posed(float(th), [float(x), float(y)]), color="tab:blue",
                     lw=1.0, label="robot (nominal)" if k == 0 else None)
        ax.annotate(f"{t:.1f} s", (float(x), float(y)), color="tab:blue", fontsize=7,
                    textcoords="offset points", xytext=(4, -10))
    tt = np.linspace(0, T, 200)
    for j, (motion, polygon) in enumerate(obstacles):
        track = motion.pose_at(tt)
        ax.plot(track[:, 0], track[:, 1], "--", color="tab:red", lw=1,
                label="obstacle track" if j == 0 else None)
        for k, t in enumerate(times):
            px, py, yaw = motion.pose_at(t)
            draw_polygon(ax, polygon.posed(yaw, [px, py]), color="tab:red", lw=1.0,
                         label="obstacle" if (j == 0 and k == 0) else None)
            ax.annotate(f"{t:.1f} s", (px, py), color="tab:red", fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


def velocity_band_figure(offline, title: str):
    """The paper's Fig. 4 for this path: v_skid, v_max, v_min, plans against s."""
    band, profile = offline.band, offline.profile
    s = profile.s
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.plot(s, profile.v_skid, color="0.5", lw=1.2, label=r"$v_{skid}(s)$ (skid bound, capped by $V_{max}$)")
    ax.plot(s, band.v_max, "r--", lw=1.5, label=r"$v_{max}(s)$ (band upper edge)")
    ax.plot(s, band.v_min, "b--", lw=1.5, label=r"$v_{min}(s)$ (band lower edge)")
    ax.plot(s, offline.optimal.v_of_s(s), "g-", lw=1.0,
            label=f"time-optimal plan ($T_{{opt}}$ = {offline.optimal.final_time:.3f} s)")
    ax.plot(s, offline.nominal.v_of_s(s), "k-", lw=1.5,
            label=f"nominal plan $v_n(s)$ (T = {offline.nominal.final_time:.3f} s)")
    top = min(max(band.v_max.max(), offline.optimal.v_grid.max()) * 1.15,
              profile.v_skid.max() * 1.05)
    ax.set_ylim(0, top)
    ax.set_xlim(0, s[-1])
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel("speed v [m/s]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return fig
