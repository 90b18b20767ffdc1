"""True motion of a moving obstacle (docs/equations.md section 4).

The paper's obstacle translates with constant acceleration; the model here adds
a constant yaw rate so that orientation-dependent code (the footprint's pose,
the estimator's yaw channel) can be exercised as well:

    p(t)   = p0 + v0 t + a t^2 / 2        [m]
    yaw(t) = yaw0 + yaw_rate t            [rad]

Lengths are in metres, times in seconds, angles in radians. The yaw is not
wrapped: it is the continuous angle, so that its trajectory stays polynomial.

A model-mismatch fault (the estimator assumes constant acceleration): with
`switch_time` t_s set, the acceleration changes at t_s to `acceleration_after`
a_2, the motion staying C1 (position and velocity continuous):

    p(t) = p(t_s) + v(t_s) (t - t_s) + a_2 (t - t_s)^2 / 2    for t > t_s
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
        switch_time: time t_s at which the acceleration changes [s], or None
            (constant acceleration throughout).
        acceleration_after: (2,) acceleration after t_s [m/s^2] (required with
            switch_time).

    Raises ValueError naming the field for a wrong shape or a non-finite value.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray = (0.0, 0.0)
    yaw: float = 0.0
    yaw_rate: float = 0.0
    switch_time: float | None = None
    acceleration_after: np.ndarray | None = None

    def __post_init__(self):
        for field in ("position", "velocity", "acceleration"):
            object.__setattr__(self, field, _vector2(getattr(self, field), field))
        for field in ("yaw", "yaw_rate"):
            object.__setattr__(self, field, _scalar(getattr(self, field), field))
        if self.switch_time is None:
            if self.acceleration_after is not None:
                raise ValueError("acceleration_after: needs switch_time")
            return
        t_s = _scalar(self.switch_time, "switch_time")
        if t_s < 0.0:
            raise ValueError(f"switch_time: must be >= 0, got {t_s}")
        object.__setattr__(self, "switch_time", t_s)
        if self.acceleration_after is None:
            raise ValueError("acceleration_after: required with switch_time")
        object.__setattr__(
            self,
            "acceleration_after",
            _vector2(self.acceleration_after, "acceleration_after"),
        )

    def _translation(self, t: np.ndarray):
        """(position (..., 2), velocity (..., 2), acceleration (..., 2)) at t."""
        tt = t[..., None]
        p = self.position + self.velocity * tt + 0.5 * self.acceleration * tt**2
        v = self.velocity + self.acceleration * tt
        a = np.broadcast_to(self.acceleration, v.shape)
        if self.switch_time is None:
            return p, v, a
        t_s, a2 = self.switch_time, self.acceleration_after
        p_s = self.position + self.velocity * t_s + 0.5 * self.acceleration * t_s**2
        v_s = self.velocity + self.acceleration * t_s
        tau = np.maximum(tt - t_s, 0.0)
        after = tt > t_s
        p = np.where(after, p_s + v_s * tau + 0.5 * a2 * tau**2, p)
        v = np.where(after, v_s + a2 * tau, v)
        a = np.where(after, np.broadcast_to(a2, v.shape), a)
        return p, v, a

    def pose_at(self, t) -> np.ndarray:
        """[x, y, yaw] at time(s) `t` [s]: shape (3,) for scalar t, (n, 3) for (n,)."""
        t = np.asarray(t, dtype=float)
        xy = self._translation(t)[0]
        yaw = self.yaw + self.yaw_rate * t
        return np.concatenate([xy, yaw[..., None]], axis=-1)

    def velocity_at(self, t) -> np.ndarray:
        """[vx, vy] at time(s) `t` [s] in m/s: shape (2,) or (n, 2)."""
        return self._translation(np.asarray(t, dtype=float))[1]

    def state_at(self, t) -> np.ndarray:
        """The estimator's layout [x, y, vx, vy, ax, ay, yaw, yaw_rate] at `t` [s].

        SI units (m, m/s, m/s^2, rad, rad/s); shape (8,) or (n, 8). The yaw is
        the continuous (unwrapped) angle.
        """
        t = np.asarray(t, dtype=float)
        pose = self.pose_at(t)
        _, velocity, acceleration = self._translation(t)
        yaw_rate = np.full(t.shape + (1,), self.yaw_rate)
        return np.concatenate(
            [pose[..., :2], velocity, acceleration, pose[..., 2:], yaw_rate], axis=-1
        )

    def trajectory(self, t_end: float) -> PiecewisePolynomial:
        """The exact pose [x, y, yaw] (3x1) as one quadratic segment over [0, t_end]
        (two, split at switch_time, when the acceleration changes before t_end).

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
        t_s = self.switch_time
        if t_s is None or t_s >= t_end:
            return PiecewisePolynomial([matrix], [0.0, t_end])
        if t_s <= 0.0:
            first = []
        else:
            first = [matrix]
        p_s, v_s, _ = self._translation(np.asarray(t_s))
        a2 = self.acceleration_after
        yaw_s = self.yaw + self.yaw_rate * t_s
        after = [
            [p_s[0], v_s[0], 0.5 * a2[0]],
            [p_s[1], v_s[1], 0.5 * a2[1]],
            [yaw_s, self.yaw_rate],
        ]
        second = np.array([[Polynomial(np.array(c))] for c in after])
        breaks = [0.0, t_s, t_end] if first else [0.0, t_end]
        return PiecewisePolynomial(first + [second], breaks)
