"""Seeing a run: the Meshcat replay (opened in headless Chromium), the live
visualizer system, the s-t graph's occupancy (against shapely) and the GIF.

The browser test opens the case study's replay.html (one `pfs-drake simulate
--replay`, shared); the visualizer test runs the case study cut at 4 s (the
alarm fires at 3.28 s) twice; the s-t tests use the stored case-study logs of
tests/reference/ (which test_reference_outputs.py proves the current code
reproduces).
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import logging
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from shapely.affinity import rotate, translate
from shapely.geometry import Polygon

from pfs_drake.app import replay
from pfs_drake.app.cli import main
from pfs_drake.app.st_graph import curve_distance, st_graph_data
from pfs_drake.scenario import build_obstacle_polygon, build_path, build_robot
from pfs_drake.sim.meshcat_view import (
    MODE_COLOURS,
    frames_from_log,
    publish_period,
    start_meshcat,
)
from pfs_drake.sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
CASE_STUDY = ROOT / "diagrams" / "scenarios" / "kyriakopoulos1993.yaml"
REFERENCE = Path(__file__).resolve().parent / "reference"
SHORT_T = 4.0  # [s] the cut case study: tracking until 3.28 s, then alarming
SCREENSHOTS = ROOT / "out" / "browser_test"  # kept after the run (CI artefact)


def _read_log(name: str):
    text = gzip.decompress((REFERENCE / name).read_bytes()).decode()
    header = text.split("\n", 1)[0].strip().split(",")
    return header, np.loadtxt(text.splitlines()[1:], delimiter=",")


@pytest.fixture(scope="module")
def short_case(case_study):
    scenario, offline = case_study
    sim = dataclasses.replace(scenario.simulator, time_limit=SHORT_T)
    return dataclasses.replace(scenario, simulator=sim), offline


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """`pfs-drake simulate --replay` of the case study (via the CLI)."""
    out = tmp_path_factory.mktemp("replay") / "run"
    code = main(["simulate", str(CASE_STUDY), "--out", str(out), "--replay"])
    assert code == 0
    return out, CASE_STUDY


def test_visualizer_in_the_diagram_leaves_the_log_identical(short_case):
    """The live view's LeafSystem publishes on controller ticks only: the log
    is bit-identical to the diagram without it, and its frames (the live
    view's) are those replayed from the log (one painter for both)."""
    scenario, offline = short_case
    period = publish_period(25.0, scenario.controller.period)
    assert period == pytest.approx(0.04, abs=1e-15)
    plain = simulate(scenario, offline=offline)
    meshcat = start_meshcat()
    live = simulate(scenario, offline=offline, meshcat=meshcat, meshcat_period=period)
    np.testing.assert_array_equal(live.log, plain.log)
    geometry = replay.scene_geometry(scenario)
    frames = frames_from_log(plain.columns, plain.log, geometry, 1.0 / period)
    published = live.handles.visualizer.frames
    # The last publish can fall after the log's last row (the final tick has
    # no controller update, so the log drops it).
    assert len(published) >= len(frames)
    for a, b in zip(frames, published):
        assert a.t == pytest.approx(b.t, abs=1e-12)
        # Same poses to rounding (the log stores centroid = origin here).
        np.testing.assert_allclose(a.robot_pose, b.robot_pose, atol=1e-12)
        np.testing.assert_allclose(a.obstacle_poses, b.obstacle_poses, atol=1e-12)
        np.testing.assert_allclose(a.estimates[:, :4], b.estimates[:, :4], atol=1e-12)
    # Modes: the visualizer reads the controller's held output, which Drake
    # publishes before the tick's update: the mode of the previous tick (the
    # log re-aligns it to its tick). At 3.28 s, a frame time and the alarm's
    # onset, the live view still shows tracking; the replay shows alarming.
    t_log = plain.column("t")
    mode_log = plain.column("mode")
    for b in published[1 : len(frames)]:
        k = int(np.argmin(np.abs(t_log - (b.t - scenario.controller.period))))
        assert b.mode == mode_log[k], b.t
    assert {f.mode for f in frames} == {0, 1}
    # The live Meshcat holds the recording: one command per object, and the
    # animation (base64 msgpack in the page).
    html = replay.static_html(meshcat, "live")
    assert html.count("data:application/octet-binary;base64,") > 10


def test_a_recorded_replay_announces_no_server(case_study, tmp_path, caplog):
    """`--replay` (and `pfs-drake replay`) write a file: Drake's "Meshcat
    listening for connections at http://localhost:..." line is not logged
    for it (nothing is served to anyone), while a live Meshcat still says
    where it listens (the control that shows the capture sees the line)."""
    scenario, _ = case_study
    columns, log = _read_log("k93_pfs_log.csv.gz")
    with caplog.at_level(logging.INFO, logger="drake"):
        replay.write_replay(str(tmp_path / "replay.html"), scenario, columns, log[:40])
        recorded = caplog.text
        start_meshcat()
    assert (tmp_path / "replay.html").stat().st_size > 0
    assert "listening" not in recorded, recorded
    assert "Meshcat listening for connections" in caplog.text


def test_swept_polygon_is_the_hull_of_the_sweep():
    """The drawn swept region: the convex hull of the footprint and its
    translate (shapely's hull of the union as the oracle)."""
    from shapely.ops import unary_union

    from pfs_drake.model.geometry import ConvexPolygon
    from pfs_drake.sim.meshcat_view import swept_polygon

    box = ConvexPolygon.from_box(0.52, 0.30).posed(0.7, [1.0, 2.0])
    for v, horizon in (([0.3, -0.2], 4.0), ([0.0, 1.0], 2.5), ([1e-12, 0.0], 4.0)):
        dut = swept_polygon(box, v, horizon)
        a = Polygon(box.vertices)
        b = translate(a, horizon * v[0], horizon * v[1])
        oracle = unary_union([a, b]).convex_hull
        # Areas ~1 m^2: rounding ~1e-15 m^2; a sweep under 1e-9 m is drawn
        # as the footprint itself, off by at most shift x diameter (2.4e-12
        # m^2 for the third case).
        assert dut.area == pytest.approx(oracle.area, abs=1e-11)
        assert Polygon(dut.vertices).symmetric_difference(oracle).area < 1e-11


def test_simulate_replay_writes_html_and_st_graph(run_dir):
    out, _ = run_dir
    html = (out / "replay.html").read_text()
    # Self-contained: meshcat's script inlined, no network reference.
    assert "MeshCat.Viewer" in html and 'src="http' not in html
    assert replay.READY_ATTRIBUTE in html
    # The legend names the pfs controller's modes (and no other's).
    assert "robot: tracking" in html and "robot: alarming" in html
    assert "robot: planner" not in html
    assert (out / "figures" / "st_graph.png").stat().st_size > 10_000
    assert (out / "figures" / "st_graph.svg").exists()


def test_simulate_meshcat_serves_live_and_saves_its_recording(tmp_path, capsys):
    # 0.5 s of the case study: the glue of the CLI, not the physics (the
    # time-optimal plan: a nominal final time after the time limit is an
    # error).
    doc = yaml.safe_load(CASE_STUDY.read_text())
    doc["simulator"]["time_limit"] = 0.5
    doc["plan"]["nominal_final_time"] = None
    scenario_file = tmp_path / "k93_half_second.yaml"
    scenario_file.write_text(yaml.safe_dump(doc))
    out = tmp_path / "live"
    args = ["simulate", str(scenario_file), "--out", str(out), "--meshcat"]
    assert main(args + ["--replay", "--realtime-rate", "0"]) == 0
    printed = capsys.readouterr().out
    assert "Meshcat live at http://localhost:" in printed
    assert "published every 0.04 s" in printed
    html = (out / "replay.html").read_text()
    assert "MeshCat.Viewer" in html and replay.READY_ATTRIBUTE in html


def test_replay_command_needs_scenario_yaml(run_dir, tmp_path, capsys):
    source, scenario_file = run_dir
    out = tmp_path / "run"  # a copy: the shared folder stays as simulate wrote it
    shutil.copytree(source, out)
    target = out / "scenario.yaml"
    saved = target.read_bytes() if target.exists() else scenario_file.read_bytes()
    target.unlink(missing_ok=True)
    (out / "replay.html").unlink()
    assert main(["replay", str(out)]) == 2
    err = capsys.readouterr().err
    assert "scenario.yaml" in err and "not found" in err
    assert not (out / "replay.html").exists()
    target.write_bytes(saved)
    # The controller (its mode names) comes from summary.json.
    summary = json.loads((out / "summary.json").read_text())
    summary["controller"] = "cbf_filter"
    (out / "summary.json").write_text(json.dumps(summary))
    assert main(["replay", str(out), "--rate", "10"]) == 0
    html = (out / "replay.html").read_text()
    assert len(html) > 1_000_000 and "robot: filtering" in html
    assert main(["replay", str(out), "--rate", "0"]) == 2
    assert "--rate" in capsys.readouterr().err


# ----------------------------------------------------------------------------
# The browser test.


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


def _browser(args: list[str], url: str) -> subprocess.CompletedProcess:
    exe = _chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("CI: chromium is not installed (.ci/run installs it)")
        pytest.skip(
            "headless Chromium not installed (Debian package 'chromium'; "
            ".ci/run installs it in CI)"
        )
    flags = [
        "--headless",
        "--no-sandbox",  # CI runs as root
        "--disable-gpu",
        # WebGL on the CPU: SwiftShader through ANGLE (no GPU on CI machines).
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--hide-scrollbars",
        "--no-first-run",
        # Virtual time: the page's fetches, WebGL frames and our seek all
        # run before the capture, whatever the machine's load.
        "--virtual-time-budget=5000",
    ]
    return subprocess.run(
        [exe, *flags, *args, url], capture_output=True, text=True, timeout=120
    )


# Window of the same aspect as the scene's bounds, so that the orthographic
# top view maps world (x, y) to pixels by one scale (Set2dRenderMode).
WIDTH = 1100


def _window(bounds) -> tuple[int, int]:
    xmin, xmax, ymin, ymax = bounds
    return WIDTH, int(round(WIDTH * (ymax - ymin) / (xmax - xmin)))


def _pixel(bounds, size, x, y) -> tuple[int, int]:
    xmin, xmax, ymin, ymax = bounds
    w, h = size
    return (
        int(round((x - xmin) / (xmax - xmin) * w)),
        int(round((ymax - y) / (ymax - ymin) * h)),
    )


def _near_colour(image: np.ndarray, px, py, rgb, radius=6, tol=40) -> float:
    """Fraction of the (2 radius + 1)^2 pixels around (px, py) within `tol`
    (per channel, 0-255) of `rgb` (0-1)."""
    patch = image[py - radius : py + radius + 1, px - radius : px + radius + 1, :3]
    target = np.array(rgb) * 255.0
    close = np.all(np.abs(patch.astype(float) - target) <= tol, axis=-1)
    return float(close.mean())


def test_replay_in_headless_chromium(run_dir, tmp_path):
    """Open replay.html at a slider time (`#t=3.6`), wait for the recording to
    load and seek, screenshot (one browser launch): the canvas is not blank,
    the robot's alarming colour is where the log puts the robot at 3.6 s
    (and not its tracking colour), nothing robot-coloured is left where it
    was at 2.0 s, and the obstacle's colour is where the log puts it."""
    from pfs_drake.scenario import load_scenario
    from pfs_drake.sim.meshcat_view import OBSTACLE_COLOUR

    out, scenario_file = run_dir
    scenario = load_scenario(str(scenario_file))
    columns, rows = replay.read_log(str(out / "log.csv"))
    col = {name: rows[:, i] for i, name in enumerate(columns)}
    geometry = replay.scene_geometry(
        scenario, extent=replay._obstacle_extent(columns, rows)
    )
    bounds = geometry.bounds()
    size = _window(bounds)
    t_view = 3.6
    shot = tmp_path / f"replay_t{t_view:.2f}.png"
    res = _browser(
        [f"--window-size={size[0]},{size[1]}", "--dump-dom", f"--screenshot={shot}"],
        f"file://{out / 'replay.html'}#t={t_view}",
    )
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    # Waiting for the scene: the page marks itself once the recording is
    # loaded and paused at the requested time (the DOM is dumped after it).
    assert f'{replay.READY_ATTRIBUTE}="{t_view:g}"' in res.stdout
    for folder in (out, SCREENSHOTS):
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, folder / shot.name)
    image = np.asarray(Image.open(shot).convert("RGB"))
    assert image.shape[:2] == (size[1], size[0])
    # Not blank: a white page with one line has a grey-level variance of
    # ~30; the drawn scene (path, bodies, legend) has > 300.
    assert image.mean(axis=-1).var() > 150.0

    def at(t):
        k = int(np.searchsorted(col["t"], t + 1e-9) - 1)
        return k, _pixel(bounds, size, col["x"][k], col["y"][k])

    k, (px, py) = at(t_view)
    assert int(col["mode"][k]) == 1  # alarming from 3.28 s
    # The robot (0.52 m x 0.30 m, ~40 x 23 px here) in the alarming colour
    # at the logged pose (within 6 px); not in the tracking colour.
    assert _near_colour(image, px, py, MODE_COLOURS["alarming"]) > 0.5
    assert _near_colour(image, px, py, MODE_COLOURS["tracking"]) < 0.05
    # Seeking moved it: at its pose of 2.0 s (1.2 m back) no robot colour.
    _, (qx, qy) = at(2.0)
    for mode in ("tracking", "alarming"):
        assert _near_colour(image, qx, qy, MODE_COLOURS[mode]) < 0.05
    ox, oy = _pixel(bounds, size, col["obs0_x"][k], col["obs0_y"][k])
    assert _near_colour(image, ox, oy, OBSTACLE_COLOUR, radius=4) > 0.4


# ----------------------------------------------------------------------------
# The s-t graph's data against shapely, on the stored case-study logs.


@pytest.fixture(scope="module")
def geometry_k93(case_study):
    scenario = case_study[0]
    return (
        scenario,
        build_path(scenario.path),
        build_robot(scenario.robot).footprint_polygon,
        build_obstacle_polygon(scenario.obstacles[0]),
    )


def _shapely(polygon, x, y, yaw) -> Polygon:
    return translate(
        rotate(Polygon(polygon.vertices), yaw, origin=(0, 0), use_radians=True), x, y
    )


def test_st_occupancy_matches_shapely_and_the_nominal_collision(geometry_k93):
    scenario, path, robot, obstacle = geometry_k93
    columns, rows = _read_log("k93_nominal_log.csv.gz")
    data = st_graph_data(columns, rows, path, robot, [obstacle], 4.0)
    d = data.true_distance[0]
    occupied = d < 0
    assert occupied.any()
    # Every occupied cell, and as many free cells near the region, against
    # shapely's intersection of the posed footprints (area > 0: overlapping).
    rng = np.random.default_rng(7)
    t_in, s_in = np.nonzero(occupied)
    near = np.argwhere(~occupied & (d < 0.2))
    pick = rng.choice(len(near), size=min(len(near), len(t_in)), replace=False)
    cells = list(zip(t_in, s_in)) + [tuple(c) for c in near[pick]]
    x, y, theta = path.pose_2d(data.s)
    for kt, ks in cells:
        ox, oy, yaw = data.true_poses[0][kt]
        a = _shapely(robot, x[ks], y[ks], theta[ks])
        b = _shapely(obstacle, ox, oy, yaw)
        assert (a.intersection(b).area > 1e-12) == bool(occupied[kt, ks])
        if not occupied[kt, ks]:
            # Separated: the grid holds the distance itself (shapely's, to
            # rounding of ~1e-15 m on ~10 m coordinates).
            assert d[kt, ks] == pytest.approx(a.distance(b), abs=1e-9)
    # The obstacle's true poses on the grid are the scenario's motion.
    from pfs_drake.scenario import build_obstacle_motion

    truth = build_obstacle_motion(scenario.obstacles[0]).pose_at(data.t)
    np.testing.assert_allclose(data.true_poses[0], truth, atol=1e-9)
    # The nominal plan s_n(t) enters the true occupancy exactly when the
    # nominal run first collides (d < 0 in its log): 5.60 s. Along the
    # curve (t_k, s_n(t_k)) at the log's ticks, the signed distance turns
    # negative at the first collision tick; on the figure's grid the same
    # crossing shows within one cell (0.02 s).
    col = {name: rows[:, i] for i, name in enumerate(columns)}
    first = float(col["t"][np.argmax(col["d"] < 0)])
    assert first == pytest.approx(5.60, abs=1e-9)
    # The true poses at the log's ticks (its columns are footprint centroids,
    # here the body origins: the obstacle's footprint is centred).
    assert np.allclose(obstacle.centroid, 0.0)
    poses = np.column_stack([col["obs0_x"], col["obs0_y"], col["obs0_yaw"]])
    along_plan = curve_distance(path, robot, obstacle, poses, col["s_n"])
    along_run = curve_distance(path, robot, obstacle, poses, col["s"])
    np.testing.assert_allclose(along_run, col["d"], atol=1e-9)
    assert float(col["t"][np.argmax(along_plan < 0)]) == pytest.approx(first, abs=1e-9)
    s_n_grid = np.interp(data.t, col["t"], col["s_n"])
    k_grid = np.argmax([np.interp(s, data.s, d[k]) < 0 for k, s in enumerate(s_n_grid)])
    assert abs(data.t[k_grid] - first) <= 0.02 + 1e-9


def test_st_graph_pfs_run_passes_in_front(geometry_k93):
    """Under PFS the simulated s(t) never enters the true occupancy and passes
    above it (in front of the obstacle); one alarm interval, 3.28-5.28 s, and
    the occupancy predicted at its onset."""
    scenario, path, robot, obstacle = geometry_k93
    columns, rows = _read_log("k93_pfs_log.csv.gz")
    data = st_graph_data(columns, rows, path, robot, [obstacle], 4.0)
    assert [(round(a, 2), round(b, 2)) for a, b in data.alarm_intervals] == [
        (3.28, 5.28)
    ]
    assert len(data.predicted) == 1 and data.predicted[0].t_onset == pytest.approx(3.28)
    d = data.true_distance[0]
    s_run = np.interp(data.t, data.run_t, data.run_s)
    inside = [np.interp(s, data.s, d[k]) < 0 for k, s in enumerate(s_run)]
    assert not any(inside)
    t_occ, s_occ = np.nonzero(d < 0)
    k = int(np.median(t_occ))
    assert s_run[k] > data.s[s_occ[t_occ == k]].max()  # in front


def test_animation_gif(run_dir, tmp_path):
    from pfs_drake.app.animation import GIF_FPS, write_fig7_gif
    from pfs_drake.scenario import load_scenario

    out, scenario_file = run_dir
    scenario = load_scenario(str(scenario_file))
    columns, rows = replay.read_log(str(out / "log.csv"))
    cut = rows[rows[:, 0] <= 0.5]
    gif = tmp_path / "fig7.gif"
    n = write_fig7_gif(str(gif), scenario, columns, cut, "test")
    im = Image.open(gif)
    assert im.n_frames == n == 6  # 0.0, 0.1, ..., 0.5 s at 10 frames/s
    assert im.info["duration"] == pytest.approx(1000.0 / GIF_FPS)
