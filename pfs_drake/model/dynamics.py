"""Path dynamics M(s) vdot + a(s) v^2 + m g z'(s) = u ((21), (31)-(33)).

Equations: docs/equations.md 2.3.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot

PathState = namedview("PathState", ["s", "v"])
Pose2d = namedview("Pose2d", ["x", "y", "theta"])


def path_coefficients(
    path: Path, robot: Robot, s
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients of the path dynamics at arc length(s) `s` [m].

    Returns:
        M: generalized mass M(s) = m + I_c f(s)^2 [kg].
        a: a(s) = M'(s)/2 = I_c f f' [kg/m] (I_c' = 0, see `Robot.I_c`).
        gravity_force: m g z'(s) [N].
    """
    if isinstance(s, AutoDiffXd):
        # AutoDiffXd arc length: M, a, m g z' carry their exact d/ds.
        q = path.point_autodiff(s)
        M = robot.mass + robot.I_c * q.f**2
        return M, robot.I_c * q.f * q.f_prime, robot.mass * robot.gravity * q.z_prime
    if isinstance(s, float) or np.ndim(s) == 0:
        return scalar_path_coefficients(path, robot, s)
    s = np.asarray(s, dtype=float)
    f, df = path.f(s), path.f_prime(s)
    I_c = robot.I_c
    M = robot.mass + I_c * f**2
    a = I_c * f * df
    gravity_force = robot.mass * robot.gravity * path.z_prime(s)
    return M, a, gravity_force


def scalar_path_coefficients(path: Path, robot: Robot, s: float):
    """`path_coefficients` at one float arc length `s` [m] (the fast path
    the controller and the integrator's callers take at every tick): (M
    [kg], a [kg/m], m g z' [N])."""
    f, f_prime, z_prime = path.curvature_terms(s)
    I_c = robot.I_c
    M = robot.mass + I_c * f**2
    return M, I_c * f * f_prime, robot.mass * robot.gravity * z_prime


def path_acceleration(path: Path, robot: Robot, s, v, u) -> np.ndarray:
    """vdot = (u - a(s) v^2 - m g z'(s)) / M(s) [m/s^2].

    State (s [m], v [m/s]), input u [N].
    """
    M, a, gz = path_coefficients(path, robot, s)
    if np.ndim(s) == 0 and np.ndim(v) == 0 and np.ndim(u) == 0:
        # Scalar fast path (every integrator stage): the same operations on
        # floats (v * v is what numpy's ** 2 computes).
        v = float(v)
        return (float(u) - a * (v * v) - gz) / M
    return (np.asarray(u, float) - a * np.asarray(v, float) ** 2 - gz) / M


@TemplateSystem.define("PathDynamics_")
def PathDynamics_(T):
    """The robot's motion along the fixed path, (31)-(33), for the scalar
    type T (float, or AutoDiffXd: `PathDynamics(...).ToAutoDiffXd()`, through
    which the Lyapunov checks differentiate this system).

    Continuous state [s (m), v (m/s)]. Input port `u`: generalized force along
    the path [N]. Output ports `state` ([s, v]) and `pose` ([x (m), y (m),
    theta (rad)], the body origin r(s) and body yaw in the world). With
    AutoDiffXd the path quantities are evaluated in AutoDiffXd arithmetic
    (`Path.point_autodiff`), so their derivatives along s are exact.
    """

    class Impl(LeafSystem_[T]):
        def _construct(
            self,
            path: Path,
            robot: Robot,
            s0: float = 0.0,
            v0: float = 0.0,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            for name, value in (("s0", s0), ("v0", v0)):
                if not np.isfinite(value):
                    raise ValueError(
                        f"PathDynamics: {name} must be finite, got {value}"
                    )
            self._path, self._robot, self._s0, self._v0 = path, robot, s0, v0
            self._mass, self._I_c, self._gravity = robot.mass, robot.I_c, robot.gravity
            self._u = self.DeclareVectorInputPort("u", 1)
            index = self.DeclareContinuousState(
                BasicVector_[T]([T(s0), T(v0)]), 1, 1, 0
            )
            self.DeclareStateOutputPort("state", index)
            self.DeclareVectorOutputPort(
                "pose",
                len(Pose2d.get_fields()),
                self.CalcPose,
                prerequisites_of_calc={self.xc_ticket()},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other._path, other._robot, other._s0, other._v0, converter
            )

        def DoCalcTimeDerivatives(self, context, derivatives):
            if T is float:
                # Inlined `path_acceleration` (same operations, so the same
                # floats): this runs at every integrator stage.
                # Python floats (tolist: the same values; numpy scalars
                # would make the arithmetic below several times slower), of
                # the state's BasicVector read in place (no copy).
                s, v = context.get_continuous_state_vector().get_value().tolist()
                f, f_prime, z_prime = self._path.curvature_terms(s)
                u = float(self._u.Eval(context)[0])
                M = self._mass + self._I_c * f**2
                a = self._I_c * f * f_prime
                gz = self._mass * self._gravity * z_prime
                # ContinuousState.SetFromVector: one binding call, not two.
                derivatives.SetFromVector([v, (u - a * (v * v) - gz) / M])
                return
            x = PathState(context.get_continuous_state_vector().CopyToVector())
            u = self._u.Eval(context)[0]
            M, a, gz = path_coefficients(self._path, self._robot, x.s)
            vdot = (u - a * x.v * x.v - gz) / M
            derivatives.get_mutable_vector().SetFromVector([x.v, vdot])

        def CalcPose(self, context, output):
            x = PathState(context.get_continuous_state_vector().CopyToVector())
            if T is float:
                q = self._path.point(x.s)
            else:
                q = self._path.point_autodiff(x.s)
            output.SetFromVector([q.x, q.y, q.theta])

    return Impl


# The float instantiation, PathDynamics(path, robot, s0=..., v0=...).
PathDynamics = PathDynamics_[None]
