"""Tests of the robot's multibody model (pfs_drake/model/multibody.py) and
the path projection it is measured by (`Path.closest_arc_length`).

Oracles: Drake's own composite mass properties of the parsed model against
the `robot:` section (mass, centre of mass, inertia), statics (the normal
forces of a robot at rest sum to m g), Newton's law for a straight roll in
closed form, dense sampling for the closest point, the 1-D model's wheel
kinematics (Appendix A) for the twist law's ideal-rolling angles.
"""

import math

import numpy as np
import pytest
from conftest import make_robot
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from pfs_drake.config import ScenarioError
from pfs_drake.control.wheels import wheel_kinematics
from pfs_drake.model.multibody import (
    REST_PENETRATION,
    SLIP_DAMPING,
    AddRobotModel,
    chassis_inertial,
    check_multibody_terrain,
    drake_plant_config,
    effective_mass,
    robot_actuators,
    rolling_radius,
    wheel_parts,
)
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Wheel
from pfs_drake.plant_config import PlantConfig
from pfs_drake.sim.multibody_diagram import project
from pfs_drake.sim.multibody_drive import motor_torque, twist_steering

# The closed forms below are checked at a 1 ms plant step (the default is
# 5 ms: `test_straight_roll_has_the_closed_form_acceleration` checks both).
CONFIG = PlantConfig(model="multibody", time_step=1e-3)
CURVE = Path([[0, 0], [3, 2], [6, -1], [9, 0]])


class RollingRates(LeafSystem):
    """The drive dampers' desired rates on a straight line along x: every
    wheel at the chassis' speed over its radius (steering held at 0)."""

    def __init__(self, plant, model, robot):
        super().__init__()
        order = [int(i) for i in plant.GetJointActuatorIndices(model.instance)]
        driven = [(a, w) for a, w in zip(model.drive_actuators, robot.wheels) if a]
        self._columns = [order.index(int(a.index())) for a, _ in driven]
        self._n = len(order)
        self._r = [w.radius for _, w in driven]
        nq = plant.num_positions(model.instance)
        self._vx = nq + 3  # the free body's [w, v] rates come first
        self._state = self.DeclareVectorInputPort(
            "state", nq + plant.num_velocities(model.instance)
        )
        self.DeclareVectorOutputPort("desired_state", 2 * self._n, self.Calc)

    def Calc(self, context, output):
        state = self._state.Eval(context)
        vx, depth = state[self._vx], -state[6]  # the chassis sinks delta
        x = np.zeros(2 * self._n)
        for column, r in zip(self._columns, self._r):
            x[self._n + column] = vx / rolling_radius(r, depth)
        output.SetFromVector(x)


def _plant(robot, config=CONFIG):
    builder = DiagramBuilder()
    from pydrake.multibody.plant import AddMultibodyPlant

    plant, _ = AddMultibodyPlant(drake_plant_config(config), builder)
    model = AddRobotModel(plant, robot, config)
    plant.Finalize()
    robot_actuators(plant, model, robot)
    rates = builder.AddSystem(RollingRates(plant, model, robot))
    builder.Connect(plant.get_state_output_port(model.instance), rates.get_input_port())
    builder.Connect(
        rates.get_output_port(), plant.get_desired_state_input_port(model.instance)
    )
    diagram = builder.Build()
    return diagram, plant, model


def _fix_inputs(plant, model, context, torques=None):
    n = plant.num_actuated_dofs(model.instance)
    u = np.zeros(n)
    order = [int(i) for i in plant.GetJointActuatorIndices(model.instance)]
    if torques is not None:
        for actuator, tau in zip(model.drive_actuators, torques):
            u[order.index(int(actuator.index()))] = tau
    plant.get_actuation_input_port(model.instance).FixValue(context, u)


ROBOTS = {
    "case_study": make_robot(cog_height=0.15),
    # Asymmetric wheels, one fixed and undriven, a full inertia matrix.
    "asymmetric": make_robot(
        cog_height=0.2,
        inertia=[[20.0, 0.5, 0.0], [0.5, 25.0, -0.3], [0.0, -0.3, 32.0]],
        wheels=[
            Wheel((0.25, 0.1), radius=0.06),
            Wheel((0.2, -0.14), radius=0.05),
            Wheel(
                (-0.2, 0.12),
                radius=0.05,
                driven=False,
                steerable=False,
                steer_angle=0.2,
            ),
            Wheel((-0.22, -0.12), radius=0.07),
        ],
    ),
}


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_mass_properties_match_the_robot_section(name):
    robot = ROBOTS[name]
    diagram, plant, model = _plant(robot)
    context = plant.CreateDefaultContext()
    bodies = plant.GetBodyIndices(model.instance)
    assert plant.CalcTotalMass(context) == pytest.approx(robot.mass, rel=1e-12)
    com = plant.CalcCenterOfMassPositionInWorld(context)
    np.testing.assert_allclose(com, [0.0, 0.0, robot.cog_height], atol=1e-12)
    M = plant.CalcSpatialInertia(context, plant.world_frame(), bodies)
    J = M.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()
    # Round-off of the parallel-axis sums on ~30 kg m^2 entries.
    np.testing.assert_allclose(J, robot.inertia, atol=1e-9)
    # The chassis itself: the remainder in closed form (its mass is m minus
    # the wheels' and forks').
    chassis = chassis_inertial(robot, CONFIG.wheel_mass)
    parts = [p for pair in wheel_parts(robot, CONFIG.wheel_mass) for p in pair]
    assert chassis.mass == pytest.approx(robot.mass - sum(p.mass for p in parts))
    body = model.chassis
    assert body.default_mass() == pytest.approx(chassis.mass, rel=1e-12)
    G = body.default_spatial_inertia()
    np.testing.assert_allclose(G.get_com(), chassis.com, atol=1e-12)
    Jc = G.Shift(G.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
    np.testing.assert_allclose(Jc, chassis.inertia, atol=1e-9)
    # One drive actuator per driven wheel, one steering servo per steered one.
    assert [a is not None for a in model.drive_actuators] == [
        w.driven for w in robot.wheels
    ]
    assert [j is not None for j in model.steer_joints] == [
        w.steerable for w in robot.wheels
    ]


def test_too_heavy_wheels_are_refused():
    robot = make_robot(mass=2.0, inertia=0.05)
    with pytest.raises(ValueError, match="plant.wheel_mass"):
        chassis_inertial(robot, 0.5)
    with pytest.raises(ValueError, match="robot.inertia"):
        chassis_inertial(make_robot(inertia=1e-3), 0.1)


def test_terrain_other_than_flat_is_refused():
    check_multibody_terrain("flat")
    for kind in ("plane", "grid"):
        with pytest.raises(ScenarioError, match=r"plant.model.*path.terrain"):
            check_multibody_terrain(kind)


def _run(robot, seconds, torques=None, drop=0.0):
    diagram, plant, model = _plant(robot)
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    _fix_inputs(plant, model, pc, torques)
    plant.SetFreeBodyPose(pc, model.chassis, RigidTransform([0.0, 0.0, drop]))
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(seconds)
    return plant, model, pc


def test_static_drop_settles_on_the_weight():
    robot = ROBOTS["case_study"]
    plant, model, context = _run(robot, 1.0, drop=0.005)
    results = plant.get_contact_results_output_port().Eval(context)
    forces = [
        abs(results.point_pair_contact_info(k).contact_force()[2])
        for k in range(results.num_point_pair_contacts())
    ]
    assert len(forces) == 4
    weight = robot.mass * robot.gravity
    # At rest the discrete solver's contact impulses balance gravity to its
    # convergence tolerance; 1 s is many relaxation times of the contact.
    assert sum(forces) == pytest.approx(weight, rel=1e-4)
    # The CoG over the wheels' centre: each carries a quarter.
    np.testing.assert_allclose(forces, weight / 4, rtol=1e-3)
    z = plant.GetFreeBodyPose(context, model.chassis).translation()[2]
    # The declared stiffness: sunk REST_PENETRATION (to 1 %).
    assert -z == pytest.approx(REST_PENETRATION, rel=1e-2)


# (plant step [s], relative tolerance): at 1 ms the wheels roll on r - delta
# (delta = REST_PENETRATION, 0.2 % of r) and the regularised friction of the
# discrete solver creeps by less than its stiction tolerance (1e-4 m/s, 0.01 %
# of v): 0.5 % covers both. The roll's deficit against the closed form grows
# linearly with the step beyond the d h lag inertia (measured: 0.17, 0.43, 1.1
# and 2.1 % at 1, 2, 5 and 10 ms): 1.5 % at the default 5 ms.
ROLL_TOLERANCES = [(1e-3, 5e-3), (5e-3, 1.5e-2)]


@pytest.mark.parametrize("time_step, rel", ROLL_TOLERANCES)
def test_straight_roll_has_the_closed_form_acceleration(time_step, rel):
    robot = ROBOTS["case_study"]
    config = PlantConfig(model="multibody", time_step=time_step)
    tau, T = 0.25, 2.0  # N m per wheel (20 N in all), s
    diagram, plant, model = _plant(robot, config)
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    _fix_inputs(plant, model, pc, [tau] * 4)
    plant.SetFreeBodyPose(
        pc, model.chassis, RigidTransform([0.0, 0.0, -REST_PENETRATION])
    )
    Simulator(diagram, context).AdvanceTo(T)
    v = plant.EvalBodySpatialVelocityInWorld(pc, model.chassis).translational()
    r = 0.05
    # Each disc's axle inertia and its damper's lag inertia d h (the desired
    # rate is the step's start).
    spin = 0.5 * config.wheel_mass * r**2 + SLIP_DAMPING * config.time_step
    a = 4 * tau / r / (robot.mass + 4 * spin / r**2)
    assert robot.mass + 4 * spin / r**2 == pytest.approx(
        effective_mass(robot, config), rel=1e-12
    )
    assert v[0] == pytest.approx(a * T, rel=rel)
    assert abs(v[1]) < 1e-6


def test_closest_arc_length_against_dense_sampling():
    rng = np.random.default_rng(3)
    grid = np.linspace(0.0, CURVE.length, 200_001)
    table = CURVE.position(grid)[:, :2]
    for _ in range(40):
        s_true = rng.uniform(0.0, CURVE.length)
        p = CURVE.position(s_true)[:2] + rng.normal(0.0, 0.05, 2)
        s = CURVE.closest_arc_length(*p)
        s_dense = grid[np.argmin(np.sum((table - p) ** 2, axis=1))]
        # The dense grid's spacing is 5e-5 m.
        assert s == pytest.approx(s_dense, abs=1e-4)
        # Newton's optimality: the offset is normal to the tangent.
        q = CURVE.point(s)
        assert abs((p[0] - q.x) * q.tx + (p[1] - q.y) * q.ty) < 1e-9
    # Beyond the goal: the straight continuation.
    end = CURVE.point(CURVE.length)
    beyond = (end.x + 0.3 * end.tx, end.y + 0.3 * end.ty)
    assert CURVE.closest_arc_length(*beyond) == pytest.approx(CURVE.length + 0.3)


def test_projected_speed_is_the_derivative_of_s():
    # A point moving off the path: v = (V . t) / (1 - kappa e) against a
    # central difference of the projected s.
    p0, V = np.array([3.0, 2.1]), np.array([1.2, -0.4])
    h = 1e-5
    s_plus = CURVE.closest_arc_length(*(p0 + h * V))
    s_minus = CURVE.closest_arc_length(*(p0 - h * V))
    _, v, e, _ = project(CURVE, *p0, 0.0, *V)
    assert abs(e) > 0.01
    assert v == pytest.approx((s_plus - s_minus) / (2 * h), rel=1e-6)


def test_twist_law_without_error_steers_the_ideal_rolling_angles():
    robot = make_robot()
    for s in (1.0, 4.0, 7.5):
        delta, rho = twist_steering(CURVE, robot, (s, 1.3, 0.0, 0.0), (2.0, 4.0))
        spin, steer = wheel_kinematics(CURVE, robot, s, 1.3)
        np.testing.assert_allclose(delta, steer, atol=1e-9)
        # rho: the contact point's speed per unit path speed = spin r / v.
        np.testing.assert_allclose(rho, spin * 0.05 / 1.3, rtol=1e-9)


def test_twist_law_turns_towards_the_path():
    robot = make_robot()
    straight = Path([[0, 0], [10, 0]])
    left, _ = twist_steering(straight, robot, (3.0, 1.0, 0.1, 0.0), (2.0, 4.0))
    # Left of the path: every wheel steers right by atan(k_e e / v).
    np.testing.assert_allclose(left, -math.atan(0.2), atol=1e-12)
    far, _ = twist_steering(straight, robot, (3.0, 1.0, 5.0, 0.0), (2.0, 4.0))
    np.testing.assert_allclose(far, -math.radians(30.0), atol=1e-12)


def test_slip_damper_holds_a_wheel_driven_past_friction():
    # 2 x eta m g of drive: the wheels slip, the dampers hold the slip at
    # (f - eta F) r / d per wheel, and the body accelerates at eta g at most.
    robot = ROBOTS["case_study"]
    tau = 2 * robot.friction * robot.mass * robot.gravity * 0.05 / 4
    plant, model, context = _run(robot, 1.0, torques=[tau] * 4, drop=-REST_PENETRATION)
    v = plant.EvalBodySpatialVelocityInWorld(context, model.chassis).translational()
    assert v[0] <= robot.friction * robot.gravity * 1.0 * (1 + 1e-3)
    results = plant.get_contact_results_output_port().Eval(context)
    slips = [
        results.point_pair_contact_info(k).slip_speed()
        for k in range(results.num_point_pair_contacts())
    ]
    # Excess ~17 N per wheel (35 N asked, eta F ~ 17.6 N) over d / r^2 =
    # 400 N s/m: ~4.4 cm/s; bounded far below the motors' runaway (8 m/s).
    assert 0.01 < max(slips) < 0.1


def test_motor_torque_tops_out():
    assert motor_torque(1.0, 50.0, 160.0) == 1.0
    assert motor_torque(1.0, 152.0, 160.0) == pytest.approx(0.5)
    assert motor_torque(1.0, 170.0, 160.0) == 0.0
    assert motor_torque(-1.0, 170.0, 160.0) == -1.0  # braking is never cut
    assert motor_torque(-1.0, -170.0, 160.0) == 0.0
