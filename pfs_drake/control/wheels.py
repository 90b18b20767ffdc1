"""Inverse kinematics of the wheels along the path (docs/equations.md 2.1, Appendix A).

Under ideal rolling (1) every wheel's contact point moves with the rigid
body. Its velocity is `v w_i(s)` with the contact-point velocity per unit
path speed

    w_i(s) = t(s) + Omega(s) x rho_i(s),   rho_i = R(s) x_i^B - l k(s)     (A.1)

(`Omega(s) v` the body's angular velocity, `Omega = f(s) k` on flat ground,
so that `w_i = t + f k x R(theta) x_i^B`: equations.md's `v t + omega k x R x_i^B`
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

These are the same rolling directions e_i that `contact.ContactModel` uses for
the actuator forces u_i = f_i . e_i, so a positive u_i in `allocation` pushes
the wheel along its spin direction for v > 0; the steering angle is reported
in (-pi, pi] (a wheel beyond the instantaneous centre, f y_i > 1 on flat
ground, gets an angle beyond +-pi/2 rather than a reversed spin).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from pfs_drake.model.dynamics import PathState
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot

# Below this contact speed per unit path speed [-] a steerable wheel is taken
# to sit at the instantaneous centre (its direction is then undefined); the
# same threshold as `contact.ContactModel`.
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
    R_body = path.body_rotation(s)  # (..., 3, 3)
    k = path.frame(s)[..., 2]
    t = path.tangent(s)
    x_body = np.column_stack([robot.wheel_positions, np.zeros(robot.num_wheels)])
    rho = (
        np.einsum("...ab,wb->...wa", R_body, x_body)
        - robot.cog_height * k[..., None, :]
    )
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
    w = contact_velocities(path, robot, s)  # (..., n_w, 3)
    R_body = path.body_rotation(s)
    # Components along the body x and y axes (both in the contact plane).
    wx = np.einsum("...wa,...a->...w", w, R_body[..., :, 0])
    wy = np.einsum("...wa,...a->...w", w, R_body[..., :, 1])
    return _spin_steer(robot, path.theta_offset, v, wx, wy)


def _flat_body_velocities(
    path: Path, robot: Robot, s: float
) -> tuple[np.ndarray, np.ndarray]:
    """(wx, wy), (n_w,) each: w_i (A.1) in body axes at one s [m] on flat ground.

    There Omega = f e_z, the -l k part of rho_i does not move, and the
    tangent in body axes is (cos, -sin)(theta_offset), so
    w_i^B = (cos(theta_offset) - f y_i, -sin(theta_offset) + f x_i) with f
    from the scalar `Path.point` (~10 us instead of ~0.35 ms for the
    vectorised general form).
    """
    f = path.point(s).f
    xy = robot.wheel_positions
    return (
        np.cos(path.theta_offset) - f * xy[:, 1],
        -np.sin(path.theta_offset) + f * xy[:, 0],
    )


def _spin_steer(
    robot: Robot, theta_offset: float, v, wx, wy
) -> tuple[np.ndarray, np.ndarray]:
    """Spin rates [rad/s] and steering angles [rad] from the body-axes contact
    velocities per unit speed (wx, wy) (..., n_w) and the speed v [m/s] (...)."""
    steer = np.arctan2(wy, wx)
    speed = np.hypot(wx, wy)
    # At the instantaneous centre: the tangent's direction in the body frame.
    steer = np.where(speed > _AT_CENTRE, steer, -theta_offset)
    rolling = speed.copy()
    fixed = np.array([not wheel.steerable for wheel in robot.wheels])
    if fixed.any():
        mount = np.array([wheel.steer_angle for wheel in robot.wheels])[fixed]
        steer[..., fixed] = mount
        # Only the velocity along the wheel's rolling direction turns the wheel.
        rolling[..., fixed] = wx[..., fixed] * np.cos(mount) + wy[..., fixed] * np.sin(
            mount
        )
    steer = np.angle(np.exp(1j * steer))  # wrap to (-pi, pi]
    radius = np.array([wheel.radius for wheel in robot.wheels])
    spin = v[..., None] * rolling / radius
    return spin, steer


def logged_wheel_kinematics(
    path: Path, robot: Robot, s, v
) -> tuple[np.ndarray, np.ndarray]:
    """What `WheelKinematics` outputs at each state (s[k], v[k]), for logs.

    The simulation's log computes the wheel columns from the logged path
    state after the run (nothing in the diagram reads them, so the diagram
    does not carry the system): on flat ground by the same scalar closed form
    per row as the system, so the values are the same to the bit.

    Args:
        s, v: (n,) arc lengths [m] and speeds [m/s].
    Returns:
        (spin, steer), each (n_w, n): [rad/s] and [rad].
    """
    s = np.asarray(s, dtype=float).reshape(-1)
    v = np.asarray(v, dtype=float).reshape(-1)
    n = robot.num_wheels
    if len(s) == 0:
        return np.zeros((n, 0)), np.zeros((n, 0))
    if path.terrain.is_flat:
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(v))):
            raise ValueError("wheel kinematics: state must be finite")
        # `_flat_body_velocities` row by row, with f of every row first (the
        # same elementwise operations, so the same floats).
        f = np.array([path.curvature_terms(x)[0] for x in s])[:, None]
        xy = robot.wheel_positions
        wx = np.cos(path.theta_offset) - f * xy[:, 1]
        wy = -np.sin(path.theta_offset) + f * xy[:, 0]
        spin, steer = _spin_steer(robot, path.theta_offset, v, wx, wy)
    else:
        spin, steer = wheel_kinematics(path, robot, s, v)
    return spin.T, steer.T


class WheelKinematics(LeafSystem):
    """Wheel spin rates and steering angles from the path state (Appendix A).

    Stateless, direct feedthrough from `state`. Both outputs read one cache
    entry, so a state is evaluated once however many ports are read; on flat
    ground by the scalar closed form of `_flat_body_velocities` (same values
    as `wheel_kinematics` to rounding, tested), elsewhere by
    `wheel_kinematics`.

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
        # (2, n_w): spin [rad/s] and steer [rad] rows.
        self._kinematics = self.DeclareCacheEntry(
            "wheel spin and steer",
            ValueProducer(
                allocate=AbstractValue.Make(np.zeros((2, n))).Clone,
                calc=self._calc_kinematics,
            ),
            prerequisites_of_calc={self._state.ticket()},
        )
        ticket = {self._kinematics.ticket()}
        self.DeclareVectorOutputPort(
            "spin", n, self.CalcSpin, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "steer", n, self.CalcSteer, prerequisites_of_calc=ticket
        )

    def _calc_kinematics(self, context, value):
        x = PathState(self._state.Eval(context))
        s, v = float(x.s), float(x.v)
        if self._path.terrain.is_flat:
            if not (np.isfinite(s) and np.isfinite(v)):
                raise ValueError(
                    f"wheel kinematics: state must be finite, got {[s, v]}"
                )
            wx, wy = _flat_body_velocities(self._path, self._robot, s)
            spin, steer = _spin_steer(
                self._robot, self._path.theta_offset, np.asarray(v), wx, wy
            )
        else:
            spin, steer = wheel_kinematics(self._path, self._robot, s, v)
        value.set_value(np.vstack([spin, steer]))

    def CalcSpin(self, context, output: BasicVector):
        output.SetFromVector(self._kinematics.Eval(context)[0])

    def CalcSteer(self, context, output: BasicVector):
        output.SetFromVector(self._kinematics.Eval(context)[1])
