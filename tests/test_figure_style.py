"""The run figures speak each controller's language and lay out legibly
(issue 24 item 3): the label and colour choices of `sim.figure_style`, its
layout measurements against hand-made cases, and the figures of synthetic
logs of every controller (legends off the data, titles inside the figure,
clipped commands marked, NaN distances tolerated)."""

from __future__ import annotations

import gzip
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.transforms import Bbox  # noqa: E402

from pfs_drake.control.baselines import CBF_INFEASIBLE  # noqa: E402
from pfs_drake.control.st_planner import PLAN_STATUS_NAMES  # noqa: E402
from pfs_drake.sim import figure_style as fs  # noqa: E402
from pfs_drake.sim.diagram import CONTROLLERS  # noqa: E402
from pfs_drake.sim.simulate import plan_columns  # noqa: E402
from pfs_drake.sim.trace_plots import traces  # noqa: E402

REFERENCE = Path(__file__).parent / "reference"


# ------------------------------------------------------------ vocabulary
def test_every_controller_has_its_own_vocabulary():
    assert set(fs.LANGUAGES) == set(CONTROLLERS)
    with pytest.raises(ValueError, match="controller: no figure vocabulary"):
        fs.controller_language("magic")


def test_modes_are_the_codes_each_controller_logs():
    st = fs.controller_language("st_planner")
    # The planner's status column, every status code, named as the planner does.
    assert st.mode_column == "plan_status" and st.mode_column in plan_columns(1)
    assert {m.code for m in st.modes} == set(PLAN_STATUS_NAMES)
    for code, name in PLAN_STATUS_NAMES.items():
        assert name in st.name(code)
    cbf = fs.controller_language("cbf_filter")
    assert {m.code for m in cbf.modes} == {0, 1, CBF_INFEASIBLE}
    assert "fallback" in cbf.name(CBF_INFEASIBLE) and "active" in cbf.name(1)
    pfs = fs.controller_language("pfs")
    assert "alarming" in pfs.name(1) and "tracking" in pfs.name(0)
    # "alarming" is PFS's word (and stop-and-go's alarm): never the planner's
    # or the filter's.
    for name in ("st_planner", "cbf_filter", "nominal"):
        lang = fs.controller_language(name)
        assert not any("alarming" in m.name for m in lang.modes), name


def test_lyapunov_traced_only_where_one_exists():
    assert fs.controller_language("pfs").lyapunov == {
        0: "V_track (54)",
        1: "V_alarm (60)",
    }
    assert fs.controller_language("nominal").lyapunov == {0: "V_track (54)"}
    for name in ("st_planner", "cbf_filter"):
        lang = fs.controller_language(name)
        assert lang.lyapunov is None and lang.extra is not None
        assert "Lyapunov" not in lang.traces_subject()
    assert "active Lyapunov" in fs.controller_language("pfs").traces_subject()
    assert "active" not in fs.controller_language("nominal").traces_subject()


def test_mode_intervals_with_nan_rows():
    t = np.arange(8) * 0.1
    codes = [0, 0, 1, 1, np.nan, 2, 2, 0]
    got = fs.mode_intervals(t, codes, 0.1)
    assert got[1] == [(pytest.approx(0.2), pytest.approx(0.4))]
    assert got[2] == [(pytest.approx(0.5), pytest.approx(0.7))]
    assert got[0] == [
        (0.0, pytest.approx(0.2)),
        (pytest.approx(0.7), pytest.approx(0.8)),
    ]


# --------------------------------------------------------------- colours
# RGB distance below which two colours read as one at line widths of ~1 pt
# (tab:orange vs tab:red is 0.52, tab:blue vs tab:cyan 0.53; a tab colour
# and its light tab20 variant ~0.4).
DISTINCT = 0.25


@pytest.mark.parametrize("n", [2, 4, 8])
def test_obstacle_and_wheel_colours_distinct_and_not_shading(n):
    shading = [*fs.SHADE_COLOURS, fs.SKID_COLOUR, fs.CONTACT_COLOUR]
    for colours in (fs.data_colours(n), fs.obstacle_colours(n)):
        assert len(colours) == n
        for i in range(n):
            for j in range(i):
                assert fs.colour_distance(colours[i], colours[j]) > DISTINCT
            for s in shading:
                assert fs.colour_distance(colours[i], s) > DISTINCT, (colours[i], s)
    assert all(
        fs.colour_distance(c, fs.ROBOT_COLOUR) > DISTINCT
        for c in fs.obstacle_colours(n)
    )


def test_legend_names_the_closest_obstacles_and_counts_the_rest():
    d = [3.0, np.nan, 0.5, 1.0, 2.0, 0.1, 4.0, 5.0, 0.2]
    shown, more = fs.legend_subset(d, max_shown=4)
    assert shown == [2, 3, 5, 8] and more == 5
    shown, more = fs.legend_subset([np.nan, 1.0], max_shown=6)
    assert shown == [0, 1] and more == 0
    assert np.isnan(fs.nan_min([np.nan, np.nan])) and fs.nan_min([np.nan, 2.0]) == 2.0


# ---------------------------------------------------------------- layout
def _axes():
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 10)
    return fig, ax


def _box(ax, x0, y0, x1, y1):
    return Bbox(ax.transData.transform([[x0, y0], [x1, y1]]))


def test_overlap_sees_a_segment_crossing_a_box_without_vertices_inside():
    fig, ax = _axes()
    ax.plot([0, 10], [0, 10], "k-")  # crosses the box, no vertex inside
    renderer = fig.canvas.get_renderer()
    assert fs.overlapping(ax, _box(ax, 4, 4, 6, 6), renderer)
    assert not fs.overlapping(ax, _box(ax, 7, 1, 9, 3), renderer)
    ax.fill_between([0, 10], 0, 10, color="r", alpha=0.1, gid="background")
    assert not fs.overlapping(ax, _box(ax, 7, 1, 9, 3), renderer)  # shading
    ax.text(8, 2, "label")
    assert fs.overlapping(ax, _box(ax, 7, 1, 9, 3), renderer)
    # A step line crosses the box only as drawn (post steps), not as its
    # straight segments.
    fig2, ax2 = _axes()
    ax2.step([0, 10], [0, 10], where="post")
    r2 = fig2.canvas.get_renderer()
    assert fs.overlapping(ax2, _box(ax2, 4, -0.5, 6, 0.5), r2)
    assert not fs.overlapping(ax2, _box(ax2, 4, 4, 6, 6), r2)
    plt.close("all")


def test_place_legend_finds_free_space_or_goes_outside():
    fig, ax = _axes()
    ax.plot([0, 10], [9, 9], label="upper line")
    ax.plot([0, 10], [8, 8], label="another")
    legend = fs.place_legend(ax)
    renderer = fig.canvas.get_renderer()
    box = legend.get_window_extent(renderer)
    assert not fs.overlapping(ax, box, renderer)
    assert box.y1 < ax.transData.transform([0, 8])[1]  # below the lines
    # Data everywhere: a zigzag through the whole axes leaves no corner.
    fig, ax = _axes()
    x = np.linspace(0, 10, 400)
    ax.plot(x, 5 + 5 * np.sin(12 * x), label="everywhere")
    legend = fs.place_legend(ax)
    renderer = fig.canvas.get_renderer()
    box = legend.get_window_extent(renderer)
    assert box.x0 > ax.get_window_extent(renderer).x1  # outside, right
    plt.close("all")


def test_fit_title_shrinks_and_wraps_into_the_figure():
    fig, ax = plt.subplots(figsize=(3, 2))
    title = ax.set_title("a title that is much too long for such a small figure " * 2)
    assert not fs.title_fits(fig, title)
    fs.fit_title(fig, title)
    assert fs.title_fits(fig, title)
    assert title.get_fontsize() >= 7.0
    plt.close(fig)


def test_clip_markers_one_per_excursion_at_its_extreme():
    y = np.array([0, 5, 9, 7, 0, np.nan, -8, -3, 0, 6])
    above, below = fs.clip_markers(y, -2.0, 4.0)
    assert above.tolist() == [2, 9] and below.tolist() == [6]


# -------------------------------------------------- figures of synthetic logs
def _synthetic(controller: str, n_obstacles: int = 2):
    """A 12 s log with the columns `traces` reads: an approach, u_cmd spikes
    beyond the limits, band limits chattering after 10 s, the controller's
    mode codes, and obstacle 1 absent (NaN) for the first 3 s."""
    t = np.arange(0.0, 12.0, 0.01)
    n = len(t)
    d_obs = [np.abs(t - 5.0) * 0.8 + 0.2, np.abs(t - 8.0) * 0.5 + 0.4]
    d_obs[1][t < 3.0] = np.nan
    d = np.fmin.reduce(d_obs[:n_obstacles])
    u_cmd = 40 * np.sin(t)
    u_cmd[(t > 3.3) & (t < 3.32)] = 800.0
    u_cmd[(t > 6.0) & (t < 6.5)] = -170.0
    u_hi = np.full(n, 140.0)
    u_hi[(t > 10) & (np.arange(n) % 3 == 0)] = -60.0  # chatter
    alarm = ((t > 3.3) & (t < 5.3)).astype(float)
    codes = {
        "st_planner": np.where(alarm > 0, 1.0, 0.0),
        "cbf_filter": np.where(alarm > 0, 1.0, 0.0) + 1.0 * (t > 8.8) * (t < 9.0),
    }
    mode = codes.get(controller, alarm)
    cols = {
        "t": t,
        "s": t,
        "v": np.ones(n),
        "d": d,
        "d_est": d + 0.01,
        "dd_ds": -np.ones(n),
        "dd_dt": np.zeros(n),
        "F_a": alarm,
        "mode": alarm if controller == "st_planner" else mode,
        "u_cmd": u_cmd,
        "u": np.clip(u_cmd, -60, u_hi),
        "u_lo": np.full(n, -60.0),
        "u_hi": u_hi,
        "V": np.where(alarm > 0, 5e3 - 100 * t, 1e-3 + 1e-12 * t),
    }
    for j in range(n_obstacles):
        cols[f"obs{j}_d"] = d_obs[j]
    if controller == "st_planner":
        cols["plan_status"] = mode
        for j in range(n_obstacles):
            cols[f"obs{j}_plan_decision"] = np.where(alarm > 0, -1.0, 0.0)
    columns = list(cols)
    log = np.column_stack([cols[c] for c in columns])
    return SimpleNamespace(
        columns=columns,
        log=log,
        column=lambda name: log[:, columns.index(name)],
        summary={"controller": controller, "safety_distance": 0.05},
        run=None,
    )


def _texts(fig) -> str:
    out = []
    for ax in fig.axes:
        out += [ax.get_ylabel(), ax.get_title()]
        out += [tick.get_text() for tick in ax.get_yticklabels()]
        legend = ax.get_legend()
        if legend is not None:
            out += [x.get_text() for x in legend.get_texts()]
    return "\n".join(out)


def _assert_legible(fig):
    renderer = fig.canvas.get_renderer()
    fig.draw_without_rendering()
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            box = legend.get_window_extent(renderer)
            assert not fs.overlapping(ax, box, renderer), ax.get_ylabel()
            for other in fig.axes:  # an outside legend covers no other panel
                if other is not ax:
                    assert not box.overlaps(other.get_window_extent(renderer))
    titles = [ax.title for ax in fig.axes if ax.get_title()]
    assert titles and all(fs.title_fits(fig, t) for t in titles)


@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
def test_traces_speak_the_controllers_language(controller):
    lang = fs.controller_language(controller)
    result = _synthetic(controller)
    fig = traces(result, f"case ({controller}): {lang.traces_subject()}")
    try:
        _assert_legible(fig)
        text = _texts(fig)
        for m in lang.modes:
            assert m.name in text
        if lang.lyapunov is None:
            assert "Lyapunov" not in text and "V [J]" not in text
        else:
            assert all(name in text for name in lang.lyapunov.values())
        if controller in ("st_planner", "cbf_filter"):
            assert "alarming" not in text
        # u_cmd's spikes (800 N, -170 N) leave the axes: clipped to them and
        # marked once per excursion at the edge.
        ax_u = fig.axes[2]
        lo, hi = ax_u.get_ylim()
        u_line = next(ln for ln in ax_u.lines if ln.get_label().startswith("u_cmd ("))
        assert np.nanmax(u_line.get_ydata()) <= hi
        assert np.nanmin(u_line.get_ydata()) >= lo
        marks = [ln for ln in ax_u.lines if "the axes" in ln.get_label()]
        assert sorted(len(ln.get_xdata()) for ln in marks) == [1, 1]
        assert "to 800 N" in text and "to -170 N" in text
    finally:
        plt.close(fig)


def test_traces_of_a_log_without_obstacles():
    result = _synthetic("pfs")
    nan = np.full(len(result.log), np.nan)
    for name in ("d", "d_est", "obs0_d", "obs1_d"):
        result.log[:, result.columns.index(name)] = nan
    fig = traces(result, "no obstacle")
    try:
        assert "no obstacle present" in [t.get_text() for t in fig.axes[0].texts]
    finally:
        plt.close(fig)


def _reference_log(name: str):
    text = gzip.decompress((REFERENCE / name).read_bytes()).decode()
    header = text.split("\n", 1)[0].strip().split(",")
    return header, np.loadtxt(text.splitlines()[1:], delimiter=",")


def test_st_graph_shades_the_planner_status_and_tolerates_absent_obstacles():
    from pfs_drake.app.st_graph import st_figure, st_graph_data
    from pfs_drake.scenario import (
        build_obstacle_polygon,
        build_path,
        build_robot,
        load_scenario,
    )

    scenario = load_scenario(
        str(Path(__file__).parents[1] / "diagrams/scenarios/kyriakopoulos1993.yaml")
    )
    path = build_path(scenario.path)
    robot = build_robot(scenario.robot).footprint_polygon
    obstacle = build_obstacle_polygon(scenario.obstacles[0])
    columns, rows = _reference_log("k93_pfs_log.csv.gz")
    col = {c: rows[:, i] for i, c in enumerate(columns)}
    # As an st_planner log: its status column, the PFS mode as "qp".
    columns = [*columns, "plan_status", "obs0_present"]
    # Obstacle absent (NaN cells and present = 0) from 6 s to 7 s: its
    # occupancy there vanishes, and nothing fails.
    absent = (col["t"] >= 6.0) & (col["t"] < 7.0)
    rows = np.column_stack([rows, col["mode"], (~absent).astype(float)])
    for c in ("obs0_x", "obs0_y", "obs0_d"):
        rows[absent, columns.index(c)] = np.nan
    data = st_graph_data(
        columns, rows, path, robot, [obstacle], 4.0, controller="st_planner"
    )
    assert [(round(a, 2), round(b, 2)) for a, b in data.mode_intervals[1]] == [
        (3.28, 5.28)
    ]
    d = data.true_distance[0]
    gone = (data.t > 6.02) & (data.t < 6.98)
    assert not np.any(d[gone] < 0) and np.all(np.isnan(d[gone]))
    assert np.any(d[~gone] < 0)  # the occupancy outside the absence remains
    fig = st_figure(data, "k93 (st_planner): s-t graph " * 3)
    try:
        _assert_legible(fig)
        text = _texts(fig)
        assert "planner status: qp profile" in text and "alarming" not in text
    finally:
        plt.close(fig)
