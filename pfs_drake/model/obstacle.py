"""True motion of a moving obstacle (docs/equations.md section 4).

The paper's obstacle translates with constant acceleration; the model here adds
a constant yaw rate so that orientation-dependent code (the footprint's pose,
the estimator's yaw channel) can be exercised as well:

    p(t)   = p0 + v0 t + a t^2 / 2        [m]
    yaw(t) = yaw0 + yaw_rate t            [rad]

Lengths are in metres, times in seconds, angles in radians. The yaw is not
wrapped: it is the continuous angle, so that its trajectory stays polynomial.

A recorded obstacle (`TrajectoryMotion`) follows tabulated samples
(t_k, x_k, y_k, yaw_k) instead, interpolated by a Drake `PiecewisePolynomial`,
and exists only during its lifetime [t_0, t_N): before its first sample and
from its last on it is absent (`present_at`, `presence`).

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

    # Always present (the paper's obstacle): no lifetime, no presence signal.
    lifetime = None

    def present_at(self, t) -> np.ndarray:
        """True at every time(s) `t` [s]: the obstacle is always there."""
        return np.ones(np.shape(t), dtype=bool)

    def presence(self, t_end: float) -> PiecewisePolynomial | None:
        """None: always present (see `TrajectoryMotion.presence`)."""
        return None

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


# -- Recorded (tabulated) motion -------------------------------------------------
# Physical bounds of recorded samples (`check_trajectory_samples`): 70 m/s
# (252 km/h) is above any road vehicle of the recorded data sets (highway
# traffic peaks near 45 m/s); 30 m/s^2 (3 g) is above any braking a tyre gives
# (about 10 m/s^2) with room for recording noise: a sample beyond either is a
# unit or a time-stamp mistake, not a motion.
MAX_SAMPLE_SPEED = 70.0  # [m/s], between consecutive samples
MAX_SAMPLE_ACCELERATION = 30.0  # [m/s^2], between consecutive segment velocities


class TrajectorySampleError(ValueError):
    """Recorded samples are wrong: `row` is the offending sample's index (from
    0; None: the whole table), `detail` the message without the row."""

    def __init__(self, row: int | None, detail: str):
        super().__init__(detail if row is None else f"row {row}: {detail}")
        self.row, self.detail = row, detail


def check_trajectory_samples(samples) -> np.ndarray:
    """The samples as an (n, 4) float array [t (s), x (m), y (m), yaw (rad)],
    or `TrajectorySampleError` naming the offending row (from 0).

    Checks: at least 2 rows of 4 finite numbers, t >= 0, t strictly
    increasing, the speed |p_{k+1} - p_k| / (t_{k+1} - t_k) of each segment at
    most `MAX_SAMPLE_SPEED`, and the change of that velocity between
    consecutive segments over the time between their midpoints at most
    `MAX_SAMPLE_ACCELERATION`."""
    try:
        array = np.array(samples, dtype=float)
    except (TypeError, ValueError):
        raise TrajectorySampleError(
            None, "must be rows [t, x, y, yaw] of four numbers"
        ) from None
    if array.ndim != 2 or array.shape[1] != 4:
        raise TrajectorySampleError(
            None, f"must be rows [t, x, y, yaw], got shape {array.shape}"
        )
    if len(array) < 2:
        raise TrajectorySampleError(None, f"needs at least 2 samples, has {len(array)}")
    bad = np.flatnonzero(~np.isfinite(array).all(axis=1))
    if len(bad):
        raise TrajectorySampleError(
            int(bad[0]), f"{array[bad[0]].tolist()} is not finite"
        )
    t = array[:, 0]
    if t[0] < 0.0:
        raise TrajectorySampleError(
            0, f"t = {t[0]:g} s is before the run's start (t >= 0)"
        )
    dt = np.diff(t)
    bad = np.flatnonzero(~(dt > 0.0))
    if len(bad):
        k = int(bad[0]) + 1
        raise TrajectorySampleError(
            k,
            f"t = {t[k]:g} s does not follow t = {t[k - 1]:g} s (times must "
            "increase strictly)",
        )
    v = np.diff(array[:, 1:3], axis=0) / dt[:, None]
    mid = 0.5 * (t[:-1] + t[1:])
    # (per segment or segment pair, the bound, what it is), each row k + 1's.
    bounds = [
        (
            np.linalg.norm(v, axis=1),
            MAX_SAMPLE_SPEED,
            "{:.4g} m/s from the sample before, faster than {:g} m/s (a unit "
            "or time-stamp mistake?)",
        ),
        (
            np.linalg.norm(np.diff(v, axis=0), axis=1) / np.diff(mid),
            MAX_SAMPLE_ACCELERATION,
            "an acceleration of {:.4g} m/s^2 between the segments around it, "
            "more than {:g} m/s^2",
        ),
    ]
    for values, bound, message in bounds:
        k = int(np.argmax(values)) if len(values) else 0
        if len(values) and values[k] > bound:
            raise TrajectorySampleError(k + 1, message.format(values[k], bound))
    return array


def sample_velocities(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """d values / dt at the sample times `t` (n,) for `values` (n, m): the
    derivative of the parabola through each sample and its two neighbours
    (second-order accurate on unequal spacing; one-sided three-point at the
    ends; the secant with only two samples), as `numpy.gradient`."""
    return np.gradient(values, t, axis=0, edge_order=2 if len(t) > 2 else 1)


@dataclass(frozen=True, eq=False)
class TrajectoryMotion:
    """An obstacle that follows recorded samples, with a lifetime.

    The pose [x, y, yaw] between samples is a Drake `PiecewisePolynomial`:

    * "cubic_hermite" (the default): `CubicHermite` through every sample
      with the velocities `sample_velocities` (3-point finite differences of
      the samples) on x, y and the unwrapped yaw. Why: it passes through the
      samples exactly, is C1 (the velocity the sensor's truth, the estimator's
      reference and the alarm see is continuous, the acceleration bounded),
      and is local (a sample moves only its two neighbouring segments: a
      glitch in a recording does not ring through the whole trajectory, as a
      C2 spline's global solve would make it). Its error on a smooth motion
      p(t) with knot spacing h is at most h^4 max|p^(4)| / 384 (the Hermite
      remainder with exact slopes) plus h/4 times the slopes' error (h^2/6
      max|p'''| inside, h^2/3 at the ends): <= h^4 max|p^(4)| / 384 +
      h^3 max|p'''| / 12.
    * "first_order_hold": `FirstOrderHold`, straight segments at constant
      velocity (the velocity jumps at every sample, the acceleration is 0):
      no overshoot between sparse or noisy samples.

    The yaw is unwrapped (`numpy.unwrap`: consecutive samples are taken to
    differ by less than pi), so that the interpolation turns the short way.

    Lifetime: the obstacle is present on [t_0, t_N) (its first sample's time
    up to its last's, half-open as the sensor's dropouts); outside it, it is
    absent: `pose_at` holds the nearest end pose (a placeholder, never a
    place the obstacle is), `velocity_at` and the rates are zero.

    Attributes:
        samples: (n, 4) [t (s), x (m), y (m), yaw (rad)] (checked by
            `check_trajectory_samples`).
        interpolation: "cubic_hermite" or "first_order_hold".
    """

    samples: np.ndarray
    interpolation: str = "cubic_hermite"

    def __post_init__(self):
        array = check_trajectory_samples(self.samples)
        array[:, 3] = np.unwrap(array[:, 3])
        array.setflags(write=False)
        object.__setattr__(self, "samples", array)
        t, values = array[:, 0], array[:, 1:].T
        if self.interpolation == "cubic_hermite":
            pose = PiecewisePolynomial.CubicHermite(
                t, values, sample_velocities(t, array[:, 1:]).T
            )
        elif self.interpolation == "first_order_hold":
            pose = PiecewisePolynomial.FirstOrderHold(t, values)
        else:
            raise ValueError(
                "interpolation: must be 'cubic_hermite' or 'first_order_hold', "
                f"got {self.interpolation!r}"
            )
        object.__setattr__(self, "_pose", pose)
        object.__setattr__(self, "_rate", pose.derivative(1))
        object.__setattr__(self, "_acceleration", pose.derivative(2))

    @property
    def lifetime(self) -> tuple[float, float]:
        """(t_0, t_N) [s]: present on [t_0, t_N)."""
        return float(self.samples[0, 0]), float(self.samples[-1, 0])

    def present_at(self, t) -> np.ndarray:
        """Whether the obstacle exists at time(s) `t` [s] (bool, shape of t)."""
        t = np.asarray(t, dtype=float)
        t_0, t_n = self.lifetime
        return (t >= t_0) & (t < t_n)

    def presence(self, t_end: float) -> PiecewisePolynomial:
        """The presence (1 present, 0 absent) as a zero-order hold over
        [0, max(t_end, t_N) + 1] (right-continuous: 1 at t_0, 0 at t_N, as
        `present_at`); Drake holds its last value (0) after that."""
        t_0, t_n = self.lifetime
        t_stop = max(float(t_end), t_n) + 1.0
        if t_0 > 0.0:
            breaks, values = [0.0, t_0, t_n, t_stop], [0.0, 1.0, 0.0, 0.0]
        else:
            breaks, values = [0.0, t_n, t_stop], [1.0, 0.0, 0.0]
        return PiecewisePolynomial.ZeroOrderHold(breaks, np.array([values]))

    def _eval(self, pp: PiecewisePolynomial, t: np.ndarray) -> np.ndarray:
        flat = np.atleast_1d(t).reshape(-1)
        out = pp.vector_values(flat).T if len(flat) else np.zeros((0, 3))
        return out.reshape(np.shape(t) + (3,))

    def pose_at(self, t) -> np.ndarray:
        """[x, y, yaw] at time(s) `t` [s]: shape (3,) or (n, 3); the yaw
        continuous. Outside the lifetime: the nearest end pose (absent)."""
        return self._eval(self._pose, np.asarray(t, dtype=float))

    def _rates(self, pp, t: np.ndarray) -> np.ndarray:
        values = self._eval(pp, t)
        return np.where(self.present_at(t)[..., None], values, 0.0)

    def velocity_at(self, t) -> np.ndarray:
        """[vx, vy] at time(s) `t` [s] in m/s (zero while absent)."""
        return self._rates(self._rate, np.asarray(t, dtype=float))[..., :2]

    def state_at(self, t) -> np.ndarray:
        """[x, y, vx, vy, ax, ay, yaw, yaw_rate] at `t` [s] (as
        `ObstacleMotion.state_at`; the rates zero while absent)."""
        t = np.asarray(t, dtype=float)
        pose = self.pose_at(t)
        rate = self._rates(self._rate, t)
        acc = self._rates(self._acceleration, t)
        xy, yaw = pose[..., :2], pose[..., 2:]
        parts = [xy, rate[..., :2], acc[..., :2], yaw, rate[..., 2:]]
        return np.concatenate(parts, axis=-1)

    def trajectory(self, t_end: float) -> PiecewisePolynomial:
        """The pose [x, y, yaw] (3x1) over [t_0, t_N]; Drake's
        `PiecewisePolynomial` holds its end values outside, so `t_end` [s]
        (the span other motions need) is not used."""
        return self._pose
