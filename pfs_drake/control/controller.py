"""The PFS controller: tracking law (57) or alarming law (65) (docs/equations.md 3).

`PfsController` is a discrete-time LeafSystem, periodic at the control period:
at each tick it reads the path state, the nominal plan and the alarm
classifier's per-obstacle outputs, picks the mode and computes the
unsaturated command `u_cmd`, the active Lyapunov function `V` and its
predicted derivative (58) or (66). Everything is held between ticks.

The laws themselves are in `pfs_drake.control.laws`, called from there by
attribute, so that the verification checks the code that runs.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.control import laws
from pfs_drake.control.laws import ALARMING, TRACKING, PfsGains, c_upper_bound
from pfs_drake.control.ports import ControllerPorts, ControllerState
from pfs_drake.model.dynamics import path_coefficients, scalar_path_coefficients
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.prediction.classifier import ALARM_SIZE, ObstacleAlarm

FORCED_MODES = (None, "tracking", "alarming")
# An alarm off for `alarm_off_delay` [s] ends its hold: tick times are
# k * period in floating point, so the comparison gives 1 ns (far below any
# period) to an exact multiple, which would otherwise end it a tick late or
# early by rounding.
_DELAY_EPS = 1e-9


def check_c_bound(path: Path, robot: Robot, gains: PfsGains) -> tuple[float, float]:
    """(M_bar [kg], c_max [1/s]) of (61) on `path`; ValueError giving the bound
    if `gains.c` violates it. M_bar is the largest M(s) on a 2,001-point grid."""
    M_grid, _, _ = path_coefficients(path, robot, np.linspace(0.0, path.length, 2001))
    M_bar = float(M_grid.max())
    c_max = c_upper_bound(gains.K_p, gains.K_v, M_bar)
    if not gains.c < c_max:
        raise ValueError(
            f"controller.c = {gains.c} violates the positive-definiteness bound (61): "
            f"need 0 < c < 2 (K_v + sqrt(K_v^2 + M_bar K_p)) / M_bar = {c_max:.6g} "
            f"1/s (K_p = {gains.K_p}, K_v = {gains.K_v}, M_bar = {M_bar:.6g} kg)"
        )
    return M_bar, c_max


# Columns of an `ObstacleAlarm` row.
_F_A, _D, _DD_DS, _DD_DT = (
    ObstacleAlarm.get_fields().index(name) for name in ("F_a", "d", "dd_ds", "dd_dt")
)


class PfsController(ControllerPorts):
    """The Potential Fields Strategy controller (docs/equations.md 3.4), discrete-time.

    Input ports:
        state: [s (m), v (m/s)] of the path dynamics.
        nominal: [s_n (m), v_n (m/s), vdot_n (m/s^2)] of the nominal plan.
        obstacles: 6 per obstacle, `ObstacleAlarm` layout
            [F_a, lambda_max (s), mu_max (s), d (m), dd/ds (-), dd/dt (m/s)].
    Output ports (held between ticks):
        u_cmd: unsaturated generalized force [N].
        mode: 0 tracking, 1 alarming.
        lyapunov: [V (J), Vdot (W)], the active Lyapunov function and its
            derivative predicted by (58) or (66) at the unsaturated law.
        sampled_state: [s, v, t] the tick's sample (the saturation uses it, so
            the applied input is constant between ticks).
        time_shift: [tau] (s), the plan's time shift (non-zero only with
            `resume="retime"` after an alarm).
        tick: the whole tick, stamped by its sample time t: the
            `ControllerState` fields, then the alarm rows the law used
            (`ObstacleAlarm` layout, F_a as the law read it: 1 or 0 for every
            obstacle in a forced mode, and 1 for an obstacle held by
            `gains.alarm_off_delay`). One logger of this port gives
            everything a tick computed, aligned by `sim.logs.align_by_stamp`.

    With `gains.alarm_off_delay` > 0 (and mode "pfs") an obstacle whose alarm
    turns off stays in the alarming set until it has been off that long
    [s]: a second discrete state group holds each obstacle's last tick time
    with F_a on (-inf before the first). With 0 that group is never read
    into the law: the paper's rule, bit for bit.

    Args:
        path, robot: the path and robot (for M, a, m g z').
        gains: `PfsGains`; c must satisfy (61) with M_bar the largest M(s) on
            the path, else ValueError with the bound.
        num_obstacles: number of obstacles (>= 0).
        period: control period [s].
        plan: the nominal plan (a `NominalPlan`); required with
            `gains.resume == "retime"`, which evaluates it at shifted times.
        forced_mode: None (the PFS switching rule), or "tracking" / "alarming"
            to apply that law at every tick, the latter with every obstacle
            alarming (the Lyapunov checks' runs of one law).
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        gains: PfsGains,
        num_obstacles: int,
        period: float = 0.01,
        plan=None,
        forced_mode: str | None = None,
    ):
        super().__init__()
        if forced_mode not in FORCED_MODES:
            raise ValueError(
                f"forced_mode must be one of {FORCED_MODES}, got {forced_mode!r}"
            )
        self.forced_mode = forced_mode
        if not np.isfinite(period) or period <= 0:
            raise ValueError(f"controller.period must be positive, got {period}")
        if num_obstacles < 0:
            raise ValueError("num_obstacles must be >= 0")
        self.M_bar, self.c_max = check_c_bound(path, robot, gains)
        if gains.resume == "retime" and plan is None:
            raise ValueError(
                "controller.resume 'retime' needs the nominal plan (plan=...)"
            )
        self._path, self._robot, self.gains = path, robot, gains
        self._plan = plan
        self.num_obstacles = num_obstacles
        self.period = period
        self.DeclareControllerInputPorts(num_obstacles)
        # One discrete state group: the held `ControllerState`, then the alarm
        # rows the law used. The `tick` output is that group itself, a state
        # output port (computed in C++, no Python call per evaluation).
        self._num_fields = len(ControllerState.get_fields())
        self._xd = self.DeclareDiscreteState(
            self._num_fields + ALARM_SIZE * num_obstacles
        )
        # The last tick time [s] each obstacle's alarm was on (-inf: never).
        self._last_on = (
            self.DeclareDiscreteState(np.full(num_obstacles, -np.inf))
            if num_obstacles
            else None
        )
        # Whether `compute` is this class's (`Update` then skips its copy of
        # the rows).
        self._own_compute = type(self).compute is PfsController.compute
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        # A forced update runs the same tick on demand (unit tests, analysis).
        self.DeclareForcedDiscreteUpdateEvent(self.Update)
        self.DeclareControllerOutputPorts(state_groups=("u_cmd", "sampled_state"))
        self.DeclareStateOutputPort("tick", self._xd)

    def held_state(self, context) -> ControllerState:
        """The held tick's `ControllerState` in this system's `context` (a
        copy; the alarm rows follow it in the same discrete state group)."""
        held = context.get_discrete_state(self._xd).get_value()
        return ControllerState(held[: self._num_fields].copy())

    def used_rows(self, obstacles) -> np.ndarray:
        """The alarm rows (n, 6) as the law reads them: F_a forced to 1 (or 0)
        for every obstacle in a forced mode."""
        rows = np.array(obstacles, float).reshape(self.num_obstacles, ALARM_SIZE)
        if self.forced_mode is not None:
            rows[:, 0] = 1.0 if self.forced_mode == "alarming" else 0.0
        return rows

    def held_rows(
        self, t: float, obstacles, last_on, in_set=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(rows (n, 6), last_on (n,)) at tick time t [s]: the alarm rows with
        F_a set to 1 for every obstacle whose alarm is off but was on less
        than `gains.alarm_off_delay` [s] ago (or, with
        `gains.alarm_off_distance` > 0, that was in the alarming set at the
        previous tick, `in_set` (n,) bool, and is nearer than that [m]),
        and each obstacle's last time [s] with F_a on, this tick included
        (`last_on`: the previous ones)."""
        rows = np.array(obstacles, float).reshape(self.num_obstacles, ALARM_SIZE)
        on = rows[:, 0] > 0.5
        last = np.where(on, t, np.asarray(last_on, float))
        if self.gains.mode != "pfs":
            return rows, last
        delay, near = self.gains.alarm_off_delay, self.gains.alarm_off_distance
        if delay > 0:
            rows[~on & (t - last < delay - _DELAY_EPS), 0] = 1.0
        if near > 0 and in_set is not None:
            rows[~on & np.asarray(in_set, bool) & (rows[:, _D] < near), 0] = 1.0
        return rows, last

    def compute(
        self, t: float, state, nominal, obstacles, previous=None
    ) -> ControllerState:
        """The tick's outputs for given inputs (also used by the Lyapunov checks).

        t [s]; state [s (m), v (m/s)]; nominal [s_n (m), v_n (m/s), vdot_n
        (m/s^2)]; obstacles: 6 per obstacle in the `ObstacleAlarm` layout.

        `previous` is the last tick's `ControllerState` (its mode and tau
        matter only for `resume="retime"`); None means a first tick.
        """
        return self._compute(t, state, nominal, self.used_rows(obstacles), previous)

    def _compute(self, t, state, nominal, rows, previous) -> ControllerState:
        """`compute` given the rows (n, 6) as the law reads them
        (`used_rows`), which it does not modify."""
        s, v = float(state[0]), float(state[1])
        prev_mode = TRACKING if previous is None else int(previous.mode)
        tau = 0.0 if previous is None else float(previous.tau)
        # Python floats (the same values): numpy scalars would make the
        # law's arithmetic several times slower, with the same IEEE results.
        # The `NominalInput` fields as a list (a namedview per tick costs
        # more than the law).
        nom = np.asarray(nominal, float).tolist()
        M, a, gz = scalar_path_coefficients(self._path, self._robot, s)
        M, a, gz = float(M), float(a), float(gz)
        alarming = rows[:, _F_A] > 0.5
        if self.forced_mode == "alarming" or (
            self.forced_mode is None
            and self.gains.mode == "pfs"
            and np.count_nonzero(alarming)  # ndarray.any's wrapper costs ~2 us
        ):
            # The alarming obstacles' rows (`ObstacleAlarm` layout), as
            # arrays: a view per obstacle and tick cost more than the law.
            active = rows[alarming]
            u, V, Vdot, *_ = laws.alarming_law(
                M,
                a,
                gz,
                s,
                v,
                self._path.length,
                active[:, _D],
                active[:, _DD_DS],
                active[:, _DD_DT],
                self.gains,
            )
            mode = ALARMING
        else:
            if self.gains.resume == "retime":
                if prev_mode == ALARMING:
                    # Resume the plan from where the robot is: t_nom(s) = t - tau.
                    s_clip = min(max(s, 0.0), self._path.length)
                    tau = t - float(self._plan.t_of_s(s_clip))
                if tau != 0.0:
                    t_plan = max(t - tau, 0.0)
                    nom = [
                        float(self._plan.s_n(t_plan)),
                        float(self._plan.v_n(t_plan)),
                        float(self._plan.vdot_n(t_plan)),
                    ]
            u, V, Vdot, *_ = laws.tracking_law(M, a, gz, s, v, *nom, self.gains)
            mode = TRACKING
        return ControllerState(
            [float(u), mode, float(V), float(Vdot), s, v, t, tau, *nom[:]]
        )

    def Update(self, context, discrete_state):
        t = context.get_time()
        held = context.get_discrete_state(self._xd).get_value()
        previous = ControllerState(held[: self._num_fields])
        rows = np.empty((0, ALARM_SIZE))
        if self.num_obstacles:
            last_on = context.get_discrete_state(self._last_on).get_value()
            in_set = held[self._num_fields :: ALARM_SIZE] > 0.5
            rows, last_on = self.held_rows(
                t, self._obstacles.Eval(context), last_on, in_set
            )
            discrete_state.set_value(self._last_on, last_on)
        # Without a forced mode the rows the law reads are the held rows
        # (`used_rows` would copy them unchanged).
        used = rows if self.forced_mode is None else self.used_rows(rows)
        state, nominal = self._state.Eval(context), self._nominal.Eval(context)
        if self._own_compute:
            x = self._compute(t, state, nominal, used, previous)
        else:  # a subclass's law (the baselines override `compute`)
            x = self.compute(t, state, nominal, rows.reshape(-1), previous)
        if self.num_obstacles:
            x = np.concatenate([x[:], used.reshape(-1)])
        else:
            x = x[:]
        discrete_state.set_value(self._xd, x)
        self.WriteOutputGroups(discrete_state, x)
