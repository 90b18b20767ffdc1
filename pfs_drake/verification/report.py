"""`verify`: the six checks on a scenario, and their `VerificationReport`
(`lyapunov.json`, the printed summary); a `plant.model: multibody` scenario
gets a seventh, `multibody_prediction` (`verification/multibody.py`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pfs_drake.control.laws import ALARMING, c_upper_bound
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.prediction.classifier import AlarmClassifier
from pfs_drake.scenario import (
    Scenario,
    build_alarm_params,
    build_gains,
    plan_offline,
)
from pfs_drake.verification.common import (
    CHECK_NAMES,
    FAIL,
    PASS,
    SKIPPED,
    CheckResult,
    VerifyOptions,
)
from pfs_drake.verification.decrease_maps import check_decrease_maps, map_time
from pfs_drake.verification.derivatives import check_trajectories
from pfs_drake.verification.dwell import check_dwell
from pfs_drake.verification.equilibria import check_stationary
from pfs_drake.verification.gains import analysis_bounds, check_gains, decrease_radii
from pfs_drake.verification.rates import LyapunovRates
from pfs_drake.verification.records import run_forced_law, simulate_pfs
from pfs_drake.verification.switching import check_switching


@dataclass
class VerificationReport:
    """What `verify` found; `status` is "pass" when no check failed."""

    scenario: str
    checks: dict
    options: VerifyOptions
    artifacts: dict = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        """Names of the failed checks."""
        return [name for name, c in self.checks.items() if c.status == FAIL]

    @property
    def status(self) -> str:
        return FAIL if self.failed else PASS

    def to_json(self) -> dict:
        """A JSON-serialisable dict (non-finite numbers become null)."""
        return _jsonable(
            {
                "scenario": self.scenario,
                "status": self.status,
                "failed_checks": self.failed,
                "options": self.options.__dict__,
                "checks": {
                    name: {
                        "status": c.status,
                        "summary": c.summary,
                        "failures": c.failures,
                        **c.data,
                    }
                    for name, c in self.checks.items()
                },
            }
        )


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x


def verify(
    scenario: Scenario,
    offline: OfflinePlan | None = None,
    options: VerifyOptions = VerifyOptions(),
) -> VerificationReport:
    """Run the six checks on `scenario` (see the module docstring).

    Raises ValueError for inconsistent options (e.g. a map time outside the
    run). Gains violating (61) are a finding, not an error: check 3 fails and
    the checks that need a simulation are skipped (the controller refuses them).
    """
    offline = offline or plan_offline(scenario)
    gains = build_gains(scenario.controller)
    checks, artifacts = {}, {}
    b, _ = analysis_bounds(scenario, offline, gains, scenario.simulator.time_limit)
    if not 0 < gains.c < c_upper_bound(gains.K_p, gains.K_v, b.M_bar):
        checks["gain_conditions"] = check_gains(
            scenario, offline, gains, scenario.simulator.time_limit, options
        )
        reason = "skipped: the controller refuses gains that violate (61)"
        for name in CHECK_NAMES:
            checks.setdefault(name, CheckResult(name, SKIPPED, reason))
        return VerificationReport(
            scenario.name, {n: checks[n] for n in CHECK_NAMES}, options
        )

    record, h = simulate_pfs(scenario, offline)
    rates = LyapunovRates(offline, gains)
    horizon = float(record.t[-1])
    records = [record]
    forced = None
    if scenario.obstacles:
        # The unsaturated alarming law from the first alarm state, with the true
        # obstacle motion: where the PFS run's alarming ticks are all saturated
        # (the case study's), (66) is otherwise checked on no tick at all.
        on = np.flatnonzero(record.mode == ALARMING)
        k0 = on[0] if on.size else int(np.nanargmin(record.true_distance))
        k1 = on[-1] if on.size else k0
        t1 = max(record.t[k1], record.t[k0] + 1.0)
        forced = run_forced_law(
            scenario,
            offline,
            mode="alarming",
            s0=float(record.s[k0]),
            v0=float(record.v[k0]),
            t0=float(record.t[k0]),
            t_end=t1,
        )
        records.append(forced)
    artifacts.update(record=record, forced=forced, offline=offline)

    # 1. Along trajectories.
    checks["trajectory_derivatives"], artifacts["series"] = check_trajectories(
        records, rates, offline, options
    )
    # 2. Decrease maps.
    t_map = map_time(record, options)
    if t_map > horizon + 1e-9 and options.map_time is not None:
        raise ValueError(
            f"verify.map_time = {t_map} s is after the run's end ({horizon:.2f} s)"
        )
    radius = decrease_radii(
        gains, analysis_bounds(scenario, offline, gains, horizon)[0]
    )["radius"]
    alarm = AlarmClassifier(
        offline.path,
        offline.robot.footprint_polygon,
        h.obstacle_polygons,
        build_alarm_params(scenario.controller),
    )
    checks["decrease_maps"], artifacts["maps"] = check_decrease_maps(
        offline, gains, t_map, h.motions, alarm, radius, options
    )
    # 3. Gain conditions.
    checks["gain_conditions"] = check_gains(
        scenario, offline, gains, horizon, options, record, forced
    )

    # 4. Stationary equilibria.
    checks["stationary_equilibria"] = check_stationary(
        scenario, offline, gains, options, artifacts
    )
    # 5. Switching.
    checks["switching"] = check_switching(record, rates, options)
    # 6. Average dwell time of the switched system.
    checks["dwell_time"] = check_dwell(record, checks["switching"].data)
    ordered = {n: checks[n] for n in CHECK_NAMES}
    if scenario.plant is not None and scenario.plant.model == "multibody":
        # 7. The 1-D model predicts the body where no wheel slips.
        from pfs_drake.sim.simulate import simulate
        from pfs_drake.verification.multibody import NAME, check_multibody_prediction

        ordered[NAME] = check_multibody_prediction(
            simulate(scenario, offline=offline), scenario
        )
    return VerificationReport(scenario.name, ordered, options, artifacts)


def format_summary(report: VerificationReport) -> str:
    """The readable multi-line summary that `pfs-drake verify` prints."""
    lines = [f"{report.scenario}: Lyapunov verification {report.status.upper()}"]
    for i, (name, c) in enumerate(report.checks.items(), 1):
        lines.append(f"  {i}. {name:<23} {c.status.upper():<15} {c.summary}")
        for f in c.failures:
            lines.append(f"       - {f}")
    if report.failed:
        lines.append(f"failed: {', '.join(report.failed)}")
    return "\n".join(lines)
