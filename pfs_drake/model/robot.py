"""The robot's physical parameters (docs/equations.md 2), with units and validation."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon, _signed_area

GRAVITY = 9.81  # m/s^2, used everywhere g appears


@dataclass(frozen=True)
class Wheel:
    """One wheel, in the body frame (x forward, y left, origin at the CoG's
    projection on the contact plane).

    Attributes:
        position: (x, y) of the contact point in the body frame [m].
        radius: wheel radius r_w [m].
        driven: whether the wheel has an actuator (else it only rolls: its
            rolling-direction force is zero).
        steerable: whether the wheel steers to satisfy ideal rolling (1); a
            fixed wheel rolls along `steer_angle`.
        steer_angle: fixed steering angle of a non-steerable wheel, measured
            from the body x-axis [rad].
    """

    position: tuple[float, float]
    radius: float = 0.05
    driven: bool = True
    steerable: bool = True
    steer_angle: float = 0.0


@dataclass(frozen=True, eq=False)
class Robot:
    """Mass, inertia, footprint, wheels and actuator limits of the mobile robot.

    Attributes:
        mass: m [kg], > 0.
        inertia: 3x3 inertia matrix J about the centre of mass in the body frame
            [kg m^2], symmetric positive definite. Pass a float for I_zz alone
            (the other diagonal entries are then set equal to I_zz, which only
            matters on terrain).
        footprint: (n, 2) convex polygon vertices in the body frame,
            counter-clockwise [m].
        wheels: the wheels (at least one driven).
        cog_height: l, height of the CoG above the contact plane [m], >= 0.
        friction: eta, wheel-floor friction coefficient, > 0.
        wheel_force_max: Ubar1, largest accelerating force per driven wheel [N].
        wheel_brake_max: Ubar2, largest decelerating force per driven wheel [N].
        U1: largest accelerating generalized force [N]; None derives it by (25),
            U1 = c1 n_w Ubar1 (n_w the number of driven wheels).
        U2: largest decelerating generalized force [N] (a positive number:
            u >= -U2); None derives it by (26).
        c1: lower bound on |sin phi_i| in (24) used by (25)-(26), in (0, 1].
        top_speed: V_max [m/s], > 0.
        gravity: g [m/s^2].
    """

    mass: float
    inertia: object
    footprint: object
    wheels: tuple
    cog_height: float = 0.0
    friction: float = 0.5
    wheel_force_max: float = 50.0
    wheel_brake_max: float = 50.0
    U1: float | None = None
    U2: float | None = None
    c1: float = 1.0
    top_speed: float = 8.0
    gravity: float = GRAVITY
    footprint_polygon: ConvexPolygon = field(init=False, repr=False)

    def __post_init__(self):
        def positive(name):
            value = getattr(self, name)
            if value is None or not np.isfinite(value) or value <= 0:
                raise ValueError(
                    f"robot.{name} must be positive and finite, got {value}"
                )

        for name in (
            "mass",
            "friction",
            "wheel_force_max",
            "wheel_brake_max",
            "top_speed",
            "gravity",
        ):
            positive(name)
        if not np.isfinite(self.cog_height) or self.cog_height < 0:
            raise ValueError(
                f"robot.cog_height must be >= 0 and finite, got {self.cog_height}"
            )
        if not (0 < self.c1 <= 1):
            raise ValueError(f"robot.c1 must be in (0, 1], got {self.c1}")

        J = np.asarray(self.inertia, dtype=float)
        if J.ndim == 0:
            J = float(J) * np.eye(3)
        if J.shape != (3, 3) or not np.all(np.isfinite(J)):
            raise ValueError(
                f"robot.inertia must be a number or a 3x3 matrix, got {J.tolist()}"
            )
        if not np.allclose(J, J.T, rtol=1e-9, atol=1e-12):
            raise ValueError("robot.inertia must be symmetric")
        if np.linalg.eigvalsh(J).min() <= 0:
            raise ValueError("robot.inertia must be positive definite")
        object.__setattr__(self, "inertia", J)

        vertices = np.asarray(self.footprint, dtype=float)
        if vertices.ndim != 2 or vertices.shape[1] != 2 or len(vertices) < 3:
            raise ValueError("robot.footprint must be an (n, 2) array with n >= 3")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("robot.footprint must be finite")
        if _signed_area(vertices) <= 0:
            raise ValueError(
                "robot.footprint must be counter-clockwise with positive area "
                "(got a clockwise or degenerate polygon)"
            )
        edges = np.roll(vertices, -1, axis=0) - vertices
        turns = (
            edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
            - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
        )
        if np.any(turns < -1e-12):
            raise ValueError("robot.footprint must be convex (found a reflex vertex)")
        object.__setattr__(self, "footprint", vertices)
        object.__setattr__(
            self,
            "footprint_polygon",
            ConvexPolygon.from_vertices(vertices, name="robot.footprint"),
        )

        wheels = tuple(self.wheels)
        if len(wheels) == 0:
            raise ValueError("robot.wheels must not be empty")
        for i, w in enumerate(wheels):
            if not isinstance(w, Wheel):
                raise ValueError(f"robot.wheels[{i}] must be a Wheel")
            if len(w.position) != 2 or not np.all(np.isfinite(w.position)):
                raise ValueError(
                    f"robot.wheels[{i}].position must be two finite numbers"
                )
            if not np.isfinite(w.radius) or w.radius <= 0:
                raise ValueError(f"robot.wheels[{i}].radius must be positive")
            if not np.isfinite(w.steer_angle):
                raise ValueError(f"robot.wheels[{i}].steer_angle must be finite")
        if not any(w.driven for w in wheels):
            raise ValueError("robot.wheels: at least one wheel must be driven")
        object.__setattr__(self, "wheels", wheels)

        n_driven = sum(w.driven for w in wheels)
        for name, per_wheel in (
            ("U1", self.wheel_force_max),
            ("U2", self.wheel_brake_max),
        ):
            value = getattr(self, name)
            if value is None:
                object.__setattr__(self, name, self.c1 * n_driven * per_wheel)
            else:
                positive(name)

    @property
    def I_zz(self) -> float:
        """Yaw inertia about the body z axis [kg m^2]."""
        return float(self.inertia[2, 2])

    @property
    def I_c(self) -> float:
        """Reflected inertia I_c = k^T J k [kg m^2].

        The body frame's z axis is the surface normal k (the robot sits on the
        terrain), so k^T J k = J_zz along the whole path and I_c' = 0.
        """
        return self.I_zz

    @property
    def num_wheels(self) -> int:
        """n_w, the number of wheels."""
        return len(self.wheels)

    @property
    def wheel_positions(self) -> np.ndarray:
        """(n_w, 2) wheel contact positions in the body frame [m]."""
        return np.array([w.position for w in self.wheels], dtype=float)

    @property
    def driven_mask(self) -> np.ndarray:
        """(n_w,) bool, which wheels are driven."""
        return np.array([w.driven for w in self.wheels])
