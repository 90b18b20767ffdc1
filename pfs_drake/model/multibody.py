"""The robot as a Drake multibody model: SDFormat text from the `robot:` section.

The chassis is a free body whose frame is the robot's body frame (x forward,
y left, origin at the CoG's projection on the ground, `model.robot.Robot`).
Each wheel i is two links at its position (x_i, y_i) and its radius r_i above
the ground: a light steering link (the fork) and the wheel, a disc whose
contact geometry is a sphere of radius r_i (one contact point under its
centre, whatever its camber). A steerable wheel's fork turns on a vertical
revolute joint `steer_{i}` with a PD-controlled actuator (the plant's
desired-state input, implicit in the discrete solver, so that a stiff
steering servo on a light fork stays stable at any step); a fixed wheel's
fork is welded at its `steer_angle`. A driven wheel spins on the revolute
joint `drive_{i}` (about the fork's y axis) with a torque actuator and a
slip damper (`SLIP_DAMPING`); an undriven one rolls freely.

The masses are split so that the whole model has the robot's mass m, its
centre of mass at (0, 0, l) (l = `cog_height`) and its inertia J about it
(`chassis_inertial`): the chassis carries what the wheels and forks do not.
The ground is a slab with its top face at z = 0 with the robot's friction coefficient on
both sides (Drake's combination of two equal coefficients is that
coefficient). Only flat ground is built (`check_multibody_terrain`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import AddContactMaterial, Box, ProximityProperties
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction, MultibodyPlantConfig

from pfs_drake.config import ScenarioError
from pfs_drake.model.robot import Robot
from pfs_drake.plant_config import PlantConfig

MODEL_NAME = "pfs_robot"
# The fork's mass as a fraction of its wheel's: light, so that the steering
# servo moves little inertia, but not zero (a massless link with a joint
# makes the mass matrix singular).
FORK_MASS_FRACTION = 0.25
# Steering servo gains of the PD-controlled actuators (implicit in SAP):
# the fork and wheel weigh ~0.1 kg with ~1e-4 kg m^2 about the steering
# axis, so p = 20 N m/rad, d = 0.5 N m s/rad settle a step within a few
# 1 ms steps; the ground exerts no torque about the axis (the contact point
# lies on it), so the servo only fights the wheel's own inertia.
STEER_P = 20.0  # N m/rad
STEER_D = 0.5  # N m s/rad
# The drive's traction control: a damper on the wheel's rate about the rate
# its ground speed rolls it at (the plant's implicit PD with p = 0, whose
# desired rate `WheelDrive` sets each step), which passes the commanded
# torque while the wheel rolls and resists its spinning up once it slips: a
# torque-driven wheel at the friction limit has nothing but its ~1e-4 kg m^2
# to stop it (measured without it: the case study's wheels ran to the
# motors' top rate within 0.3 s of the first slip). Its desired rate is the
# step's start, so an accelerating wheel lags it by alpha h: the damper then
# acts as an added inertia d h per wheel (`effective_mass`; measured in the
# straight roll at 1 N m s/rad: 2.7 % slower), which `WheelDrive` feeds
# forward with the wheel's own inertia. 1 N m s/rad: an excess of 1 N over
# a wheel's friction settles at a slip of 2.5 mm/s (d / r^2 = 400 N s/m on
# 5 cm); measured on the friction-saturated case study, 0.2 N m s/rad let
# the wheels slip at up to 0.2 m/s and the body off the path by 3.3 cm.
SLIP_DAMPING = 1.0  # N m s/rad
# The point contact's penetration at rest, delta = m g / (n k): 0.1 mm keeps
# the rolling radius r - delta within 0.2 % of r on 5 cm wheels (the 1-D
# model rolls on r), and is far from stiff enough to trouble SAP.
REST_PENETRATION = 1e-4  # m
# SAP's near-rigid threshold: Drake's default (1) softens a contact whose
# stiffness would act faster than ~the time step, which on the case-study
# robot (light wheels on a 60 kg chassis, 1 ms) sank the wheels 4.5 mm
# instead of REST_PENETRATION and rolled them on a 9 % smaller radius
# (measured 4.5 % faster than the closed-form roll); 0.1 keeps the declared
# stiffness (0.1 mm).
NEAR_RIGID_THRESHOLD = 0.1
# The ground slab, top face z = 0: wider than any scenario's coordinates.
GROUND_SIZE = 1e5  # m
GROUND_DEPTH = 1.0  # m


def check_multibody_terrain(terrain_type: str) -> None:
    """ScenarioError unless the terrain can be built as multibody ground."""
    if terrain_type != "flat":
        raise ScenarioError(
            f"plant.model multibody: path.terrain.type {terrain_type!r} is not "
            "built as multibody ground (only 'flat' is; use plant.model "
            "path_dynamics on terrain)"
        )


@dataclass(frozen=True)
class Part:
    """A rigid part in the chassis frame: mass [kg], centre of mass [m]
    (3,), inertia about it [kg m^2] (3, 3) in the chassis axes."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def _f(value) -> str:
    """A number for the SDFormat text, exactly (repr of the float)."""
    return repr(float(value))


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _shift(mass: float, d: np.ndarray) -> np.ndarray:
    """The parallel-axis term m (|d|^2 I - d d^T) [kg m^2]."""
    d = np.asarray(d, dtype=float)
    return mass * (d @ d * np.eye(3) - np.outer(d, d))


def wheel_parts(robot: Robot, wheel_mass: float) -> list[tuple[Part, Part]]:
    """Per wheel (wheel, fork) at rest (steering angle 0, or a fixed wheel's
    `steer_angle`): the wheel a uniform disc (I_axle = m r^2 / 2, the others
    m r^2 / 4), the fork a small sphere (2/5 m (r/2)^2), both centred at
    (x_i, y_i, r_i)."""
    parts = []
    for w in robot.wheels:
        r = w.radius
        centre = np.array([w.position[0], w.position[1], r])
        yaw = 0.0 if w.steerable else w.steer_angle
        R = _rot_z(yaw)
        disc = np.diag([0.25, 0.5, 0.25]) * wheel_mass * r**2
        m_f = FORK_MASS_FRACTION * wheel_mass
        parts.append(
            (
                Part(wheel_mass, centre, R @ disc @ R.T),
                Part(m_f, centre, 0.4 * m_f * (0.5 * r) ** 2 * np.eye(3)),
            )
        )
    return parts


def chassis_inertial(robot: Robot, wheel_mass: float) -> Part:
    """The chassis' mass, centre of mass and inertia such that chassis,
    wheels and forks together have the robot's mass m, centre of mass
    (0, 0, l) and inertia J about it.

    Raises ValueError naming plant.wheel_mass and robot.inertia when the
    wheels leave no physical chassis (no mass, or an inertia that is not
    positive definite or breaks the triangle inequality)."""
    parts = [p for pair in wheel_parts(robot, wheel_mass) for p in pair]
    m_c = robot.mass - sum(p.mass for p in parts)
    if m_c <= 0.05 * robot.mass:
        raise ValueError(
            f"plant.wheel_mass = {wheel_mass:g} kg: the wheels and forks weigh "
            f"{robot.mass - m_c:g} kg of robot.mass = {robot.mass:g} kg (at most "
            "95 % of it)"
        )
    c = np.array([0.0, 0.0, robot.cog_height])
    p_c = (robot.mass * c - sum(p.mass * p.com for p in parts)) / m_c
    J_c = robot.inertia - sum(p.inertia + _shift(p.mass, p.com - c) for p in parts)
    J_c = J_c - _shift(m_c, p_c - c)
    principal = np.linalg.eigvalsh(0.5 * (J_c + J_c.T))
    if principal.min() <= 0 or 2.0 * principal.max() > principal.sum() * (1 + 1e-12):
        raise ValueError(
            f"plant.wheel_mass = {wheel_mass:g} kg leaves the chassis the principal "
            f"inertias {np.round(principal, 6).tolist()} kg m^2, not a rigid body "
            "(robot.inertia is too small for its wheels)"
        )
    return Part(m_c, p_c, J_c)


def _inertial(part: Part, origin: np.ndarray) -> str:
    """An SDFormat <inertial> of `part`, its pose relative to a link at
    `origin` (the link's axes are the chassis'; a fixed wheel's are turned,
    which its inertia, given in the chassis axes, is rotated back for)."""
    x, y, z = np.asarray(part.com) - origin
    J = part.inertia
    return (
        f"<inertial><pose>{_f(x)} {_f(y)} {_f(z)} 0 0 0</pose>"
        f"<mass>{_f(part.mass)}</mass><inertia><ixx>{_f(J[0, 0])}</ixx>"
        f"<iyy>{_f(J[1, 1])}</iyy><izz>{_f(J[2, 2])}</izz>"
        f"<ixy>{_f(J[0, 1])}</ixy><ixz>{_f(J[0, 2])}</ixz><iyz>{_f(J[1, 2])}</iyz>"
        "</inertia></inertial>"
    )


def effective_mass(robot: Robot, config: PlantConfig) -> float:
    """The mass [kg] a straight roll accelerates under the wheels' total
    traction: m plus, per driven wheel, its spin inertia and its slip
    damper's lag inertia (SLIP_DAMPING h) over r^2 (undriven: the spin
    inertia only)."""
    extra = 0.0
    for w in robot.wheels:
        inertia = 0.5 * config.wheel_mass * w.radius**2
        if w.driven:
            inertia += SLIP_DAMPING * config.time_step
        extra += inertia / w.radius**2
    return robot.mass + extra


def rolling_radius(radius: float, depth: float) -> float:
    """The radius [m] a wheel of `radius` [m] sunk `depth` [m] into the
    ground rolls on: Drake's point contact sits halfway down the overlap,
    at radius - depth / 2 from the wheel's centre."""
    return radius - 0.5 * max(depth, 0.0)


def drake_plant_config(config: PlantConfig) -> MultibodyPlantConfig:
    """Drake's MultibodyPlantConfig of the `plant:` section: a discrete plant
    at `time_step` solved by SAP with its "lagged" approximation (friction
    bounded by the previous step's normal force), and the section's contact
    model. Why lagged and not "sap" or "similar": their convex friction
    makes a sliding contact separate at mu times its slip speed (the
    "gliding" of the convex formulation); a wheel slipping at the friction
    limit then lifts the body (measured: a straight roll at u = eta m g hops
    up to 2 mm within 0.4 s with either, and stays at rest penetration with
    "lagged")."""
    return MultibodyPlantConfig(
        time_step=config.time_step,
        discrete_contact_approximation="lagged",
        contact_model=config.contact,
        sap_near_rigid_threshold=NEAR_RIGID_THRESHOLD,
    )


def contact_stiffness(robot: Robot) -> float:
    """The point contact stiffness k [N/m] of each wheel: the robot at rest
    on n_w wheels sinks REST_PENETRATION."""
    return robot.mass * robot.gravity / (robot.num_wheels * REST_PENETRATION)


def chassis_height(robot: Robot) -> float:
    """The chassis visual's height [m]: twice the CoG height less its 2 cm
    clearance, at least 5 cm (only drawn: the inertia is `chassis_inertial`)."""
    return max(0.05, 2.0 * robot.cog_height - 0.02)


def robot_sdformat(robot: Robot, config: PlantConfig) -> str:
    """The SDFormat 1.9 text of the robot (see the module docstring)."""
    chassis = chassis_inertial(robot, config.wheel_mass)
    mu = robot.friction
    k = contact_stiffness(robot)
    xy = np.asarray(robot.footprint)
    size = xy.max(axis=0) - xy.min(axis=0)
    mid = 0.5 * (xy.max(axis=0) + xy.min(axis=0))
    height = chassis_height(robot)
    links = [
        '<link name="chassis">'
        + _inertial(chassis, np.zeros(3))
        + f'<visual name="body"><pose>{_f(mid[0])} {_f(mid[1])} '
        f"{_f(0.02 + 0.5 * height)} 0 0 0</pose><geometry><box><size>"
        f"{_f(size[0])} {_f(size[1])} {_f(height)}</size></box></geometry></visual>"
        "</link>"
    ]
    joints = []
    for i, (w, (disc, fork)) in enumerate(
        zip(robot.wheels, wheel_parts(robot, config.wheel_mass))
    ):
        r = w.radius
        centre = disc.com
        yaw = 0.0 if w.steerable else w.steer_angle
        pose = f"{_f(centre[0])} {_f(centre[1])} {_f(centre[2])} 0 0 {_f(yaw)}"
        # Inertias are given in the chassis axes: back into the link's.
        R = _rot_z(yaw)
        local = [Part(p.mass, p.com, R.T @ p.inertia @ R) for p in (fork, disc)]
        links.append(
            f'<link name="fork_{i}"><pose>{pose}</pose>'
            + _inertial(local[0], centre)
            + "</link>"
        )
        links.append(
            f'<link name="wheel_{i}"><pose>{pose}</pose>'
            + _inertial(local[1], centre)
            + f'<collision name="tyre_{i}"><geometry><sphere><radius>{_f(r)}'
            "</radius></sphere></geometry><drake:proximity_properties>"
            f"<drake:mu_dynamic>{_f(mu)}</drake:mu_dynamic>"
            f"<drake:mu_static>{_f(mu)}</drake:mu_static>"
            "<drake:point_contact_stiffness>"
            f"{_f(2.0 * k)}</drake:point_contact_stiffness>"
            "</drake:proximity_properties></collision>"
            f'<visual name="tyre_{i}"><pose>0 0 0 1.5707963267948966 0 0</pose>'
            f"<geometry><cylinder><radius>{_f(r)}</radius><length>{_f(0.4 * r)}"
            "</length></cylinder></geometry></visual></link>"
        )
        if w.steerable:
            joints.append(
                f'<joint name="steer_{i}" type="revolute"><parent>chassis</parent>'
                f"<child>fork_{i}</child><axis><xyz>0 0 1</xyz><limit>"
                "<effort>1000</effort></limit></axis>"
                f'<drake:controller_gains p="{_f(STEER_P)}" d="{_f(STEER_D)}"/></joint>'
            )
        else:
            joints.append(
                f'<joint name="steer_{i}" type="fixed"><parent>chassis</parent>'
                f"<child>fork_{i}</child></joint>"
            )
        effort = "<effort>1e6</effort>" if w.driven else "<effort>0</effort>"
        damper = (
            f'<drake:controller_gains p="0" d="{_f(SLIP_DAMPING)}"/>'
            if w.driven
            else ""
        )
        joints.append(
            f'<joint name="drive_{i}" type="revolute"><parent>fork_{i}</parent>'
            f"<child>wheel_{i}</child><axis><xyz>0 1 0</xyz><limit>{effort}"
            f"</limit></axis>{damper}</joint>"
        )
    return (
        '<?xml version="1.0"?>\n<sdf version="1.9" xmlns:drake="http://drake.mit.edu">'
        f'<model name="{MODEL_NAME}">' + "".join(links + joints) + "</model></sdf>"
    )


@dataclass
class RobotModel:
    """The robot's pieces inside a MultibodyPlant (`AddRobotModel`).

    Attributes:
        instance: the model instance.
        chassis: the chassis body (its frame is the robot's body frame).
        wheels: per wheel its wheel body.
        steer_joints: per wheel its steering joint (None: a fixed wheel).
        drive_joints: per wheel its drive joint.
        drive_actuators: per wheel its drive actuator (None: undriven).
        steer_actuators: per wheel its steering actuator (None: fixed).
        radii: per wheel its radius [m].
    """

    instance: object
    chassis: object
    wheels: list
    steer_joints: list
    drive_joints: list
    drive_actuators: list
    steer_actuators: list
    radii: np.ndarray


def AddRobotModel(plant, robot: Robot, config: PlantConfig) -> RobotModel:
    """Parse `robot_sdformat(robot, config)` into `plant` (not finalized) and
    register the flat ground with the robot's friction; returns the
    `RobotModel` (its actuators are looked up after `plant.Finalize()` by
    `robot_actuators`)."""
    (instance,) = Parser(plant).AddModelsFromString(
        robot_sdformat(robot, config), "sdf"
    )
    mu = robot.friction
    ground = ProximityProperties()
    # Tyre and ground stiffnesses act in series: 2 k each makes k.
    AddContactMaterial(
        point_stiffness=2.0 * contact_stiffness(robot),
        friction=CoulombFriction(mu, mu),
        properties=ground,
    )
    # A thick slab rather than a HalfSpace: the same point contact, without
    # Drake's notice that half spaces take no part in deformable contact.
    plant.RegisterCollisionGeometry(
        plant.world_body(),
        RigidTransform([0.0, 0.0, -0.5 * GROUND_DEPTH]),
        Box(GROUND_SIZE, GROUND_SIZE, GROUND_DEPTH),
        "ground",
        ground,
    )
    n = robot.num_wheels
    steer = [
        plant.GetJointByName(f"steer_{i}", instance) if w.steerable else None
        for i, w in enumerate(robot.wheels)
    ]
    return RobotModel(
        instance=instance,
        chassis=plant.GetBodyByName("chassis", instance),
        wheels=[plant.GetBodyByName(f"wheel_{i}", instance) for i in range(n)],
        steer_joints=steer,
        drive_joints=[plant.GetJointByName(f"drive_{i}", instance) for i in range(n)],
        drive_actuators=[],
        steer_actuators=[],
        radii=np.array([w.radius for w in robot.wheels]),
    )


def robot_actuators(plant, model: RobotModel, robot: Robot) -> None:
    """Fill `model.drive_actuators` and `model.steer_actuators` (after
    `Finalize`): the actuators are those of the joints of the same name."""
    by_joint = {}
    for index in plant.GetJointActuatorIndices(model.instance):
        actuator = plant.get_joint_actuator(index)
        by_joint[actuator.joint().name()] = actuator
    model.drive_actuators = [
        by_joint.get(f"drive_{i}") if w.driven else None
        for i, w in enumerate(robot.wheels)
    ]
    model.steer_actuators = [
        by_joint.get(f"steer_{i}") if w.steerable else None
        for i, w in enumerate(robot.wheels)
    ]
