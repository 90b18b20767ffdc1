"""Check 3, `gain_conditions`: (61), (67), a_0 and S_0 (69), Vbar (74), region
(70), and the derived sufficient conditions for the decrease (76) (docs/lyapunov.md),
sampled against the law's (66)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pfs_drake.control import laws
from pfs_drake.control.laws import ALARMING, PfsGains, c_upper_bound
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.scenario import (
    Scenario,
    build_obstacle_motion,
    build_obstacle_polygon,
)
from pfs_drake.verification.common import FAIL, PASS, CheckResult, VerifyOptions
from pfs_drake.verification.records import TrajectoryRecord


def robot_diameter(offline: OfflinePlan) -> float:
    """delta_r, the diameter of the robot's convex hull [m]."""
    p = offline.robot.footprint_polygon.vertices
    return float(np.max(np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)))


def speed_bound(scenario: Scenario, horizon: float) -> float:
    """Vbar (74) [m/s]: the largest obstacle point speed over [0, horizon] [s],
    |v_o(t)| + |omega_o| rho_o (rho_o the largest vertex radius about the centre),
    which bounds |dd/dt| = |n . (v_o + omega_o k x (y* - c_o))| for |n| = 1."""
    bound = 0.0
    for j, o in enumerate(scenario.obstacles):
        motion = build_obstacle_motion(o)
        # |v0 + a t| is convex in t: its maximum is at an end of the horizon.
        speed = max(np.linalg.norm(motion.velocity_at(x)) for x in (0.0, horizon))
        rho = float(np.max(np.linalg.norm(build_obstacle_polygon(o).vertices, axis=1)))
        bound = max(bound, speed + abs(o.yaw_rate) * rho)
    return float(bound)


@dataclass(frozen=True)
class AnalysisBounds:
    """The bounds of the paper's analysis (67)-(70), (74) for one scenario.

    M_min, M_bar [kg]; a_0 [kg/m] (69); S_0 [-] (69); Vbar [m/s] (74); V_max
    [m/s] (70) = max_s v_max(s); g0 = -G'(0) = k_G D / d_0 [N]; n: number of
    obstacles (the sums in (66) have at most n terms); s_f [m].
    """

    M_min: float
    M_bar: float
    a_0: float
    S_0: float
    Vbar: float
    V_max: float
    g0: float
    n: int
    s_f: float


def decrease_radii(gains: PfsGains, b: AnalysisBounds) -> dict:
    """Smallest |Delta_s_t| [m] for which (66) < 0 on all of region (70), by the
    two derivations in docs/lyapunov.md; None where a premise fails.

    "paper" (the reading of (77)): with (67), every indefinite term of (66)
    bounded by a constant on (70):
        (c K_p / 2) Ds_t^2 > (c/2) n g0 S_0 s_f + a_0 V_max^3 + n g0 Vbar.
    "sharp": with kappa_v = 2 K_v - c M_bar / 2 - a_0 V_max > 0 (the cubic term
    absorbed in the v^2 term), the cross term kept linear in |Delta_s|:
        (c K_p / 2) r^2 - (c/2) n g0 S_0 r - n g0 Vbar > 0.
    """
    c, K_p, K_v = gains.c, gains.K_p, gains.K_v
    G0 = b.n * b.g0
    out = {"kappa_v": 2 * K_v - c * b.M_bar / 2 - b.a_0 * b.V_max}
    if c <= 4 * K_v / b.M_bar:
        out["paper"] = math.sqrt(
            (0.5 * c * G0 * b.S_0 * b.s_f + b.a_0 * b.V_max**3 + G0 * b.Vbar)
            / (0.5 * c * K_p)
        )
    else:
        out["paper"] = None
    if out["kappa_v"] > 0:
        h = G0 * b.S_0 / (2 * K_p)
        out["sharp"] = h + math.sqrt(h * h + 2 * G0 * b.Vbar / (c * K_p))
    else:
        out["sharp"] = None
    valid = [r for r in (out["paper"], out["sharp"]) if r is not None]
    out["radius"] = min(valid) if valid else None
    return out


def sample_decrease(
    gains: PfsGains,
    b: AnalysisBounds,
    radius: float,
    num: int,
    rng: np.random.Generator,
    variant: str,
) -> dict:
    """(66) at random admissible states with |Delta_s| in (radius, s_f]: the
    derived conditions claim it is negative there. Returns the largest value.

    Admissible: M in [M_min, M_bar], |a| <= a_0, |v| <= V_max, d in [0, D],
    |dd/ds| <= S_0, |dd/dt| <= Vbar; a quarter of the samples sit on the worst
    corners (d = 0, the signs that make each term positive).
    """
    n = b.n
    ds = -rng.uniform(radius, b.s_f, num)
    ds[: num // 8] = -np.nextafter(radius, np.inf)  # the boundary itself
    M = rng.uniform(b.M_min, b.M_bar, num)
    a = rng.uniform(-b.a_0, b.a_0, num)
    v = rng.uniform(-b.V_max, b.V_max, num)
    d = rng.uniform(0.0, gains.D, (num, n))
    dds = rng.uniform(-b.S_0, b.S_0, (num, n))
    ddt = rng.uniform(-b.Vbar, b.Vbar, (num, n))
    worst = slice(num // 4, num // 2)
    d[worst] = 0.0
    dds[worst] = -b.S_0  # -(c/2) G' dd/ds Delta_s > 0 for G' < 0, Delta_s < 0
    ddt[worst] = -b.Vbar  # G' dd/dt > 0
    a[worst] = -b.a_0 * np.sign(v[worst])  # -a v^3 > 0
    M[worst] = b.M_bar
    if variant == "sharp":
        v[num // 4 : 3 * num // 8] = 0.0  # the sharp bound is tight at v = 0
    Vdot = laws.alarming_law(M, a, 0.0, ds + b.s_f, v, b.s_f, d, dds, ddt, gains).Vdot
    i = int(np.argmax(Vdot))
    return {
        "samples": int(num),
        "max_Vdot": float(Vdot[i]),
        "at": {"Delta_s": float(ds[i]), "v": float(v[i])},
        "holds": bool(Vdot[i] < 0),
    }


def analysis_bounds(
    scenario: Scenario, offline: OfflinePlan, gains: PfsGains, horizon: float
) -> tuple[AnalysisBounds, dict]:
    """The bounds (67)-(70), (74) and the path quantities behind them."""
    path, robot = offline.path, offline.robot
    s = np.linspace(0.0, path.length, 20001)
    M, a, _ = path_coefficients(path, robot, s)
    f_max, fp_max = (
        float(np.max(np.abs(path.f(s)))),
        float(np.max(np.abs(path.f_prime(s)))),
    )
    # (69) with I_c' = 0 (the body z axis is the surface normal, see Robot.I_c).
    a_0 = robot.I_c * f_max * fp_max
    delta_r = robot_diameter(offline)
    rho_r = float(np.max(np.linalg.norm(robot.footprint_polygon.vertices, axis=1)))
    b = AnalysisBounds(
        M_min=float(M.min()),
        M_bar=float(M.max()),
        a_0=a_0,
        S_0=1.0 + delta_r * f_max,
        Vbar=speed_bound(scenario, horizon),
        V_max=float(np.max(offline.band.v_max)),
        g0=gains.k_G * gains.D / gains.d_0,
        n=max(len(scenario.obstacles), 1),
        s_f=path.length,
    )
    extra = {
        "f_max": f_max,
        "f_prime_max": fp_max,
        "I_c": robot.I_c,
        "a_max_on_path": float(np.max(np.abs(a))),
        "delta_r": delta_r,
        "body_origin_radius": rho_r,
        "horizon": horizon,
    }
    return b, extra


def check_gains(
    scenario: Scenario,
    offline: OfflinePlan,
    gains: PfsGains,
    horizon: float,
    options: VerifyOptions,
    pfs: TrajectoryRecord | None = None,
    forced: TrajectoryRecord | None = None,
) -> CheckResult:
    """Check 3. The alarm rows of `pfs` (the PFS run, estimated obstacles) and
    `forced` (true obstacle motion) are tested against S_0 and Vbar; the
    alarming states of `pfs` against region (70) and the region where the
    derived conditions guarantee the decrease (76)."""
    records = [r for r in (pfs, forced) if r is not None]
    b, extra = analysis_bounds(scenario, offline, gains, horizon)
    c_max = c_upper_bound(gains.K_p, gains.K_v, b.M_bar)
    c_67 = 4 * gains.K_v / b.M_bar
    radii = decrease_radii(gains, b)
    conditions = []

    def cond(name, expression, value, bound, holds, required, note=""):
        conditions.append(
            {
                "name": name,
                "expression": expression,
                "value": value,
                "bound": bound,
                "holds": bool(holds),
                "required": required,
                "note": note,
            }
        )

    cond(
        "(61) V_alarm positive definite",
        "0 < c < 2 (K_v + sqrt(K_v^2 + M_bar K_p)) / M_bar",
        gains.c,
        c_max,
        0 < gains.c < c_max,
        True,
    )
    cond(
        "(67) v^2 coefficient non-positive",
        "c <= 4 K_v / M_bar",
        gains.c,
        c_67,
        gains.c <= c_67,
        True,
    )
    cond(
        "(69) |a(s)| <= a_0",
        "a_0 = I_c f_max f'_max (I_c' = 0)",
        extra["a_max_on_path"],
        b.a_0,
        extra["a_max_on_path"] <= b.a_0 * (1 + 1e-9),
        True,
    )
    rho_r = extra["body_origin_radius"]
    cond(
        "(69) S_0 covers the body",
        "max |x - r(s)| <= delta_r",
        rho_r,
        extra["delta_r"],
        rho_r <= extra["delta_r"],
        True,
        "dd/ds = n.(t + f k x (x* - r)) needs |x* - r| <= delta_r",
    )
    max_dds, max_ddt_est = 0.0, 0.0
    for rec in records:
        finite = np.isfinite(rec.rows[:, :, 3])
        if np.any(finite):
            max_dds = max(max_dds, float(np.max(np.abs(rec.rows[:, :, 4][finite]))))
    if pfs is not None and np.any(np.isfinite(pfs.rows[:, :, 3])):
        max_ddt_est = float(
            np.max(np.abs(pfs.rows[:, :, 5][np.isfinite(pfs.rows[:, :, 3])]))
        )
    on = pfs.mode == ALARMING if pfs is not None else np.zeros(0, bool)
    ds_all = pfs.s[on] - b.s_f if pfs is not None else np.zeros(0)
    v_all = pfs.v[on] if pfs is not None else np.zeros(0)
    cond(
        "(69) |dd/ds| <= S_0 along the runs",
        "S_0 = 1 + delta_r f_max",
        max_dds,
        b.S_0,
        max_dds <= b.S_0 * (1 + 1e-9),
        True,
    )
    if forced is not None:
        finite = np.isfinite(forced.rows[:, :, 3])
        max_ddt_true = (
            float(np.max(np.abs(forced.rows[:, :, 5][finite])))
            if np.any(finite)
            else 0.0
        )
        cond(
            "(74) |dd/dt| <= Vbar (true motion)",
            "Vbar = max_t |v_o| + |omega_o| rho_o",
            max_ddt_true,
            b.Vbar,
            max_ddt_true <= b.Vbar * (1 + 1e-9),
            True,
        )
    cond(
        "(74) |dd/dt| <= Vbar (controller's estimates)",
        "estimates include sensor noise",
        max_ddt_est,
        b.Vbar,
        max_ddt_est <= b.Vbar,
        False,
        "the analysis bounds the true motion; the controller reads estimates",
    )
    in70 = bool(np.all((ds_all >= -b.s_f) & (ds_all < 0) & (np.abs(v_all) <= b.V_max)))
    cond(
        "(70) alarming states in the analysis region",
        "-s_f <= Delta_s < 0, |v| <= V_max",
        float(np.max(ds_all)) if ds_all.size else None,
        0.0,
        in70,
        False,
        f"{ds_all.size} alarming ticks",
    )
    cond(
        "(76) paper-style bound: decrease on |Delta_s| > r_P",
        "(c K_p/2) r^2 > (c/2) n g0 S_0 s_f + a_0 V_max^3 + n g0 Vbar",
        radii["paper"],
        b.s_f,
        radii["paper"] is not None and radii["paper"] < b.s_f,
        False,
        "r_P < s_f: the guaranteed region in (70) is not empty",
    )
    cond(
        "(76) sharp bound, kappa_v > 0",
        "kappa_v = 2 K_v - c M_bar/2 - a_0 V_max",
        radii["kappa_v"],
        0.0,
        radii["kappa_v"] > 0,
        False,
    )
    cond(
        "(76) sharp bound: decrease on |Delta_s| > r_S",
        "r_S = n g0 S_0/(2 K_p) + sqrt((n g0 S_0/(2 K_p))^2 + 2 n g0 Vbar/(c K_p))",
        radii["sharp"],
        b.s_f,
        radii["sharp"] is not None and radii["sharp"] < b.s_f,
        False,
    )
    samples = {}
    rng = np.random.default_rng(options.seed)
    failures = []
    for variant in ("paper", "sharp"):
        r = radii[variant]
        if r is not None and r < b.s_f:
            samples[variant] = sample_decrease(
                gains, b, r, options.decrease_samples, rng, variant
            )
            if not samples[variant]["holds"]:
                failures.append(
                    f"(66) >= 0 at a sampled state where the {variant} conditions "
                    f"guarantee a decrease ({samples[variant]['max_Vdot']:.3g} W)"
                )
    radius = radii["radius"]
    covered = (
        (np.abs(ds_all) > radius)
        if (radius is not None and ds_all.size)
        else np.zeros(ds_all.size, bool)
    )
    coverage = float(np.mean(covered)) if ds_all.size else None
    for cnd in conditions:
        if cnd["required"] and not cnd["holds"]:
            failures.append(f"{cnd['name']}: {cnd['value']:.6g} vs {cnd['bound']:.6g}")
    if options.strict and ds_all.size and not np.all(covered):
        failures.append(
            f"strict: {np.count_nonzero(~covered)} of {ds_all.size} alarming ticks "
            "lie outside the region where the derived conditions guarantee (76)"
        )
    status = FAIL if failures else PASS
    legible = ", ".join(
        f"{c['name'].split()[0]} {'holds' if c['holds'] else 'FAILS'}"
        for c in conditions[:2]
    )
    if radius is None:
        where = "nowhere (the premises fail)"
    elif radius >= b.s_f:
        where = f"nowhere in (70) (|s - s_f| would need to exceed {radius:.3f} m > s_f)"
    else:
        where = f"for |s - s_f| > {radius:.3f} m"
    summary = f"{legible}; decrease (76) guaranteed {where}" + (
        f", covering {100 * coverage:.0f}% of the alarming ticks"
        if coverage is not None
        else ""
    )
    data = {
        "bounds": b.__dict__,
        "path": extra,
        "c_max_61": c_max,
        "c_max_67": c_67,
        "decrease_radii": radii,
        "conditions": conditions,
        "samples": samples,
        "alarm_ticks": int(ds_all.size),
        "alarm_ticks_with_guaranteed_decrease": coverage,
    }
    return CheckResult("gain_conditions", status, summary, failures, data)
