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
driven wheels' forces are the wheel-force allocation (81) of u at the
controller's sample (`plant.wheel_forces: allocation`, one SOCP per tick
shared with the logged allocation, `MemoAllocation`), else (or where it is
infeasible) u shared in proportion to the measured normal forces N_i:
f_i = u N_i / sum_j N_j rho_j, rho_j = |v_j| / v_f its contact point's
speed per unit path speed, so that the wheels' power sum_i f_i |v_i| is
u s_dot, the 1-D model's (virtual work), and every wheel uses the same
fraction of its friction (an equal split slips the wheels that the pitch
unloads first: measured on the case-study robot, the front wheels at
u = eta m g); its torque is f_i r_i. All of it runs once per control tick
(`WheelDrive`); at the plant step only the slip dampers' desired rates, a
held linear map of the body's state.

Why these gains: 2 1/s and 4 1/s are slow next to the steering servo
(~10 ms) and the control period, and fast next to the path's curvature
changes (a few metres at ~1.5 m/s, > 1 s), so the body stays within
millimetres of r(s) while its turns follow the path.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import AddMultibodyPlant, ContactResults
from pydrake.systems.framework import LeafSystem, ValueProducer

from pfs_drake.control.allocation_program import AllocationProgram
from pfs_drake.model.dynamics import PathDynamics
from pfs_drake.model.multibody import (
    REST_PENETRATION,
    SLIP_DAMPING,
    AddRobotModel,
    RobotModel,
    drake_plant_config,
    robot_actuators,
)
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.plant_config import PlantConfig
from pfs_drake.scenario import BuiltScenario
from pfs_drake.sim.multibody_drive import (
    DriveLayout,
    MemoAllocation,
    WheelDrive,
    twist_steering,
)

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


class WheelJoints(LeafSystem):
    """Per wheel the plant's joint state: the drive joint's rate [rad/s]
    (positive rolling forward) and the steering joint's angle [rad] in the
    body frame, in (-pi, pi] (a fixed wheel: its `steer_angle`); the
    multibody run's `w{i}_spin`, `w{i}_steer` (the path dynamics' are the 1-D
    kinematics of (s, v)).

    Input port `body_state` (the model instance's state); output port
    `wheel_joints` [spin_0..n-1, steer_0..n-1]. Evaluated only where read
    (the log, at the control period).
    """

    def __init__(self, robot: Robot, layout: DriveLayout, num_states: int):
        super().__init__()
        self._spin, self._steer_q = layout.spin, layout.steer_q
        self._fixed = [w.steer_angle for w in robot.wheels]
        self._state = self.DeclareVectorInputPort("body_state", num_states)
        self.DeclareVectorOutputPort(
            "wheel_joints", 2 * robot.num_wheels, self.CalcWheelJoints
        )

    def CalcWheelJoints(self, context, output):
        x = self._state.Eval(context)
        spin = [x[k] for k in self._spin]
        steer = [
            self._fixed[i] if k is None else _wrap(float(x[k]))
            for i, k in enumerate(self._steer_q)
        ]
        output.SetFromVector(np.concatenate([spin, steer]))


class MultibodyBody:
    """The multibody robot inside a diagram under construction, with the
    ports of the path dynamics it replaces: input `u`, outputs `state`,
    `pose`; also `projection` and `slip` (`AddMultibodyRobot`)."""

    def __init__(
        self, plant, model: RobotModel, projection, drive, slip, joints, initial
    ):
        self.plant, self.model, self.drive = plant, model, drive
        self._inputs = {
            "u": drive.GetInputPort("u"),
            "sample": drive.GetInputPort("sample"),
        }
        self._outputs = {
            "state": projection.GetOutputPort("state"),
            "pose": projection.GetOutputPort("pose"),
            "projection": projection.GetOutputPort("projection"),
            "slip": slip.GetOutputPort("slip"),
            "wheel_joints": joints.GetOutputPort("wheel_joints"),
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
            allocation=(
                AllocationProgram(path, robot, formulation="socp")
                if config.wheel_forces == "allocation"
                else None
            ),
            # Half a plant step after the controller's tick: the update
            # reads the tick's new u (at the tick itself it would read the
            # last), and the plant's next step applies its split.
            offset=0.5 * config.time_step,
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
    joints = builder.AddNamedSystem(
        "wheel_joints",
        WheelJoints(robot, layout, nq + plant.num_velocities(model.instance)),
    )
    builder.Connect(
        plant.get_state_output_port(model.instance),
        joints.GetInputPort("body_state"),
    )
    return MultibodyBody(
        plant, model, projection, drive, slip, joints, (path, robot, s0, v0, gains)
    )


def ConnectMultibodyDrive(builder, body, ctrl, allocation=None) -> None:
    """Feed the multibody drive the controller `ctrl`'s sample (its
    allocation splits u at it) and, with the diagram's logged
    `WheelAllocation` `allocation` (None: none), let both share one
    `MemoAllocation` of its program: one SOCP per tick instead of two."""
    builder.Connect(ctrl.GetOutputPort("sampled_state"), body.GetInputPort("sample"))
    if (
        allocation is not None
        and body.drive._allocation is not None
        and allocation.program.formulation == "socp"
    ):
        shared = MemoAllocation(allocation.program)
        allocation.program = shared
        body.drive.set_allocation(shared)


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
    builder.ExportOutput(body.GetOutputPort("wheel_joints"), "wheel_joints")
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
