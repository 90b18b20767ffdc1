"""The skid bound v_skid(s): a friction-cone program per grid point (spec (11)-(17)).

`ContactModel` writes the full Newton-Euler balance (11)-(12) of the robot on
the path as linear equations in the wheel forces, shared by the skid program
here and the force allocation of `allocation.py`. `SkidBoundProgram` maximises
sigma = v^2 subject to (11)-(15) with Lorentz cones for (13): a second-order
cone program, built once and updated per grid point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    ScsSolver,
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
        """`balance` on flat ground from scalar path queries (`Path.point`).

        The per-tick callers (allocation, friction limits) need one point at a
        time; the vectorised `balances` costs ~0.4 ms for a single point. Flat
        ground makes the frame explicit: k = e_z, j = k x t, r'' = f j
        (f = curvature, theta = heading + offset), Omega = f e_z,
        Omega' = f' e_z.
        """
        q = self.path.point(s)
        robot, n = self.robot, self.n_w
        t = np.array([q.tx, q.ty, 0.0])
        t /= np.linalg.norm(t)
        j = np.array([-t[1], t[0], 0.0])
        k = np.array([0.0, 0.0, 1.0])
        c, sn = np.cos(q.theta), np.sin(q.theta)
        R_body = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        rho = self._x_body @ R_body.T
        rho[:, 2] = -robot.cog_height
        A_f = np.empty((6, 3 * n))
        for col0, axis in ((0, t), (1, j)):
            A_f[:3, col0 : 2 * n : 2] = axis[:, None]
            A_f[3:, col0 : 2 * n : 2] = _cross(rho, axis).T
        A_f[:3, 2 * n :] = k[:, None]
        A_f[3:, 2 * n :] = _cross(rho, k).T
        J_world = R_body @ robot.inertia @ R_body.T
        Omega, dOmega = q.f * k, q.f_prime * k
        J_Omega = J_world @ Omega
        A_sigma = -np.concatenate(
            [robot.mass * q.f * j, J_world @ dOmega + _cross(Omega, J_Omega)]
        )
        A_sdd = -np.concatenate([robot.mass * t, J_Omega])
        b = np.zeros(6)
        b[2] = robot.mass * robot.gravity
        R = np.column_stack([t, j, k])
        rolling = self._rolling(R[None], Omega[None], rho[None])[0]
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
        # N = J omegadot + omega x J omega = (J Omega' + Omega x J Omega) sigma + J Omega sdd.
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
        """(n_w, 2) unit rolling direction of each wheel in the path (t, j) axes at `s` [m].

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

    def actuator_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds on u_i [N]: [-Ubar2, Ubar1] driven, 0 otherwise."""
        lb = np.where(self._driven, -self.robot.wheel_brake_max, 0.0)
        ub = np.where(self._driven, self.robot.wheel_force_max, 0.0)
        return lb, ub


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (broadcasting); np.cross is slow on small arrays."""
    a, b = np.broadcast_arrays(a, b)
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


class SkidBoundError(RuntimeError):
    """A skid-bound program failed at a grid point."""


_SOLVERS = {"clarabel": ClarabelSolver, "scs": ScsSolver}


class SkidBoundProgram:
    """v_skid(s)^2 = max sigma s.t. (11)-(15) (spec (16)), one SOCP built once.

    Args:
        path, robot: the path and the robot.
        solver: "clarabel" (default, interior point, accurate to ~1e-8) or "scs".
        sdd_free: False (spec [choice], default): steady cornering, sdd = 0.
            True: sdd is a free variable too, giving the TOPP maximum-velocity
            curve (the largest sigma for which some acceleration is feasible).
    """

    def __init__(
        self, path: Path, robot: Robot, solver: str = "clarabel", sdd_free: bool = False
    ):
        if solver not in _SOLVERS:
            raise ValueError(
                f"skid bound: solver must be one of {sorted(_SOLVERS)}, got {solver!r}"
            )
        self.model = ContactModel(path, robot)
        self.sdd_free = sdd_free
        self.solver_name = solver
        self._solver = _SOLVERS[solver]()
        self._options = SolverOptions()
        n = self.model.n_w
        prog = MathematicalProgram()
        self._X = prog.NewContinuousVariables(3 * n, "X")
        self._sigma = prog.NewContinuousVariables(1, "sigma")
        self._sdd = prog.NewContinuousVariables(1, "sdd")
        sigma_cap = robot.top_speed**2
        prog.AddBoundingBoxConstraint(0.0, sigma_cap, self._sigma)
        if sdd_free:
            prog.AddBoundingBoxConstraint(-np.inf, np.inf, self._sdd)
        else:
            prog.AddBoundingBoxConstraint(0.0, 0.0, self._sdd)
        prog.AddBoundingBoxConstraint(0.0, np.inf, self._X[2 * n :])  # (14)
        eta = robot.friction
        for i in range(n):
            # (13): [eta F_i, f_it, f_ij] in the Lorentz cone.
            A = np.zeros((3, 3 * n))
            A[0, 2 * n + i] = eta
            A[1, 2 * i] = 1.0
            A[2, 2 * i + 1] = 1.0
            prog.AddLorentzConeConstraint(A, np.zeros(3), self._X)
        all_vars = np.concatenate([self._X, self._sigma, self._sdd])
        self._balance = prog.AddLinearEqualityConstraint(
            np.zeros((6, 3 * n + 2)), np.zeros(6), all_vars
        )
        lb, ub = self.model.actuator_bounds()
        self._lb, self._ub = lb, ub
        self._actuator = prog.AddLinearConstraint(np.zeros((n, 3 * n)), lb, ub, self._X)
        prog.AddLinearCost(-1.0 * self._sigma[0])
        self.prog = prog

    def _solve_with(self, s: float, A_f, A_sigma, A_sdd, b, rolling):
        A = np.column_stack([A_f, A_sigma, A_sdd])
        self._balance.evaluator().UpdateCoefficients(A, b)
        self._actuator.evaluator().UpdateCoefficients(
            self.model.actuator_rows(rolling), self._lb, self._ub
        )
        result = self._solver.Solve(self.prog, None, self._options)
        if not result.is_success():
            raise SkidBoundError(
                f"skid bound program failed at s = {s:.6g} m: solver "
                f"{self.solver_name} returned {result.get_solution_result()}"
            )
        sigma = max(float(result.GetSolution(self._sigma)[0]), 0.0)
        return float(np.sqrt(sigma)), result.GetSolution(self._X)

    def solve(self, s: float) -> tuple[float, np.ndarray]:
        """Largest steady speed at arc length `s` [m].

        Returns:
            (v_skid [m/s] capped by V_max, the optimal wheel forces X [N]).
        Raises:
            SkidBoundError naming `s` and the solver's result if the program
            fails (e.g. infeasible: the robot cannot hold the path even at rest).
        """
        bal = self.model.balance(s)
        return self._solve_with(
            float(s), bal.A_f, bal.A_sigma, bal.A_sdd, bal.b, bal.rolling
        )

    def profile(self, s_grid) -> np.ndarray:
        """v_skid on a grid of arc lengths [m] -> [m/s], capped by V_max."""
        s_grid = np.asarray(s_grid, dtype=float).reshape(-1)
        # The geometry is evaluated for the whole grid at once; only the
        # coefficient update and the solve are per point.
        batch = self.model.balances(s_grid)
        return np.array(
            [
                self._solve_with(float(s), *(field[i] for field in batch))[0]
                for i, s in enumerate(s_grid)
            ]
        )


def skid_bound_profile(
    path: Path, robot: Robot, s_grid, solver: str = "clarabel", sdd_free: bool = False
) -> np.ndarray:
    """v_skid(s) [m/s] on `s_grid` [m]: one program built, updated per point."""
    return SkidBoundProgram(path, robot, solver=solver, sdd_free=sdd_free).profile(
        s_grid
    )
