"""The contact model: the robot's wheel contacts on the path ((11)-(15), (23')
in docs/equations.md).

One module for everything the skid bound (16), the wheel-force allocation
(81)-(82) and the friction saturation share:

* `ContactModel`: the full Newton-Euler balance (11)-(12) of the robot on the
  path as linear equations in the wheel forces, the wheels' rolling directions
  and the actuator rows and bounds (15);
* `add_friction_cones`: the friction cones (13) |f_i| <= eta F_i (optionally
  with a common margin t, |f_i| + t <= eta F_i) as Lorentz cones;
* `generalized_force_row`: g(s), the generalized force g^T X of the contact
  forces along the path (23');
* `FrictionLimits`: the range of generalized forces a friction-feasible
  wheel-force set can produce at a state (s, v), [u_fric_min, u_fric_max].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    SolutionResult,
    SolverOptions,
)

from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot


@dataclass(frozen=True)
class Balance:
    """The Newton-Euler balance at one s, `A_f X + A_sigma sigma + A_sdd sdd = b`.

    X = [f_1t, f_1j, ..., f_nt, f_nj, F_1, ..., F_n]: friction forces in the
    path frame's (t, j) contact-plane axes and normal forces along k [N].
    Rows 0-2: force balance (11) in world axes [N]; rows 3-5: moment balance
    (12) about G in world axes [N m].

    Attributes:
        A_f: (6, 3 n_w) [dimensionless for forces, m for moments].
        A_sigma: (6,) coefficient of sigma = v^2 [kg/m, kg].
        A_sdd: (6,) coefficient of the path acceleration sdd [kg, kg m].
        b: (6,) right-hand side: the weight [N] and zero moment.
        rolling: (n_w, 2) unit rolling direction e_i of each wheel in (t, j).
    """

    A_f: np.ndarray
    A_sigma: np.ndarray
    A_sdd: np.ndarray
    b: np.ndarray
    rolling: np.ndarray


class ContactModel:
    """The robot's wheel contacts on the path: balance (11)-(12) and rolling directions.

    Args:
        path: the fixed path.
        robot: the robot; wheel contact points are `rho_i = R x_i^B - l k`
            relative to the centre of mass G.
    """

    def __init__(self, path: Path, robot: Robot):
        self.path, self.robot = path, robot
        self.n_w = robot.num_wheels
        xy = robot.wheel_positions
        self._x_body = np.column_stack([xy, np.zeros(self.n_w)])
        self._driven = robot.driven_mask
        self._fixed_angle = np.array(
            [np.nan if w.steerable else w.steer_angle for w in robot.wheels]
        )

    @property
    def num_forces(self) -> int:
        """Length of X (3 n_w)."""
        return 3 * self.n_w

    def balance(self, s: float) -> Balance:
        """The balance (11)-(12) at arc length `s` [m]."""
        if self.path.terrain.is_flat:
            return self._balance_flat(float(s))
        batch = self.balances(np.array([float(s)]))
        return Balance(*(field[0] for field in batch))

    def _balance_flat(self, s: float) -> Balance:
        """`balance` on flat ground from one scalar path query (`Path.point`).

        The per-tick callers (allocation, friction limits) need one point at a
        time; the vectorised `balances` costs ~0.4 ms for a single point. Flat
        ground makes the frame explicit: k = e_z, j = k x t, r'' = f j
        (f = curvature, theta = heading + offset), Omega = f e_z,
        Omega' = f' e_z, so every cross product has a closed form in the
        wheels' planar offsets (written out below: this runs at every tick).
        """
        q = self.path.point(s)
        robot, n = self.robot, self.n_w
        norm = float(np.hypot(q.tx, q.ty))
        tx, ty = q.tx / norm, q.ty / norm
        c, sn = np.cos(q.theta), np.sin(q.theta)
        # rho_i = R_body x_i^B - h k: planar part (px, py), height -h.
        xb, yb = self._x_body[:, 0], self._x_body[:, 1]
        px, py = c * xb - sn * yb, sn * xb + c * yb
        h = robot.cog_height
        A_f = np.zeros((6, 3 * n))
        # Friction along t: force t, moment rho x t = (h ty, -h tx, px ty - py tx).
        A_f[0, 0 : 2 * n : 2], A_f[1, 0 : 2 * n : 2] = tx, ty
        A_f[3, 0 : 2 * n : 2] = h * ty
        A_f[4, 0 : 2 * n : 2] = -h * tx
        A_f[5, 0 : 2 * n : 2] = px * ty - py * tx
        # Friction along j = (-ty, tx, 0): moment (h tx, h ty, px tx + py ty).
        A_f[0, 1 : 2 * n : 2], A_f[1, 1 : 2 * n : 2] = -ty, tx
        A_f[3, 1 : 2 * n : 2] = h * tx
        A_f[4, 1 : 2 * n : 2] = h * ty
        A_f[5, 1 : 2 * n : 2] = px * tx + py * ty
        # Normal force along k: moment rho x k = (py, -px, 0).
        A_f[2, 2 * n :] = 1.0
        A_f[3, 2 * n :] = py
        A_f[4, 2 * n :] = -px
        # J_world = R_body J R_body^T; only its third column enters (Omega = f k).
        J = robot.inertia
        Jc = np.array(
            [
                c * J[0, 2] - sn * J[1, 2],
                sn * J[0, 2] + c * J[1, 2],
                J[2, 2],
            ]
        )
        m, f, fp = robot.mass, q.f, q.f_prime
        J_Omega = f * Jc
        # Omega x J Omega = f^2 (e_z x Jc) = f^2 (-Jc_y, Jc_x, 0).
        A_sigma = -np.array(
            [
                -m * f * ty,
                m * f * tx,
                0.0,
                fp * Jc[0] - f * f * Jc[1],
                fp * Jc[1] + f * f * Jc[0],
                fp * Jc[2],
            ]
        )
        A_sdd = -np.array([m * tx, m * ty, 0.0, J_Omega[0], J_Omega[1], J_Omega[2]])
        b = np.zeros(6)
        b[2] = m * robot.gravity
        # Rolling: w_i = t + Omega x rho_i = t + f (-py, px, 0); in (t, j) axes.
        wt = 1.0 + f * (-py * tx + px * ty)
        wj = f * (py * ty + px * tx)
        rn = np.hypot(wt, wj)
        ok = rn > 1e-12
        safe = np.where(ok, rn, 1.0)
        rolling = np.column_stack(
            [np.where(ok, wt / safe, 1.0), np.where(ok, wj / safe, 0.0)]
        )
        fixed = ~np.isnan(self._fixed_angle)
        if fixed.any():
            angle = self.path.theta_offset + self._fixed_angle[fixed]
            rolling[fixed] = np.column_stack([np.cos(angle), np.sin(angle)])
        return Balance(A_f, A_sigma, A_sdd, b, rolling)

    def balances(self, s) -> tuple[np.ndarray, ...]:
        """The balance at every point of `s` [m], vectorised over the grid.

        Returns the fields of `Balance` with a leading grid axis:
        A_f (N, 6, 3 n_w), A_sigma (N, 6), A_sdd (N, 6), b (N, 6), rolling (N, n_w, 2).
        """
        path, robot, n = self.path, self.robot, self.n_w
        s = np.asarray(s, dtype=float)
        N = len(s)
        R = path.frame(s)  # (N, 3, 3)
        t, j, k = R[..., 0], R[..., 1], R[..., 2]
        R_body = path.body_rotation(s)
        rho = (
            np.einsum("nab,wb->nwa", R_body, self._x_body)
            - robot.cog_height * k[:, None, :]
        )
        Omega, dOmega = path.angular_rate(s)  # (N, 3)
        J_world = R_body @ robot.inertia @ np.swapaxes(R_body, 1, 2)
        m = robot.mass

        A_f = np.empty((N, 6, 3 * n))
        for i in range(n):
            for col, axis in ((2 * i, t), (2 * i + 1, j), (2 * n + i, k)):
                A_f[:, :3, col] = axis
                A_f[:, 3:, col] = _cross(rho[:, i], axis)
        # Inertial terms moved to the left: m a_G = m (sdd t + sigma r'') and
        # N = J omegadot + omega x J omega
        #   = (J Omega' + Omega x J Omega) sigma + J Omega sdd.
        J_Omega = np.einsum("nab,nb->na", J_world, Omega)
        J_dOmega = np.einsum("nab,nb->na", J_world, dOmega)
        A_sigma = -np.concatenate(
            [m * path.second_derivative(s), J_dOmega + _cross(Omega, J_Omega)], axis=1
        )
        A_sdd = -np.concatenate([m * t, J_Omega], axis=1)
        b = np.zeros((N, 6))
        b[:, 2] = m * robot.gravity
        return A_f, A_sigma, A_sdd, b, self._rolling(R, Omega, rho)

    def rolling_directions(self, s) -> np.ndarray:
        """(n_w, 2) unit rolling directions of the wheels in the path's (t, j) axes.

        At arc length `s` [m].

        A steerable wheel rolls along its contact point's velocity per unit
        speed, w_i = t + Omega x rho_i (Appendix A); a fixed wheel along its
        mounting angle. A steerable wheel at the instantaneous centre
        (w_i = 0) is given the tangent direction.
        """
        return self.balance(s).rolling

    def _rolling(self, R, Omega, rho) -> np.ndarray:
        t, j = R[..., 0], R[..., 1]
        w = t[:, None, :] + _cross(Omega[:, None, :], rho)  # (N, n_w, 3)
        wt = np.einsum("nwa,na->nw", w, t)
        wj = np.einsum("nwa,na->nw", w, j)
        norm = np.hypot(wt, wj)
        ok = norm > 1e-12
        e = np.stack(
            [
                np.where(ok, wt / np.where(ok, norm, 1.0), 1.0),
                np.where(ok, wj / np.where(ok, norm, 1.0), 0.0),
            ],
            axis=-1,
        )
        fixed = ~np.isnan(self._fixed_angle)
        angle = self.path.theta_offset + self._fixed_angle[fixed]
        e[:, fixed] = np.column_stack([np.cos(angle), np.sin(angle)])
        return e

    def actuator_rows(self, rolling: np.ndarray) -> np.ndarray:
        """(n_w, 3 n_w) rows giving u_i = f_i . e_i from X (15)."""
        A = np.zeros((self.n_w, 3 * self.n_w))
        for i in range(self.n_w):
            A[i, 2 * i : 2 * i + 2] = rolling[i]
        return A

    def actuator_rows_batch(self, rolling: np.ndarray) -> np.ndarray:
        """(N, n_w, 3 n_w): `actuator_rows` of each of N rolling arrays (N, n_w, 2)."""
        n = self.n_w
        A = np.zeros((len(rolling), n, 3 * n))
        for i in range(n):
            A[:, i, 2 * i : 2 * i + 2] = rolling[:, i]
        return A

    def actuator_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds on u_i [N]: [-Ubar2, Ubar1] driven, 0 otherwise."""
        lb = np.where(self._driven, -self.robot.wheel_brake_max, 0.0)
        ub = np.where(self._driven, self.robot.wheel_force_max, 0.0)
        return lb, ub


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (broadcasting).

    np.cross is slow on small arrays."""
    a, b = np.broadcast_arrays(a, b)
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def add_friction_cones(
    prog: MathematicalProgram,
    X: np.ndarray,
    eta: float,
    margin=None,
) -> list:
    """Add the friction cones (13) of every wheel to `prog`; returns the bindings.

    With X = [f_1t, f_1j, ..., f_nt, f_nj, F_1, ..., F_n] [N] (the
    `ContactModel` layout), each wheel gets the Lorentz cone
    [eta F_i - t, f_it, f_ij], i.e. |f_i| + t <= eta F_i [N], where t is the
    decision variable `margin` (a common friction margin [N], the allocation's
    objective) or 0 when `margin` is None (the plain cone |f_i| <= eta F_i).

    Args:
        prog: the program to add to.
        X: (3 n_w,) decision variables in `ContactModel` layout.
        eta: the friction coefficient [-].
        margin: None, or a decision variable t [N].
    """
    n = len(X) // 3
    variables = np.asarray(X) if margin is None else np.append(np.asarray(X), margin)
    bindings = []
    for i in range(n):
        A = np.zeros((3, len(variables)))
        A[0, 2 * n + i] = eta
        if margin is not None:
            A[0, 3 * n] = -1.0
        A[1, 2 * i] = 1.0
        A[2, 2 * i + 1] = 1.0
        bindings.append(prog.AddLorentzConeConstraint(A, np.zeros(3), variables))
    return bindings


def generalized_force_row(
    path: Path, robot: Robot, s: float, A_f: np.ndarray, A_sdd: np.ndarray
) -> np.ndarray:
    """g(s), (3 n_w,) [-]: g^T X is the contact forces' generalized force (23') [N].

    Formed as the combination [t; Omega]^T A_f of the balance rows at s
    (`A_f`, `A_sdd` from `ContactModel.balance(s)`), so that (23') and the
    balance share one construction (see the module notes). t is read back
    from the balance's inertial column, A_sdd[:3] = -m t, so that it is
    exactly the balance's tangent. Shared by the allocation (23') and
    `FrictionLimits`, which bounds g^T X over the friction-feasible wheel forces.
    """
    t = -A_sdd[:3] / robot.mass
    if path.terrain.is_flat and np.ndim(s) == 0:
        # Omega = f e_z (`Path.angular_rate` on flat ground), f from the same
        # scalar query as the flat balance: a per-tick cost.
        return t @ A_f[:3] + path.curvature_terms(float(s))[0] * A_f[5]
    Omega, _ = path.angular_rate(s)
    return t @ A_f[:3] + Omega @ A_f[3:]


class FrictionLimitsError(RuntimeError):
    """The friction-limit program failed for a reason other than infeasibility."""


class FrictionLimits:
    """The generalized forces friction allows at a state: [u_fric_min, u_fric_max] [N].

        u_fric_max(s, v) = max g(s)^T X
            s.t.  balance (11)-(12) at sigma = v^2, sdd free,
                  |f_i| <= eta F_i (13), F_i >= 0 (14), -Ubar2 <= u_i <= Ubar1 (15)

    and u_fric_min the min, with g(s)^T X the generalized force of the
    contact forces (23') (`generalized_force_row`). These are the
    largest and smallest u for which the allocation (81) has a margin >= 0:
    the same constraints with the margin t fixed to 0 and u free. sdd is
    free because u decides the acceleration (the balance with (23') gives
    (21)'s vdot on flat ground). One SOCP (Clarabel) built once from the
    shared `ContactModel`; per call the balance and actuator rows at s and
    the sign of the linear cost are updated, and two solves run.

    On a straight flat path with l = 0 the balance gives sum F_i = m g and
    sum f_it = u, so u_fric_max = min(sum of Ubar1 over driven wheels,
    eta m g) and u_fric_min = -min(sum of Ubar2, eta m g) (tested).

    Nothing is memoised here (the program is shared by every context of a
    diagram): `BandSaturation` computes the limits once per tick in a cache
    entry of its context.

    Args:
        path, robot: the path and the robot.
        utilisation: the share of each wheel's friction eta F_i the limits
            may use, in (0, 1]: the cones are |f_i| <= utilisation eta F_i
            (a margin below the friction edge; 1: the edge itself).
    """

    def __init__(self, path: Path, robot: Robot, utilisation: float = 1.0):
        if not (0.0 < utilisation <= 1.0):
            raise ValueError(
                f"friction utilisation must be in (0, 1], got {utilisation}"
            )
        self.path, self.robot = path, robot
        self.utilisation = float(utilisation)
        self.model = ContactModel(path, robot)
        n = self.model.n_w
        self.n_w = n
        prog = MathematicalProgram()
        self._X = prog.NewContinuousVariables(3 * n, "X")
        sdd = prog.NewContinuousVariables(1, "sdd")
        prog.AddBoundingBoxConstraint(0.0, np.inf, self._X[2 * n :])  # (14)
        add_friction_cones(prog, self._X, self.utilisation * robot.friction)  # (13)
        self._balance = prog.AddLinearEqualityConstraint(
            np.zeros((6, 3 * n + 1)), np.zeros(6), np.concatenate([self._X, sdd])
        )
        self._lb, self._ub = self.model.actuator_bounds()
        self._actuator = prog.AddLinearConstraint(
            np.zeros((n, 3 * n)), self._lb, self._ub, self._X
        )  # (15)
        self._cost = prog.AddLinearCost(np.zeros(3 * n), 0.0, self._X)
        self.prog = prog
        self._solver = ClarabelSolver()
        self._options = SolverOptions()

    def limits(self, s: float, v: float) -> tuple[float, float]:
        """(u_fric_min, u_fric_max) [N] at arc length s [m] and speed v [m/s].

        Returns (nan, nan) when no wheel forces within friction hold the path
        at this speed (v beyond the maximum-velocity curve with sdd free): the
        robot slides whatever u is.

        Raises:
            FrictionLimitsError naming the state and the solver's result on
            any other failure.
        """
        s, v = float(s), float(v)
        bal = self.model.balance(s)
        self._balance.evaluator().UpdateCoefficients(
            np.column_stack([bal.A_f, bal.A_sdd]), bal.b - bal.A_sigma * v**2
        )
        self._actuator.evaluator().UpdateCoefficients(
            self.model.actuator_rows(bal.rolling), self._lb, self._ub
        )
        g = generalized_force_row(self.path, self.robot, s, bal.A_f, bal.A_sdd)
        out = []
        for sign in (1.0, -1.0):  # min g^T X, then max g^T X
            self._cost.evaluator().UpdateCoefficients(sign * g, 0.0)
            result = self._solver.Solve(self.prog, None, self._options)
            status = result.get_solution_result()
            if status in (
                SolutionResult.kInfeasibleConstraints,
                SolutionResult.kInfeasibleOrUnbounded,
            ):
                out = [np.nan, np.nan]
                break
            if not result.is_success():
                raise FrictionLimitsError(
                    f"friction limits failed at s = {s:.6g} m, v = {v:.6g} m/s: solver "
                    f"clarabel returned {status}"
                )
            out.append(float(g @ result.GetSolution(self._X)))
        return out[0], out[1]
