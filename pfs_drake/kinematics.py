"""Inverse kinematics of the wheels along the path (spec 2.1, Appendix A).

Under ideal rolling (1) every wheel's contact point moves with the rigid
body. Its velocity is `v w_i(s)` with the contact-point velocity per unit
path speed

    w_i(s) = t(s) + Omega(s) x rho_i(s),   rho_i = R(s) x_i^B - l k(s)     (A.1)

(`Omega(s) v` the body's angular velocity, `Omega = f(s) k` on flat ground,
so that `w_i = t + f k x R(theta) x_i^B`: the spec's `v t + omega k x R x_i^B`
divided by v). Then, for each wheel:

* spin rate `v |w_i| / r_w` [rad/s] (A.1): the wheel rolls without slipping
  at the speed of its contact point. Its sign follows v (reversing spins the
  wheels backwards).
* steering angle (A.2) [rad], measured from the body x-axis about the body z
  axis (the surface normal): the angle of `w_i` in the body's (x, y) plane, so
  that the wheel's rolling direction is parallel to its contact velocity.
  Because `w_i` is per unit speed, the angle depends on s only: it is the
  angle the wheel needs on this path, also when the robot is at rest, and it
  does not flip when v changes sign. A fixed (non-steerable) wheel keeps its
  mounting angle `Wheel.steer_angle` and spins at the rolling component
  `v (w_i . e_i) / r_w` (any remaining velocity is side slip: the path is then
  not rolling-compatible for that wheel). A steerable wheel exactly at the
  instantaneous centre (`w_i = 0`) is given the path tangent's direction.

These are the same rolling directions e_i that `bounds.ContactModel` uses for
the actuator forces u_i = f_i . e_i, so a positive u_i in `allocation` pushes
the wheel along its spin direction for v > 0; the steering angle is reported
in (-pi, pi] (a wheel beyond the instantaneous centre, f y_i > 1 on flat
ground, gets an angle beyond +-pi/2 rather than a reversed spin).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from pfs_drake.dynamics import PathState
from pfs_drake.path import Path
from pfs_drake.robot import Robot

# Below this contact speed per unit path speed [-] a steerable wheel is taken
# to sit at the instantaneous centre (its direction is then undefined); the
# same threshold as `bounds.ContactModel`.
_AT_CENTRE = 1e-12


def contact_velocities(path: Path, robot: Robot, s) -> np.ndarray:
    """Contact-point velocities per unit path speed w_i(s) (A.1), world frame.

    Args:
        path, robot: the path and the robot.
        s: arc length(s) [m], scalar or array.

    Returns:
        Array of shape s.shape + (n_w, 3) [dimensionless: (m/s) per (m/s)].
    """
    s = np.asarray(s, dtype=float)
    R_body = path.body_rotation(s)                                   # (..., 3, 3)
    k = path.frame(s)[..., 2]
    t = path.tangent(s)
    x_body = np.column_stack([robot.wheel_positions, np.zeros(robot.num_wheels)])
    rho = np.einsum("...ab,wb->...wa", R_body, x_body) - robot.cog_height * k[..., None, :]
    Omega, _ = path.angular_rate(s)
    return t[..., None, :] + np.cross(Omega[..., None, :], rho)


def wheel_kinematics(path: Path, robot: Robot, s, v) -> tuple[np.ndarray, np.ndarray]:
    """Spin rates and steering angles of all wheels at state (s, v) (Appendix A).

    Args:
        path, robot: the path and the robot.
        s: arc length [m] (scalar or array).
        v: path speed ds/dt [m/s], broadcastable with s.

    Returns:
        (spin, steer), each of shape broadcast(s, v).shape + (n_w,):
        spin rate [rad/s] (positive rolling forward) and steering angle
        relative to the body x-axis [rad], in (-pi, pi].

    Raises:
        ValueError naming `s` or `v` if it is not finite.
    """
    for name, value in (("s", s), ("v", v)):
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise ValueError(f"wheel kinematics: {name} must be finite, got {value}")
    s, v = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(v, dtype=float))
    w = contact_velocities(path, robot, s)                            # (..., n_w, 3)
    R_body = path.body_rotation(s)
    # Components along the body x and y axes (both in the contact plane).
    wx = np.einsum("...wa,...a->...w", w, R_body[..., :, 0])
    wy = np.einsum("...wa,...a->...w", w, R_body[..., :, 1])
    steer = np.arctan2(wy, wx)
    speed = np.hypot(wx, wy)
    # At the instantaneous centre: the tangent's direction in the body frame.
    steer = np.where(speed > _AT_CENTRE, steer, -path.theta_offset)
    rolling = speed.copy()
    fixed = np.array([not wheel.steerable for wheel in robot.wheels])
    if fixed.any():
        mount = np.array([wheel.steer_angle for wheel in robot.wheels])[fixed]
        steer[..., fixed] = mount
        # Only the velocity along the wheel's rolling direction turns the wheel.
        rolling[..., fixed] = wx[..., fixed] * np.cos(mount) + wy[..., fixed] * np.sin(mount)
    steer = np.angle(np.exp(1j * steer))                              # wrap to (-pi, pi]
    radius = np.array([wheel.radius for wheel in robot.wheels])
    spin = v[..., None] * rolling / radius
    return spin, steer


class WheelKinematics(LeafSystem):
    """Wheel spin rates and steering angles from the path state (Appendix A).

    Stateless, direct feedthrough from `state`.

    Input port:
        state: [s (m), v (m/s)].
    Output ports:
        spin: (n_w,) wheel spin rates v |w_i| / r_w [rad/s], wheel order of
            `robot.wheels`.
        steer: (n_w,) steering angles relative to the body x-axis [rad], in
            (-pi, pi]; fixed wheels report their mounting angle.

    Args:
        path, robot: the path and the robot.
    """

    def __init__(self, path: Path, robot: Robot):
        super().__init__()
        self._path, self._robot = path, robot
        n = robot.num_wheels
        self._state = self.DeclareVectorInputPort("state", 2)
        ticket = {self._state.ticket()}
        self.DeclareVectorOutputPort("spin", n, self.CalcSpin, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("steer", n, self.CalcSteer, prerequisites_of_calc=ticket)

    def _evaluate(self, context):
        x = PathState(self._state.Eval(context))
        return wheel_kinematics(self._path, self._robot, float(x.s), float(x.v))

    def CalcSpin(self, context, output: BasicVector):
        output.SetFromVector(self._evaluate(context)[0])

    def CalcSteer(self, context, output: BasicVector):
        output.SetFromVector(self._evaluate(context)[1])
