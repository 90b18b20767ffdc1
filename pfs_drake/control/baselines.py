"""Baseline controllers compared with PFS in campaigns (beyond the paper).

Each is a discrete-time LeafSystem with the ports of `PfsController` (it
subclasses it; the ports are declared by their common base,
`pfs_drake.control.ports.ControllerPorts`), so it drops into the same diagram
(`sim.diagram.CONTROLLERS`):

* `pfs_retime` is `PfsController` with `resume="retime"` (no new class).
* `StopAndGoController` ("stop_and_go"): the simplest baseline a practitioner
  would try. While any obstacle alarms it brakes at -U2 to rest (and holds
  there), then tracks the nominal plan re-timed to where the robot stopped.
* `CbfFilterController` ("cbf_filter"): the tracking law's command passed
  through a control-barrier-function safety filter, a one-variable QP per
  tick (`MathematicalProgram`, built once and updated).

`mode` output: 0 tracking; 1 alarming (stop_and_go braking) or the filter
changed the command (cbf_filter); 2 the filter's QP was infeasible and the
tick fell back to maximum braking (cbf_filter only; counted by campaigns).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from pfs_drake.control.controller import ControllerState, PfsController
from pfs_drake.control.laws import ALARMING, TRACKING, PfsGains
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.offline.band import VelocityBand
from pfs_drake.prediction.classifier import ObstacleAlarm

# `mode` value of a cbf_filter tick whose QP was infeasible (fallback braking).
CBF_INFEASIBLE = 2


def braking_input(M: float, a: float, gravity_force: float, v: float, period: float):
    """Maximum braking that does not reverse within one control period [N].

    u = max(-U2, a v^2 + m g z' - M v / period) is supplied by the caller's
    clamp to -U2; this returns the second term: the input that brings v to 0
    in one period under (21) with frozen coefficients (M [kg], a [kg/m],
    m g z' [N], v [m/s], period [s]). At rest on flat ground it is 0 (hold).
    """
    return a * v * v + gravity_force - M * v / period


class StopAndGoController(PfsController):
    """On alarm, brake at -U2 to rest and wait; then track the re-timed plan.

    While any obstacle's alarm F_a is set: u = max(-U2, a v^2 + m g z' -
    M v / period), i.e. full braking that stops exactly at rest instead of
    reversing, and the robot holds there while the alarm lasts. When the
    alarm clears the tracking law (57) tracks the plan re-timed to the
    robot's position, s_n(t - tau) with tau = t - t_nom(s) (as PFS's
    `resume: retime`), so it restarts from rest along the nominal profile.

    Args: as `PfsController`; `gains.resume` is forced to "retime" and
    `plan` (the nominal `NominalPlan`) is required.
    """

    def __init__(self, path: Path, robot: Robot, gains: PfsGains, num_obstacles, **kw):
        gains = dataclasses.replace(gains, mode="pfs", resume="retime")
        super().__init__(path, robot, gains, num_obstacles, **kw)

    def compute(self, t, state, nominal, obstacles, previous=None) -> ControllerState:
        alarms = [
            ObstacleAlarm(np.asarray(obstacles[6 * j : 6 * j + 6], float))
            for j in range(self.num_obstacles)
        ]
        if not any(o.F_a > 0.5 for o in alarms):
            # The tracking branch of PFS, which re-times at the end of an alarm.
            return super().compute(t, state, nominal, obstacles, previous)
        s, v = float(state[0]), float(state[1])
        M, a, gz = (float(x) for x in path_coefficients(self._path, self._robot, s))
        u = max(-self._robot.U2, braking_input(M, a, gz, v, self.period))
        u = min(u, self._robot.U1)
        tau = 0.0 if previous is None else float(previous.tau)
        # V: kinetic energy, which full braking decreases (Vdot = v (u - a v^2 - m g z')
        # + a v^3 = v (u - m g z') is the power of the net force along the path).
        V = 0.5 * M * v * v
        Vdot = v * (u - a * v * v - gz) + a * v**3
        # The row also carries the nominal the law was given (s_n, v_n, vdot_n).
        nominal = np.asarray(nominal, dtype=float)[:3]
        return ControllerState([u, ALARMING, V, Vdot, s, v, t, tau, *nominal])


class CbfFilterController(PfsController):
    """The tracking law (57) filtered by a higher-order control barrier function.

    Barrier per obstacle j: h_j = d_j - d^0 (d_j the classifier's distance from
    the estimates, d^0 = `safety_distance`). Along the path
    dh/dt = dd/ds v + dd/dt, which does not contain u (relative degree 2), so
    the filter uses the standard higher-order CBF (Xiao & Belta 2019) with
    psi_1 = dh/dt + alpha_1 h and requires dpsi_1/dt + alpha_2 psi_1 >= 0:

        dd/ds vdot + (alpha_1 + alpha_2) dh/dt + alpha_1 alpha_2 h >= 0,
        vdot = (u - a v^2 - m g z') / M                                  (21)

    with d's second derivatives neglected (dd/ds and dd/dt held over the tick:
    the classifier gives first derivatives only). Per tick, the QP

        min (u - u_track)^2  s.t.  the barrier rows (one per obstacle),
                                   -U2 <= u <= U1,
                                   v_min(s) <= v + vdot T <= v_max(s)  (band)

    (T the control period) is solved by Clarabel; it is built once and only
    its coefficients change. An infeasible tick (or a solver failure) falls
    back to maximum braking without reversing (`braking_input`) and is marked
    mode = `CBF_INFEASIBLE`; a tick where the filter changed the command by
    more than 1e-6 N is mode 1, else 0.

    Args: as `PfsController` plus `band` (the `VelocityBand`), `alpha_1`,
    `alpha_2` [1/s] (> 0). `gains.mode` is forced to "nominal" (the tracking
    law is the filtered command).
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        gains: PfsGains,
        num_obstacles: int,
        *,
        band: VelocityBand,
        alpha_1: float = 1.0,
        alpha_2: float = 1.0,
        **kw,
    ):
        for name, value in (("cbf_alpha_1", alpha_1), ("cbf_alpha_2", alpha_2)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"controller.{name} must be positive, got {value}")
        gains = dataclasses.replace(gains, mode="nominal")
        super().__init__(path, robot, gains, num_obstacles, **kw)
        self._band, self.alpha_1, self.alpha_2 = band, float(alpha_1), float(alpha_2)
        prog = MathematicalProgram()
        self._u = prog.NewContinuousVariables(1, "u")
        self._cost = prog.AddQuadraticCost(
            np.array([[2.0]]), np.zeros(1), 0.0, self._u, is_convex=True
        )
        n = max(num_obstacles, 1)
        self._barrier_rows = prog.AddLinearConstraint(
            np.zeros((n, 1)), np.full(n, -np.inf), np.full(n, np.inf), self._u
        )
        self._box = prog.AddBoundingBoxConstraint(-robot.U2, robot.U1, self._u)
        self.prog = prog
        self._solver = ClarabelSolver()
        self.last_solution_result = None

    def filter(self, s: float, v: float, u_track: float, alarms) -> tuple[float, int]:
        """(u [N], mode) for the tracking command `u_track` [N] at (s [m], v [m/s])
        and the classifier's per-obstacle `ObstacleAlarm` rows."""
        M, a, gz = (float(x) for x in path_coefficients(self._path, self._robot, s))
        T = self.period
        drift = a * v * v + gz
        s_in = min(max(s, 0.0), self._band.s[-1])
        v_lo, v_hi = self._band.at(s_in)
        lo = max(-self._robot.U2, M * (v_lo - v) / T + drift)
        hi = min(self._robot.U1, M * (v_hi - v) / T + drift)
        n = max(self.num_obstacles, 1)
        A, lb = np.zeros((n, 1)), np.full(n, -np.inf)
        d0 = self.gains.safety_distance
        for j, o in enumerate(alarms):
            if not np.isfinite(o.d):
                continue  # no estimate yet (status not ok)
            h = o.d - d0
            hdot = o.dd_ds * v + o.dd_dt
            A[j, 0] = o.dd_ds / M
            lb[j] = (
                o.dd_ds * drift / M
                - (self.alpha_1 + self.alpha_2) * hdot
                - self.alpha_1 * self.alpha_2 * h
            )
        self._barrier_rows.evaluator().UpdateCoefficients(A, lb, np.full(n, np.inf))
        # The band can ask for less than -U2 (above v_max): the actuator wins.
        self._box.evaluator().set_bounds([lo], [max(lo, hi)])
        self._cost.evaluator().UpdateCoefficients(np.array([[2.0]]), [-2.0 * u_track])
        result = self._solver.Solve(self.prog)
        self.last_solution_result = result.get_solution_result()
        if not result.is_success():
            u = max(-self._robot.U2, min(self._robot.U1, braking_input(M, a, gz, v, T)))
            return u, CBF_INFEASIBLE
        u = float(result.GetSolution(self._u)[0])
        return u, int(abs(u - u_track) > 1e-6)

    def compute(self, t, state, nominal, obstacles, previous=None) -> ControllerState:
        x = super().compute(t, state, nominal, obstacles, previous)
        alarms = [
            ObstacleAlarm(np.asarray(obstacles[6 * j : 6 * j + 6], float))
            for j in range(self.num_obstacles)
        ]
        u, mode = self.filter(x.s, x.v, x.u_cmd, alarms)
        out = ControllerState(np.array(x[:], dtype=float))
        out.u_cmd, out.mode = u, float(mode)
        return out


__all__ = [
    "ALARMING",
    "CBF_INFEASIBLE",
    "TRACKING",
    "CbfFilterController",
    "StopAndGoController",
    "braking_input",
]
