"""`replay.html`: a run recorded with Drake's Meshcat into one offline HTML file.

`write_replay(filename, scenario, columns, log)` draws the run's frames
(`pfs_drake.sim.meshcat_view.frames_from_log`) into a local `Meshcat`,
records them as its animation, and saves `Meshcat.StaticHtml()` (three.js,
meshcat and the recording inlined: no network, no server). On top of Drake's
page the file gets a clock, a legend and one URL option: `replay.html#t=5.2`
opens the recording paused at t = 5.2 s (the browser test uses it; in the
page, the time is on the "Animations" slider of "Open Controls").
"""

from __future__ import annotations

import csv
import json
import os

import numpy as np

from pfs_drake.sim.meshcat_view import (
    DEFAULT_MODES,
    DEFAULT_RATE,
    ESTIMATE_COLOUR,
    MODE_COLOURS,
    OBSTACLE_COLOUR,
    SEGMENT_COLOUR,
    SceneGeometry,
    frames_from_log,
    mode_names,
    record_frames,
    start_meshcat,
)

REPLAY_RATE = DEFAULT_RATE  # frames per second of replay.html [Hz]

# Marks the page as loaded and seeked, for scripts (the browser test).
READY_ATTRIBUTE = "data-pfs-ready"


def scene_geometry(scenario, extent=None, controller=None) -> SceneGeometry:
    """The `SceneGeometry` of a scenario (path, footprints, alarm horizons,
    and with `plant.model: multibody` the robot's 3-D body) and a controller
    (its mode names); `extent` (k, 2) adds points [m] the view must show."""
    from pfs_drake.build import build_geometry, build_robot
    from pfs_drake.sim.meshcat_body import body_geometry

    geometry = build_geometry(scenario)
    multibody = scenario.plant is not None and scenario.plant.model == "multibody"
    return SceneGeometry(
        path=geometry.path,
        robot_footprint=geometry.robot_footprint,
        obstacle_footprints=geometry.obstacle_footprints,
        lambda_alarm=scenario.controller.lambda_alarm,
        mu_alarm=scenario.controller.mu_alarm,
        extent=extent,
        modes=mode_names(controller),
        # A multibody run: its 3-D body from the logged wheel joints.
        body=body_geometry(build_robot(scenario.robot)) if multibody else None,
    )


def _obstacle_extent(columns, log) -> np.ndarray:
    """The obstacles' logged true centres (k, 2) [m]."""
    col = {name: i for i, name in enumerate(columns)}
    points = []
    j = 0
    while f"obs{j}_x" in col:
        points.append(log[:, [col[f"obs{j}_x"], col[f"obs{j}_y"]]])
        j += 1
    if not points:
        return np.zeros((0, 2))
    points = np.vstack(points)
    return points[np.isfinite(points).all(axis=1)]  # not while absent (empty)


def _css(rgb) -> str:
    return "rgb({}, {}, {})".format(*(int(round(255 * c)) for c in rgb))


def _overlay(title: str, modes) -> str:
    """HTML+JS added to Drake's page: clock, legend, `#t=` seeking."""
    items = [(MODE_COLOURS[name], f"robot: {name}") for name in modes]
    items += [
        (OBSTACLE_COLOUR, "obstacle (true pose)"),
        (ESTIMATE_COLOUR, "obstacle (estimate, wire frame)"),
        (SEGMENT_COLOUR, "closest points robot-obstacle"),
        ((1.0, 0.78, 0.75), "swept regions while the alarm is on"),
    ]
    legend = "".join(
        f'<div><span style="display:inline-block;width:12px;height:12px;'
        f'background:{_css(c)};margin-right:6px"></span>{label}</div>'
        for c, label in items
    )
    return f"""
<div id="pfs-overlay" style="position:fixed;right:8px;bottom:8px;z-index:10;
  font:13px sans-serif;background:rgba(255,255,255,0.85);padding:4px 8px;
  border-radius:4px;pointer-events:none">
  <div style="font-weight:bold">{title}</div>
  <div id="pfs-clock" style="font:16px monospace">t = 0.00 s</div>
  {legend}
  <div style="color:#555">time: Open Controls &gt; Animations &gt; default</div>
</div>
<script>
// Clock, and `#t=SECONDS` in the URL: pause the recording at that time.
(function () {{
  const hash = new URLSearchParams(window.location.hash.slice(1));
  const target = hash.has("t") ? parseFloat(hash.get("t")) : null;
  const clock = document.getElementById("pfs-clock");
  let done = false;
  function tick() {{
    const a = viewer.animator;
    if (!done && a.actions.length > 0) {{
      if (target !== null && isFinite(target)) {{
        a.pause();
        a.seek(target);
        a.display_progress(Math.min(Math.max(target, 0), a.duration));
      }}
      done = true;
      document.body.setAttribute("{READY_ATTRIBUTE}", String(a.time));
    }}
    clock.textContent = "t = " + a.time.toFixed(2) + " s";
    requestAnimationFrame(tick);
  }}
  requestAnimationFrame(tick);
}})();
</script>
"""


def static_html(meshcat, title: str, modes=DEFAULT_MODES) -> str:
    """`meshcat.StaticHtml()` with the overlay (legend of the robot's `modes`)
    and the page title `title`."""
    html = meshcat.StaticHtml()
    html = html.replace("<title>Drake MeshCat</title>", f"<title>{title}</title>", 1)
    # Drake's page shows "No connection to server" only when one is expected.
    head, sep, tail = html.rpartition("</body>")
    if not sep:
        raise RuntimeError("Meshcat.StaticHtml() returned no </body>")
    return head + _overlay(title, modes) + sep + tail


def write_replay(
    filename: str,
    scenario,
    columns,
    log,
    rate: float = REPLAY_RATE,
    title=None,
    controller=None,
) -> int:
    """Record the run (`log.csv` columns and rows) of `controller` at `rate`
    [frames/s] and write `filename`; returns the number of frames."""
    geometry = scene_geometry(
        scenario, extent=_obstacle_extent(columns, log), controller=controller
    )
    frames = frames_from_log(list(columns), np.asarray(log), geometry, rate)
    # Meshcat always serves; nothing connects to this one, the file is kept.
    meshcat = start_meshcat(quiet=True)
    record_frames(meshcat, geometry, frames, rate)
    html = static_html(
        meshcat, title or f"pfs-drake replay: {scenario.name}", geometry.modes
    )
    with open(filename, "w", encoding="utf-8") as f:
        f.write(html)
    return len(frames)


def read_log(filename: str) -> tuple[list[str], np.ndarray]:
    """(columns, rows) of a `log.csv`."""
    with open(filename, encoding="utf-8", newline="") as f:
        reader = csv.reader(f)
        columns = next(reader)
        # An empty cell is a value that does not exist (the distance to an
        # absent obstacle): NaN.
        rows = [[float(v) if v else np.nan for v in row] for row in reader]
    if not rows:
        raise ValueError(f"{filename}: no rows")
    return columns, np.array(rows)


def run_controller(run_dir: str) -> str | None:
    """The controller of a run folder (its summary.json), None if unknown."""
    try:
        with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as f:
            return json.load(f).get("controller")
    except (OSError, ValueError, AttributeError):
        return None


def load_run(run_dir: str):
    """(scenario, columns, rows) of a `pfs-drake simulate` output folder.

    Raises FileNotFoundError naming a missing `log.csv` or `scenario.yaml`,
    and ScenarioError for a bad `scenario.yaml`.
    """
    from pfs_drake.scenario import load_scenario

    for name in ("log.csv", "scenario.yaml"):
        p = os.path.join(run_dir, name)
        if not os.path.isfile(p):
            raise FileNotFoundError(
                f"{p}: not found (pfs-drake replay needs the log.csv and "
                "scenario.yaml that pfs-drake simulate writes)"
            )
    scenario = load_scenario(os.path.join(run_dir, "scenario.yaml"))
    columns, rows = read_log(os.path.join(run_dir, "log.csv"))
    missing = [
        c for c in ("t", "s", "v", "mode", "x", "y", "heading") if c not in columns
    ]
    if missing:
        raise ValueError(f"{run_dir}/log.csv: missing columns {missing}")
    return scenario, columns, rows
