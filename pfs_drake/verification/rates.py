"""V and dV/dt by AutoDiffXd with the plant's EvalTimeDerivatives, and the laws'
(58)/(66) at a state: `LyapunovRates` (docs/equations.md (54)-(66); the laws are
`pfs_drake.control.laws`)."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd

from pfs_drake.control import laws
from pfs_drake.control.laws import TRACKING, PfsGains
from pfs_drake.model.dynamics import PathDynamics, path_coefficients
from pfs_drake.offline.plan import OfflinePlan


def active_rows(rows: np.ndarray) -> np.ndarray:
    """The alarming obstacles' rows (F_a > 1/2, the controller's rule), (k, 6)."""
    rows = np.asarray(rows, float).reshape(-1, 6)
    return rows[rows[:, 0] > 0.5]


def _lift(value: float, gradient) -> AutoDiffXd:
    return AutoDiffXd(float(value), np.asarray(gradient, dtype=float))


class LyapunovRates:
    """V, (58)/(66) and dV/dt by AutoDiffXd with the plant's EvalTimeDerivatives.

    The AutoDiff variables are (s, v, t). The system differentiated is the
    diagram's own `PathDynamics`, converted with `ToAutoDiffXd`: its state is
    seeded with (s, v), so (sdot, vdot) from its `EvalTimeDerivatives` at the
    given input carry their state derivatives, and M(s) enters V through the
    same `path_coefficients` the plant evaluates (in AutoDiffXd arithmetic along
    the spline: M'(s) exact). The nominal enters with ds_n/dt = v_n and
    dv_n/dt = vdot_n, each alarming distance with (dd/ds, dd/dt). The rate is
    then the true one for that input.
    """

    def __init__(self, offline: OfflinePlan, gains: PfsGains):
        self.path, self.robot, self.gains = offline.path, offline.robot, gains
        self.s_f = offline.path.length
        self.plant = PathDynamics(offline.path, offline.robot).ToAutoDiffXd()
        self.context = self.plant.CreateDefaultContext()
        self._u = self.plant.get_input_port(0)

    def coefficients(self, s: float) -> tuple[float, float, float]:
        """(M [kg], M' [kg/m], a [kg/m]) at s [m], M' by AutoDiffXd through
        the plant's `path_coefficients`."""
        M, a, _ = path_coefficients(self.path, self.robot, _lift(s, [1.0]))
        return M.value(), float(M.derivatives()[0]), a.value()

    def state_derivatives(self, s: float, v: float, u: float) -> np.ndarray:
        """[sdot, vdot] of the AutoDiffXd plant at (s, v) seeded as its
        variables and the input u [N]: AutoDiffXd entries whose derivatives are
        the rows of d(sdot, vdot)/d(s, v)."""
        self.context.SetContinuousState([_lift(s, [1, 0]), _lift(v, [0, 1])])
        self._u.FixValue(self.context, [_lift(u, [0, 0])])
        return self.plant.EvalTimeDerivatives(self.context).CopyToVector()

    def lyapunov_ad(self, mode: int, s: float, v: float, nominal, rows) -> AutoDiffXd:
        """The active V at (s, v, t) as AutoDiffXd with gradient [V_s, V_v, V_t]:
        the law's own V (`control.laws`) evaluated on AutoDiffXd inputs."""
        M, dM, a = self.coefficients(s)
        S, Vel, Mad = _lift(s, [1, 0, 0]), _lift(v, [0, 1, 0]), _lift(M, [dM, 0, 0])
        if mode == TRACKING:
            s_n, v_n, vdot_n = (float(x) for x in nominal)
            return laws.tracking_law(
                Mad,
                a,
                0.0,
                S,
                Vel,
                _lift(s_n, [0, 0, v_n]),
                _lift(v_n, [0, 0, vdot_n]),
                vdot_n,
                self.gains,
            ).V
        act = active_rows(rows)
        d = np.array([_lift(r[3], [r[4], 0, r[5]]) for r in act], dtype=object)
        return laws.alarming_law(
            Mad, a, 0.0, S, Vel, self.s_f, d, act[:, 4], act[:, 5], self.gains
        ).V

    def state_rate(self, s: float, v: float, u: float) -> np.ndarray:
        """[sdot, vdot] of the plant at (s, v) and input u [N] (values)."""
        return np.array([x.value() for x in self.state_derivatives(s, v, u)])

    def rate(self, mode: int, s: float, v: float, u: float, nominal, rows):
        """(dV/dt [W], sum of |chain-rule terms| [W], V [J]) at input u.

        The sum of absolute terms is the scale of the rounding error of dV/dt.
        """
        V = self.lyapunov_ad(mode, s, v, nominal, rows)
        grad = V.derivatives()
        xdot = self.state_rate(s, v, u)
        terms = np.array([grad[0] * xdot[0], grad[1] * xdot[1], grad[2]])
        return float(terms.sum()), float(np.abs(terms).sum()), V.value()

    def law(self, mode: int, s: float, v: float, nominal, rows) -> laws.LawValues:
        """The mode's law (`control.laws`) at the state (s [m], v [m/s]), the
        nominal [s_n, v_n, vdot_n] and the alarm rows (F_a > 1/2 alarming)."""
        M, dM, a = self.coefficients(s)
        gz = float(path_coefficients(self.path, self.robot, s)[2])
        if mode == TRACKING:
            s_n, v_n, vdot_n = (float(x) for x in nominal)
            return laws.tracking_law(
                M, a, gz, s, v, s_n, v_n, vdot_n, self.gains, M_s=dM
            )
        act = active_rows(rows)
        return laws.alarming_law(
            M,
            a,
            gz,
            s,
            v,
            self.s_f,
            act[:, 3],
            act[:, 4],
            act[:, 5],
            self.gains,
            M_s=dM,
        )

    def analytic(
        self, mode: int, s: float, v: float, nominal, rows
    ) -> tuple[float, float]:
        """((58) or (66) [W], V [J]) at the state (the law assumed applied)."""
        law = self.law(mode, s, v, nominal, rows)
        return float(law.Vdot), float(law.V)

    def input_sensitivity(self, mode: int, s: float, v: float, nominal, rows):
        """d(dV/dt)/du = V_v / M [m/s] at the state (`laws.input_sensitivity`)."""
        M = self.coefficients(s)[0]
        return float(laws.input_sensitivity(self.law(mode, s, v, nominal, rows), M))
