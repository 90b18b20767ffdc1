"""Falsification (issue 14 item 6): the STL robustness against rtamt, the
obstacle construction against its claim, and `pfs-drake falsify` end to end on
a small spec (short paths, budget 4) whose worst.yaml `pfs-drake simulate`
reruns to the same robustness."""

import contextlib
import copy
import csv
import io
import json

import numpy as np
import pytest
import shapely.geometry
from pydrake.common.yaml import yaml_dump_typed

from pfs_drake.app.cli import main
from pfs_drake.campaign.falsify import (
    obstacles_of,
    parameters,
    robustness_closed_form,
    robustness_rtamt,
)
from pfs_drake.campaign.families import generate, scenario_list
from pfs_drake.campaign.spec import (
    CampaignSpec,
    PathGenConfig,
    check_campaign,
    load_campaign,
)
from pfs_drake.scenario import build_obstacle_motion

SHIPPED = "diagrams/campaigns/crossings.yaml"


def test_robustness_matches_rtamt():
    pytest.importorskip("rtamt")
    rng = np.random.default_rng(7)
    for n in (1, 2, 17, 300):
        d = rng.normal(0.2, 0.3, size=n)
        t = 0.01 * np.arange(n)
        for d0 in (0.0, 0.05, 0.3):
            # rtamt works in floating point on the same samples: equal to 1e-15.
            assert robustness_rtamt(t, d, d0) == pytest.approx(
                robustness_closed_form(t, d, d0), abs=1e-15
            )
    # The definition: the worst margin over the trace, negative when violated.
    assert robustness_closed_form([0, 1, 2], [0.3, 0.04, 0.2], 0.05) == pytest.approx(
        -0.01
    )


@pytest.fixture(scope="module")
def small_spec():
    spec = copy.deepcopy(load_campaign(SHIPPED))
    spec.path = PathGenConfig(length=[2.5, 4.0], segments=2, max_turn_deg=30.0)
    spec.families = [copy.deepcopy(f) for f in spec.families if f.family == "crossing"]
    spec.families[0].count = 2
    spec.families[0].nominal_stretch = [1.6]
    spec.base.plan.grid_points = 100
    spec.base.controller.allocation_formulation = "none"
    spec.base.controller.allocation_period = None
    spec.time_limit_factor = 1.2
    spec.time_limit_margin = 0.5
    check_campaign(spec)
    return spec


@pytest.mark.parametrize(
    "family",
    ["crossing", "two_crossings", "head_on", "slower_ahead", "stationary", "near_miss"],
)
@pytest.mark.parametrize("offset", [[0.0, 0.0], [0.1, 0.4]])
def test_searched_obstacles_meet_the_nominal_plan_as_the_family_says(family, offset):
    spec = copy.deepcopy(load_campaign(SHIPPED))
    fi = [f.family for f in spec.families].index(family)
    fam = spec.families[fi]
    fam.offset = offset
    index = next(i for i, (f, k, _) in enumerate(scenario_list(spec)) if f == fi)
    g = generate(spec, fi, 0, index, "x")
    params = parameters(fam)
    rng = np.random.default_rng(3)
    x = [rng.uniform(p.lo, p.hi) for p in params]
    obstacles = obstacles_of(fam, g.offline, x)
    named = {p.name: v for p, v in zip(params, x)}
    T = g.offline.nominal.final_time
    prefix = "first_" if family == "two_crossings" else ""
    t_c = named[f"{prefix}t_c_fraction"] * T
    if family == "near_miss":
        t_c += (1 if named["offset_sign_t"] >= 0 else -1) * named["time_offset"]
    s_c = float(g.offline.nominal.s_n(named[f"{prefix}t_c_fraction"] * T))
    p_c = g.offline.path.position(s_c)[:2]
    motion = build_obstacle_motion(obstacles[0])
    # At t_c the obstacle's centre is at the robot's nominal position then
    # (to rounding: positions are sums of terms of ~10 m), moved by the offset
    # along the path's normal.
    theta = float(g.offline.path.heading(s_c))
    normal = np.array([-np.sin(theta), np.cos(theta)])
    delta = 0.0
    if offset[1] > 0:
        sign = 1 if named[f"{prefix}offset_sign"] >= 0 else -1
        delta = sign * named[f"{prefix}offset"]
        assert offset[0] <= abs(delta) <= offset[1]
    np.testing.assert_allclose(motion.pose_at(t_c)[:2], p_c + delta * normal, atol=1e-9)
    # Every footprint the search proposes is one the generator can draw: a
    # box or a convex polygon of the declared vertex count inside the size.
    for o in obstacles:
        poly = shapely.geometry.Polygon(o.footprint)
        assert poly.is_valid and poly.convex_hull.area == pytest.approx(poly.area)
        assert poly.exterior.is_ccw
        n = len(o.footprint)
        assert n == 4 or fam.polygon_vertices[0] <= n <= fam.polygon_vertices[1]
        extent = np.ptp(np.array(o.footprint), axis=0)
        assert np.all(extent <= fam.size[1] + 1e-12)
        np.testing.assert_allclose(poly.centroid.coords[0], [0.0, 0.0], atol=1e-12)
    for p, v in zip(params, x):
        assert p.lo <= v <= p.hi
    speed = np.linalg.norm(motion.velocity_at(t_c))
    if "speed" in named:
        assert speed == pytest.approx(named["speed"])
    if family == "stationary":
        assert speed == 0.0


def test_polygon_search_covers_every_vertex_count_and_the_generator_offset():
    """The polygon parameters give every vertex count of the range as a valid
    convex counter-clockwise polygon; the generator's `offset` moves the
    obstacle's whole motion sideways by a distance in range, the other draws
    unchanged (it is drawn last)."""
    from pfs_drake.campaign.falsify import polygon_footprint

    for n in range(3, 9):
        for gaps in ([0.0] * 8, [1.0] + [0.0] * 7, list(np.linspace(0, 1, 8))):
            v = np.array(polygon_footprint(n, 0.5, 0.3, 17.0, gaps))
            poly = shapely.geometry.Polygon(v)
            assert len(v) == n and poly.is_valid and poly.exterior.is_ccw
            assert poly.convex_hull.area == pytest.approx(poly.area)
    spec = copy.deepcopy(load_campaign(SHIPPED))
    fi = [f.family for f in spec.families].index("head_on")
    shifted = copy.deepcopy(spec)
    shifted.families[fi].offset = [0.2, 0.3]
    index = next(i for i, (f, k, _) in enumerate(scenario_list(spec)) if f == fi)
    for k in range(3):
        g0 = generate(spec, fi, k, index + k, "x")
        g1 = generate(shifted, fi, k, index + k, "x")
        assert g0.draws == g1.draws == 1
        (o0,), (o1,) = g0.scenario.obstacles, g1.scenario.obstacles
        assert o0.velocity == o1.velocity and o0.footprint == o1.footprint
        shift = np.subtract(o1.position, o0.position)
        assert 0.2 <= np.linalg.norm(shift) <= 0.3
        # head_on moves along the path's tangent at p_c: the shift is normal.
        assert abs(np.dot(shift, o0.velocity)) < 1e-9


def test_falsify_cli_reports_a_rerunnable_worst_case(small_spec, tmp_path, monkeypatch):
    spec_file = tmp_path / "small.yaml"
    spec_file.write_text(yaml_dump_typed(small_spec, schema=CampaignSpec))
    out = tmp_path / "falsify"
    # Every simulated diagram is released (pydrake keeps it alive), and the
    # worst run's log is still read afterwards.
    from pfs_drake.campaign import memory

    released = []
    release = memory.release_systems
    monkeypatch.setattr(
        memory, "release_systems", lambda d: released.append(release(d))
    )
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(
            [
                "falsify",
                str(spec_file),
                "--controller",
                "nominal",
                "--budget",
                "4",
                "--out",
                str(out),
            ]
        )
    assert code == 0, printed.getvalue()
    summary = json.loads((out / "falsify.json").read_text())
    assert summary["evaluations"] <= 4 and summary["budget"] == 4
    assert len(released) == summary["evaluations"] and min(released) > 0
    # The search is reproducible from its own record.
    assert summary["command"]["budget"] == 4 and "seed" in summary["command"]
    assert summary["command"]["controller"] == "nominal"
    assert summary["robustness_method"] == "rtamt"
    # The nominal controller rides into a crossing built to meet it.
    assert summary["collided"] and summary["robustness_m"] < 0
    assert summary["avoidable"] in (True, False)
    # The worst case's s-t graph, drawn from the worst run's log.
    assert (out / "figures" / "st_graph.png").stat().st_size > 10_000
    assert "figures/st_graph.png" in printed.getvalue()
    history = list(csv.DictReader(open(out / "history.csv")))
    assert min(float(r["robustness"]) for r in history) == summary["robustness_m"]
    # worst.yaml (which names the controller) reruns with `pfs-drake
    # simulate` alone to the same robustness.
    # Only its log.csv is read: its figures (tested by tests/test_diagram.py)
    # are closed undrawn, rendering them is most of the command's time.
    from pfs_drake.app import plots

    monkeypatch.setattr(plots, "save", lambda fig, *_: plots.plt.close(fig))
    rerun = tmp_path / "rerun"
    with contextlib.redirect_stdout(io.StringIO()):
        assert (
            main(
                [
                    "simulate",
                    str(out / "worst.yaml"),
                    "--out",
                    str(rerun),
                ]
            )
            == 0
        )
    rows = list(csv.DictReader(open(rerun / "log.csv")))
    d = np.array([float(r["d"]) for r in rows])
    d0 = small_spec.base.controller.safety_distance
    assert robustness_closed_form(None, d, d0) == pytest.approx(
        summary["robustness_m"], abs=1e-12
    )


@pytest.mark.parametrize(
    "flags, field",
    [
        (["--controller", "magic", "--budget", "3"], "--controller"),
        (["--controller", "pfs", "--budget", "0"], "--budget"),
        (["--controller", "pfs", "--budget", "3", "--family", "zig"], "--family"),
        (["--controller", "pfs", "--budget", "100000000000"], "--budget"),
        (["--controller", "pfs", "--budget", "3", "--seed", "-1"], "--seed"),
        (["--controller", "pfs", "--budget", "3", "--seed", "4294967296"], "--seed"),
    ],
)
def test_falsify_bad_options_exit_2_before_work(small_spec, tmp_path, flags, field):
    spec_file = tmp_path / "small.yaml"
    spec_file.write_text(yaml_dump_typed(small_spec, schema=CampaignSpec))
    out = tmp_path / "never"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["falsify", str(spec_file), *flags, "--out", str(out)])
    assert code == 2 and field in err.getvalue()
    assert not out.exists()
