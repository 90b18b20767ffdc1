"""A run in Drake's Meshcat: live during a simulation, or recorded into one
self-contained HTML file (`replay.html`) that plays it offline.

One painter, `MeshcatPainter`, draws a `SceneFrame` (everything visible at
one instant); frames come either from the diagram, through the
`PfsMeshcatVisualizer` LeafSystem (a `MeshcatVisualizer`-style system that
publishes at a stated rate), or from a run's `log.csv` (`frames_from_log`).
Live and recorded views therefore share the drawing code.

What is drawn (top view, Drake's z-up world; lengths in metres):

* the path r(s) as a thin ribbon (a line: WebGL ignores line widths);
* the robot's footprint at its true pose as a thin prism, coloured by the
  controller's mode (`MODE_COLOURS`: tracking blue, alarming red, planner
  green; `mode_names` says what each controller's mode values are);
* each obstacle's footprint at its true pose as a thin prism, and at the
  pose the controller saw (the estimator's) as a wire frame;
* while obstacle j's alarm F_a is on: the swept regions of the prediction
  (docs/equations.md (41)-(42)): the robot's footprint swept along its world velocity
  v t(s) over [0, lambda_alarm], the estimated obstacle's swept along its
  estimated velocity over [0, mu_alarm] (the paper sweeps whole lines; the
  horizons bound the part the alarm can fire on, (48)-(49));
* the closest-point segment between the robot and each obstacle (true
  poses, the witness points of `polygon_distance`).

Meshcat animations cannot add objects while recording, so a swept region
(whose shape changes every frame) is drawn as one object per frame, shown
only during that frame; the closest-point segment is a unit box moved,
turned and scaled along its length by the recorded transform and `scale`
property.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Meshcat, MeshcatParams, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem

from pfs_drake.model.geometry import ConvexPolygon, _convex_hull
from pfs_drake.model.path import Path
from pfs_drake.prediction.classifier import STATUS_SIZE
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.sim.meshcat_body import BodyPainter, wheel_roll_angles

# Frames per second of the views [Hz]: smooth playback (the log has 100).
DEFAULT_RATE = 25.0


def publish_period(rate: float, control_period: float) -> float:
    """The visualizer's publish period [s] for a requested `rate` [Hz]: the
    nearest whole multiple (>= 1) of the controller's period [s]. Its events
    then fall on controller ticks and add no integrator step boundaries, so
    the simulated trajectory and log are those of the diagram without it
    (tests/test_replay.py); any other period moves them by ~1e-10 m."""
    if not (rate > 0 and np.isfinite(rate)):
        raise ValueError(f"rate must be positive and finite, got {rate}")
    k = max(1, int(round(1.0 / (rate * control_period))))
    return k * control_period


# Colours of the robot by the name of the controller's mode.
MODE_COLOURS = {
    "tracking": (0.10, 0.35, 0.95),  # blue
    "alarming": (0.95, 0.15, 0.10),  # red
    "planner": (0.10, 0.75, 0.25),  # green
    "filtering": (0.95, 0.60, 0.05),  # orange
    "fallback": (0.35, 0.35, 0.35),  # grey
}
# What the `mode` output (log column) means, per registered controller
# (sim/diagram.py CONTROLLERS; control/baselines.py, control/st_controller.py):
# index = mode value. Any other controller: `DEFAULT_MODES`.
DEFAULT_MODES = ("tracking", "alarming")
CONTROLLER_MODES = {
    "cbf_filter": ("tracking", "filtering", "fallback"),
    "st_planner": ("tracking", "planner"),
}


def mode_names(controller: str | None) -> tuple:
    """The mode names of `controller`'s `mode` values 0, 1, ... (see
    `CONTROLLER_MODES`)."""
    return CONTROLLER_MODES.get(controller, DEFAULT_MODES)


OBSTACLE_COLOUR = (0.55, 0.20, 0.70)  # true obstacle: purple
ESTIMATE_COLOUR = (0.15, 0.15, 0.15)  # estimated obstacle: dark wire frame
PATH_COLOUR = (0.2, 0.2, 0.2)
SEGMENT_COLOUR = (0.0, 0.6, 0.6)  # closest-point segment: teal

# Heights [m] of the thin prisms and ribbons, stacked so that nothing
# z-fights in the top view: path < swept regions < footprints < segment.
_Z_PATH, _Z_SWEPT, _Z_BODY, _Z_SEGMENT = 0.0, 0.002, 0.004, 0.02
_THICKNESS = 0.01  # footprint prisms [m]
_PATH_WIDTH = 0.03  # path ribbon [m]
_SEGMENT_WIDTH = 0.025  # closest-point segment [m]


@dataclass(frozen=True)
class SceneGeometry:
    """What does not change during a run.

    Attributes:
        path: the path r(s).
        robot_footprint: the robot's footprint in its body frame [m].
        obstacle_footprints: each obstacle's footprint in its own frame [m].
        lambda_alarm, mu_alarm: the alarm horizons [s] (the swept lengths).
        extent: (k, 2) more points [m] the top view must show (e.g. the
            obstacles' true positions over the run), besides the path.
        modes: the names of the controller's mode values 0, 1, ...
            (`mode_names`).
        body: the multibody robot's 3-D body (`meshcat_body.BodyGeometry`),
            drawn in a 3-D view from the frames' wheel angles; None: the
            top view of the footprints only.
    """

    path: Path
    robot_footprint: ConvexPolygon
    obstacle_footprints: list
    lambda_alarm: float
    mu_alarm: float
    extent: np.ndarray | None = None
    modes: tuple = DEFAULT_MODES
    body: object = None

    def bounds(self, margin: float = 0.8) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) [m] of the path and `extent`, with `margin`
        [m] around them."""
        xy = self.path.position(np.linspace(0.0, self.path.length, 400))[:, :2]
        if self.extent is not None and len(self.extent):
            xy = np.vstack([xy, np.asarray(self.extent, dtype=float).reshape(-1, 2)])
        lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
        return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


@dataclass
class SceneFrame:
    """Everything drawn at one instant.

    Attributes:
        t: time [s].
        s, v: the robot's arc length [m] and speed [m/s].
        robot_pose: [x, y, theta] of the robot's body origin r(s) [m, rad].
        mode: controller mode (an index of `SceneGeometry.modes`).
        obstacle_poses: (n, 3) true [x, y, yaw] of each obstacle's origin.
        estimates: (n, 5) the controller's view [x, y, vx, vy, yaw] (m, m/s,
            rad); rows of NaN while an obstacle is not yet estimated.
        alarms: (n,) F_a per obstacle.
        wheel_steer, wheel_roll: (n_w,) the wheels' steering and roll
            angles [rad] (the 3-D body's; None without one).
    """

    t: float
    s: float
    v: float
    robot_pose: np.ndarray
    mode: int
    obstacle_poses: np.ndarray
    estimates: np.ndarray
    alarms: np.ndarray
    wheel_steer: np.ndarray | None = None
    wheel_roll: np.ndarray | None = None


def swept_polygon(polygon: ConvexPolygon, velocity, horizon: float) -> ConvexPolygon:
    """`polygon` swept along `velocity` [m/s] for `horizon` [s]: the convex hull
    of it and its translate by `horizon * velocity` ((41)-(42) limited to
    [0, horizon]); the polygon itself for a zero sweep."""
    shift = horizon * np.asarray(velocity, dtype=float)
    if not np.all(np.isfinite(shift)) or np.hypot(*shift) < 1e-9:
        return polygon
    points = np.vstack([polygon.vertices, polygon.vertices + shift])
    # The inner vertices are not the hull's: from_vertices rejects them.
    return ConvexPolygon.from_vertices(_convex_hull(points))


def _rgba(colour, alpha: float = 1.0) -> Rgba:
    return Rgba(*colour, alpha)


def _prism(polygon: ConvexPolygon, z0: float, height: float):
    """Vertices (3, 2n) and triangles (3, m) of `polygon` extruded in z."""
    v = polygon.vertices
    n = len(v)
    bottom = np.column_stack([v, np.full(n, z0)])
    top = np.column_stack([v, np.full(n, z0 + height)])
    vertices = np.vstack([bottom, top]).T
    faces = []
    for i in range(1, n - 1):  # fans: convex polygons
        faces.append([0, i + 1, i])
        faces.append([n, n + i, n + i + 1])
    for i in range(n):
        j = (i + 1) % n
        faces.append([i, j, n + j])
        faces.append([i, n + j, n + i])
    return np.ascontiguousarray(vertices), np.ascontiguousarray(
        np.array(faces, dtype=np.int32).T
    )


def _flat(polygon: ConvexPolygon, z: float):
    """Vertices (3, n) and triangles (3, n-2) of a flat convex polygon at z."""
    v = polygon.vertices
    vertices = np.column_stack([v, np.full(len(v), z)]).T
    faces = np.array([[0, i, i + 1] for i in range(1, len(v) - 1)], dtype=np.int32).T
    return np.ascontiguousarray(vertices), np.ascontiguousarray(faces)


def _pose(x: float, y: float, yaw: float, z: float = 0.0) -> RigidTransform:
    return RigidTransform(RotationMatrix.MakeZRotation(float(yaw)), [x, y, z])


class MeshcatPainter:
    """Draws `SceneFrame`s of one run into a `Meshcat`.

    Call `setup()` once (it creates the static objects and the top-view
    camera), then `draw(frame, time_in_recording)` for each frame; pass the
    frame's time as `time_in_recording` while the Meshcat is recording
    (`Meshcat.StartRecording`), None for a live-only update.
    """

    def __init__(self, meshcat: Meshcat, geometry: SceneGeometry, prefix="/pfs"):
        self.meshcat, self.geometry, self.prefix = meshcat, geometry, prefix
        self._swept_shown: list[str] = []
        self._absent: set[int] = set()  # obstacles hidden (absent) now
        self._frame_index = 0
        n = len(geometry.obstacle_footprints)
        # Scene-tree names: one per obstacle, unique whatever the scenario's names.
        self._names = [f"obstacle_{j}" for j in range(n)]
        self._body = (
            None
            if geometry.body is None
            else BodyPainter(meshcat, geometry.body, prefix)
        )

    def setup(self) -> None:
        """Static objects, per-mode robot prisms, obstacles and the camera."""
        m, g, p = self.meshcat, self.geometry, self.prefix
        m.Delete(p)
        xmin, xmax, ymin, ymax = g.bounds()
        if self._body is not None:
            self._setup_3d(xmin, xmax, ymin, ymax)
        else:
            self._setup_top_view(xmin, xmax, ymin, ymax)
        self._setup_scene()

    def _setup_3d(self, xmin, xmax, ymin, ymax) -> None:
        """The 3-D body and a perspective camera looking down on the scene
        from its -y side (orbit with the mouse)."""
        self._body.setup()
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        span = max(xmax - xmin, ymax - ymin)
        self.meshcat.SetCameraPose([cx, cy - 0.9 * span, 0.7 * span], [cx, cy, 0.0])

    def _setup_top_view(self, xmin, xmax, ymin, ymax) -> None:
        # Top view: an orthographic camera above the path looking down (-z),
        # world x to the right and y up on the screen (Set2dRenderMode's
        # camera looks along its +y axis; turned by -90 deg about x it looks
        # along world -z, with its +z, the screen's up, along world +y).
        m = self.meshcat
        m.Set2dRenderMode(
            RigidTransform(RotationMatrix.MakeXRotation(-math.pi / 2), [0, 0, 10.0]),
            xmin,
            xmax,
            ymin,
            ymax,
        )
        # Flat colours: the 2-D mode's lights shade a top view unevenly.
        m.SetProperty("/Lights/AmbientLight/<object>", "intensity", 3.0)
        for light in ("SpotLight", "PointLightNegativeX", "PointLightPositiveX"):
            m.SetProperty(f"/Lights/{light}/<object>", "intensity", 0.0)
        m.SetProperty("/Lights/FillLight/<object>", "intensity", 0.0)

    def _setup_scene(self) -> None:
        m, g, p = self.meshcat, self.geometry, self.prefix
        s = np.linspace(0.0, g.path.length, 600)
        xy = g.path.position(s)[:, :2]
        tangent = np.gradient(xy, axis=0)
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        left = xy + 0.5 * _PATH_WIDTH * normal
        right = xy - 0.5 * _PATH_WIDTH * normal
        vertices = np.vstack([left, right])
        vertices = np.column_stack([vertices, np.full(len(vertices), _Z_PATH)]).T
        k, n = np.arange(len(s) - 1), len(s)
        faces = np.vstack(
            [
                np.column_stack([k, n + k, k + 1]),
                np.column_stack([k + 1, n + k, n + k + 1]),
            ]
        ).T.astype(np.int32)
        m.SetTriangleMesh(
            f"{p}/path",
            np.ascontiguousarray(vertices),
            np.ascontiguousarray(faces),
            _rgba(PATH_COLOUR),
        )
        verts, faces = _prism(g.robot_footprint, _Z_BODY, _THICKNESS)
        for k, name in enumerate(g.modes):
            m.SetTriangleMesh(
                f"{p}/robot/mode_{k}", verts, faces, _rgba(MODE_COLOURS[name])
            )
        for j, polygon in enumerate(g.obstacle_footprints):
            name = self._names[j]
            verts, faces = _prism(polygon, _Z_BODY, _THICKNESS)
            m.SetTriangleMesh(f"{p}/{name}/true", verts, faces, _rgba(OBSTACLE_COLOUR))
            verts, faces = _prism(polygon, _Z_BODY + _THICKNESS, 0.002)
            m.SetTriangleMesh(
                f"{p}/{name}_estimate",
                verts,
                faces,
                _rgba(ESTIMATE_COLOUR),
                wireframe=True,
                wireframe_line_width=2.0,
            )
            m.SetObject(
                f"{p}/{name}_closest",
                Box(1.0, _SEGMENT_WIDTH, 0.002),
                _rgba(SEGMENT_COLOUR),
            )

    def draw(self, frame: SceneFrame, time_in_recording: float | None = None) -> None:
        """Pose, colour and show/hide everything for `frame`."""
        m, g, p, t = self.meshcat, self.geometry, self.prefix, time_in_recording
        x, y, theta = (float(c) for c in frame.robot_pose)
        m.SetTransform(f"{p}/robot", _pose(x, y, theta), t)
        if self._body is not None and frame.wheel_steer is not None:
            self._body.draw((x, y, theta), frame.wheel_steer, frame.wheel_roll, t)
        mode = int(round(frame.mode)) if np.isfinite(frame.mode) else -1
        # A mode value the controller does not name shows no robot body.
        for k in range(len(g.modes)):
            m.SetProperty(f"{p}/robot/mode_{k}", "visible", mode == k, t)
        robot = g.robot_footprint.posed(theta, [x, y])
        q = g.path.point(frame.s)
        v_robot = frame.v * np.array([q.tx, q.ty])
        for name in self._swept_shown:
            m.SetProperty(name, "visible", False, t)
        self._swept_shown = []
        for j, polygon in enumerate(g.obstacle_footprints):
            name = self._names[j]
            est = frame.estimates[j]
            # An absent obstacle (a recorded one outside its lifetime) has no
            # pose: hidden, with its closest-point segment, until it is back.
            present = bool(np.all(np.isfinite(frame.obstacle_poses[j])))
            if present == (j in self._absent):
                for part in (name, f"{name}_closest"):
                    m.SetProperty(f"{p}/{part}", "visible", present, t)
                self._absent ^= {j}
            if present:
                ox, oy, yaw = (float(c) for c in frame.obstacle_poses[j])
                m.SetTransform(f"{p}/{name}", _pose(ox, oy, yaw), t)
            known = bool(np.all(np.isfinite(est)))
            m.SetProperty(f"{p}/{name}_estimate", "visible", known, t)
            if known:
                m.SetTransform(
                    f"{p}/{name}_estimate",
                    _pose(est[0], est[1], est[4]),
                    t,
                )
            if not present:
                continue
            self._draw_closest(
                f"{p}/{name}_closest", robot, polygon.posed(yaw, [ox, oy]), t
            )
            if known and frame.alarms[j] > 0.5:
                obstacle = polygon.posed(float(est[4]), est[0:2])
                self._draw_swept(j, robot, v_robot, obstacle, est[2:4], t)
        self._frame_index += 1

    def _draw_closest(self, path, robot, obstacle, t) -> None:
        res = polygon_distance(robot, obstacle)
        a, b = np.asarray(res.x_star), np.asarray(res.y_star)
        length = float(np.hypot(*(a - b)))
        # Overlapping bodies: the witness points span the penetration depth.
        mid = 0.5 * (a + b)
        yaw = math.atan2(a[1] - b[1], a[0] - b[0]) if length > 0 else 0.0
        self.meshcat.SetTransform(path, _pose(mid[0], mid[1], yaw, _Z_SEGMENT), t)
        self.meshcat.SetProperty(path, "scale", [max(length, 1e-4), 1.0, 1.0], t)

    def _draw_swept(self, j, robot, v_robot, obstacle, v_obstacle, t) -> None:
        m, g, p = self.meshcat, self.geometry, self.prefix
        k = self._frame_index
        name = self._names[j]
        for who, polygon, velocity, horizon, colour in (
            ("robot", robot, v_robot, g.lambda_alarm, MODE_COLOURS["alarming"]),
            ("obstacle", obstacle, v_obstacle, g.mu_alarm, OBSTACLE_COLOUR),
        ):
            swept = swept_polygon(polygon, velocity, horizon)
            path = f"{p}/swept/{name}/{who}/{k}"
            verts, faces = _flat(swept, _Z_SWEPT)
            m.SetTriangleMesh(path, verts, faces, _rgba(colour, 0.25))
            if t is not None:
                # Hidden before its frame (the recording starts with every
                # object visible), shown from its frame to the next one.
                m.SetProperty(path, "visible", False, 0.0)
            m.SetProperty(path, "visible", True, t)
            self._swept_shown.append(path)


def _origin_from_centre(cx, cy, yaw, centroid):
    """Body origin [m] of a footprint whose centroid (body frame) is at (cx, cy)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return cx - (c * centroid[0] - s * centroid[1]), cy - (
        s * centroid[0] + c * centroid[1]
    )


def frames_from_log(
    columns: list[str], log: np.ndarray, geometry: SceneGeometry, rate: float
) -> list[SceneFrame]:
    """Frames at times k / `rate` [Hz] from the rows of a `log.csv` (the row at
    or just before each time; the log's rows are control ticks).

    The log records the footprints' centres (`x, y`, `obs{j}_x, obs{j}_y`);
    the frames hold body origins. The log has no estimated yaw, so the
    estimated obstacle is drawn with its true yaw, and an estimate that is
    exactly zero (the estimator's state before its first measurement) is
    taken as not yet known.
    """
    if not rate > 0:
        raise ValueError(f"rate must be positive, got {rate}")
    col = {name: log[:, i] for i, name in enumerate(columns)}
    t = col["t"]
    # Frame times up to the last row (1e-9 s: the ticks' rounding).
    times = np.arange(0.0, t[-1] + 1e-9, 1.0 / rate)
    rows = np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)
    n = len(geometry.obstacle_footprints)
    frames = []
    rc = geometry.robot_footprint.centroid
    steer = roll = None
    if geometry.body is not None:
        wheels = range(geometry.body.num_wheels)
        steer = np.array([col[f"w{i}_steer"] for i in wheels])
        roll = wheel_roll_angles(t, np.array([col[f"w{i}_spin"] for i in wheels]))
    for time, i in zip(times, rows):
        heading = col["heading"][i]
        x, y = _origin_from_centre(col["x"][i], col["y"][i], heading, rc)
        poses = np.zeros((n, 3))
        estimates = np.full((n, 5), np.nan)
        alarms = np.zeros(n)
        for j, polygon in enumerate(geometry.obstacle_footprints):
            yaw = col[f"obs{j}_yaw"][i]
            ox, oy = _origin_from_centre(
                col[f"obs{j}_x"][i], col[f"obs{j}_y"][i], yaw, polygon.centroid
            )
            poses[j] = [ox, oy, yaw]
            # An absent obstacle's pose is NaN: its estimate (a track not yet
            # dropped) is drawn unrotated.
            yaw = yaw if np.isfinite(yaw) else 0.0
            est = [
                col[f"obs{j}_x_est"][i],
                col[f"obs{j}_y_est"][i],
                col[f"obs{j}_vx_est"][i],
                col[f"obs{j}_vy_est"][i],
            ]
            # Before its first measurement the estimator outputs its default
            # state, exactly zero (the log has no status column): not drawn.
            if any(e != 0.0 for e in est):
                estimates[j] = est + [yaw]
            alarms[j] = col[f"obs{j}_F_a"][i]
        frames.append(
            SceneFrame(
                t=float(time),
                s=float(col["s"][i]),
                v=float(col["v"][i]),
                robot_pose=np.array([x, y, heading]),
                mode=int(col["mode"][i]),
                obstacle_poses=poses,
                estimates=estimates,
                alarms=alarms,
                wheel_steer=None if steer is None else steer[:, i],
                wheel_roll=None if roll is None else roll[:, i],
            )
        )
    return frames


def record_frames(
    meshcat: Meshcat, geometry: SceneGeometry, frames: list[SceneFrame], rate: float
) -> None:
    """Record `frames` into `meshcat`'s animation at `rate` [frames/s] and
    publish it (a page opening it plays it once)."""
    painter = MeshcatPainter(meshcat, geometry)
    painter.setup()
    meshcat.StartRecording(rate, False)
    for frame in frames:
        painter.draw(frame, frame.t)
    meshcat.StopRecording()
    meshcat.PublishRecording()


def start_meshcat(quiet: bool = False) -> Meshcat:
    """A Meshcat server on the loopback interface (localhost only), on the
    first free port from 7000 (Drake's `StartMeshcat` serves all interfaces).

    Args:
        quiet: do not log Drake's "Meshcat listening for connections at ..."
            line. Meshcat always serves, but a recording written to a file
            (`--replay`, `pfs-drake replay`) is never served to anyone, and
            the line reads as a server the user must open.
    """
    params = MeshcatParams()
    params.host = "localhost"
    if not quiet:
        return Meshcat(params)
    # pydrake routes Drake's spdlog through the Python logger "drake".
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat(params)
    finally:
        logger.setLevel(level)


class PfsMeshcatVisualizer(LeafSystem):
    """Publishes the PFS diagram's state to Meshcat at a fixed rate, like
    Drake's `MeshcatVisualizer`: live, and recorded when `record=True`.

    Input ports: `state` [s (m), v (m/s)], `robot_pose` [x, y, theta] of
    r(s), `mode`, and per obstacle j `obstacle_{j}_pose` (true [x, y, yaw]),
    `obstacle_{j}_estimate` (the estimator's 8-vector) and
    `obstacle_{j}_status` (its first entry 0 until the first estimate), and
    `alarm` (the classifier's 6 values per obstacle, F_a first).
    Publishes every `publish_period` [s] from t = 0 (choose a whole number
    of control periods, `publish_period()`, so that its events add no
    integrator steps); initialization sets up the scene and starts the
    recording. Drake publishes before a tick's discrete update, so the mode
    shown at a controller tick is the previous tick's (the log's rows are
    re-aligned; `frames_from_log` shows the tick's own).
    """

    def __init__(
        self,
        meshcat: Meshcat,
        geometry: SceneGeometry,
        publish_period: float,
        record: bool = True,
    ):
        super().__init__()
        if not publish_period > 0:
            raise ValueError(f"publish_period must be positive, got {publish_period}")
        self.meshcat, self.geometry = meshcat, geometry
        self.publish_period, self.record = float(publish_period), record
        self.painter = MeshcatPainter(meshcat, geometry)
        n = len(geometry.obstacle_footprints)
        self._state = self.DeclareVectorInputPort("state", 2)
        self._pose = self.DeclareVectorInputPort("robot_pose", 3)
        self._mode = self.DeclareVectorInputPort("mode", 1)
        self._truth = [
            self.DeclareVectorInputPort(f"obstacle_{j}_pose", 3) for j in range(n)
        ]
        self._estimate = [
            self.DeclareVectorInputPort(f"obstacle_{j}_estimate", 8) for j in range(n)
        ]
        self._status = [
            self.DeclareVectorInputPort(f"obstacle_{j}_status", STATUS_SIZE)
            for j in range(n)
        ]
        self._alarm = self.DeclareVectorInputPort("alarm", 6 * n)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._initialize)
        self.frames: list[SceneFrame] = []

    def _initialize(self, context):
        self.painter.setup()
        if self.record:
            self.meshcat.StartRecording(1.0 / self.publish_period, True)
        return EventStatus.Succeeded()

    def frame(self, context) -> SceneFrame:
        """The `SceneFrame` of the inputs at `context`'s time."""
        s, v = self._state.Eval(context)
        n = len(self._truth)
        alarm = self._alarm.Eval(context).reshape(n, 6) if n else np.zeros((0, 6))
        estimates = np.full((n, 5), np.nan)
        for j in range(n):
            if self._status[j].Eval(context)[0] > 0.5:
                e = self._estimate[j].Eval(context)
                estimates[j] = [e[0], e[1], e[2], e[3], e[6]]
        return SceneFrame(
            t=context.get_time(),
            s=float(s),
            v=float(v),
            robot_pose=np.array(self._pose.Eval(context)),
            mode=int(round(self._mode.Eval(context)[0])),
            obstacle_poses=np.array([p.Eval(context) for p in self._truth]).reshape(
                n, 3
            ),
            estimates=estimates,
            alarms=alarm[:, 0].copy(),
        )

    def _publish(self, context):
        frame = self.frame(context)
        self.frames.append(frame)
        self.painter.draw(frame, frame.t if self.record else None)
        return EventStatus.Succeeded()

    def finish(self) -> None:
        """Stop recording and send the recording to the live viewers."""
        if self.record:
            self.meshcat.StopRecording()
            self.meshcat.PublishRecording()
