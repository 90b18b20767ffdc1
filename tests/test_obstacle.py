"""Tests for pfs_drake.model.obstacle: the true obstacle motion."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from paper_case import (
    PAPER_OBSTACLE_MOTION,
    PAPER_OBSTACLE_SIDE,
    paper_obstacle_footprint,
)
from pfs_drake.model.obstacle import ObstacleMotion

finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)


def _closed_form(motion, t):
    """The kinematics written out per component, independent of the module."""
    x = (
        motion.position[0]
        + motion.velocity[0] * t
        + 0.5 * motion.acceleration[0] * t**2
    )
    y = (
        motion.position[1]
        + motion.velocity[1] * t
        + 0.5 * motion.acceleration[1] * t**2
    )
    return np.array([x, y, motion.yaw + motion.yaw_rate * t])


def test_paper_values():
    dut = PAPER_OBSTACLE_MOTION
    np.testing.assert_array_equal(dut.position, [4.0, 7.0])
    np.testing.assert_array_equal(dut.velocity, [0.04, -0.075])
    np.testing.assert_array_equal(dut.acceleration, [0.094, -0.041])
    footprint = paper_obstacle_footprint()
    assert footprint.area == pytest.approx(PAPER_OBSTACLE_SIDE**2, rel=1e-12)
    np.testing.assert_allclose(footprint.centroid, [0.0, 0.0], atol=1e-15)


def test_pose_and_velocity_closed_form_and_vectorised():
    dut = ObstacleMotion((1.0, -2.0), (0.5, 0.25), (0.1, -0.3), yaw=0.2, yaw_rate=-0.4)
    times = np.linspace(0.0, 12.0, 25)
    poses = dut.pose_at(times)
    assert poses.shape == (25, 3)
    assert dut.pose_at(3.0).shape == (3,)
    for t, pose in zip(times, poses):
        np.testing.assert_allclose(pose, _closed_form(dut, t), rtol=0, atol=1e-13)
        np.testing.assert_allclose(dut.pose_at(t), pose, rtol=0, atol=0)
    # Velocity against a central difference of the pose: exact for a quadratic
    # up to rounding (h^2 f''' = 0), so the tolerance is rounding only.
    h = 1e-3
    difference = (dut.pose_at(times + h) - dut.pose_at(times - h)) / (2 * h)
    np.testing.assert_allclose(dut.velocity_at(times), difference[:, :2], atol=1e-9)
    np.testing.assert_allclose(difference[:, 2], dut.yaw_rate, atol=1e-9)
    assert dut.velocity_at(1.0).shape == (2,)


def test_state_layout():
    dut = PAPER_OBSTACLE_MOTION
    state = dut.state_at(np.array([0.0, 2.0]))
    assert state.shape == (2, 8)
    np.testing.assert_allclose(state[1, [0, 1, 6]], dut.pose_at(2.0))
    np.testing.assert_allclose(state[1, 2:4], dut.velocity_at(2.0))
    np.testing.assert_allclose(state[1, 4:6], dut.acceleration)
    assert state[1, 7] == dut.yaw_rate
    np.testing.assert_allclose(dut.state_at(2.0), state[1])


@settings(max_examples=30, deadline=None)
@given(
    p=st.tuples(finite, finite),
    v=st.tuples(finite, finite),
    a=st.tuples(finite, finite),
    yaw=finite,
    yaw_rate=finite,
    t_end=st.floats(min_value=0.5, max_value=30.0),
)
def test_trajectory_equals_closed_form(p, v, a, yaw, yaw_rate, t_end):
    dut = ObstacleMotion(p, v, a, yaw, yaw_rate)
    trajectory = dut.trajectory(t_end)
    assert (trajectory.rows(), trajectory.cols()) == (3, 1)
    assert trajectory.start_time() == 0.0 and trajectory.end_time() == t_end
    derivative = trajectory.MakeDerivative()
    scale = 1.0 + np.abs(_closed_form(dut, t_end)).max()
    for t in np.linspace(0.0, t_end, 7):
        np.testing.assert_allclose(
            trajectory.value(t).ravel(), _closed_form(dut, t), atol=1e-12 * scale
        )
        np.testing.assert_allclose(
            derivative.value(t).ravel()[:2], dut.velocity_at(t), atol=1e-12 * scale
        )


def test_trajectory_holds_end_value_beyond_t_end():
    # The sensor relies on this: Drake does not extrapolate a PiecewisePolynomial.
    trajectory = PAPER_OBSTACLE_MOTION.trajectory(5.0)
    np.testing.assert_allclose(
        trajectory.value(7.0).ravel(), PAPER_OBSTACLE_MOTION.pose_at(5.0), atol=1e-12
    )


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(position=(0.0, np.nan), velocity=(0, 0)), "position"),
        (dict(position=(0.0, 0.0, 0.0), velocity=(0, 0)), "position"),
        (dict(position=(0, 0), velocity=(np.inf, 0)), "velocity"),
        (dict(position=(0, 0), velocity=(0, 0), acceleration=[[1, 2]]), "acceleration"),
        (dict(position=(0, 0), velocity=(0, 0), yaw=np.nan), "yaw"),
        (dict(position=(0, 0), velocity=(0, 0), yaw_rate=(1.0, 2.0)), "yaw_rate"),
    ],
)
def test_bad_motion_raises_naming_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        ObstacleMotion(**kwargs)


def test_bad_t_end_and_frozen():
    with pytest.raises(ValueError, match="t_end"):
        PAPER_OBSTACLE_MOTION.trajectory(0.0)
    with pytest.raises(ValueError):
        PAPER_OBSTACLE_MOTION.position[0] = 1.0  # read-only array
    with pytest.raises(AttributeError):
        PAPER_OBSTACLE_MOTION.yaw = 1.0
