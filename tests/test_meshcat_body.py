"""The multibody robot's 3-D body in Meshcat replays (sim/meshcat_body.py).

Oracles: the closed-form integral of a linear spin rate; the wheel's world
pose composed by hand from the logged pose, its position and its steering
and roll angles against the transforms the painter sends; and a replay of a
real multibody run (its log's columns, the page's scene paths, and headless
Chromium opening it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import make_robot, short_case_text
from pydrake.math import RigidTransform, RotationMatrix

from pfs_drake.app import replay
from pfs_drake.app.cli import main
from pfs_drake.plant_config import PlantConfig
from pfs_drake.sim.meshcat_body import (
    BodyPainter,
    body_geometry,
    wheel_roll_angles,
)
from pfs_drake.sim.meshcat_view import frames_from_log, record_frames, start_meshcat


def test_roll_angles_integrate_the_spin_rates():
    # A linear rate a + b t integrates to a t + b t^2 / 2: exact under the
    # trapezoidal rule on any grid.
    t = np.sort(np.random.default_rng(4).uniform(0.0, 3.0, 50))
    t[0] = 0.0
    a, b = np.array([[2.0], [-1.5]]), np.array([[0.5], [3.0]])
    roll = wheel_roll_angles(t, a + b * t)
    np.testing.assert_allclose(roll, a * t + 0.5 * b * t**2, atol=1e-12)


class RecordingMeshcat:
    """The calls of a Meshcat the painter makes (an independent stub)."""

    def __init__(self):
        self.transforms, self.objects = {}, {}

    def SetObject(self, path, shape, rgba):
        self.objects[path] = shape

    def SetTransform(self, path, X, t=None):
        self.transforms[path] = X


def test_wheels_are_drawn_where_the_pose_and_joints_put_them():
    robot = make_robot()
    body = body_geometry(robot)
    meshcat = RecordingMeshcat()
    painter = BodyPainter(meshcat, body, "/pfs")
    painter.setup()
    pose = (1.3, -0.4, 0.7)
    steer = [0.3, -0.2, 0.0, 1.1]
    roll = [0.0, 1.0, -2.5, 4.0]
    painter.draw(pose, steer, roll)
    T = meshcat.transforms
    for i, w in enumerate(robot.wheels):
        X = T["/pfs/body"] @ T[f"/pfs/body/wheel_{i}"] @ T[f"/pfs/body/wheel_{i}/tyre"]
        # By hand: the centre at (x, y) + R(yaw) (x_i, y_i), r_i up.
        c, s = math.cos(pose[2]), math.sin(pose[2])
        x_i, y_i = w.position
        centre = [pose[0] + c * x_i - s * y_i, pose[1] + s * x_i + c * y_i, w.radius]
        np.testing.assert_allclose(X.translation(), centre, atol=1e-12)
        # The cylinder's axis (its z) along the axle: the wheel's heading
        # yaw + steer turned by +90 deg, horizontal.
        heading = pose[2] + steer[i]
        axle = [-math.sin(heading), math.cos(heading), 0.0]
        np.testing.assert_allclose(X.rotation().col(2), axle, atol=1e-12)
        # Rolled about the axle: the tyre frame's x is the wheel's forward
        # direction turned by the roll angle about the axle (forward roll
        # turns the top forward: x tips down).
        R = RotationMatrix.MakeZRotation(heading) @ RotationMatrix.MakeYRotation(
            roll[i]
        )
        np.testing.assert_allclose(X.rotation().col(0), R.col(0), atol=1e-12)
    chassis = meshcat.objects["/pfs/body/chassis"]
    xy = np.asarray(robot.footprint)
    assert chassis.width() == pytest.approx(np.ptp(xy[:, 0]))
    assert chassis.depth() == pytest.approx(np.ptp(xy[:, 1]))
    assert isinstance(T["/pfs/body/chassis"], RigidTransform)


@pytest.fixture(scope="module")
def multibody_run(tmp_path_factory):
    """`pfs-drake simulate` then `pfs-drake replay` of the short case on the
    multibody robot."""
    tmp = tmp_path_factory.mktemp("mb_replay")
    scenario = tmp / "short_mb.yaml"
    scenario.write_text(short_case_text() + "plant:\n  model: multibody\n")
    out = tmp / "run"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 0
    assert main(["replay", str(out)]) == 0
    return out


def test_replay_of_a_multibody_run_draws_its_body(multibody_run):
    out = multibody_run
    assert (out / "replay.html").stat().st_size > 100_000
    scenario, columns, rows = replay.load_run(str(out))
    geometry = replay.scene_geometry(scenario)
    assert geometry.body is not None and geometry.body.num_wheels == 4
    frames = frames_from_log(columns, rows, geometry, 25.0)
    # The page's scene (write_replay's steps, into a Meshcat we can ask).
    meshcat = start_meshcat(quiet=True)
    record_frames(meshcat, geometry, frames, 25.0)
    for path in ("/pfs/body/chassis", "/pfs/body/wheel_0/tyre/spoke", "/pfs/robot"):
        assert meshcat.HasPath(path), path
    col = {name: rows[:, k] for k, name in enumerate(columns)}
    # Each frame's wheel angles are its row's joint columns (the row at or
    # just before the frame's time).
    for frame in frames[:: max(1, len(frames) // 7)]:
        k = int(np.searchsorted(col["t"], frame.t + 1e-9, side="right") - 1)
        steer = [col[f"w{i}_steer"][k] for i in range(4)]
        np.testing.assert_allclose(frame.wheel_steer, steer, atol=0.0)
    # A path-dynamics run keeps the top view (no body).
    plain = replay.scene_geometry(dataclasses.replace(scenario, plant=PlantConfig()))
    assert plain.body is None


def test_multibody_replay_opens_in_headless_chromium(multibody_run, tmp_path):
    from test_replay import _browser

    out = multibody_run
    shot = tmp_path / "mb_replay.png"
    res = _browser(
        ["--window-size=900,600", "--dump-dom", f"--screenshot={shot}"],
        f"file://{out / 'replay.html'}#t=1.5",
    )
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    assert f'{replay.READY_ATTRIBUTE}="1.5"' in res.stdout
    from PIL import Image

    image = np.asarray(Image.open(shot).convert("RGB")).astype(float)
    # The drawn scene, not a blank page (see test_replay's threshold).
    assert image.mean(axis=-1).var() > 150.0
