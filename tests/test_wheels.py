"""Tests of the wheel inverse kinematics (spec 2.1, Appendix A).

Oracles: textbook Ackermann geometry on circles (closed forms), the
instantaneous-centre condition (1) by line intersection, and the skid
program's rolling directions (`ContactModel`, written independently).
"""

import numpy as np
import pytest
from conftest import circle_path, make_robot
from hypothesis import given, settings
from hypothesis import strategies as st

from pfs_drake.control.wheels import (
    WheelKinematics,
    contact_velocities,
    logged_wheel_kinematics,
    wheel_kinematics,
)
from pfs_drake.model.contact import ContactModel
from pfs_drake.model.path import Path, PlaneTerrain
from pfs_drake.model.robot import Wheel

CURVE = Path([[0, 0], [3, 2], [6, -1], [9, 0]])


def test_straight_path_equal_spin_zero_steer():
    robot = make_robot()
    path = Path([[0, 0], [10, 0]])
    for v in (1.5, -0.7):
        spin, steer = wheel_kinematics(path, robot, 4.0, v)
        np.testing.assert_allclose(spin, v / 0.05, rtol=1e-12)  # r_w = 0.05 m
        np.testing.assert_allclose(steer, 0.0, atol=1e-12)


@pytest.mark.parametrize("R", [3.0, -2.0])
def test_circle_textbook_ratios(R):
    # Turning about a centre at signed distance R on the body's left (R > 0
    # turns left): a wheel at (x, y) is at distance sqrt((R - y)^2 + x^2) from
    # the centre, so its spin is v sqrt((R - y)^2 + x^2) / (|R| r_w) and its
    # steering angle atan(x / (R - y)).
    if R > 0:
        path = circle_path(R)
    else:  # clockwise arc: a right turn, f = 1 / R < 0
        th = np.linspace(0.0, 1.5 * np.pi, 49)
        path = Path(
            np.column_stack([-R * np.cos(th), R * np.sin(th)]), end_curvature="free"
        )
    robot = make_robot(
        wheels=[
            Wheel((0.2, 0.12), radius=0.05),
            Wheel((0.2, -0.12), radius=0.05),
            Wheel((-0.2, 0.12), radius=0.08),
            Wheel((-0.2, -0.12), radius=0.08),
        ]
    )
    s, v = 0.5 * path.length, 1.3
    assert path.f(s) == pytest.approx(1.0 / R, rel=1e-6)
    spin, steer = wheel_kinematics(path, robot, s, v)
    x, y = robot.wheel_positions.T
    r_w = np.array([w.radius for w in robot.wheels])
    # The spline circle's curvature is exact to ~1e-7 relative.
    np.testing.assert_allclose(spin, v * np.hypot(R - y, x) / (abs(R) * r_w), rtol=1e-6)
    np.testing.assert_allclose(steer, np.arctan(x / (R - y)), atol=1e-6)
    # Inner/outer ratios (front axle, equal radii).
    inner, outer = (0, 1) if R > 0 else (1, 0)
    assert spin[inner] / spin[outer] == pytest.approx(
        np.hypot(abs(R) - 0.12, 0.2) / np.hypot(abs(R) + 0.12, 0.2), rel=1e-6
    )


def _axis_lines(path, robot, s):
    """Point on and direction of each wheel's axle line, in the world (x, y)."""
    _, steer = wheel_kinematics(path, robot, s, 1.0)
    p0 = path.position(s)[:2]
    theta = float(path.theta(s))
    c, sn = np.cos(theta), np.sin(theta)
    Rb = np.array([[c, -sn], [sn, c]])
    points = p0 + robot.wheel_positions @ Rb.T
    rolling = np.column_stack([np.cos(theta + steer), np.sin(theta + steer)])
    return points, rolling @ np.array([[0.0, 1.0], [-1.0, 0.0]])  # rotate +90 deg


@pytest.mark.parametrize("s", [1.0, 2.5, 4.0, 6.0, 8.0])
def test_rolling_compatibility_one_instantaneous_centre(s):
    # (1): all wheel axle lines meet in one point. Least-squares intersection
    # of the lines, then every line's distance to it must vanish (rounding:
    # ~1e-12 relative to the ~1-10 m centre distance), and the point is
    # r(s) + j / f(s), the centre of curvature.
    robot = make_robot(
        wheels=[
            Wheel((x, y))
            for x, y in [
                (0.3, 0.1),
                (0.25, -0.15),
                (-0.2, 0.2),
                (-0.1, -0.12),
                (0.0, 0.3),
            ]
        ]
    )
    points, axes = _axis_lines(CURVE, robot, s)
    normals = axes @ np.array([[0.0, -1.0], [1.0, 0.0]])  # normal of each line
    centre, *_ = np.linalg.lstsq(normals, np.sum(normals * points, axis=1), rcond=None)
    distances = np.abs(np.sum(normals * (centre - points), axis=1))
    radius = 1.0 / abs(float(CURVE.f(s)))
    assert distances.max() < 1e-9 * max(radius, 1.0)
    expected = CURVE.position(s)[:2] + CURVE.frame(s)[:2, 1] / float(CURVE.f(s))
    np.testing.assert_allclose(centre, expected, atol=1e-8 * radius)


def test_agrees_with_contact_model_rolling_directions():
    # The skid/allocation model's e_i (in path (t, j) axes) must be the
    # kinematic steering direction; also on terrain and with the body turned
    # against the tangent (theta_offset).
    for path in (
        CURVE,
        Path([[0, 0], [3, 2], [6, -1], [9, 0]], terrain=PlaneTerrain(0.05, -0.03)),
        Path([[0, 0], [3, 2], [6, -1], [9, 0]], theta_offset=0.4),
    ):
        robot = make_robot(cog_height=0.2)
        model = ContactModel(path, robot)
        for s in (1.5, 4.0, 7.5):
            _, steer = wheel_kinematics(path, robot, s, 1.0)
            e = model.rolling_directions(s)
            angle_in_path = steer + path.theta_offset
            np.testing.assert_allclose(
                np.column_stack([np.cos(angle_in_path), np.sin(angle_in_path)]),
                e,
                atol=1e-9,
            )


def test_theta_offset_steers_against_the_body():
    # The body turned by +90 deg against the tangent drives sideways: on a
    # straight path every wheel points along the tangent, i.e. at -90 deg from
    # the body x-axis, and spins at v / r_w.
    path = Path([[0, 0], [10, 0]], theta_offset=np.pi / 2)
    spin, steer = wheel_kinematics(path, make_robot(), 5.0, 2.0)
    np.testing.assert_allclose(steer, -np.pi / 2, atol=1e-12)
    np.testing.assert_allclose(spin, 2.0 / 0.05, rtol=1e-12)


def test_fixed_wheels_keep_their_angle():
    # A rear axle of fixed wheels (mounting angle 0) on a left circle of
    # radius R: the steering angle stays 0, the spin is the rolling component
    # of the contact velocity, v (1 - y / R) / r_w (its side slip v x / R does
    # not turn the wheel).
    R = 3.0
    path = circle_path(R)
    wheels = [
        Wheel((0.2, 0.12)),
        Wheel((0.2, -0.12)),
        Wheel((-0.2, 0.12), steerable=False),
        Wheel((-0.2, -0.12), steerable=False),
    ]
    robot = make_robot(wheels=wheels)
    spin, steer = wheel_kinematics(path, robot, 0.5 * path.length, 1.0)
    np.testing.assert_allclose(steer[2:], 0.0, atol=1e-15)
    np.testing.assert_allclose(
        spin[2:], (1.0 - np.array([0.12, -0.12]) / R) / 0.05, rtol=1e-6
    )
    assert steer[0] == pytest.approx(np.arctan(0.2 / (R - 0.12)), abs=1e-6)


def test_contact_velocities_flat_formula():
    # w_i = t + f k x R(theta) x_i^B on flat ground (spec 2.1), per unit speed.
    robot = make_robot()
    s = 3.3
    w = contact_velocities(CURVE, robot, s)
    t = CURVE.tangent(s)
    f = float(CURVE.f(s))
    R = CURVE.body_rotation(s)
    for i, (x, y) in enumerate(robot.wheel_positions):
        r = R @ np.array([x, y, 0.0])
        np.testing.assert_allclose(
            w[i], t + f * np.array([-r[1], r[0], 0.0]), atol=1e-12
        )


@settings(max_examples=30, deadline=None)
@given(
    x=st.floats(-0.5, 0.5),
    y=st.floats(-0.4, 0.4),
    R=st.sampled_from([1.5, 3.0, 6.0]),
    v=st.floats(-3.0, 3.0),
)
def test_circle_any_wheel_position(x, y, R, v):
    # The closed forms hold for a wheel anywhere (within the turning radius).
    path = _CIRCLES[R]
    robot = make_robot(wheels=[Wheel((x, y))])
    spin, steer = wheel_kinematics(path, robot, 0.5 * path.length, v)
    assert spin[0] == pytest.approx(
        v * np.hypot(R - y, x) / (R * 0.05), rel=1e-6, abs=1e-9
    )
    assert steer[0] == pytest.approx(np.arctan2(x, R - y), abs=1e-6)


_CIRCLES = {R: circle_path(R) for R in (1.5, 3.0, 6.0)}


def test_vectorised_over_states():
    robot = make_robot()
    s = np.array([1.0, 4.0, 7.0])
    v = np.array([0.5, 1.0, -2.0])
    spin, steer = wheel_kinematics(CURVE, robot, s, v)
    assert spin.shape == steer.shape == (3, 4)
    for k in range(3):
        sp, stv = wheel_kinematics(CURVE, robot, s[k], v[k])
        np.testing.assert_allclose(spin[k], sp, rtol=1e-13)
        np.testing.assert_allclose(steer[k], stv, rtol=1e-13)


def test_wheel_kinematics_system():
    robot = make_robot()
    dut = WheelKinematics(CURVE, robot)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("state").FixValue(context, [4.0, 1.7])
    spin, steer = wheel_kinematics(CURVE, robot, 4.0, 1.7)
    np.testing.assert_allclose(
        dut.GetOutputPort("spin").Eval(context), spin, rtol=1e-14
    )
    np.testing.assert_allclose(
        dut.GetOutputPort("steer").Eval(context), steer, rtol=1e-14
    )
    assert dut.HasDirectFeedthrough(0, 0) and dut.HasDirectFeedthrough(0, 1)


@pytest.mark.parametrize("case", ["offset", "fixed_wheels", "beyond_end", "terrain"])
def test_wheel_kinematics_system_matches_the_function(case):
    # The system's flat-ground closed form (scalar Path.point) against the
    # vectorised general form, where they could part: a body offset, fixed
    # wheels, the straight continuation past s_f, and (general branch) terrain.
    robot = (
        make_robot(
            wheels=[
                Wheel((0.2, 0.12)),
                Wheel((0.2, -0.12)),
                Wheel((-0.2, 0.12), steerable=False, steer_angle=0.1),
                Wheel((-0.2, -0.12), steerable=False),
            ]
        )
        if case == "fixed_wheels"
        else make_robot(cog_height=0.2)
    )
    path = {
        "offset": Path(CURVE.waypoints, theta_offset=0.4),
        "fixed_wheels": CURVE,
        "beyond_end": CURVE,
        "terrain": Path(CURVE.waypoints, terrain=PlaneTerrain(0.05, -0.03)),
    }[case]
    dut = WheelKinematics(path, robot)
    context = dut.CreateDefaultContext()
    for s, v in (
        ([1.3, 0.8], [4.0, -1.2], [path.length + 0.5, 0.6])
        if case == "beyond_end"
        else ([1.3, 0.8], [4.0, -1.2], [6.6, 2.0])
    ):
        dut.GetInputPort("state").FixValue(context, [s, v])
        spin, steer = wheel_kinematics(path, robot, s, v)
        # Rounding only: the two forms evaluate the same spline differently.
        np.testing.assert_allclose(
            dut.GetOutputPort("spin").Eval(context),
            spin,
            rtol=1e-10,
            atol=1e-10,
            err_msg=f"{case} s={s}",
        )
        np.testing.assert_allclose(
            dut.GetOutputPort("steer").Eval(context),
            steer,
            rtol=0,
            atol=1e-10,
            err_msg=f"{case} s={s}",
        )


@pytest.mark.parametrize("s, v, field", [(np.nan, 1.0, "s"), (1.0, np.inf, "v")])
def test_bad_inputs(s, v, field):
    with pytest.raises(ValueError, match=rf"wheel kinematics: {field} must be finite"):
        wheel_kinematics(CURVE, make_robot(), s, v)


@pytest.mark.parametrize("terrain", [None, PlaneTerrain(0.05, -0.03)])
def test_logged_wheel_kinematics_equal_the_system(terrain):
    # The log's wheel columns are computed after the run from the logged state
    # (the diagram carries no kinematics system): they must be what the system
    # outputs, to the bit on flat ground (same scalar closed form per row) and
    # to rounding on terrain (the vectorised form over rows vs one row).
    robot = make_robot(cog_height=0.2)
    path = Path(CURVE.waypoints, terrain=terrain)
    s = np.array([0.0, 1.3, 4.0, 6.6, path.length, path.length + 0.5])
    v = np.array([0.0, 0.8, -1.2, 2.0, 0.3, 0.6])
    spin, steer = logged_wheel_kinematics(path, robot, s, v)
    dut = WheelKinematics(path, robot)
    context = dut.CreateDefaultContext()
    for k in range(len(s)):
        dut.GetInputPort("state").FixValue(context, [s[k], v[k]])
        rtol = 0.0 if terrain is None else 1e-13
        np.testing.assert_allclose(
            spin[:, k], dut.GetOutputPort("spin").Eval(context), rtol=rtol, atol=0
        )
        np.testing.assert_allclose(
            steer[:, k], dut.GetOutputPort("steer").Eval(context), rtol=rtol, atol=0
        )
