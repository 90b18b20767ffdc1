"""Check 2, `decrease_maps`: dV/dt of each mode's closed loop (unsaturated law)
on an (s, v) grid inside the band at one frozen time, by one
`BatchEvalTimeDerivatives` call of the plant and the laws' partials."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import Parallelism
from pydrake.systems.analysis import (
    BatchEvalTimeDerivatives,
)

from pfs_drake.control import laws
from pfs_drake.control.laws import ALARMING, TRACKING, PfsGains
from pfs_drake.model.dynamics import PathDynamics, path_coefficients
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.prediction.classifier import AlarmClassifier
from pfs_drake.verification.common import (
    FAIL,
    MODE_NAMES,
    PASS,
    CheckResult,
    VerifyOptions,
)
from pfs_drake.verification.records import TrajectoryRecord


@dataclass
class DecreaseMap:
    """dV/dt of one mode's closed loop (unsaturated law) on an (s, v) grid.

    s: (n_s,) [m]; v: (n_v,) [m/s]; Vdot: (n_v, n_s) chain rule with the batched
    plant derivative [W], nan outside the band; Vdot_formula: (58)/(66) [W];
    inside: (n_v, n_s) in the band; t: the frozen time [s]; obstacle_poses:
    (n_obs, 3) frozen [x, y, yaw]; distance: (n_s,) nearest d(s) [m] (alarming);
    D: the potential's range [m]; scale: (n_v, n_s) sum of the absolute
    chain-rule terms [W] (the rounding scale of Vdot).
    """

    mode: int
    t: float
    s: np.ndarray
    v: np.ndarray
    Vdot: np.ndarray
    Vdot_formula: np.ndarray
    inside: np.ndarray
    obstacle_poses: np.ndarray
    distance: np.ndarray | None = None
    D: float = np.inf
    scale: np.ndarray | None = None


def decrease_map(
    offline: OfflinePlan,
    gains: PfsGains,
    mode: int,
    t: float,
    motions: list[ObstacleMotion],
    alarm: AlarmClassifier,
    points: tuple = (161, 121),
) -> DecreaseMap:
    """The sign map of dV/dt for `mode` at time t [s] (obstacles frozen at t).

    The unsaturated law (57)/(65) is evaluated on the grid with numpy, the plant's
    derivatives for all grid points in one `BatchEvalTimeDerivatives` call, and
    dV/dt = V_s sdot + V_v vdot + V_t with the partial derivatives of (54)/(60).
    """
    path, robot, band = offline.path, offline.robot, offline.band
    s_f = path.length
    s = np.linspace(0.0, s_f, points[0])
    v_top = 1.05 * float(np.max(band.v_max))
    v = np.linspace(0.0, v_top, points[1])
    S, Vel = np.meshgrid(s, v)
    M, a, gz = path_coefficients(path, robot, s)
    dM = 2.0 * robot.I_c * path.f(s) * path.f_prime(s)
    M, a, gz, dM = (np.broadcast_to(x, S.shape) for x in (M, a, gz, dM))
    poses = np.array([m.pose_at(t) for m in motions]).reshape(-1, 3)
    distance = None
    if mode == TRACKING:
        s_n, v_n, vdot_n = (
            float(offline.nominal.s_n(t)),
            float(offline.nominal.v_n(t)),
            float(offline.nominal.vdot_n(t)),
        )
        law = laws.tracking_law(M, a, gz, S, Vel, s_n, v_n, vdot_n, gains, M_s=dM)
    else:
        # d(s) with the obstacles frozen at t: one distance per grid abscissa.
        states = [m.state_at(t) for m in motions]
        rows = np.array([alarm.evaluate(float(x), 0.0, states, t) for x in s]).reshape(
            len(s), len(motions), 6
        )
        d, dds, ddt = (
            np.broadcast_to(rows[None, :, :, k], S.shape + (len(motions),))
            for k in (3, 4, 5)
        )
        distance = np.min(rows[:, :, 3], axis=1)
        law = laws.alarming_law(M, a, gz, S, Vel, s_f, d, dds, ddt, gains, M_s=dM)
    u, V_s, V_v, V_t, formula = law.u, law.V_s, law.V_v, law.V_t, law.Vdot
    plant = PathDynamics(path, robot)
    context = plant.CreateDefaultContext()
    states = np.asfortranarray(np.vstack([S.ravel(), Vel.ravel()]))
    xdot = BatchEvalTimeDerivatives(
        plant,
        context,
        np.full((1, S.size), t),
        states,
        np.asfortranarray(u.reshape(1, -1)),
        parallelize=Parallelism(False),
    )
    terms = (
        V_s * xdot[0].reshape(S.shape),
        V_v * xdot[1].reshape(S.shape),
        np.broadcast_to(V_t, S.shape),
    )
    Vdot = terms[0] + terms[1] + terms[2]
    scale = np.abs(terms[0]) + np.abs(terms[1]) + np.abs(terms[2])
    lo = np.sqrt(np.interp(s, band.s, band.v_min**2))
    hi = np.sqrt(np.interp(s, band.s, band.v_max**2))
    inside = (Vel >= lo[None, :]) & (Vel <= hi[None, :])
    return DecreaseMap(
        mode,
        float(t),
        s,
        v,
        np.where(inside, Vdot, np.nan),
        np.where(inside, formula, np.nan),
        inside,
        poses,
        distance,
        gains.D,
        scale,
    )


def map_time(record: TrajectoryRecord | None, options: VerifyOptions) -> float:
    if options.map_time is not None:
        return float(options.map_time)
    if record is None or record.rows.shape[1] == 0:
        return 0.0
    on = record.mode == ALARMING
    d = np.min(record.rows[:, :, 3], axis=1)
    if np.any(on):
        return float(record.t[np.flatnonzero(on)[np.argmin(d[on])]])
    return float(record.t[np.nanargmin(record.true_distance)])


def check_decrease_maps(
    offline: OfflinePlan,
    gains: PfsGains,
    t_map: float,
    motions: list[ObstacleMotion],
    alarm: AlarmClassifier,
    radius,
    options: VerifyOptions,
):
    """Check 2 at time t_map [s]; `radius` [m]: where the derived conditions
    guarantee (76) (|s - s_f| > radius), or None. Returns (CheckResult, maps)."""
    maps, map_data, failures = [], {}, []
    modes = [TRACKING] + ([ALARMING] if motions else [])
    for m in modes:
        dm = decrease_map(offline, gains, m, t_map, motions, alarm, options.map_points)
        maps.append(dm)
        inside = dm.inside
        # Relative to the summed chain-rule terms (the rounding scale), as in check 1.
        diff = np.abs(dm.Vdot[inside] - dm.Vdot_formula[inside])
        agree = np.divide(
            diff,
            dm.scale[inside],
            out=np.where(diff > 0, np.inf, 0.0),
            where=dm.scale[inside] > 0,
        )
        entry = {
            "t": t_map,
            "grid": list(dm.Vdot.shape),
            "points_in_band": int(inside.sum()),
            "max_rel_chain_rule_vs_formula": float(np.max(agree)),
            "fraction_negative": float(np.mean(dm.Vdot[inside] < 0)),
            "fraction_positive": float(np.mean(dm.Vdot[inside] > 0)),
            "max_Vdot": float(np.nanmax(dm.Vdot)),
            "min_Vdot": float(np.nanmin(dm.Vdot)),
        }
        if np.max(agree) > options.exact_rtol:
            failures.append(
                f"{MODE_NAMES[m]} map: the chain rule with the batched plant "
                f"derivatives differs from ({'58' if m == TRACKING else '66'}) by "
                f"{np.max(agree):.3g}"
            )
        if m == TRACKING:
            # (58) <= 0 everywhere, up to the rounding of the chain rule.
            entry["claim"] = "(58): dV/dt <= 0 everywhere"
            entry["holds"] = bool(
                np.all(dm.Vdot[inside] <= options.exact_rtol * dm.scale[inside])
            )
            if not entry["holds"]:
                failures.append(f"tracking map: dV/dt = {entry['max_Vdot']:.3g} W > 0")
        else:
            S = np.broadcast_to(dm.s[None, :], dm.Vdot.shape)
            region = inside & (
                np.abs(S - offline.path.length)
                > (radius if radius is not None else np.inf)
            )
            entry["guaranteed_radius"] = radius
            entry["points_in_guaranteed_region"] = int(region.sum())
            entry["claim"] = "(76): dV/dt < 0 where the derived conditions guarantee it"
            entry["holds"] = bool(np.all(dm.Vdot[region] < 0)) if region.any() else None
            if entry["holds"] is False:
                failures.append("alarming map: dV/dt >= 0 inside the guaranteed region")
        map_data[MODE_NAMES[m]] = entry
    summary = (
        "; ".join(
            f"{k}: {100 * v['fraction_negative']:.1f}% of the band has dV/dt < 0, "
            f"{100 * v['fraction_positive']:.1f}% > 0"
            for k, v in map_data.items()
        )
        + f" (t = {t_map:.2f} s)"
    )
    return (
        CheckResult(
            "decrease_maps",
            FAIL if failures else PASS,
            summary,
            failures,
            {"maps": map_data},
        ),
        maps,
    )
