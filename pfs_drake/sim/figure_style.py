"""What the run figures say and how they are laid out (issue 24 item 3).

* `controller_language(name)`: each controller's own modes and quantities,
  from the codes its log holds (`mode` of PFS, the baselines and the CBF
  filter; `plan_status` and `obs{j}_plan_decision` of the s-t planner), and
  whether it has a Lyapunov function to trace.
* Colours: `data_colours` for obstacles and wheels, none of them a shading
  colour (`SHADE_COLOURS`: the skid, mode and contact shading) nor, for
  obstacles, the robot's blue.
* Layout: `place_legend` puts a legend where it covers no data artist
  (measured in display space), else outside the axes; `fit_title` shrinks
  and wraps a title until its extent is inside the figure; `clip_markers`
  finds the excursions of a signal beyond an axis range.

Units: display coordinates are pixels of the figure's renderer.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

import numpy as np
from matplotlib import cbook
from matplotlib.colors import to_rgb
from matplotlib.transforms import Bbox

from pfs_drake.control.baselines import CBF_INFEASIBLE
from pfs_drake.control.laws import ALARMING, TRACKING
from pfs_drake.control.st_planner import (
    PASS,
    PLAN_BRAKE,
    PLAN_DP,
    PLAN_FAILSAFE,
    PLAN_NOMINAL,
    PLAN_QP,
    YIELD,
)

# Shading (backgrounds marking ticks): skid and the first non-default mode in
# red, further modes in greys; contact in dark red. No data colour is one of
# these (`data_colours`, tests/test_figure_style.py).
SKID_COLOUR = "tab:red"
CONTACT_COLOUR = "darkred"
SHADE_COLOURS = ("tab:red", "0.45", "0.15")
ROBOT_COLOUR = "tab:blue"
# Data colours: tab10 without its red (shading), its brown (0.22 from the
# 0.45 grey shading in RGB: tests/test_figure_style.py) and its grey
# (references, the unsaturated command), then the light tab20 variants of
# those, without the light pink that the red shading at low alpha looks like.
_DATA = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:purple",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "#ffbb78",
    "#98df8a",
    "#c5b0d5",
    "#c49c94",
    "#dbdb8d",
    "#9edae5",
)
# Legends list at most this many obstacles (the closest ones), then "+k more".
MAX_LEGEND_OBSTACLES = 6


def data_colours(n: int, exclude=()) -> list[str]:
    """`n` colours for data series (obstacles, wheels), distinct for the first
    len(_DATA) - len(exclude) of them (then the cycle repeats; legends name
    at most `MAX_LEGEND_OBSTACLES`); never a shading colour nor one of
    `exclude` (e.g. the robot's `ROBOT_COLOUR`)."""
    excluded = {to_rgb(c) for c in exclude}
    cycle = [c for c in _DATA if to_rgb(c) not in excluded]
    return [cycle[i % len(cycle)] for i in range(n)]


def obstacle_colours(n: int) -> list[str]:
    """Colours of `n` obstacles: `data_colours` without the robot's blue."""
    return data_colours(n, exclude=(ROBOT_COLOUR,))


def colour_distance(a, b) -> float:
    """Euclidean distance of two matplotlib colours in RGB [0, 1]^3."""
    return float(np.linalg.norm(np.subtract(to_rgb(a), to_rgb(b))))


def legend_subset(min_distances, max_shown: int = MAX_LEGEND_OBSTACLES):
    """(indices to name in a legend, number left out): the `max_shown`
    obstacles that came closest (smallest of `min_distances` [m]; NaN, an
    obstacle never present, counts as farthest), in index order."""
    d = np.asarray(min_distances, dtype=float)
    key = np.where(np.isfinite(d), d, np.inf)
    shown = sorted(np.argsort(key, kind="stable")[:max_shown].tolist())
    return shown, len(d) - len(shown)


def nan_min(x) -> float:
    """The smallest finite value of `x`, NaN if there is none (an obstacle
    never present leaves its distance column NaN)."""
    x = np.asarray(x, dtype=float)
    finite = x[np.isfinite(x)]
    return float(finite.min()) if finite.size else float("nan")


# ----------------------------------------------------------------- language
@dataclass(frozen=True)
class Mode:
    """One code of a controller's mode column: its name, and the colour that
    shades its ticks (None: the default mode, not shaded)."""

    code: int
    name: str
    shade: str | None = None


@dataclass(frozen=True)
class ControllerLanguage:
    """The words of one controller's figures.

    Attributes:
        controller: its name (`sim.diagram.CONTROLLERS`).
        mode_axis: the label of its mode panel.
        modes: every code of its mode column, the default first.
        mode_column: the log column of its mode ("mode" or "plan_status").
        lyapunov: mode code -> name of the Lyapunov function active in that
            mode (the log's `V`); None: the controller has none to trace.
        extra: what the last traces panel shows instead of V: "barrier"
            (the CBF's h = d_est - d^0) or "decisions" (the planner's pass/yield).
        alarm_used: whether the alarm F_a drives it (not for `nominal`).
        command: how its `u_cmd` column is made.
    """

    controller: str
    mode_axis: str
    modes: tuple
    mode_column: str = "mode"
    lyapunov: dict | None = None
    extra: str | None = None
    alarm_used: bool = True
    command: str = "u_cmd (law, before saturation)"

    def name(self, code) -> str:
        """The name of mode `code` ("code k" if it has none)."""
        for m in self.modes:
            if m.code == int(code):
                return m.name
        return f"{self.mode_column} {int(code)}"

    @property
    def shaded(self) -> tuple:
        """The modes whose ticks figures shade (every mode but the default)."""
        return tuple(m for m in self.modes if m.shade is not None)

    def traces_subject(self) -> str:
        """What `traces.png` shows, for its title."""
        several = self.lyapunov and len(self.lyapunov) > 1
        last = {
            "barrier": "CBF barrier",
            "decisions": "pass/yield decisions",
            None: ("active " if several else "") + "Lyapunov function"
            if self.lyapunov
            else "",
        }[self.extra]
        words = ["distance", f"alarm and {self.mode_axis}", "input", last]
        return ", ".join(w for w in words if w)


_PFS = dict(
    mode_axis="PFS mode",
    modes=(
        Mode(TRACKING, "tracking (law 57)"),
        Mode(ALARMING, "alarming (law 65)", SHADE_COLOURS[0]),
    ),
    lyapunov={TRACKING: "V_track (54)", ALARMING: "V_alarm (60)"},
)
LANGUAGES = {
    "pfs": ControllerLanguage("pfs", **_PFS),
    "pfs_retime": ControllerLanguage("pfs_retime", **_PFS),
    "nominal": ControllerLanguage(
        "nominal",
        mode_axis="nominal mode",
        modes=(Mode(TRACKING, "tracking (law 57)"),),
        lyapunov={TRACKING: "V_track (54)"},
        alarm_used=False,
    ),
    "stop_and_go": ControllerLanguage(
        "stop_and_go",
        mode_axis="stop-and-go mode",
        modes=(
            Mode(TRACKING, "tracking (re-timed plan)"),
            Mode(ALARMING, "braking to rest (alarm)", SHADE_COLOURS[0]),
        ),
        lyapunov={TRACKING: "V_track (54)", ALARMING: "kinetic energy M v^2/2"},
    ),
    "cbf_filter": ControllerLanguage(
        "cbf_filter",
        mode_axis="CBF filter",
        modes=(
            Mode(0, "filter inactive"),
            Mode(1, "filter active (u changed)", SHADE_COLOURS[0]),
            Mode(CBF_INFEASIBLE, "fallback braking (QP infeasible)", SHADE_COLOURS[1]),
        ),
        extra="barrier",
        command="u_cmd (filtered tracking law, before saturation)",
    ),
    "st_planner": ControllerLanguage(
        "st_planner",
        mode_column="plan_status",
        mode_axis="planner status",
        modes=(
            Mode(PLAN_NOMINAL, "nominal plan (re-timed)"),
            Mode(PLAN_QP, "qp profile", SHADE_COLOURS[0]),
            Mode(PLAN_DP, "dp fallback", SHADE_COLOURS[1]),
            Mode(PLAN_BRAKE, "brake fallback", SHADE_COLOURS[2]),
            Mode(PLAN_FAILSAFE, "failsafe stop", SHADE_COLOURS[2]),
        ),
        extra="decisions",
        command="u_cmd (tracking law on the plan, before saturation)",
    ),
}
DECISION_NAMES = {YIELD: "yield", 0: "none", PASS: "pass"}


def controller_language(controller: str) -> ControllerLanguage:
    """The `ControllerLanguage` of `controller`; a one-line error naming the
    known controllers for any other name."""
    try:
        return LANGUAGES[controller]
    except KeyError:
        raise ValueError(
            f"controller: no figure vocabulary for {controller!r}; one of "
            f"{sorted(LANGUAGES)}"
        ) from None


def mode_intervals(t, codes, dt: float) -> dict:
    """code -> [(t_start, t_end)] of the runs of each code in `codes` at the
    rows' times `t` [s]; a row counts for [t_k, t_k + dt) (dt [s] the tick).
    NaN codes (no plan yet) belong to no run."""
    t = np.asarray(t, dtype=float)
    codes = np.asarray(codes, dtype=float)
    out = {}
    k = 0
    while k < len(codes):
        if not np.isfinite(codes[k]):
            k += 1
            continue
        j = k
        while j + 1 < len(codes) and codes[j + 1] == codes[k]:
            j += 1
        end = t[j + 1] if j + 1 < len(t) else t[j] + dt
        out.setdefault(int(codes[k]), []).append((float(t[k]), float(end)))
        k = j + 1
    return out


# ------------------------------------------------------------------- layout
def _display_paths(artist):
    """The artist's outline paths in display coordinates, and whether they
    are filled, for overlap tests (lines stepped as drawn)."""
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.path import Path

    if isinstance(artist, Line2D):
        x, y = artist.get_xdata(orig=False), artist.get_ydata(orig=False)
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        style = artist.get_drawstyle()
        if style in cbook.STEP_LOOKUP_MAP and style != "default" and len(x) > 1:
            x, y = cbook.STEP_LOOKUP_MAP[style](x, y)
        xy = artist.get_transform().transform(np.column_stack([x, y]))
        if artist.get_linestyle() in ("None", "none", "", " "):
            return [(Path(p[None, :]), False) for p in xy if np.all(np.isfinite(p))]
        paths, start = [], 0
        ok = np.all(np.isfinite(xy), axis=1)
        # NaN breaks a line: each finite run is one path.
        for k in range(len(xy) + 1):
            if k == len(xy) or not ok[k]:
                if k - start >= 1:
                    seg = xy[start:k]
                    paths.append((Path(seg if len(seg) > 1 else seg[[0, 0]]), False))
                start = k + 1
        return paths
    if isinstance(artist, Collection):
        tr = artist.get_transform()
        return [
            (tr.transform_path(p), True) for p in artist.get_paths() if len(p.vertices)
        ]
    if isinstance(artist, Patch):
        return [(artist.get_transform().transform_path(artist.get_path()), True)]
    return []


def data_artists(ax) -> list:
    """The artists of `ax` a legend must not cover: lines, collections,
    patches and texts, except those whose gid is "background" (shading)."""
    found = [*ax.lines, *ax.collections, *ax.patches, *ax.texts]
    return [a for a in found if a.get_visible() and a.get_gid() != "background"]


def overlapping(ax, bbox: Bbox, renderer) -> list:
    """The data artists of `ax` (`data_artists`) that reach into `bbox`
    (display coordinates): a line segment crossing it, a filled path
    intersecting it, a text whose extent intersects it."""
    from matplotlib.text import Text

    hits = []
    for a in data_artists(ax):
        if isinstance(a, Text):
            if a.get_text() and a.get_window_extent(renderer).overlaps(bbox):
                hits.append(a)
            continue
        for path, filled in _display_paths(a):
            if path.intersects_bbox(bbox, filled=filled) or (
                len(path.vertices) == 2
                and np.allclose(path.vertices[0], path.vertices[1])
                and bbox.contains(*path.vertices[0])
            ):
                hits.append(a)
                break
    return hits


INSIDE = (
    "upper right",
    "upper left",
    "lower right",
    "lower left",
    "center right",
    "center left",
    "upper center",
    "lower center",
)


def _settle(ax):
    """Apply the axes' aspect and autoscaling, so that data transforms are final."""
    ax.apply_aspect()
    ax.get_xlim(), ax.get_ylim()


def place_legend(ax, handles=None, inside=INSIDE, outside="right", **kw):
    """A legend of `ax` where it covers no data artist: the first of the
    `inside` locations that is free (measured with the figure's renderer),
    else outside the axes: `outside` "right" (top-aligned) or "below" (under
    the x label: for axes with a colour bar on their right). Returns the
    Legend, or None if there is nothing to label."""
    if handles is None:
        handles, _ = ax.get_legend_handles_labels()
    if not handles:
        return None
    fig = ax.figure
    _settle(ax)
    renderer = fig.canvas.get_renderer()
    for loc in inside:
        legend = ax.legend(handles=handles, loc=loc, **kw)
        box = legend.get_window_extent(renderer).padded(2.0)
        if not overlapping(ax, box, renderer):
            return legend
        legend.remove()
    if outside == "below":
        # Below the tick labels and the x label, whatever their size.
        below = ax.get_tightbbox(renderer).y0 - 4.0
        y = ax.transAxes.inverted().transform([0.0, below])[1]
        return ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, y),
            ncols=2,
            **kw,
        )
    return ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), **kw
    )


def fit_title(fig, artist, min_size: float = 7.0, margin: float = 4.0):
    """Shrink the text `artist` (a title) down to `min_size` points, then wrap
    it, until its extent lies inside the figure (`margin` [px] each side)."""
    renderer = fig.canvas.get_renderer()
    limit = fig.bbox.width - 2 * margin

    def fits():
        box = artist.get_window_extent(renderer)
        return (
            box.width <= limit
            and box.x0 >= margin - 0.5
            and box.x1 <= (fig.bbox.width - margin + 0.5)
        )

    size = artist.get_fontsize()
    while not fits() and size > min_size:
        size = max(min_size, size - 0.5)
        artist.set_fontsize(size)
    text = artist.get_text()
    width = max(len(line) for line in text.splitlines())
    while not fits() and width > 20:
        width = int(width * 0.85)
        lines = []
        for line in text.splitlines():
            lines += textwrap.wrap(line, width) or [""]
        artist.set_text("\n".join(lines))
    return artist


def title_fits(fig, artist, margin: float = 0.0) -> bool:
    """Whether the text `artist`'s extent is inside the figure."""
    box = artist.get_window_extent(fig.canvas.get_renderer())
    return box.x0 >= -margin and box.x1 <= fig.bbox.width + margin


def clip_markers(y, lo: float, hi: float):
    """(indices above `hi`, indices below `lo`): one per run of consecutive
    samples of `y` beyond the range, at the run's extreme; NaN is neither."""
    y = np.asarray(y, dtype=float)
    out = []
    for beyond, pick in ((y > hi, np.argmax), (y < lo, np.argmin)):
        idx = []
        k = 0
        while k < len(y):
            if not beyond[k]:
                k += 1
                continue
            j = k
            while j + 1 < len(y) and beyond[j + 1]:
                j += 1
            idx.append(k + int(pick(y[k : j + 1])))
            k = j + 1
        out.append(np.array(idx, dtype=int))
    return out[0], out[1]


__all__ = [
    "CONTACT_COLOUR",
    "ControllerLanguage",
    "DECISION_NAMES",
    "LANGUAGES",
    "MAX_LEGEND_OBSTACLES",
    "Mode",
    "ROBOT_COLOUR",
    "SHADE_COLOURS",
    "SKID_COLOUR",
    "clip_markers",
    "colour_distance",
    "controller_language",
    "data_artists",
    "data_colours",
    "fit_title",
    "legend_subset",
    "mode_intervals",
    "nan_min",
    "obstacle_colours",
    "overlapping",
    "place_legend",
    "title_fits",
]
