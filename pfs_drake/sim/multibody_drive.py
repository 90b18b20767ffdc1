"""The multibody robot's drive (`plant.model: multibody`): the twist law
that steers the wheels, and the `WheelDrive` system that turns the applied
u into wheel torques, steering angles and the slip dampers' desired rates
(docs/multibody.md; the diagram around it: `sim.multibody_diagram`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from pfs_drake.model.dynamics import path_acceleration
from pfs_drake.model.multibody import rolling_radius
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot

# The path speed the steering angles are computed for at or below it [m/s]:
# at rest the twist law has no direction, and the wheels point as for
# creeping forward (rolling back, they roll back along the same line).
V_FLOOR = 0.05
# The largest lateral correction per unit forward speed (tan 30 deg): a far
# start converges along a 30 deg approach instead of sideways.
LATERAL_SLOPE = math.tan(math.radians(30.0))
# The heading correction's yaw rate is at most v_f / TURN_RADIUS [m]: near
# rest an uncapped k_psi e_psi turned the wheels across the path (a 0.1 rad
# error at v_f = 0.05 m/s asks 0.4 rad/s, 58 deg of steer at 0.2 m from the
# centre), and the drive's u then spun the body instead of moving it on
# (measured: a short case stalled 9 cm before its goal).
TURN_RADIUS = 1.0


@dataclass(frozen=True)
class DriveLayout:
    """Where each wheel's commands go in the plant's actuation vectors:
    per wheel its drive actuator's index in the model instance's actuation
    (None: undriven) and its steering actuator's (None: a fixed wheel)."""

    drive: tuple
    steer: tuple
    num_actuators: int
    # Per wheel the index of its drive joint's rate in the model instance's
    # state vector [q, v], and of its steering angle (None: fixed).
    spin: tuple = ()
    steer_q: tuple = ()
    num_positions: int = 0


def motor_torque(tau: float, omega: float, omega_max: float) -> float:
    """The torque [N m] a drive motor delivers for the command `tau` at the
    wheel rate `omega` [rad/s]: all of it up to 90 % of its top rate
    `omega_max`, then falling linearly to none at `omega_max` when it would
    spin the wheel faster (braking is never cut). Why: a slipping wheel
    (the command above the friction limit) meets no resistance but its own
    inertia, ~1e-4 kg m^2, and would spin up without bound (measured: 1,658
    rad/s within 0.3 s on the case study, the body then bouncing); a motor
    cannot."""
    if tau * omega > 0.0:
        return tau * min(max((omega_max - abs(omega)) / (0.1 * omega_max), 0.0), 1.0)
    return tau


def twist_steering(path, robot: Robot, proj, gains) -> tuple[np.ndarray, np.ndarray]:
    """(delta, rho): per wheel the steering angle [rad] in the body frame
    (a fixed wheel: its steer_angle) and its contact point's speed per unit
    path speed under the twist law (module docstring); `proj` = (s, v, e,
    e_psi), `gains` = (k_e, k_psi) [1/s]."""
    s, v, e, e_psi = proj
    k_e, k_psi = gains
    q = path.point(s)
    v_f = max(v, V_FLOOR)
    lateral = min(max(-k_e * e, -LATERAL_SLOPE * v_f), LATERAL_SLOPE * v_f)
    # The twist in the path frame (tangent, normal), turned into the body's:
    # the body is at heading theta = theta(s) + e_psi.
    turn = v_f / TURN_RADIUS
    omega = q.f * v_f + min(max(-k_psi * e_psi, -turn), turn)
    yaw_path = math.atan2(q.ty, q.tx)
    yaw = q.theta + e_psi
    c, si = math.cos(yaw_path - yaw), math.sin(yaw_path - yaw)
    vx = c * v_f - si * lateral
    vy = si * v_f + c * lateral
    delta = np.empty(robot.num_wheels)
    rho = np.empty(robot.num_wheels)
    for i, w in enumerate(robot.wheels):
        px, py = w.position
        wx, wy = vx - omega * py, vy + omega * px
        rho[i] = math.hypot(wx, wy) / v_f
        delta[i] = math.atan2(wy, wx) if w.steerable else w.steer_angle
    return delta, rho


class WheelDrive(LeafSystem):
    """The wheels' commands from the applied u (the module docstring).

    Input ports `u` [N] (the generalized force along the path),
    `projection` (`PathProjection`'s), `body_state` (the model instance's
    state: the wheel rates the motors' limit reads, see `motor_torque`; the
    drive motors top out at robot.top_speed / r_i), `wheel_contact`
    (`WheelSlip`'s: the normal forces, which split u over the driven wheels
    where the allocation does not) and `sample` (the controller's [s, v,
    t]: the allocation splits u at it; unconnected: at the projection).
    Output ports: `actuation` (held state, read without a Python call: the
    model instance's actuation, drive torques [N m], zero feed-forward on
    the steering actuators) and `desired_state` (the model instance's
    desired state: the steering angles [rad] at the steering actuators and,
    at the drive actuators, the dampers' desired rates [rad/s], each wheel's
    rolling rate at its centre's ground speed; `desired_state`).

    Everything runs every `period` [s] (the control period) at `offset`:
    the torques are held for a tick (u is), the steering angles too (the
    twist law's gains are slow next to it). At the plant step only the
    dampers' desired rates are evaluated, as base + G x, a linear map of the
    body's state x held from the update: they must follow the wheels'
    accelerating rolling rate (held, they would lag it by alpha P: a brake
    of d alpha P / r, ~4 N per 5 cm wheel at 1 m/s^2).
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        layout: DriveLayout,
        gains,
        num_states: int,
        period: float,
        allocation=None,
        offset: float = 0.0,
        spin_inertia=None,
    ):
        super().__init__()
        self._spin_inertia = (
            np.zeros(robot.num_wheels) if spin_inertia is None else spin_inertia
        )
        self._path, self._robot, self._layout = path, robot, layout
        self._allocation = allocation
        self._gains = tuple(float(g) for g in gains)
        self._u = self.DeclareVectorInputPort("u", 1)
        self._projection = self.DeclareVectorInputPort("projection", 4)
        self._body_state = self.DeclareVectorInputPort("body_state", num_states)
        self._nq = layout.num_positions
        self._contact = self.DeclareVectorInputPort(
            "wheel_contact", 2 * robot.num_wheels
        )
        # The controller's sample [s, v, t] its u was computed from (the
        # allocation splits u at it, the same problem as the logged
        # allocation's, `MemoAllocation`); unconnected: the projection.
        self._sample = self.DeclareVectorInputPort("sample", 3)
        n = layout.num_actuators
        self._driven = [i for i, a in enumerate(layout.drive) if a is not None]
        self._torque = self.DeclareDiscreteState(n)
        self._base = self.DeclareDiscreteState(2 * n)
        self._gain = self.DeclareDiscreteState(2 * n * num_states)
        self._shape = (2 * n, num_states)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self.Update)
        self.DeclareInitializationDiscreteUpdateEvent(self.Update)
        self.DeclareStateOutputPort("actuation", self._torque)
        self.DeclareVectorOutputPort(
            "desired_state",
            2 * n,
            self.CalcDesiredState,
            prerequisites_of_calc={
                self.xd_ticket(),
                self.input_port_ticket(self._body_state.get_index()),
            },
        )

    def steering_at(self, projection) -> np.ndarray:
        """[delta, rho] of the twist law at `projection` (s, v, e, e_psi):
        the steering angles [rad] and the contact points' speeds per unit
        path speed."""
        delta, rho = twist_steering(self._path, self._robot, projection, self._gains)
        return np.concatenate([delta, rho])

    def set_allocation(self, allocation) -> None:
        """Split u with `allocation` (an `AllocationProgram` or a
        `MemoAllocation`) instead of the drive's own program."""
        self._allocation = allocation

    def _split(self, context, s: float, v: float, u: float, rho) -> np.ndarray:
        """The driven wheels' forces [N] along their rolling directions: the
        allocation's of u at (s, v), else (no allocation, or infeasible) u
        shared in proportion to the measured normal forces."""
        n_w = self._robot.num_wheels
        if self._allocation is not None:
            result = self._allocation.solve(s, v, u)
            if result.feasible:
                return np.asarray(result.u_wheel, dtype=float)
        load = self._contact.Eval(context)[n_w:]
        weight = np.zeros(n_w)
        weight[self._driven] = load[self._driven]
        if not np.sum(weight) > 0.0:
            weight[self._driven] = 1.0  # no contact yet: equal shares
        return u * weight / float(weight @ rho)

    def Update(self, context, discrete_state):
        projection = self._projection.Eval(context)
        if self._sample.HasValue(context) and context.get_time() > 0.0:
            sample = self._sample.Eval(context)
            s, v = float(sample[0]), float(sample[1])
        else:
            # At the initialization the controller has not sampled yet.
            s, v = float(projection[0]), float(projection[1])
        u = float(self._u.Eval(context)[0])
        n_w = self._robot.num_wheels
        held = self.steering_at(projection)
        delta, rho = held[:n_w], held[n_w:]
        force = self._split(context, s, v, u, rho)
        vdot = float(path_acceleration(self._path, self._robot, s, v, u))
        x = self._body_state.Eval(context)
        tau = np.zeros(self._layout.num_actuators)
        for i in self._driven:
            r = self._robot.wheels[i].radius
            # The torque that spins the wheel up with the body (its own
            # inertia and its damper's lag, `effective_mass`), at the 1-D
            # model's acceleration under u: so u is the force on the body.
            spin_up = self._spin_inertia[i] * rho[i] * vdot / r
            tau[self._layout.drive[i]] = motor_torque(
                force[i] * r + spin_up,
                x[self._layout.spin[i]],
                self._robot.top_speed / r,
            )
        base, gain = self.desired_state(x, delta)
        discrete_state.set_value(self._torque, tau)
        discrete_state.set_value(self._base, base)
        discrete_state.set_value(self._gain, gain.ravel())

    def CalcDesiredState(self, context, output):
        # The one computation at every plant step: a held linear map of the
        # body's state (a product, not the geometry).
        gain = context.get_discrete_state(self._gain).get_value()
        base = context.get_discrete_state(self._base).get_value()
        x = self._body_state.Eval(context)
        output.SetFromVector(base + gain.reshape(self._shape) @ x)

    def desired_state(self, body_state, delta):
        """(base, G): the plant's PD actuators' desired state is base + G x
        for the model instance's state x: the steering angles `delta` [rad]
        and, at the drive dampers, each wheel's rolling rate [rad/s] at its
        centre's ground speed along its heading, the chassis' twist at the
        wheel (the world-frame layout of a free body's state [w, v]). That
        rate is linear in the velocities for the heading and the wheel's
        arm of `body_state`, held for a tick (the body turns ~0.01 rad in
        one)."""
        n = self._layout.num_actuators
        x = np.zeros(2 * n)
        G = np.zeros(self._shape)
        for i, a in enumerate(self._layout.steer):
            if a is not None:
                x[a] = delta[i]
        state = np.asarray(body_state).tolist()
        qw, qx, qy, qz, _, _, z = state[:7]
        norm = qw * qw + qx * qx + qy * qy + qz * qz
        s = 2.0 / norm
        R = np.array(
            [
                [
                    1 - s * (qy * qy + qz * qz),
                    s * (qx * qy - qz * qw),
                    s * (qx * qz + qy * qw),
                ],
                [
                    s * (qx * qy + qz * qw),
                    1 - s * (qx * qx + qz * qz),
                    s * (qy * qz - qx * qw),
                ],
                [
                    s * (qx * qz - qy * qw),
                    s * (qy * qz + qx * qw),
                    1 - s * (qx * qx + qy * qy),
                ],
            ]
        )
        yaw = math.atan2(R[1, 0], R[0, 0])
        for i, a in enumerate(self._layout.drive):
            if a is None:
                continue
            wheel = self._robot.wheels[i]
            b = np.array([wheel.position[0], wheel.position[1], wheel.radius])
            ax, ay, az = (float(c) for c in R @ b)
            heading = yaw + (
                state[self._layout.steer_q[i]] if wheel.steerable else wheel.steer_angle
            )
            ch, sh = math.cos(heading), math.sin(heading)
            # A wheel rolls on its radius less half its sinking (0.2 % on the
            # case study: without it the dampers braked 1.6 N per wheel at 2 m/s).
            radius = rolling_radius(wheel.radius, wheel.radius - (z + az))
            # The centre's ground speed along the heading, (p_dot + w x
            # arm) . (cos, sin), per [wx, wy, wz, vx, vy]:
            row = (-sh * az, ch * az, sh * ax - ch * ay, ch, sh)
            for k, coefficient in enumerate(row):
                G[n + a, self._nq + k] = coefficient / radius
        return x, G


class MemoAllocation:
    """An `AllocationProgram` that answers a repeated SOCP problem from
    memory: in a multibody run the drive splits the tick's u at the
    controller's sample half a plant step after the tick, and the logged
    allocation (`WheelAllocation`, ticking with the controller) solves the
    same (s, v, u) at the next tick; one solve serves both. Only the SOCP is
    remembered: its solution depends on (s, v, u, vdot) alone (its solver
    takes no initial guess), so a remembered result is the one a new solve
    returns (tested); the NLP's depends on its start."""

    def __init__(self, program, size: int = 4):
        self.program, self._size = program, int(size)
        self._memo: dict = {}

    def __getattr__(self, name):
        return getattr(self.program, name)

    def solve(self, s, v, u, vdot=None, initial_guess=None, warm_start=True):
        """`AllocationProgram.solve`, remembered by (s, v, u, vdot)."""
        if self.program.formulation != "socp":
            return self.program.solve(s, v, u, vdot, initial_guess, warm_start)
        key = (float(s), float(v), float(u), None if vdot is None else float(vdot))
        result = self._memo.get(key)
        if result is None:
            result = self.program.solve(s, v, u, vdot, initial_guess, warm_start)
            if len(self._memo) >= self._size:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = result
        return result
