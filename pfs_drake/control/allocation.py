"""`WheelAllocation`: the wheel-force allocation (3.6, (81)-(82)) as a
discrete-time system, its held state's layout (`allocation_state_fields`)
and the slices of its outputs (`allocation_output_slices`).

The program it solves at every tick (`AllocationProgram`, `AllocationResult`,
`AllocationError`, the formulations and solvers, `failure_message`) is in
`pfs_drake.control.allocation_program`; those names are re-exported here.
Units: m, s, N. The equations: docs/equations.md; docs/allocation.md.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, LeafSystem

from pfs_drake.control.allocation_program import (
    _DEFAULT_SOLVER,
    _INFEASIBLE,
    _SOLVERS,
    DEFAULT_SOLVER,
    FORMULATIONS,
    SOLVERS,
    TIE_BREAK,
    AllocationError,
    AllocationProgram,
    AllocationResult,
    failure_message,
)
from pfs_drake.declarations import ALLOCATION_TIMINGS
from pfs_drake.model.dynamics import PathState
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot


def allocation_state_fields(n_w: int) -> list[str]:
    """Field names of `WheelAllocation`'s discrete state for n_w wheels.

    Layout: u_0..u_{n-1} [N], F_0.. [N], margin_0.. (the chosen measure),
    margin_min, feasible (1/0/-1), sdd [m/s^2], closest (wheel index, -1 if
    infeasible), t_sample (time stamp of the inputs [s], NaN before the
    first tick), failure (the solver's `SolutionResult` code of a failed
    tick, NaN otherwise), s_in, v_in, u_in (the tick's inputs [m, m/s, N]),
    then X_0..X_{3n-1} [N] (the solution, kept for the next tick's warm start).
    """
    return (
        [f"u_{i}" for i in range(n_w)]
        + [f"F_{i}" for i in range(n_w)]
        + [f"margin_{i}" for i in range(n_w)]
        + ["margin_min", "feasible", "sdd", "closest", "t_sample"]
        + ["failure", "s_in", "v_in", "u_in"]
        + [f"X_{i}" for i in range(3 * n_w)]
    )


def allocation_output_slices(n_w: int) -> dict:
    """Name -> slice of the `allocation_state_fields` layout for each vector
    output of `WheelAllocation` with n_w wheels: wheel_u [N], wheel_F [N],
    margin, margin_min, status [feasible, sdd (m/s^2), closest],
    sample_time [s], failure [code, s_in (m), v_in (m/s), u_in (N)]."""
    n = n_w
    return {
        "wheel_u": slice(0, n),
        "wheel_F": slice(n, 2 * n),
        "margin": slice(2 * n, 3 * n),
        "margin_min": slice(3 * n, 3 * n + 1),
        "status": slice(3 * n + 1, 3 * n + 4),
        "sample_time": slice(3 * n + 4, 3 * n + 5),
        "failure": slice(3 * n + 5, 3 * n + 9),
    }


MARGIN_MEASURES = ("force", "squared")
# When a diagram's allocation of control tick k runs (`ControllerConfig.
# allocation_timing`, declared in pfs_drake.declarations as ALLOCATION_TIMINGS):
# at tick k + 1 from the held sample k, or at k + 1/2.


class WheelAllocation(LeafSystem):
    """Wheel-force allocation (81)-(82) as a discrete-time system.

    At every tick (periodic at `period`, also at initialization and on a
    forced update) it reads the path state and the applied generalized force,
    solves the allocation and holds the result until the next tick. The
    outputs are for logging and analysis: nothing feeds back.

    Input ports:
        state: [s (m), v (m/s)], or with `state_size=3` [s, v, t_sample (s)]
            where t_sample is the time the state was sampled (e.g. the
            controller's `sampled_state`, with which the saturated u is
            consistent).
        u: [u] the applied generalized force [N] (after saturation).
        vdot: [vdot] [m/s^2], only with `vdot_input=True`; else the program's
            own acceleration under u is used (equal to (21)'s on flat ground).
    Output ports (held between ticks; NaN while the allocation is infeasible):
        wheel_u: (n_w,) actuator forces u_i [N].
        wheel_F: (n_w,) normal forces F_i [N].
        margin: (n_w,) friction margins, eta F_i - |f_i| [N] with
            margin_measure="force", eta^2 F_i^2 - |f_i|^2 [N^2] with "squared".
        margin_min: [min_i margin_i], same unit; negative when u makes a
            wheel slide.
        status: [feasible (1; 0 infeasible; -1 solver failure, only with
            on_failure="report"), sdd (m/s^2), closest wheel index (-1 if
            not feasible)].
        sample_time: [t_sample] [s], the time stamp of the inputs the held
            allocation was computed from: the state's third entry with
            `state_size=3`, else the tick's time (NaN before the first tick).
            Fed from a discrete controller, the held allocation lags the
            sample it belongs to, so logs are aligned by this stamp.
        failure: [code, s, v, u]: the solver's `SolutionResult` code of a
            failed tick (NaN otherwise) and the tick's inputs [m, m/s, N]
            (`failure_message` turns them into the error's text).

    Args:
        path, robot: the path and the robot.
        period: tick period [s], > 0 (the control period or slower).
        offset: time of the first periodic tick [s], >= 0. In a diagram fed
            by a discrete controller of period T, offset = T / 2 makes every
            tick read the controller's latest sample unambiguously (at an
            instant shared with the controller's tick a simultaneous update
            sees the controller's previous state, and whether two event
            times coincide depends on their rounding), and the first tick
            read its t = 0 sample rather than its default state.
        formulation, solver, max_iterations: passed to `AllocationProgram`.
        margin_measure: "force" (default, N, for either formulation) or
            "squared" (N^2).
        vdot_input: declare the `vdot` input port.
        state_size: 2 ([s, v]) or 3 ([s, v, t_sample]).
        on_failure: "raise" (default): a solver failure other than
            infeasibility raises `AllocationError` (stopping a simulation);
            "report": the tick holds NaN forces and status -1 instead, for a
            diagram where the allocation is only logged (the failure's
            solver result and inputs are held too: `failure_message`).
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        period: float = 0.01,
        formulation: str = "socp",
        solver: str | None = None,
        max_iterations: int = 1000,
        margin_measure: str = "force",
        vdot_input: bool = False,
        offset: float = 0.0,
        state_size: int = 2,
        on_failure: str = "raise",
    ):
        super().__init__()
        if on_failure not in ("raise", "report"):
            raise ValueError(
                f"allocation.on_failure must be 'raise' or 'report', got {on_failure!r}"
            )
        self.on_failure = on_failure
        if not np.isfinite(period) or period <= 0:
            raise ValueError(f"allocation.period must be positive [s], got {period}")
        if not np.isfinite(offset) or offset < 0:
            raise ValueError(f"allocation.offset must be >= 0 [s], got {offset}")
        if state_size not in (2, 3):
            raise ValueError(f"allocation.state_size must be 2 or 3, got {state_size}")
        if margin_measure not in MARGIN_MEASURES:
            raise ValueError(
                f"allocation.margin_measure must be one of {MARGIN_MEASURES}, "
                f"got {margin_measure!r}"
            )
        self.program = AllocationProgram(
            path, robot, formulation, solver, max_iterations
        )
        self.period, self.margin_measure = period, margin_measure
        n = robot.num_wheels
        self.n_w = n
        self.StateView = namedview("AllocationState", allocation_state_fields(n))
        self._state = self.DeclareVectorInputPort("state", state_size)
        self._u = self.DeclareVectorInputPort("u", 1)
        self._vdot = self.DeclareVectorInputPort("vdot", 1) if vdot_input else None
        initial = self.StateView(np.full(len(allocation_state_fields(n)), np.nan))
        initial.feasible, initial.closest = 0.0, -1.0
        self._xd = self.DeclareDiscreteState(initial[:])
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self.Update)
        # So that the outputs at t = 0 are already the t = 0 allocation.
        self.DeclareInitializationDiscreteUpdateEvent(self.Update)
        self.DeclareForcedDiscreteUpdateEvent(self.Update)
        ticket = {self.xd_ticket()}
        for name, sl in allocation_output_slices(n).items():
            self.DeclareVectorOutputPort(
                name,
                sl.stop - sl.start,
                self._make_output(sl),
                prerequisites_of_calc=ticket,
            )
        # The whole held tick (`allocation_state_fields` layout) as a state
        # output port (no Python call when evaluated): the simulation logs
        # this one port and slices it (`allocation_output_slices`).
        self.DeclareStateOutputPort("record", self._xd)

    def failure_message(self, context) -> str:
        """The error text of the held tick if it failed (status -1), else ""."""
        x = self.StateView(context.get_discrete_state(self._xd).get_value())
        if not x.feasible < -0.5:
            return ""
        return failure_message(
            self.program.formulation,
            self.program.solver_name,
            x.s_in,
            x.v_in,
            x.u_in,
            int(x.failure),
        )

    def _make_output(self, sl: slice):
        def calc(context, output: BasicVector):
            output.SetFromVector(context.get_discrete_state(self._xd).get_value()[sl])

        return calc

    def Update(self, context, discrete_state):
        state = self._state.Eval(context)
        x = PathState(state[:2])
        t_sample = float(state[2]) if len(state) == 3 else context.get_time()
        u = float(self._u.Eval(context)[0])
        vdot = float(self._vdot.Eval(context)[0]) if self._vdot is not None else None
        previous = self.StateView(context.get_discrete_state(self._xd).get_value())
        X_prev = previous[:][-3 * self.n_w :]
        # Warm start from this context's previous tick (not from the program
        # object's memory, which other contexts share).
        guess = (
            X_prev if previous.feasible > 0.5 and np.all(np.isfinite(X_prev)) else None
        )
        try:
            result = self.program.solve(
                float(x.s),
                float(x.v),
                u,
                vdot=vdot,
                initial_guess=guess,
                warm_start=False,
            )
        except AllocationError as error:
            if self.on_failure == "raise":
                raise
            n = self.n_w
            failed = self.StateView(np.full(len(allocation_state_fields(n)), np.nan))
            failed.feasible, failed.closest, failed.t_sample = -1.0, -1.0, t_sample
            failed.failure = float(int(error.status))
            failed.s_in, failed.v_in, failed.u_in = float(x.s), float(x.v), u
            discrete_state.get_mutable_vector(self._xd).SetFromVector(failed[:])
            return
        margin = (
            result.margin_force
            if self.margin_measure == "force"
            else result.margin_squared
        )
        margin_min = float(np.min(margin)) if result.feasible else np.nan
        # Layout of `allocation_state_fields`; an infeasible tick stores NaN
        # forces and X, so the next tick starts cold.
        new = np.concatenate(
            [
                result.u_wheel,
                result.F,
                margin,
                [
                    margin_min,
                    float(result.feasible),
                    result.sdd,
                    float(result.closest_wheel),
                    t_sample,
                    np.nan,
                    float(x.s),
                    float(x.v),
                    u,
                ],
                result.X,
            ]
        )
        discrete_state.get_mutable_vector(self._xd).SetFromVector(new)


__all__ = [
    "ALLOCATION_TIMINGS",
    "DEFAULT_SOLVER",
    "FORMULATIONS",
    "MARGIN_MEASURES",
    "SOLVERS",
    "TIE_BREAK",
    "AllocationError",
    "AllocationProgram",
    "AllocationResult",
    "WheelAllocation",
    "allocation_output_slices",
    "allocation_state_fields",
    "failure_message",
    # Private, kept importable from here as before the split.
    "_DEFAULT_SOLVER",
    "_INFEASIBLE",
    "_SOLVERS",
]
