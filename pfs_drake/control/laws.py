"""The two PFS laws, their Lyapunov functions and predicted rates: the one source
of truth (docs/equations.md 3.2-3.3, equations (54)-(66)).

`PfsController` and every Lyapunov check (`pfs_drake.verification`) call the
functions of this module, by attribute (`laws.tracking_law(...)`), so that a
change of a law here is a change of what runs and of what is checked.

Every function broadcasts over numpy arrays (the decrease maps evaluate a whole
(s, v) grid at once). The Lyapunov values V also accept `AutoDiffXd` scalars
(the derivative checks differentiate V(s, v, t) with respect to its inputs);
obstacle quantities (d, dd/ds, dd/dt) carry the obstacles on their LAST axis and
are summed over it.

Each law returns a `LawValues`: the input u [N], the Lyapunov function V [J],
its rate under the law applied unsaturated (58) or (66) [W], and the partial
derivatives V_s [J/m], V_v [J s/m], V_t [W] of V as a function of (s, v, t),
with M(s) entering through M_s = dM/ds [kg/m] and each distance through its
partials (dd/ds, dd/dt). The checks need the partials for the chain rule
dV/dt = V_s sdot + V_v vdot + V_t at an arbitrary applied input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import log as ad_log

from pfs_drake.config import ControllerConfig
from pfs_drake.declarations import RESUME_MODES, default_of

TRACKING, ALARMING = 0, 1


@dataclass(frozen=True)
class PfsGains:
    """Gains of the two PFS laws and the repulsive potential ((54)-(65) in
    docs/equations.md).

    Attributes:
        K_p: position gain [N/m], > 0.
        K_v: velocity gain [N s/m], > 0.
        c: cross-term weight of V_alarm (60) [1/s], 0 < c < c_max (61).
        k_G: potential gain [N], > 0 (a [choice] of docs/equations.md: not legible
            in the print).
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
        alarm_off_delay: [s], >= 0. An obstacle stays in the alarming law's
            set until its alarm has been off this long; the alarming law is
            entered at once (0: the paper's rule, F_a alone decides).
        alarm_off_distance: [m], >= 0. An obstacle in the alarming law's set
            also stays in it while its distance d is below this, whatever
            its alarm (0: no such condition); the exit half of a Schmitt
            trigger whose entry is the alarm.
    """

    # The scenario's declared defaults (pfs_drake.config.ControllerConfig).
    K_p: float = default_of(ControllerConfig, "K_p")
    K_v: float = default_of(ControllerConfig, "K_v")
    c: float = default_of(ControllerConfig, "c")
    k_G: float = default_of(ControllerConfig, "k_G")
    D: float = default_of(ControllerConfig, "D")
    d_0: float = default_of(ControllerConfig, "d_0")
    safety_distance: float = default_of(ControllerConfig, "safety_distance")
    mode: str = "pfs"
    resume: str = default_of(ControllerConfig, "resume")
    alarm_off_delay: float = default_of(ControllerConfig, "alarm_off_delay")
    alarm_off_distance: float = default_of(ControllerConfig, "alarm_off_distance")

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
        if not np.isfinite(self.alarm_off_delay) or self.alarm_off_delay < 0:
            raise ValueError(
                f"controller.alarm_off_delay must be >= 0 s, got {self.alarm_off_delay}"
            )
        if not np.isfinite(self.alarm_off_distance) or self.alarm_off_distance < 0:
            raise ValueError(
                "controller.alarm_off_distance must be >= 0 m, got "
                f"{self.alarm_off_distance}"
            )
        if self.resume not in RESUME_MODES:
            raise ValueError(
                f"controller.resume must be 'nominal' or 'retime', got {self.resume!r}"
            )


class LawValues(NamedTuple):
    """What a law gives at a state (all broadcast to the inputs' shape).

    u [N]: the law's input; V [J]: its Lyapunov function; Vdot [W]: dV/dt with u
    applied, (58) or (66); V_s [J/m], V_v [J s/m], V_t [W]: the partials of V
    in (s, v, t) (None for V_s when M_s was not given).
    """

    u: object
    V: object
    Vdot: object
    V_s: object
    V_v: object
    V_t: object


def c_upper_bound(K_p: float, K_v: float, M_bar: float) -> float:
    """The bound (61): V_alarm is positive definite for all M in [M_0, M_bar]
    iff 0 < c < 2 (K_v + sqrt(K_v^2 + M_bar K_p)) / M_bar  [1/s]."""
    return 2.0 * (K_v + np.sqrt(K_v**2 + M_bar * K_p)) / M_bar


def _is_autodiff(x) -> bool:
    return isinstance(x, AutoDiffXd) or (
        isinstance(x, np.ndarray) and x.dtype == object
    )


def _values(x) -> np.ndarray:
    """x as a float array (the values of AutoDiffXd entries)."""
    if _is_autodiff(x):
        x = np.asarray(x, dtype=object)
        return np.array([e.value() for e in x.flat], float).reshape(x.shape)
    return np.asarray(x, float)


def _potential_ad(d: AutoDiffXd, gains: PfsGains) -> AutoDiffXd:
    # The numpy branch below on one AutoDiffXd scalar: 0 beyond D, d < 0 as 0.
    if d.value() > gains.D:
        return AutoDiffXd(0.0, np.zeros(d.derivatives().size))
    if d.value() < 0.0:
        d = AutoDiffXd(0.0, d.derivatives())
    D, d0 = gains.D, gains.d_0
    return gains.k_G * ((d - D) + (D + d0) * ad_log((D + d0) / (d + d0)))


def potential(d, gains: PfsGains):
    """Repulsive potential G(d) (62) [J] for distance(s) d [m] (d < 0 treated
    as 0, G = 0 for d > D). Arrays broadcast; AutoDiffXd scalars or object
    arrays of them keep their derivatives."""
    if isinstance(d, AutoDiffXd):
        return _potential_ad(d, gains)
    if _is_autodiff(d):
        return np.array(
            [_potential_ad(x, gains) for x in d.flat], dtype=object
        ).reshape(d.shape)
    d = np.maximum(np.asarray(d, dtype=float), 0.0)
    D, d0 = gains.D, gains.d_0
    G = gains.k_G * ((d - D) + (D + d0) * np.log((D + d0) / (d + d0)))
    return np.where(d <= D, G, 0.0)


def potential_gradient(d, gains: PfsGains):
    """G'(d) = k_G (d - D) / (d + d_0) for d <= D, else 0 (63) [N]."""
    d = np.maximum(np.asarray(d, dtype=float), 0.0)
    return np.where(d <= gains.D, gains.k_G * (d - gains.D) / (d + gains.d_0), 0.0)


def _obstacle_sum(x):
    """Sum over the obstacles (last axis); 0 for no obstacle."""
    return np.sum(x, axis=-1) if np.size(x) else 0.0


def tracking_law(
    M, a, gravity_force, s, v, s_n, v_n, vdot_n, gains: PfsGains, M_s=None
) -> LawValues:
    """Law (57), V_track (54) and its rate (58).

    Args: M [kg], a [kg/m], gravity_force m g z' [N], s [m], v [m/s], the
    nominal s_n [m], v_n [m/s], vdot_n [m/s^2], the gains, and M_s = dM/ds
    [kg/m] (only for V_s). On terrain the gravity force m g z' is added to u so
    that (58) still holds exactly. V_t is the partial along the nominal:
    ds_n/dt = v_n, dv_n/dt = vdot_n.
    """
    e, ev = s - s_n, v - v_n
    u = -gains.K_p * e - gains.K_v * ev + a * v * v_n + M * vdot_n + gravity_force
    V = 0.5 * M * ev**2 + 0.5 * gains.K_p * e**2
    Vdot = -gains.K_v * ev**2
    V_s = None if M_s is None else 0.5 * M_s * ev**2 + gains.K_p * e
    V_v = M * ev
    V_t = -M * ev * vdot_n - gains.K_p * e * v_n
    return LawValues(u, V, Vdot, V_s, V_v, V_t)


def alarming_lyapunov(M, s, v, s_f, d, gains: PfsGains):
    """V_alarm (60) [J]: the obstacles of `d` [m] on its last axis. Accepts
    AutoDiffXd scalars (and a list or object array of AutoDiffXd distances)."""
    K_p, K_v, c = gains.K_p, gains.K_v, gains.c
    ds = s - s_f
    if isinstance(d, (list, tuple)):
        d = np.array(d, dtype=object if d and _is_autodiff(d[0]) else float)
    return (
        0.5 * M * v**2
        + 0.5 * (K_p + c * K_v) * ds**2
        + 0.5 * c * M * ds * v
        + _obstacle_sum(potential(d, gains))
    )


def alarming_law(
    M, a, gravity_force, s, v, s_f, d, dd_ds, dd_dt, gains: PfsGains, M_s=None
) -> LawValues:
    """Law (65) with the potentials summed over the alarming obstacles, V_alarm
    (60) and its rate (66).

    M [kg], a [kg/m], gravity_force [N], s [m], v [m/s], s_f [m]; `d`, `dd_ds`,
    `dd_dt` [m, -, m/s] have the alarming obstacles on their last axis; M_s =
    dM/ds [kg/m] (only for V_s). s, v, M may be AutoDiffXd, and d an object
    array of AutoDiffXd (then V carries d's derivatives).
    """
    # AutoDiffXd distances (the derivative checks) carry their derivatives
    # into V only; u, Vdot and the partials use their values.
    V_d = d if _is_autodiff(d) else None
    d, dd_ds, dd_dt = (_values(x) for x in (d, dd_ds, dd_dt))
    Gp = potential_gradient(d, gains)
    repulsion = _obstacle_sum(Gp * dd_ds)  # sum_j G'(d_j) dd_j/ds [N]
    moving = _obstacle_sum(Gp * dd_dt)  # sum_j G'(d_j) dd_j/dt [W]
    ds = s - s_f
    K_p, K_v, c = gains.K_p, gains.K_v, gains.c
    u = -a * v**2 - K_p * ds - 2.0 * K_v * v - repulsion + gravity_force
    V = alarming_lyapunov(M, s, v, s_f, d if V_d is None else V_d, gains)
    Vdot = (
        -(c * K_p / 2.0) * ds**2
        - (2.0 * K_v - c * M / 2.0) * v**2
        - (c / 2.0) * repulsion * ds
        - a * v**3
        + moving
    )
    V_s = (
        None
        if M_s is None
        else 0.5 * M_s * v**2
        + (K_p + c * K_v) * ds
        + 0.5 * c * M_s * ds * v
        + 0.5 * c * M * v
        + repulsion
    )
    V_v = M * v + 0.5 * c * M * ds
    return LawValues(u, V, Vdot, V_s, V_v, moving)


def input_sensitivity(law: LawValues, M):
    """d(dV/dt)/du = V_v / M [m/s] of a law's V.

    dV/dt is affine in the input (V_v vdot, vdot = (u - a v^2 - m g z')/M), so
    at an applied input u != u_law the rate is Vdot + (V_v / M)(u - u_law).
    """
    return law.V_v / M


def alarming_potential(s, s_f, d, dd_ds, gains: PfsGains):
    """(P [J], P_s [N]): the potential energy P(s) = K_p (s - s_f)^2 / 2 +
    sum_j G(d_j(s)) that the alarming law (65) descends, and its derivative
    along the path, the left side of (73): P_s = K_p (s - s_f) + sum_j G'(d_j)
    dd_j/ds. With a stationary obstacle the equilibria of the closed loop are
    the roots of P_s, and the stable ones the minima of P (the law's u at v = 0
    on flat ground must be -P_s: check 4 tests that through its runs)."""
    d, dd_ds = np.asarray(d, float), np.asarray(dd_ds, float)
    ds = s - s_f
    P = 0.5 * gains.K_p * ds**2 + _obstacle_sum(potential(d, gains))
    P_s = gains.K_p * ds + _obstacle_sum(potential_gradient(d, gains) * dd_ds)
    return P, P_s
