"""`verify`'s check of a `plant.model: multibody` scenario: the 1-D path
dynamics (21) predicts the multibody run where no wheel slips.

From every tick k of the multibody run at which no wheel slips (some
wheel's contact slip speed above `plant.slip_speed`), the 1-D model is
integrated from the measured (s_k, v_k) under the run's own applied u
(held per tick, as the plant saw it) over the following non-slipping
ticks, for at most `HORIZON`; the largest deviations of the predicted s and
v from the measured ones over all these windows must stay within
`TOLERANCE_S`, `TOLERANCE_V`. Windows restart from the measurement (a drift
would otherwise accumulate what the feedback laws correct), each starting
at the end of the previous one.

Tolerances: on the case study with the friction saturation the deviations
are 6.1 mm and 9.2 mm/s (the body's pitch and load transfer, the dampers'
creep at the friction edge, the plant's one-step lag behind each tick's u); the same
predictor on the path dynamics' own run gives 1e-5 (its integration
error). 2 cm and 2 cm/s over 1 s: a 2 % error of the modelled mass at the
case study's ~1 m/s^2 is 2 cm/s in 1 s. The check can fail: the default
saturation's run (which slides on 853 ticks and leaves the body turned by
up to 0.25 rad, off the 1-D model's geometry) deviates by 0.17 m/s on its
non-slipping ticks.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.model.dynamics import path_acceleration
from pfs_drake.verification.common import FAIL, PASS, CheckResult

NAME = "multibody_prediction"
HORIZON = 1.0  # s
TOLERANCE_S = 0.02  # m
TOLERANCE_V = 0.02  # m/s
# Integration sub-steps per control tick of the predictor (midpoint in s,
# exact in v for the held u over the substep's frozen coefficients: its own
# error is 1e-5 on the case study, three orders below the tolerances).
SUBSTEPS = 10


def prediction_deviation(path, robot, t, s, v, u, slipping, horizon=HORIZON):
    """(max |s_pred - s| [m], max |v_pred - v| [m/s], ticks compared, time
    of the worst v [s]) of the 1-D prediction over the non-slipping windows
    (the module docstring); `t, s, v, u` per tick [s, m, m/s, N], `slipping`
    per tick bool."""
    worst_s = worst_v = 0.0
    worst_t, compared = None, 0
    k, n = 0, len(t)
    while k < n - 1:
        if slipping[k]:
            k += 1
            continue
        j, ss, vv = k, float(s[k]), float(v[k])
        while j < n - 1 and not slipping[j + 1] and t[j + 1] - t[k] <= horizon + 1e-9:
            h = (t[j + 1] - t[j]) / SUBSTEPS
            for _ in range(SUBSTEPS):
                a = float(path_acceleration(path, robot, ss, vv, u[j]))
                ss += h * vv + 0.5 * h * h * a
                vv += h * a
            j += 1
            compared += 1
            worst_s = max(worst_s, abs(ss - s[j]))
            if abs(vv - v[j]) > worst_v:
                worst_v, worst_t = abs(vv - v[j]), float(t[j])
        k = j if j > k else k + 1
    return worst_s, worst_v, compared, worst_t


def check_multibody_prediction(result, scenario) -> CheckResult:
    """The check on a multibody `SimulationResult` of `scenario`."""
    path, robot = result.handles.offline.path, result.handles.offline.robot
    slips = [c for c in result.columns if c.endswith("_slip")]
    slipping = np.any(
        np.array([result.column(c) for c in slips]) > scenario.plant.slip_speed, axis=0
    )
    worst_s, worst_v, compared, worst_t = prediction_deviation(
        path,
        robot,
        result.column("t"),
        result.column("s"),
        result.column("v"),
        result.column("u"),
        slipping,
    )
    failures = []
    if worst_s > TOLERANCE_S:
        failures.append(f"|s_pred - s| = {worst_s:.4f} m > {TOLERANCE_S} m")
    if worst_v > TOLERANCE_V:
        failures.append(
            f"|v_pred - v| = {worst_v:.4f} m/s > {TOLERANCE_V} m/s (at t = {worst_t} s)"
        )
    summary = (
        f"1-D prediction over {HORIZON:g} s windows of {compared} non-slipping "
        f"ticks ({int(np.count_nonzero(slipping))} slipping): max |ds| = "
        f"{worst_s:.4f} m, max |dv| = {worst_v:.4f} m/s"
    )
    return CheckResult(
        NAME,
        FAIL if failures else PASS,
        summary,
        failures,
        {
            "max_s_deviation": worst_s,
            "max_v_deviation": worst_v,
            "compared_ticks": compared,
            "slipping_ticks": int(np.count_nonzero(slipping)),
            "tolerance_s": TOLERANCE_S,
            "tolerance_v": TOLERANCE_V,
            "horizon": HORIZON,
        },
    )
