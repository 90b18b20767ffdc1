"""The PFS controller: tracking law (57) or alarming law (65) (spec section 3).

`PfsController` is a discrete-time LeafSystem, periodic at the control period:
at each tick it reads the path state, the nominal plan and the alarm
classifier's per-obstacle outputs, picks the mode and computes the
unsaturated command `u_cmd`, the active Lyapunov function `V` and its
predicted derivative (58) or (66). Everything is held between ticks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, LeafSystem

from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot

# Per-obstacle layout of the alarm classifier's `obstacles` output.
ObstacleAlarm = namedview(
    "ObstacleAlarm", ["F_a", "lambda_max", "mu_max", "d", "dd_ds", "dd_dt"]
)
ControllerState = namedview(
    "ControllerState", ["u_cmd", "mode", "V", "Vdot", "s", "v", "t", "tau"]
)
NominalInput = namedview("NominalInput", ["s_n", "v_n", "vdot_n"])

TRACKING, ALARMING = 0, 1


@dataclass(frozen=True)
class PfsGains:
    """Gains of the two PFS laws and the repulsive potential (spec (54)-(65)).

    Attributes:
        K_p: position gain [N/m], > 0.
        K_v: velocity gain [N s/m], > 0.
        c: cross-term weight of V_alarm (60) [1/s], 0 < c < c_max (61).
        k_G: potential gain [N], > 0 (spec [choice]: not legible in the print).
        D: largest distance of concern [m], > 0; G = 0 beyond it.
        d_0: potential offset [m], > 0 (G'(0) = -k_G D / d_0).
        safety_distance: d^0, the distance the scheme must keep [m], >= 0
            (used by monitors and reports; the laws themselves use D, d_0).
        mode: "pfs" (switch on the alarm) or "nominal" (tracking law only,
            alarms ignored: the paper's baseline).
        resume: what the tracking law tracks after an alarm ends.
            "nominal" (the paper): the original plan s_n(t), so a robot that
            got ahead brakes back to it. "retime" (beyond the paper): the plan
            is shifted in time to where the robot is, s_n(t - tau) with
            tau = t - t_nom(s) at the end of the alarm, so the time gained (or
            lost) while alarming is kept.
    """

    K_p: float = 10.0
    K_v: float = 20.0
    c: float = 0.5
    k_G: float = 50.0
    D: float = 1.5
    d_0: float = 0.1
    safety_distance: float = 0.05
    mode: str = "pfs"
    resume: str = "nominal"

    def __post_init__(self):
        for name in ("K_p", "K_v", "c", "k_G", "D", "d_0"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(
                    f"controller.{name} must be positive and finite, got {value}"
                )
        if not np.isfinite(self.safety_distance) or self.safety_distance < 0:
            raise ValueError(
                f"controller.safety_distance must be >= 0, got {self.safety_distance}"
            )
        if self.mode not in ("pfs", "nominal"):
            raise ValueError(
                f"controller.mode must be 'pfs' or 'nominal', got {self.mode!r}"
            )
        if self.resume not in ("nominal", "retime"):
            raise ValueError(
                f"controller.resume must be 'nominal' or 'retime', got {self.resume!r}"
            )


def c_upper_bound(K_p: float, K_v: float, M_bar: float) -> float:
    """The bound (61): V_alarm is positive definite for all M in [M_0, M_bar]
    iff 0 < c < 2 (K_v + sqrt(K_v^2 + M_bar K_p)) / M_bar  [1/s]."""
    return 2.0 * (K_v + np.sqrt(K_v**2 + M_bar * K_p)) / M_bar


def potential(d, gains: PfsGains):
    """Repulsive potential G(d) (62) [J] for distance(s) d [m] (d < 0 treated as 0)."""
    d = np.maximum(np.asarray(d, dtype=float), 0.0)
    D, d0 = gains.D, gains.d_0
    G = gains.k_G * ((d - D) + (D + d0) * np.log((D + d0) / (d + d0)))
    return np.where(d <= D, G, 0.0)


def potential_gradient(d, gains: PfsGains):
    """G'(d) = k_G (d - D) / (d + d_0) for d <= D, else 0 (63) [N]."""
    d = np.maximum(np.asarray(d, dtype=float), 0.0)
    return np.where(d <= gains.D, gains.k_G * (d - gains.D) / (d + gains.d_0), 0.0)


def tracking_law(M, a, gravity_force, s, v, s_n, v_n, vdot_n, gains: PfsGains):
    """Law (57) and its Lyapunov pair (54), (58).

    Args: M [kg], a [kg/m], gravity_force m g z' [N], s [m], v [m/s], the
    nominal s_n [m], v_n [m/s], vdot_n [m/s^2], and the gains.
    Returns (u [N], V [J], Vdot [W]). On terrain the gravity force m g z' is
    added to u so that (58) still holds exactly.
    """
    e, ev = s - s_n, v - v_n
    u = -gains.K_p * e - gains.K_v * ev + a * v * v_n + M * vdot_n + gravity_force
    V = 0.5 * M * ev**2 + 0.5 * gains.K_p * e**2
    Vdot = -gains.K_v * ev**2
    return u, V, Vdot


def alarming_law(M, a, gravity_force, s, v, s_f, d, dd_ds, dd_dt, gains: PfsGains):
    """Law (65) with potentials summed over alarming obstacles, and (60), (66).

    M [kg], a [kg/m], gravity_force [N], s [m], v [m/s], s_f [m];
    `d`, `dd_ds`, `dd_dt` are arrays over the alarming obstacles [m, -, m/s].
    Returns (u [N], V [J], Vdot [W]).
    """
    d, dd_ds, dd_dt = (np.atleast_1d(np.asarray(x, float)) for x in (d, dd_ds, dd_dt))
    Gp = potential_gradient(d, gains)
    ds = s - s_f
    K_p, K_v, c = gains.K_p, gains.K_v, gains.c
    u = -a * v**2 - K_p * ds - 2.0 * K_v * v - np.sum(Gp * dd_ds) + gravity_force
    V = (
        0.5 * M * v**2
        + 0.5 * (K_p + c * K_v) * ds**2
        + 0.5 * c * M * ds * v
        + np.sum(potential(d, gains))
    )
    Vdot = (
        -(c * K_p / 2.0) * ds**2
        - (2.0 * K_v - c * M / 2.0) * v**2
        - (c / 2.0) * np.sum(Gp * dd_ds) * ds
        - a * v**3
        + np.sum(Gp * dd_dt)
    )
    return float(u), float(V), float(Vdot)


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


class PfsController(LeafSystem):
    """The Potential Fields Strategy controller (spec 3.4), discrete-time.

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

    Args:
        path, robot: the path and robot (for M, a, m g z').
        gains: `PfsGains`; c must satisfy (61) with M_bar the largest M(s) on
            the path, else ValueError with the bound.
        num_obstacles: number of obstacles (>= 0).
        period: control period [s].
        plan: the nominal plan (a `NominalPlan`); required with
            `gains.resume == "retime"`, which evaluates it at shifted times.
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        gains: PfsGains,
        num_obstacles: int,
        period: float = 0.01,
        plan=None,
    ):
        super().__init__()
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
        self._state = self.DeclareVectorInputPort("state", 2)
        self._nominal = self.DeclareVectorInputPort("nominal", 3)
        self._obstacles = self.DeclareVectorInputPort("obstacles", 6 * num_obstacles)
        self._xd = self.DeclareDiscreteState(len(ControllerState.get_fields()))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self.Update)
        # A forced update runs the same tick on demand (unit tests, analysis).
        self.DeclareForcedDiscreteUpdateEvent(self.Update)
        # Outputs read only the discrete state: no direct feedthrough.
        for name, size, fields in (
            ("u_cmd", 1, ["u_cmd"]),
            ("mode", 1, ["mode"]),
            ("lyapunov", 2, ["V", "Vdot"]),
            ("sampled_state", 3, ["s", "v", "t"]),
            ("time_shift", 1, ["tau"]),
        ):
            self.DeclareVectorOutputPort(
                name,
                size,
                self._make_output(fields),
                prerequisites_of_calc={self.xd_ticket()},
            )

    def _make_output(self, fields):
        def calc(context, output: BasicVector):
            x = ControllerState(context.get_discrete_state(self._xd).get_value())
            output.SetFromVector([getattr(x, f) for f in fields])

        return calc

    def compute(
        self, t: float, state, nominal, obstacles, previous=None
    ) -> ControllerState:
        """The tick's outputs for given inputs (also used by the Lyapunov checks).

        t [s]; state [s (m), v (m/s)]; nominal [s_n (m), v_n (m/s), vdot_n
        (m/s^2)]; obstacles: 6 per obstacle in the `ObstacleAlarm` layout.

        `previous` is the last tick's `ControllerState` (its mode and tau
        matter only for `resume="retime"`); None means a first tick.
        """
        s, v = float(state[0]), float(state[1])
        prev_mode = TRACKING if previous is None else int(previous.mode)
        tau = 0.0 if previous is None else float(previous.tau)
        nom = NominalInput(np.asarray(nominal, float))
        M, a, gz = (float(x) for x in path_coefficients(self._path, self._robot, s))
        alarms = [
            ObstacleAlarm(np.asarray(obstacles[6 * j : 6 * j + 6], float))
            for j in range(self.num_obstacles)
        ]
        active = [o for o in alarms if o.F_a > 0.5]
        if self.gains.mode == "pfs" and active:
            u, V, Vdot = alarming_law(
                M,
                a,
                gz,
                s,
                v,
                self._path.length,
                [o.d for o in active],
                [o.dd_ds for o in active],
                [o.dd_dt for o in active],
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
                    nom = NominalInput(
                        [
                            float(self._plan.s_n(t_plan)),
                            float(self._plan.v_n(t_plan)),
                            float(self._plan.vdot_n(t_plan)),
                        ]
                    )
            u, V, Vdot = tracking_law(
                M, a, gz, s, v, nom.s_n, nom.v_n, nom.vdot_n, self.gains
            )
            mode = TRACKING
        return ControllerState([u, mode, V, Vdot, s, v, t, tau])

    def Update(self, context, discrete_state):
        previous = ControllerState(context.get_discrete_state(self._xd).get_value())
        x = self.compute(
            context.get_time(),
            self._state.Eval(context),
            self._nominal.Eval(context),
            self._obstacles.Eval(context) if self.num_obstacles else [],
            previous=previous,
        )
        discrete_state.get_mutable_vector(self._xd).SetFromVector(x[:])
