"""The multibody robot body of a PFS diagram (`plant.model: multibody`).

u (path-direction force, N) --> wheel_drive --actuation, desired steering--> plant
                                   ^                                          |
                                   +------- path_projection <-- body pose ----+
path_projection --state [s, v]--> the controller, the alarm classifier (as the
                                   path dynamics' `state`)
                --pose [x, y, yaw]--> the collision monitor (the body's true pose)
plant --contact results--> wheel_slip --> per wheel slip speed and normal force

`path_projection` measures the path state from the chassis' pose: s is the
arc length of the point of r(s) closest to the body origin
(`Path.closest_arc_length`), v = s_dot = (V . t) / (1 - kappa e) (the
derivative of that projection), e the lateral error (positive left of the
path) and e_psi = yaw - theta(s) the heading error.

`wheel_drive` turns the applied u into wheel torques and steering angles by
a kinematic twist law for an all-wheel-steered robot: it asks for the body
twist

    V = v_f t(s) - sat(k_e e) n(s),   omega = f(s) v_f - sat(k_psi e_psi),

(v_f = max(v, V_FLOOR), |k_e e| <= LATERAL_SLOPE v_f, |k_psi e_psi| <=
v_f / TURN_RADIUS), and steers each
wheel along the velocity of its contact point under that twist. Rolling
without slip, e and e_psi then decay at the rates k_e and k_psi
(`plant.lateral_gain`, `plant.heading_gain`) whatever the speed (the
Stanley law's division by the speed, made a velocity); with no error the
wheels take the ideal-rolling angles of the 1-D model (Appendix A). The
driven wheels share u in proportion to their normal forces N_i (measured
at the last plant step): f_i = u N_i / sum_j N_j rho_j, rho_j = |v_j| /
v_f its contact point's speed per unit path speed, so that the wheels'
power sum_i f_i |v_i| is u s_dot, the 1-D model's (virtual work), and every
wheel uses the same fraction of its friction (an equal split slips the
wheels that the pitch unloads first: measured on the case-study robot, the
front wheels at u = eta m g); its torque is f_i r_i.

Why these gains: 2 1/s and 4 1/s are slow next to the steering servo
(~10 ms) and the control period, and fast next to the path's curvature
changes (a few metres at ~1.5 m/s, > 1 s), so the body stays within
millimetres of r(s) while its turns follow the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import AddMultibodyPlant, ContactResults
from pydrake.systems.framework import LeafSystem, ValueProducer

from pfs_drake.control.allocation_program import AllocationProgram
from pfs_drake.model.dynamics import PathDynamics, path_acceleration
from pfs_drake.model.multibody import (
    REST_PENETRATION,
    SLIP_DAMPING,
    AddRobotModel,
    RobotModel,
    drake_plant_config,
    robot_actuators,
    rolling_radius,
)
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.plant_config import PlantConfig
from pfs_drake.scenario import BuiltScenario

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
# projection output layout
PROJECTION = ("s", "v", "lateral_error", "heading_error")


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def chassis_pose_2d(X: RigidTransform) -> tuple[float, float, float]:
    """(x, y, yaw) [m, m, rad] of a body pose."""
    p = X.translation()
    return float(p[0]), float(p[1]), float(RollPitchYaw(X.rotation()).yaw_angle())


def project(path: Path, x: float, y: float, yaw: float, vx: float, vy: float):
    """(s, v, e, e_psi) of a body at (x, y) [m] with yaw [rad] and horizontal
    velocity (vx, vy) [m/s] relative to `path` (the module docstring)."""
    s = path.closest_arc_length(x, y)
    q = path.point(s)
    e = (x - q.x) * (-q.ty) + (y - q.y) * q.tx
    denom = 1.0 - q.f * e
    v = (vx * q.tx + vy * q.ty) / denom
    return s, v, e, _wrap(yaw - q.theta)


class PathProjection(LeafSystem):
    """The path state of the multibody robot's chassis.

    Input ports `body_poses`, `body_spatial_velocities` (the plant's).
    Output ports `state` [s (m), v (m/s)], `pose` [x (m), y (m), yaw (rad)]
    (the chassis' true pose), `projection` [s, v, lateral error e (m),
    heading error e_psi (rad)].
    """

    def __init__(self, path: Path, chassis_index):
        super().__init__()
        self._path = path
        self._index = int(chassis_index)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()])
        )
        # One projection (a Newton solve) per change of the plant's state,
        # however many outputs and readers.
        self._cache = self.DeclareCacheEntry(
            "path projection [s, v, e, e_psi]",
            ValueProducer(
                allocate=AbstractValue.Make(np.zeros(4)).Clone,
                calc=self._calc_projection,
            ),
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )
        cached = {self._cache.ticket()}
        self.DeclareVectorOutputPort(
            "state", 2, self.CalcState, prerequisites_of_calc=cached
        )
        self.DeclareVectorOutputPort(
            "pose",
            3,
            self.CalcPose,
            prerequisites_of_calc={self.input_port_ticket(self._poses.get_index())},
        )
        self.DeclareVectorOutputPort(
            "projection", 4, self.CalcProjection, prerequisites_of_calc=cached
        )

    def _calc_projection(self, context, value):
        X = self._poses.Eval(context)[self._index]
        V = self._velocities.Eval(context)[self._index].translational()
        x, y, yaw = chassis_pose_2d(X)
        value.set_value(np.array(project(self._path, x, y, yaw, V[0], V[1])))

    def _projection(self, context) -> np.ndarray:
        return self._cache.Eval(context)

    def CalcState(self, context, output):
        output.SetFromVector(self._projection(context)[:2])

    def CalcPose(self, context, output):
        output.SetFromVector(chassis_pose_2d(self._poses.Eval(context)[self._index]))

    def CalcProjection(self, context, output):
        output.SetFromVector(self._projection(context))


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
    `projection` (`PathProjection`'s) and `body_state` (the model
    instance's state: the wheel rates the motors' limit reads, see
    `motor_torque`; the drive motors top out at robot.top_speed / r_i) and
    `wheel_contact` (`WheelSlip`'s: the normal forces of the last plant
    step, which split u over the driven wheels).
    Output ports `actuation` (the model instance's actuation: drive torques
    [N m], zero feed-forward on the steering actuators) and `desired_state`
    (the model instance's desired state: the steering angles [rad] and zero
    rates at the steering actuators, which the plant's implicit PD servos
    track).

    The twist law runs every `period` [s] (the control period: a projection
    per tick rather than per plant step) and holds its steering angles and
    speed ratios in the discrete state [delta_0..n-1, rho_0..n-1]; the
    torques follow u and the wheel rates at every plant step.
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        layout: DriveLayout,
        gains,
        num_states: int,
        period: float,
        initial,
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
        n = layout.num_actuators
        self._driven = [i for i, a in enumerate(layout.drive) if a is not None]
        n_w = robot.num_wheels
        held = np.concatenate([self.steering_at(initial), np.zeros(n_w + 2)])
        self._held = self.DeclareDiscreteState(held)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self.UpdateSteering)
        self.DeclareVectorOutputPort("actuation", n, self.CalcActuation)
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
        """The held state [delta, rho] of the twist law at `projection`
        (s, v, e, e_psi)."""
        delta, rho = twist_steering(self._path, self._robot, projection, self._gains)
        return np.concatenate([delta, rho])

    def UpdateSteering(self, context, discrete_state):
        projection = self._projection.Eval(context)
        s, v = projection[0], projection[1]
        u_now = float(self._u.Eval(context)[0])
        forces, u = np.zeros(self._robot.num_wheels), 0.0
        if self._allocation is not None:
            result = self._allocation.solve(s, v, u_now)
            if result.feasible:
                forces, u = result.u_wheel, u_now
        vdot = float(path_acceleration(self._path, self._robot, s, v, u_now))
        discrete_state.set_value(
            self._held,
            np.concatenate([self.steering_at(projection), forces, [u, vdot]]),
        )

    def CalcActuation(self, context, output):
        n_w = self._robot.num_wheels
        held = context.get_discrete_state(self._held).get_value()
        rho = held[n_w : 2 * n_w]
        allocated, u_allocated = held[2 * n_w : 3 * n_w], held[3 * n_w]
        vdot = held[3 * n_w + 1]
        u = float(self._u.Eval(context)[0])
        x = self._body_state.Eval(context)
        force = allocated
        if u != u_allocated or self._allocation is None:
            # What the allocation did not split (all of u without it, else
            # the change of u since its update) goes by normal load (read
            # only then: the contact results cost a call per step).
            load = self._contact.Eval(context)[n_w:]
            weight = np.zeros(n_w)
            weight[self._driven] = load[self._driven]
            if not np.sum(weight) > 0.0:
                weight[self._driven] = 1.0  # no contact yet: equal shares
            force = allocated + (u - u_allocated) * weight / float(weight @ rho)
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
        output.SetFromVector(tau)

    def CalcDesiredState(self, context, output):
        delta = context.get_discrete_state(self._held).get_value()
        n = self._layout.num_actuators
        x = np.zeros(2 * n)
        for i, a in enumerate(self._layout.steer):
            if a is not None:
                x[a] = delta[i]
        # The drive dampers' desired rates: each wheel's rolling rate at its
        # centre's ground speed along its heading (the chassis' twist at
        # the wheel; the world-frame layout of a free body's state).
        # Scalar arithmetic: this runs at every plant step.
        state = self._body_state.Eval(context).tolist()
        qw, qx, qy, qz, _, _, z = state[:7]
        wx, wy, wz, vx, vy, _ = state[self._nq : self._nq + 6]
        norm = qw * qw + qx * qx + qy * qy + qz * qz
        s = 2.0 / norm
        R = (
            (
                1 - s * (qy * qy + qz * qz),
                s * (qx * qy - qz * qw),
                s * (qx * qz + qy * qw),
            ),
            (
                s * (qx * qy + qz * qw),
                1 - s * (qx * qx + qz * qz),
                s * (qy * qz - qx * qw),
            ),
            (
                s * (qx * qz - qy * qw),
                s * (qy * qz + qx * qw),
                1 - s * (qx * qx + qy * qy),
            ),
        )
        yaw = math.atan2(R[1][0], R[0][0])
        for i, a in enumerate(self._layout.drive):
            if a is None:
                continue
            wheel = self._robot.wheels[i]
            b = (wheel.position[0], wheel.position[1], wheel.radius)
            ax, ay, az = (sum(R[k][j] * b[j] for j in range(3)) for k in range(3))
            # The centre's velocity p_dot + w x arm (horizontal components).
            cx = vx + wy * az - wz * ay
            cy = vy + wz * ax - wx * az
            heading = yaw + (
                state[self._layout.steer_q[i]] if wheel.steerable else wheel.steer_angle
            )
            ground = cx * math.cos(heading) + cy * math.sin(heading)
            # A wheel rolls on its radius less half its sinking (0.2 % on the
            # case study: without it the dampers braked 1.6 N per wheel at 2 m/s).
            depth = wheel.radius - (z + az)
            x[n + a] = ground / rolling_radius(wheel.radius, depth)
        output.SetFromVector(x)


class WheelSlip(LeafSystem):
    """Per wheel the contact's slip speed [m/s] and normal force [N] from
    the plant's contact results (0 for a wheel off the ground).

    Input port `contact_results`; output port `slip` [slip_0..n-1,
    normal_0..n-1].
    """

    def __init__(self, wheel_body_indices):
        super().__init__()
        self._wheel = {int(b): i for i, b in enumerate(wheel_body_indices)}
        self._n = len(self._wheel)
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self.DeclareVectorOutputPort("slip", 2 * self._n, self.CalcSlip)

    def CalcSlip(self, context, output):
        results = self._results.Eval(context)
        out = np.zeros(2 * self._n)
        for k in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(k)
            for body in (info.bodyA_index(), info.bodyB_index()):
                i = self._wheel.get(int(body))
                if i is not None:
                    out[i] = max(out[i], info.slip_speed())
                    out[self._n + i] += abs(info.contact_force()[2])
        output.SetFromVector(out)


class MultibodyBody:
    """The multibody robot inside a diagram under construction, with the
    ports of the path dynamics it replaces: input `u`, outputs `state`,
    `pose`; also `projection` and `slip` (`AddMultibodyRobot`)."""

    def __init__(self, plant, model: RobotModel, projection, drive, slip, initial):
        self.plant, self.model = plant, model
        self._inputs = {"u": drive.GetInputPort("u")}
        self._outputs = {
            "state": projection.GetOutputPort("state"),
            "pose": projection.GetOutputPort("pose"),
            "projection": projection.GetOutputPort("projection"),
            "slip": slip.GetOutputPort("slip"),
        }
        self._initial = initial

    def GetInputPort(self, name):
        return self._inputs[name]

    def GetOutputPort(self, name):
        return self._outputs[name]

    def SetInitialState(self, root_context) -> None:
        """The body on r(s0) at rest penetration, heading theta(s0), moving
        at v0 along the path, wheels spinning at v0 / r_i and steered at the
        twist law's angles (no start transient). `root_context`: the
        simulated diagram's."""
        path, robot, s0, v0, gains = self._initial
        q = path.point(s0)
        context = self.plant.GetMyMutableContextFromRoot(root_context)
        X = RigidTransform(
            RollPitchYaw(0.0, 0.0, q.theta), [q.x, q.y, -REST_PENETRATION]
        )
        self.plant.SetFreeBodyPose(context, self.model.chassis, X)
        self.plant.SetFreeBodySpatialVelocity(
            context,
            self.model.chassis,
            SpatialVelocity([0.0, 0.0, q.f * v0], [v0 * q.tx, v0 * q.ty, 0.0]),
        )
        delta, rho = twist_steering(path, robot, (s0, v0, 0.0, 0.0), gains)
        for i, joint in enumerate(self.model.steer_joints):
            if joint is not None:
                joint.set_angle(context, float(delta[i]))
            self.model.drive_joints[i].set_angular_rate(
                context, float(v0 * rho[i] / robot.wheels[i].radius)
            )


def AddMultibodyRobot(
    builder,
    path: Path,
    robot: Robot,
    config: PlantConfig,
    initial_state,
    period: float,
) -> MultibodyBody:
    """The multibody robot: the discrete plant "plant" and "scene_graph"
    (`AddMultibodyPlant`), "path_projection", "wheel_drive" (its twist law
    every `period` [s]), "wheel_slip"; `initial_state` (s0 [m], v0 [m/s]) is
    applied by `MultibodyBody.SetInitialState`."""
    plant, _ = AddMultibodyPlant(drake_plant_config(config), builder)
    model = AddRobotModel(plant, robot, config)
    plant.Finalize()
    robot_actuators(plant, model, robot)
    starts = {
        int(a.index()): k
        for k, a in enumerate(
            plant.get_joint_actuator(i)
            for i in plant.GetJointActuatorIndices(model.instance)
        )
    }

    def column(actuator):
        return None if actuator is None else starts[int(actuator.index())]

    nq = plant.num_positions(model.instance)

    def spin_index(joint) -> int:
        marker = np.zeros(plant.num_velocities())
        marker[joint.velocity_start()] = 1.0
        return nq + int(np.argmax(plant.GetVelocitiesFromArray(model.instance, marker)))

    layout = DriveLayout(
        drive=tuple(column(a) for a in model.drive_actuators),
        steer=tuple(column(a) for a in model.steer_actuators),
        num_actuators=plant.num_actuated_dofs(model.instance),
        spin=tuple(spin_index(j) for j in model.drive_joints),
        steer_q=tuple(
            None
            if j is None
            else int(
                np.argmax(
                    plant.GetPositionsFromArray(
                        model.instance,
                        np.eye(plant.num_positions())[j.position_start()],
                    )
                )
            )
            for j in model.steer_joints
        ),
        num_positions=nq,
    )
    gains = (config.lateral_gain, config.heading_gain)
    projection = builder.AddNamedSystem(
        "path_projection", PathProjection(path, model.chassis.index())
    )
    drive = builder.AddNamedSystem(
        "wheel_drive",
        WheelDrive(
            path,
            robot,
            layout,
            gains,
            nq + plant.num_velocities(model.instance),
            period,
            (initial_state[0], initial_state[1], 0.0, 0.0),
            allocation=(
                AllocationProgram(path, robot, formulation="socp")
                if config.wheel_forces == "allocation"
                else None
            ),
            # One plant step after the controller's tick: the update reads
            # the tick's new u (at the tick itself it would read the last).
            offset=config.time_step,
            spin_inertia=np.array(
                [
                    0.5 * config.wheel_mass * w.radius**2
                    + SLIP_DAMPING * config.time_step
                    for w in robot.wheels
                ]
            ),
        ),
    )
    builder.Connect(
        plant.get_state_output_port(model.instance),
        drive.GetInputPort("body_state"),
    )
    slip = builder.AddNamedSystem(
        "wheel_slip", WheelSlip([b.index() for b in model.wheels])
    )
    builder.Connect(
        plant.get_body_poses_output_port(), projection.GetInputPort("body_poses")
    )
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(),
        projection.GetInputPort("body_spatial_velocities"),
    )
    builder.Connect(
        projection.GetOutputPort("projection"), drive.GetInputPort("projection")
    )
    builder.Connect(
        drive.GetOutputPort("actuation"),
        plant.get_actuation_input_port(model.instance),
    )
    builder.Connect(
        drive.GetOutputPort("desired_state"),
        plant.get_desired_state_input_port(model.instance),
    )
    builder.Connect(
        plant.get_contact_results_output_port(),
        slip.GetInputPort("contact_results"),
    )
    builder.Connect(slip.GetOutputPort("slip"), drive.GetInputPort("wheel_contact"))
    s0, v0 = initial_state
    return MultibodyBody(
        plant, model, projection, drive, slip, (path, robot, s0, v0, gains)
    )


def AddPathDynamics(builder, built: BuiltScenario, initial_state=None):
    """The path dynamics (21) "path_dynamics" from (s0, v0) [m, m/s] (None:
    (0, v_A)); returns the system."""
    s0, v0 = initial_state or (0.0, built.v_start)
    return builder.AddNamedSystem(
        "path_dynamics", PathDynamics(built.path, built.robot, s0=s0, v0=v0)
    )


def AddRobotBody(builder, built: BuiltScenario, initial_state=None):
    """The diagram's plant, by `plant.model`: the path dynamics
    (`AddPathDynamics`), or the multibody robot (`AddMultibodyRobot`, which
    also exports `projection` and `wheel_slip`), from (s0, v0) [m, m/s]
    (None: (0, v_A)). Either has the input `u` and the outputs `state`
    [s, v] and `pose` [x, y, yaw]."""
    if built.plant is None or built.plant.model == "path_dynamics":
        return AddPathDynamics(builder, built, initial_state)
    body = AddMultibodyRobot(
        builder,
        built.path,
        built.robot,
        built.plant,
        initial_state or (0.0, built.v_start),
        built.controller.period,
    )
    builder.ExportOutput(body.GetOutputPort("projection"), "projection")
    builder.ExportOutput(body.GetOutputPort("slip"), "wheel_slip")
    return body


def multibody_summary(col: dict, scenario) -> dict:
    """Summary fields of the multibody robot from the log's columns `col`
    (name -> column) of a run of `scenario` (`plant.model: multibody`):
    the largest |lateral error| [m] and |heading error| [rad], the ticks on
    which some wheel's contact slips faster than `plant.slip_speed` [m/s],
    and the largest slip speed [m/s]."""
    slips = np.array([v for k, v in col.items() if k.endswith("_slip")])
    slipping = np.any(slips > scenario.plant.slip_speed, axis=0)
    return {
        "plant_model": "multibody",
        "max_lateral_error": float(np.max(np.abs(col["lateral_error"]))),
        "max_heading_error": float(np.max(np.abs(col["heading_error"]))),
        "slip_ticks": int(np.count_nonzero(slipping)),
        "slip_speed_threshold": scenario.plant.slip_speed,
        "max_slip_speed": float(np.max(slips)),
        "first_slip_time": (
            float(col["t"][np.argmax(slipping)]) if np.any(slipping) else None
        ),
    }
