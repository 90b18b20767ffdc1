"""Check 4, `stationary_equilibria`: the roots of (73) for the first obstacle made
stationary, the law at rest against (73), and runs of the alarming law
converging to an equilibrium."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import brentq

from pfs_drake.control import laws
from pfs_drake.control.laws import PfsGains
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.prediction.classifier import AlarmClassifier
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.scenario import (
    Scenario,
    build_alarm_params,
    build_obstacle_motion,
    build_obstacle_polygon,
)
from pfs_drake.verification.common import (
    FAIL,
    NOT_APPLICABLE,
    PASS,
    CheckResult,
    VerifyOptions,
)
from pfs_drake.verification.records import run_forced_law


def equilibrium_residual(
    s, alarm: AlarmClassifier, states, gains: PfsGains, s_f: float
):
    """F(s) = K_p (s - s_f) + sum_j G'(d_j(s)) dd_j/ds [N]: zero at the equilibria
    (73); F = dP/ds of P(s) = K_p (s - s_f)^2 / 2 + sum_j G(d_j(s))
    (`laws.alarming_potential`), so a root where F increases is a local minimum
    of P (a stable equilibrium). The runs of check 4 apply the law's u: they
    converge to a root of F only if u = -F at rest."""
    rows = alarm.evaluate(float(s), 0.0, states, 0.0)
    return float(laws.alarming_potential(s, s_f, rows[:, 3], rows[:, 4], gains)[1])


def rest_input_mismatch(
    s: np.ndarray, alarm: AlarmClassifier, states, gains: PfsGains, s_f: float
) -> np.ndarray:
    """|F(s) + u(s, v = 0)| [N] on the grid s [m]: (73) is the alarming law (65)
    at rest on flat ground, so its roots are the closed loop's rest points only
    if the law's u at v = 0 is -F (u at rest depends on neither M nor a(s), and
    the gravity force m g z' it adds is balanced by gravity: left out)."""
    out = np.empty(len(s))
    for i, x in enumerate(s):
        rows = alarm.evaluate(float(x), 0.0, states, 0.0)
        F = laws.alarming_potential(x, s_f, rows[:, 3], rows[:, 4], gains)[1]
        u = laws.alarming_law(
            1.0, 0.0, 0.0, x, 0.0, s_f, rows[:, 3], rows[:, 4], rows[:, 5], gains
        ).u
        out[i] = abs(float(F) + float(u))
    return out


def find_equilibria(
    alarm: AlarmClassifier, states, gains: PfsGains, s_f: float, num: int = 2921
) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Roots of F (73) on [0, s_f]: a grid (5 mm steps on the case study) for sign
    changes, refined by Brent's method. A sign change across a jump of dd/ds
    (a change of the closest features) is reported as such, not as a root.

    Returns (s grid, F on it, [{s, F, dF_ds, stable, kind, d}]).
    """
    s = np.linspace(0.0, s_f, num)
    F = np.array([equilibrium_residual(x, alarm, states, gains, s_f) for x in s])
    found = []
    scale = gains.K_p * s_f
    for i in np.flatnonzero(np.sign(F[:-1]) * np.sign(F[1:]) <= 0):
        if F[i] == 0 and i > 0 and F[i - 1] == 0:
            continue
        lo, hi = s[i], s[i + 1]
        if F[i] == 0:
            root = lo
        elif F[i + 1] == 0:
            if i + 1 < len(F) - 1:
                continue  # found as the left end of the next interval
            root = hi
        else:
            root = brentq(
                equilibrium_residual,
                lo,
                hi,
                args=(alarm, states, gains, s_f),
                xtol=1e-12,
            )
        value = equilibrium_residual(root, alarm, states, gains, s_f)
        h = 1e-6
        slope = (
            equilibrium_residual(min(root + h, s_f), alarm, states, gains, s_f)
            - equilibrium_residual(max(root - h, 0.0), alarm, states, gains, s_f)
        ) / (min(root + h, s_f) - max(root - h, 0.0))
        rows = alarm.evaluate(float(root), 0.0, states, 0.0)
        found.append(
            {
                "s": float(root),
                "F": float(value),
                "dF_ds": float(slope),
                "stable": bool(slope > 0),
                "kind": "root" if abs(value) <= 1e-6 * scale else "jump",
                "d": float(np.min(rows[:, 3])),
            }
        )
    return s, F, found


def equilibrium_basin(
    s: np.ndarray, F: np.ndarray, s_e: float
) -> tuple[float, float] | None:
    """The well of P(s) = integral of F (73) around a stable root s_e [m]: the
    interval of s about s_e where P stays below the lower of its two neighbouring
    maxima, so that from rest there (dE/dt <= 0) the robot cannot leave it.
    Returns (s_left, s_right) [m] or None if s_e is not a minimum on the grid."""
    P = np.concatenate([[0.0], np.cumsum(0.5 * (F[1:] + F[:-1]) * np.diff(s))])
    i = int(np.argmin(np.abs(s - s_e)))
    right = i
    while right + 1 < len(P) and P[right + 1] >= P[right]:
        right += 1
    left = i
    while left - 1 >= 0 and P[left - 1] >= P[left]:
        left -= 1
    barrier = min(P[left], P[right])
    if not barrier > P[i]:
        return None
    lo, hi = i, i
    while lo - 1 >= 0 and P[lo - 1] < barrier:
        lo -= 1
    while hi + 1 < len(P) and P[hi + 1] < barrier:
        hi += 1
    return float(s[lo]), float(s[hi])


def stationary_obstacle_position(
    scenario: Scenario, offline: OfflinePlan
) -> np.ndarray:
    """Where the first obstacle is when the robot on the nominal plan comes
    closest to it [m] (the default position of check 4's stationary obstacle)."""
    o = scenario.obstacles[0]
    motion = build_obstacle_motion(o)
    polygon = build_obstacle_polygon(o)
    robot = offline.robot.footprint_polygon
    best = (np.inf, 0.0)
    for t in np.arange(0.0, offline.nominal.final_time, 0.02):
        q = offline.path.point(float(offline.nominal.s_n(t)))
        px, py, yaw = motion.pose_at(t)
        sd = polygon_distance(
            robot.posed(q.theta, [q.x, q.y]), polygon.posed(yaw, [px, py])
        ).signed_distance
        if sd < best[0]:
            best = (sd, t)
    return motion.pose_at(best[1])[:2]


def check_stationary(
    scenario: Scenario,
    offline: OfflinePlan,
    gains: PfsGains,
    options: VerifyOptions,
    artifacts: dict,
) -> CheckResult:
    """Check 4: equilibria of (73) for the first obstacle made stationary, and
    runs of the unsaturated alarming law converging to one of them.

    The alarm is forced on: the paper's alarm never fires for an obstacle at
    rest (V_o = 0 makes the LP unbounded, hence F_a = 0 by equations.md's choice).
    Two starts: the path start (or `options.stationary_start`), and, if there is
    a stable equilibrium where the potential acts (d <= D), rest inside its
    well (`equilibrium_basin`): the first start may carry enough energy to cross
    the bounded potential G(d) <= G(0), so it passes at any root of (73); the
    second must end at the equilibrium of its well.
    """
    name = "stationary_equilibria"
    if not scenario.obstacles:
        return CheckResult(name, NOT_APPLICABLE, "no obstacle in the scenario")
    o = scenario.obstacles[0]
    xy = (
        np.asarray(options.stationary_position, float)
        if options.stationary_position is not None
        else stationary_obstacle_position(scenario, offline)
    )
    motion = ObstacleMotion(xy, (0.0, 0.0), (0.0, 0.0), o.yaw, 0.0)
    one = replace(
        scenario,
        obstacles=[
            replace(
                o,
                position=[float(xy[0]), float(xy[1])],
                velocity=[0.0, 0.0],
                acceleration=[0.0, 0.0],
                yaw_rate=0.0,
            )
        ],
    )
    alarm = AlarmClassifier(
        offline.path,
        offline.robot.footprint_polygon,
        [build_obstacle_polygon(o)],
        build_alarm_params(scenario.controller),
    )
    states = [motion.state_at(0.0)]
    s_f = offline.path.length
    grid, F, equilibria = find_equilibria(alarm, states, gains, s_f)
    roots = [e for e in equilibria if e["kind"] == "root"]
    tol_s = options.convergence_s or scenario.simulator.arrival_tolerance_s
    tol_v = options.convergence_v or scenario.simulator.arrival_tolerance_v
    # (s0, v0, the equilibrium the run must end at or None for the nearest).
    starts = [
        (*options.stationary_start, None)
        if options.stationary_start is not None
        else (0.0, scenario.plan.v_start, None)
    ]
    held = [e for e in roots if e["stable"] and e["d"] <= gains.D]
    basin = equilibrium_basin(grid, F, held[0]["s"]) if held else None
    if basin is not None:
        # Rest halfway between the basin's left edge and s_e: inside the well.
        # From rest in the well the energy cannot climb out (dE/dt <= 0): the
        # run must end at this equilibrium, not merely at some root.
        starts.append((0.5 * (basin[0] + held[0]["s"]), 0.0, held[0]))
    runs, summaries, failures = [], [], []
    mismatch = rest_input_mismatch(grid[::10], alarm, states, gains, s_f)
    rest = {
        "max_abs_F_plus_u_at_rest": float(np.max(mismatch)),
        "tolerance": options.exact_rtol * gains.K_p * s_f,
        "grid_points": int(len(mismatch)),
    }
    if rest["max_abs_F_plus_u_at_rest"] > rest["tolerance"]:
        failures.append(
            f"the alarming law at rest is not -(73): |F + u| = "
            f"{rest['max_abs_F_plus_u_at_rest']:.3g} N on the grid"
        )
    for s0, v0, expected in starts:
        run = run_forced_law(
            one,
            offline,
            mode="alarming",
            s0=float(s0),
            v0=float(v0),
            t0=0.0,
            t_end=options.stationary_duration,
            label=f"alarming law, stationary obstacle, start s = {s0:.2f} m",
        )
        s_end, v_end = float(run.s[-1]), float(run.v[-1])
        nearest = min(roots, key=lambda e: abs(e["s"] - s_end)) if roots else None
        converged = bool(
            nearest is not None
            and (expected is None or nearest is expected)
            and abs(nearest["s"] - s_end) <= tol_s
            and abs(v_end) <= tol_v
        )
        # The run is unsaturated, so the controller's (66) is dV/dt at each tick
        # (check 1 verifies that identity on the moving-obstacle run).
        rate = run.Vdot
        # The c = 0 energy E = M v^2/2 + K_p Delta_s^2/2 + G has dE/dt =
        # -(2 K_v + a v) v^2 for a stationary obstacle: the function LaSalle's
        # argument can use (V_alarm's cross term makes (71) indefinite).
        M, _, _ = path_coefficients(offline.path, offline.robot, run.s)
        P, _ = laws.alarming_potential(
            run.s, s_f, run.rows[:, :, 3], run.rows[:, :, 4], gains
        )
        energy = 0.5 * M * run.v**2 + P
        entry = {
            "start": {"s": float(s0), "v": float(v0)},
            "final": {"s": s_end, "v": v_end},
            "nearest_equilibrium": nearest,
            "converged": converged,
            "min_distance": float(np.min(run.true_distance)),
            "collides": bool(np.min(run.true_distance) <= 0.0),
            "V_alarm_increasing_ticks": int(np.count_nonzero(rate > 0)),
            "max_dV_alarm_dt": float(np.max(rate)),
            "energy_start": float(energy[0]),
            "energy_max_increase": float(
                np.max(energy - np.minimum.accumulate(energy))
            ),
        }
        runs.append((run, energy, entry))
        where = (
            "the goal"
            if nearest is not None and abs(nearest["s"] - s_f) < tol_s
            else (
                f"s_e = {nearest['s']:.3f} m (d = {nearest['d']:.3f} m)"
                if nearest
                else "none"
            )
        )
        text = (
            f"from s = {s0:.2f} m: "
            f"{'converged to ' + where if converged else 'NOT converged'}"
            f" (|v| = {abs(v_end):.1e} m/s at {options.stationary_duration:g} s"
            + (", overlapping the obstacle on the way" if entry["collides"] else "")
            + ")"
        )
        summaries.append(text)
        if not converged:
            failures.append(f"{text}: end state s = {s_end:.4f} m, v = {v_end:.3g} m/s")
    artifacts["stationary"] = {
        "grid": grid,
        "F": F,
        "runs": runs,
        "equilibria": equilibria,
        "position": xy,
    }
    data = {
        "obstacle_position": xy,
        "equilibria": equilibria,
        "duration": options.stationary_duration,
        "tolerances": {"s": tol_s, "v": tol_v},
        "runs": [r[2] for r in runs],
        "rest_input": rest,
    }
    summary = f"{len(roots)} equilibria of (73); " + "; ".join(summaries)
    return CheckResult(name, FAIL if failures else PASS, summary, failures, data)
