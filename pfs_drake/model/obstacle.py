"""True motion of a moving obstacle (spec section 4).

The paper's obstacle translates with constant acceleration; the model here adds
a constant yaw rate so that orientation-dependent code (the footprint's pose,
the estimator's yaw channel) can be exercised as well:

    p(t)   = p0 + v0 t + a t^2 / 2        [m]
    yaw(t) = yaw0 + yaw_rate t            [rad]

Lengths are in metres, times in seconds, angles in radians. The yaw is not
wrapped: it is the continuous angle, so that its trajectory stays polynomial.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.trajectories import PiecewisePolynomial


def _vector2(value, field: str) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.shape != (2,):
        raise ValueError(f"{field}: must be a 2-vector, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{field}: must be finite, got {array.tolist()}")
    array.setflags(write=False)  # the dataclass is frozen; so are its arrays
    return array


def _scalar(value, field: str) -> float:
    array = np.asarray(value, dtype=float)
    if array.shape != ():
        raise ValueError(f"{field}: must be a scalar, got shape {array.shape}")
    if not np.isfinite(array):
        raise ValueError(f"{field}: must be finite, got {float(array)}")
    return float(array)


@dataclass(frozen=True, eq=False)
class ObstacleMotion:
    """Constant-acceleration translation with constant yaw rate.

    Attributes:
        position: (2,) position of the obstacle's centre at t = 0 [m].
        velocity: (2,) velocity at t = 0 [m/s].
        acceleration: (2,) constant acceleration [m/s^2].
        yaw: orientation at t = 0 [rad].
        yaw_rate: constant yaw rate [rad/s].

    Raises ValueError naming the field for a wrong shape or a non-finite value.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray = (0.0, 0.0)
    yaw: float = 0.0
    yaw_rate: float = 0.0

    def __post_init__(self):
        for field in ("position", "velocity", "acceleration"):
            object.__setattr__(self, field, _vector2(getattr(self, field), field))
        for field in ("yaw", "yaw_rate"):
            object.__setattr__(self, field, _scalar(getattr(self, field), field))

    def pose_at(self, t) -> np.ndarray:
        """[x, y, yaw] at time(s) `t` [s]: shape (3,) for scalar t, (n, 3) for (n,)."""
        t = np.asarray(t, dtype=float)
        tt = t[..., None]
        xy = self.position + self.velocity * tt + 0.5 * self.acceleration * tt**2
        yaw = self.yaw + self.yaw_rate * t
        return np.concatenate([xy, yaw[..., None]], axis=-1)

    def velocity_at(self, t) -> np.ndarray:
        """[vx, vy] at time(s) `t` [s] in m/s: shape (2,) or (n, 2)."""
        tt = np.asarray(t, dtype=float)[..., None]
        return self.velocity + self.acceleration * tt

    def state_at(self, t) -> np.ndarray:
        """The estimator's layout [x, y, vx, vy, ax, ay, yaw, yaw_rate] at `t` [s].

        SI units (m, m/s, m/s^2, rad, rad/s); shape (8,) or (n, 8). The yaw is
        the continuous (unwrapped) angle.
        """
        t = np.asarray(t, dtype=float)
        pose = self.pose_at(t)
        velocity = self.velocity_at(t)
        acceleration = np.broadcast_to(self.acceleration, velocity.shape)
        yaw_rate = np.full(t.shape + (1,), self.yaw_rate)
        return np.concatenate(
            [pose[..., :2], velocity, acceleration, pose[..., 2:], yaw_rate], axis=-1
        )

    def trajectory(self, t_end: float) -> PiecewisePolynomial:
        """The exact pose [x, y, yaw] (3x1) as one quadratic segment over [0, t_end].

        Drake's `PiecewisePolynomial` holds its end values outside [0, t_end]
        (it does not extrapolate), so choose `t_end` to cover the simulation.
        """
        t_end = _scalar(t_end, "t_end")
        if t_end <= 0.0:
            raise ValueError(f"t_end: must be positive, got {t_end}")
        # Segment polynomials are in the local time t - t_start = t here.
        coefficients = [
            [self.position[0], self.velocity[0], 0.5 * self.acceleration[0]],
            [self.position[1], self.velocity[1], 0.5 * self.acceleration[1]],
            [self.yaw, self.yaw_rate],
        ]
        matrix = np.array([[Polynomial(np.array(c))] for c in coefficients])
        return PiecewisePolynomial([matrix], [0.0, t_end])
