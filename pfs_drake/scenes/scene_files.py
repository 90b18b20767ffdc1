"""The files of an imported scene: `write_scene` writes scenario.yaml and
trajectories/*.csv of an `ImportedScene`, `load_imported` loads them with
every check of the scenario loader (from a scratch folder)."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import tempfile
import warnings
from dataclasses import dataclass, field

import yaml

from pfs_drake.scenes import geometry, smoothing


class SceneError(ValueError):
    """A CommonRoad file that cannot be imported (one line)."""


@dataclass
class SceneReport:
    """What the import did, for the command's output (units in the names)."""

    source: str
    planning_problem: int
    vehicle: str
    route_length_m: float = 0.0
    path_length_m: float = 0.0
    fit_error_m: float = 0.0
    waypoint_spacing_m: float = 0.0
    start_offset_m: float = 0.0
    path_end: str = ""
    dynamic: int = 0
    static: int = 0
    dropped: dict = field(default_factory=dict)
    duration_s: float = 0.0
    optimal_time_s: float = 0.0
    nominal: str = ""
    v_start: float = 0.0
    v_goal: float = 0.0
    goal_speed: float = 0.0  # the lowest speed the goal admits [m/s]
    # --smooth's window [samples] (None: off) and {obstacle: displacement [m]}.
    smooth_window: int | None = None
    smoothed: dict = field(default_factory=dict)

    def lines(self) -> list[str]:
        """The report as printable lines."""
        dropped = ", ".join(f"{n} {why}" for why, n in self.dropped.items()) or "none"
        return [
            f"source: {self.source}, planning problem {self.planning_problem}",
            self.vehicle,
            f"path: route {self.route_length_m:.1f} m, cropped {self.path_length_m:.2f}"
            f" m, fit error {self.fit_error_m:.4f} m (bound {geometry.FIT_BOUND:g} m,"
            f" waypoints every {self.waypoint_spacing_m:g} m), ego "
            f"{self.start_offset_m:.3f} m off the route; end: {self.path_end}",
            f"obstacles: {self.dynamic} recorded trajectories, {self.static} "
            f"stationary; dropped: {dropped}",
            f"plan: v_start {self.v_start:.3f} m/s, v_goal {self.v_goal:.3f} m/s "
            f"(the goal admits from {self.goal_speed:.3f} m/s), "
            f"time-optimal {self.optimal_time_s:.2f} s, nominal: {self.nominal}",
            f"duration: {self.duration_s:.2f} s (simulator.time_limit)",
        ] + self._smoothing_lines()

    def _smoothing_lines(self) -> list[str]:
        if self.smooth_window is None:
            return ["smoothing: off (positions as recorded)"]
        if not self.smoothed:
            return [f"smoothing: window {self.smooth_window} samples, no obstacle"]
        worst = max(self.smoothed, key=self.smoothed.get)
        each = ", ".join(f"{n} {d:.3f}" for n, d in self.smoothed.items())
        return [
            f"smoothing: window {self.smooth_window} samples, degree "
            f"{smoothing.DEGREE}; largest displacement {self.smoothed[worst]:.3f} m "
            f"({worst}), bound {smoothing.MAX_DISPLACEMENT:g} m",
            f"smoothing displacement per obstacle [m]: {each}",
        ]


@dataclass
class ImportedScene:
    """scenario: the scenario document; trajectories: {csv name: (n, 4)
    samples t [s], x [m], y [m], yaw [rad]}; report: a `SceneReport`."""

    scenario: dict
    trajectories: dict
    report: SceneReport


class _Dumper(yaml.SafeDumper):
    """Lists of numbers in flow style ([x, y]), everything else in blocks."""


def _represent_list(dumper, data):
    flow = all(isinstance(v, (int, float)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def write_scene(scene: ImportedScene, folder, final: str | None = None) -> list[str]:
    """Write scenario.yaml and trajectories/*.csv under `folder` (a path
    factory: `folder(*parts)` returns a file path, as `OutputDir.path`);
    `final`: the folder they end up in (a staging folder is renamed), which
    `source.file` is written relative to (absolute without it); returns the
    files written."""
    written = []
    if final is not None and "source" in scene.scenario:
        source = dict(scene.scenario["source"])
        source["file"] = os.path.relpath(source["file"], os.path.abspath(final))
        scene = dataclasses.replace(
            scene, scenario={**scene.scenario, "source": source}
        )
    for name, table in scene.trajectories.items():
        target = folder("trajectories", f"{name}.csv")
        with open(target, "w", encoding="utf-8") as f:
            f.write("t,x,y,yaw\n")
            for t, x, y, yaw in table:
                f.write(f"{t:.4f},{x:.4f},{y:.4f},{yaw:.6f}\n")
        written.append(target)
    target = folder("scenario.yaml")
    header = "".join(f"# {line}\n" for line in scene.report.lines())
    with open(target, "w", encoding="utf-8") as f:
        f.write("# Written by pfs-drake import.\n" + header)
        yaml.dump(scene.scenario, f, Dumper=_Dumper, sort_keys=False, width=88)
    written.append(target)
    return written


def load_imported(scene: ImportedScene):
    """The `Scenario` that `scene` makes: written to a scratch folder and
    loaded by `load_scenario` with every check. Raises its ScenarioError,
    with the scratch folder left out of the message (the files are named as
    they are inside a written folder: `scenario.yaml`, `trajectories/...`)."""
    from pfs_drake.scenario import ScenarioError, load_scenario

    with tempfile.TemporaryDirectory(prefix="pfs-drake-scene-") as scratch:

        def folder(*parts):
            path = os.path.join(scratch, *parts)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            return path

        write_scene(scene, folder)
        try:
            return load_scenario(folder("scenario.yaml"))
        except ScenarioError as e:
            raise ScenarioError(str(e).replace(scratch + os.sep, "")) from None


def stripped(document: dict) -> dict:
    """The document without its obstacles (what the current loader reads)."""
    return {k: v for k, v in document.items() if k != "obstacles"}


def optimal_time(document: dict) -> float:
    """The time-optimal plan's final time [s] of the document's path and
    robot, loaded and planned by the project's own loader (which checks
    every section but the obstacles); SceneError naming the field."""
    from pfs_drake.scenario import ScenarioError, load_scenario, plan_offline

    with tempfile.TemporaryDirectory(prefix="pfs-drake-import-") as tmp:
        name = os.path.join(tmp, "scenario.yaml")
        with open(name, "w", encoding="utf-8") as f:
            yaml.safe_dump(stripped(document), f, sort_keys=False)
        try:
            offline = plan_offline(load_scenario(name))
        except (ScenarioError, ValueError) as e:
            message = str(e).replace(name + ": ", "")
            raise SceneError(f"the imported path or robot is refused: {message}")
    return float(offline.optimal.final_time)


class ReadTimeout(BaseException):
    """`with_budget`'s time ran out (a BaseException: a library's own
    `except Exception` does not swallow it)."""


def with_budget(function, seconds: float):
    """`function()`, interrupted by `ReadTimeout` after `seconds` [s] of wall
    time (SIGALRM; without a budget off the main thread or where the
    platform has no interval timer)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "setitimer"
    ):
        return function()

    def expire(signum, frame):
        raise ReadTimeout

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        return function()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


# The libraries the import calls, whose log records below CRITICAL are
# silenced while it runs (commonroad-io logs "Scenario tag ... not valid."
# through Python's last-resort handler: a second line on stderr).
LIBRARY_LOGGERS = ("commonroad", "commonroad_route_planner", "vehiclemodels")


@contextlib.contextmanager
def _quiet_libraries():
    """The libraries' warnings and log records (below CRITICAL) silenced:
    an import reports one line of its own or none."""
    loggers = [logging.getLogger(name) for name in LIBRARY_LOGGERS]
    levels = [logger.level for logger in loggers]
    try:
        for logger in loggers:
            logger.setLevel(logging.CRITICAL)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)
