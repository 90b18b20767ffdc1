"""The multibody robot's 3-D body in the Meshcat views (`plant.model:
multibody` runs): the chassis box and each wheel's tyre, steered and
rolling, drawn from the logged pose and wheel joints.

The shapes are those of the plant's own visuals (`robot_sdformat`): the
chassis a box of the footprint's extent, `chassis_height(robot)` tall, 2 cm
above the ground; each tyre a cylinder of the wheel's radius and 0.4 r
wide, centred at (x_i, y_i, r_i) in the body frame, turned by its steering
angle `w{i}_steer` about the vertical and rolled about its axle by the
integral of its spin rate `w{i}_spin` (a white spoke shows the roll). The
log holds the body's planar pose (x, y, heading), not its pitch, roll or
sinking (tenths of a millimetre and milliradians on the case study): the
body is drawn upright on the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Cylinder, Rgba
from pydrake.math import RigidTransform, RotationMatrix

CHASSIS_COLOUR = (0.55, 0.58, 0.62, 0.85)  # grey, a little transparent
TYRE_COLOUR = (0.08, 0.08, 0.08, 1.0)
SPOKE_COLOUR = (0.95, 0.95, 0.95, 1.0)
# The tyre's width per unit radius, and the chassis' clearance [m] (both the
# plant's visuals, `model.multibody.robot_sdformat`).
TYRE_WIDTH = 0.4
CLEARANCE = 0.02


@dataclass(frozen=True)
class BodyGeometry:
    """The drawn body: the chassis box's size and centre [m] in the body
    frame, and per wheel (x_i, y_i, r_i) [m]."""

    chassis_size: tuple
    chassis_centre: tuple
    wheels: tuple

    @property
    def num_wheels(self) -> int:
        return len(self.wheels)


def body_geometry(robot) -> BodyGeometry:
    """The `BodyGeometry` of a `Robot` (the plant's visuals)."""
    from pfs_drake.model.multibody import chassis_height

    xy = np.asarray(robot.footprint, dtype=float)
    size = xy.max(axis=0) - xy.min(axis=0)
    mid = 0.5 * (xy.max(axis=0) + xy.min(axis=0))
    height = chassis_height(robot)
    return BodyGeometry(
        chassis_size=(float(size[0]), float(size[1]), height),
        chassis_centre=(float(mid[0]), float(mid[1]), CLEARANCE + 0.5 * height),
        wheels=tuple(
            (float(w.position[0]), float(w.position[1]), float(w.radius))
            for w in robot.wheels
        ),
    )


def wheel_roll_angles(t: np.ndarray, spin: np.ndarray) -> np.ndarray:
    """(n_w, k) roll angles [rad] of the wheels: the trapezoidal integral of
    the spin rates `spin` (n_w, k) [rad/s] over the times `t` (k,) [s], from
    0 at the first row."""
    t = np.asarray(t, dtype=float)
    spin = np.atleast_2d(np.asarray(spin, dtype=float))
    steps = 0.5 * (spin[:, 1:] + spin[:, :-1]) * np.diff(t)
    return np.concatenate([np.zeros((len(spin), 1)), np.cumsum(steps, axis=1)], axis=1)


def wheel_pose(body: BodyGeometry, i: int, steer: float) -> RigidTransform:
    """Wheel i's steered frame in the body frame: at its centre (x_i, y_i,
    r_i), turned by `steer` [rad] about the vertical."""
    x, y, r = body.wheels[i]
    return RigidTransform(RotationMatrix.MakeZRotation(float(steer)), [x, y, r])


def tyre_rotation(roll: float) -> RotationMatrix:
    """The tyre's rotation in its steered frame: rolled by `roll` [rad] about
    the axle (the frame's y; forward rolling is positive), its cylinder's
    axis (z) laid along the axle's +y (so the spoke's +z face is its left)."""
    return RotationMatrix.MakeYRotation(float(roll)) @ RotationMatrix.MakeXRotation(
        -math.pi / 2
    )


class BodyPainter:
    """Draws the body under `{prefix}/body` of a `Meshcat` (see the module
    docstring): `setup()` once, then `draw(pose, steer, roll, t)`."""

    def __init__(self, meshcat, body: BodyGeometry, prefix: str):
        self.meshcat, self.body, self.path = meshcat, body, f"{prefix}/body"

    def setup(self) -> None:
        m, b, p = self.meshcat, self.body, self.path
        m.SetObject(f"{p}/chassis", Box(*b.chassis_size), Rgba(*CHASSIS_COLOUR))
        m.SetTransform(f"{p}/chassis", RigidTransform(list(b.chassis_centre)))
        for i, (_, _, r) in enumerate(b.wheels):
            tyre = f"{p}/wheel_{i}/tyre"
            m.SetObject(tyre, Cylinder(r, TYRE_WIDTH * r), Rgba(*TYRE_COLOUR))
            # A spoke from the hub to the rim, on the outer face (+y of the
            # steered frame is the cylinder's +z before the laying down).
            spoke = f"{tyre}/spoke"
            m.SetObject(spoke, Box(0.12 * r, 0.9 * r, 0.01), Rgba(*SPOKE_COLOUR))
            m.SetTransform(
                spoke, RigidTransform([0.0, 0.45 * r, 0.5 * TYRE_WIDTH * r + 0.005])
            )

    def draw(self, pose, steer, roll, t=None) -> None:
        """The body at planar `pose` (x [m], y [m], yaw [rad]) with per wheel
        its steering angle `steer` [rad] and roll angle `roll` [rad];
        `t`: the time in the recording (None: live)."""
        m, p = self.meshcat, self.path
        x, y, yaw = (float(c) for c in pose)
        m.SetTransform(
            p, RigidTransform(RotationMatrix.MakeZRotation(yaw), [x, y, 0]), t
        )
        for i in range(self.body.num_wheels):
            m.SetTransform(f"{p}/wheel_{i}", wheel_pose(self.body, i, steer[i]), t)
            m.SetTransform(
                f"{p}/wheel_{i}/tyre", RigidTransform(tyre_rotation(roll[i])), t
            )
