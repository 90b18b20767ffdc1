"""Tests of the Lyapunov verification (verification.lyapunov, `pfs-drake verify`).

Oracles: central finite differences of V along the exact ODE (for the AutoDiff
chain rule and the applied-input correction), a closed-form equilibrium on a
straight path (for the roots of (73)), the production laws in
`pfs_drake.control.laws` (for the derived decrease conditions), and
`simulate.simulate` (for the verification's own PFS run). Mutated laws,
monkeypatched into `pfs_drake.control.laws` (which the diagram's controller and
every check call), show which checks fail when a law is wrong
(`test_mutated_law_fails_every_dependent_check`).
"""

import csv
import dataclasses
import json
import os

import numpy as np
import pytest
from conftest import make_robot, short_case_text
from test_scenario import CASE_STUDY, _case_study_with

from pfs_drake.app.cli import main
from pfs_drake.config import VerifyConfig
from pfs_drake.control import laws
from pfs_drake.control.laws import ALARMING, TRACKING, PfsGains
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.model.path import Path
from pfs_drake.prediction.classifier import AlarmClassifier, AlarmParams
from pfs_drake.scenario import (
    build_alarm_params,
    build_gains,
    build_obstacle_motion,
    build_obstacle_polygon,
    load_scenario,
)
from pfs_drake.verification import lyapunov as L


@pytest.fixture(scope="module")
def verified(case_study_verified):
    return case_study_verified


# -- the derivative machinery ------------------------------------------------------


def test_mass_derivative_matches_finite_difference(case_study):
    _, offline = case_study
    dut = L.LyapunovRates(offline, build_gains(load_scenario(CASE_STUDY).controller))
    h = 1e-5
    for s in np.linspace(0.3, offline.path.length - 0.3, 37):
        M, dM, a = dut.coefficients(s)
        Mp, _, _ = path_coefficients(offline.path, offline.robot, s + h)
        Mm, _, _ = path_coefficients(offline.path, offline.robot, s - h)
        # Central difference error h^2 M'''/6 ~ 1e-10 kg/m on this quintic path.
        assert dM == pytest.approx((Mp - Mm) / (2 * h), abs=1e-8)
        assert a == pytest.approx(0.5 * dM, rel=1e-9, abs=1e-12)  # (21): a = M'/2


@pytest.mark.parametrize("mode", [TRACKING, ALARMING])
def test_autodiff_rate_matches_finite_difference_along_the_ode(case_study, rng, mode):
    # dV/dt by AutoDiff + EvalTimeDerivatives against a central difference of
    # V along the exact flow for a held input u, with d(s, t) affine.
    _, offline = case_study
    gains = PfsGains(K_p=80.0, K_v=20.0, c=0.5, k_G=50.0, D=1.5, d_0=0.1)
    dut = L.LyapunovRates(offline, gains)
    s_f = offline.path.length
    for _ in range(10):
        # The third draw (a time) is unused but kept: it fixes the rng sequence.
        s, v, _ = rng.uniform(1.0, 13.0), rng.uniform(0.2, 2.5), rng.uniform(0.0, 10.0)
        s_n, v_n, vdot_n = (
            s + rng.uniform(-0.5, 0.5),
            rng.uniform(0.5, 2.0),
            rng.uniform(-1, 1),
        )
        d0, dds, ddt = rng.uniform(0.1, 1.2), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)
        row = np.array([[1.0, 1.0, 1.0, d0, dds, ddt]])
        u = rng.uniform(-60.0, 140.0)

        def V_at(h):
            # Second-order Taylor step of the state under the held input.
            x = dut.state_rate(s, v, u)
            xdot2 = dut.state_rate(s + 0.5 * h * x[0], v + 0.5 * h * x[1], u)
            s_h, v_h = s + h * xdot2[0], v + h * xdot2[1]
            M, _, _ = path_coefficients(offline.path, offline.robot, s_h)
            if mode == TRACKING:
                return laws.tracking_law(
                    M,
                    0.0,
                    0.0,
                    s_h,
                    v_h,
                    s_n + v_n * h + 0.5 * vdot_n * h * h,
                    v_n + vdot_n * h,
                    vdot_n,
                    gains,
                ).V
            d = d0 + dds * (s_h - s) + ddt * h
            return laws.alarming_lyapunov(M, s_h, v_h, s_f, np.array([d]), gains)

        rate, scale, V = dut.rate(mode, s, v, u, [s_n, v_n, vdot_n], row)
        h = 1e-5
        fd = (V_at(h) - V_at(-h)) / (2 * h)
        assert V == pytest.approx(V_at(0.0), rel=1e-12)
        # The midpoint step is O(h^2) accurate, so is the difference: ~1e-8 W.
        assert rate == pytest.approx(fd, rel=1e-6, abs=1e-6 * scale)


@pytest.mark.parametrize("mode", [TRACKING, ALARMING])
def test_analytic_rate_and_applied_input_correction(case_study, rng, mode):
    # At u = the law, AutoDiff equals (58)/(66); at another u it equals
    # (58)/(66) + (V_v/M)(u - u_law): dV/dt is affine in u.
    _, offline = case_study
    gains = PfsGains(K_p=80.0, K_v=20.0, c=0.5, k_G=50.0, D=1.5, d_0=0.1)
    dut = L.LyapunovRates(offline, gains)
    s_f = offline.path.length
    for _ in range(20):
        s, v = rng.uniform(0.5, 14.0), rng.uniform(-0.5, 3.0)
        nominal = [s + rng.uniform(-1, 1), rng.uniform(0, 2), rng.uniform(-2, 2)]
        row = np.array(
            [
                [
                    1.0,
                    1,
                    1,
                    rng.uniform(0.0, 1.6),
                    rng.uniform(-1.1, 1.1),
                    rng.uniform(-1, 1),
                ]
            ]
        )
        M, a, gz = (float(x) for x in path_coefficients(offline.path, offline.robot, s))
        if mode == TRACKING:
            u_law = laws.tracking_law(M, a, gz, s, v, *nominal, gains).u
        else:
            u_law = laws.alarming_law(
                M, a, gz, s, v, s_f, row[:, 3], row[:, 4], row[:, 5], gains
            ).u
        analytic, _ = dut.analytic(mode, s, v, nominal, row)
        rate, scale, _ = dut.rate(mode, s, v, u_law, nominal, row)
        assert abs(rate - analytic) <= 1e-12 * scale
        u = u_law + rng.uniform(-100, 100)
        rate, scale, _ = dut.rate(mode, s, v, u, nominal, row)
        slope = dut.input_sensitivity(mode, s, v, nominal, row)
        # V_v / M: (v - v_n) for (54), v + c (s - s_f) / 2 for (60).
        expected = v - nominal[1] if mode == TRACKING else v + 0.5 * gains.c * (s - s_f)
        assert slope == pytest.approx(expected, rel=1e-14, abs=1e-14)
        assert abs(rate - (analytic + slope * (u - u_law))) <= 1e-12 * scale


def test_verification_run_matches_simulate(case_study, case_study_runs):
    scenario, offline = case_study
    record, _ = L.simulate_pfs(scenario, offline)
    # `simulate(scenario, controller="pfs", offline=offline)`, run once.
    result = case_study_runs["pfs"]
    for mine, theirs in (
        ("t", "t"),
        ("s", "s"),
        ("v", "v"),
        ("u", "u"),
        ("u_cmd", "u_cmd"),
        ("V", "V"),
        ("Vdot", "Vdot"),
        ("true_distance", "d"),
    ):
        np.testing.assert_array_equal(
            getattr(record, mine), result.column(theirs), err_msg=mine
        )
    np.testing.assert_array_equal(record.mode, result.column("mode"))
    np.testing.assert_array_equal(
        record.nominal,
        np.column_stack([result.column(c) for c in ("s_n", "v_n", "vdot_n")]),
    )
    # One obstacle: its row is the log's nearest-obstacle columns.
    np.testing.assert_array_equal(record.rows[:, 0, 3], result.column("d_est"))
    np.testing.assert_array_equal(record.rows[:, 0, 5], result.column("dd_dt"))


# -- check 1 can fail -------------------------------------------------------------


ORIGINAL_TRACKING, ORIGINAL_ALARMING = laws.tracking_law, laws.alarming_law
ORIGINAL_POTENTIAL = laws.alarming_potential


def _wrong_a_term_tracking(M, a, gz, s, v, s_n, v_n, vdot_n, gains, M_s=None):
    law = ORIGINAL_TRACKING(M, a, gz, s, v, s_n, v_n, vdot_n, gains, M_s)
    return law._replace(u=law.u - 2.0 * a * v * v_n)  # a(s) v v_n, wrong sign


def _wrong_rate_tracking(M, a, gz, s, v, s_n, v_n, vdot_n, gains, M_s=None):
    law = ORIGINAL_TRACKING(M, a, gz, s, v, s_n, v_n, vdot_n, gains, M_s)
    return law._replace(Vdot=0.5 * law.Vdot)  # (58) with K_v / 2


def _wrong_sign_alarming(M, a, gz, s, v, s_f, d, dd_ds, dd_dt, gains, M_s=None):
    law = ORIGINAL_ALARMING(M, a, gz, s, v, s_f, d, dd_ds, dd_dt, gains, M_s)
    Gp = laws.potential_gradient(laws._values(d), gains)
    return law._replace(u=law.u + 2.0 * np.sum(Gp * dd_ds, axis=-1))  # + G' dd/ds


def _wrong_a_term_alarming(M, a, gz, s, v, s_f, d, dd_ds, dd_dt, gains, M_s=None):
    law = ORIGINAL_ALARMING(M, a, gz, s, v, s_f, d, dd_ds, dd_dt, gains, M_s)
    return law._replace(u=law.u + a * v**2)  # the -a(s) v^2 term dropped


def _wrong_cross_rate_alarming(M, a, gz, s, v, s_f, d, dd_ds, dd_dt, gains, M_s=None):
    law = ORIGINAL_ALARMING(M, a, gz, s, v, s_f, d, dd_ds, dd_dt, gains, M_s)
    Gp = laws.potential_gradient(laws._values(d), gains)
    cross = (gains.c / 2.0) * np.sum(Gp * dd_ds, axis=-1) * (s - s_f)
    return law._replace(Vdot=law.Vdot - cross)  # (66) with c for c/2 in the cross term


def _wrong_cross_V_alarming(M, a, gz, s, v, s_f, d, dd_ds, dd_dt, gains, M_s=None):
    law = ORIGINAL_ALARMING(M, a, gz, s, v, s_f, d, dd_ds, dd_dt, gains, M_s)
    return law._replace(V=law.V + 0.5 * gains.c * M * (s - s_f) * v)  # (60): c M ds v


def _wrong_sign_potential(s, s_f, d, dd_ds, gains):
    P, P_s = ORIGINAL_POTENTIAL(s, s_f, d, dd_ds, gains)
    repulsion = P_s - gains.K_p * (s - s_f)
    return P, P_s - 2.0 * repulsion  # (73) with - G' dd/ds


# mutation -> (the function of control.laws it replaces, the checks that must
# fail). The list is the dependency of each check on each law: check 4's runs
# start or end at rest, where the a(s) v^2 term vanishes, so dropping it moves
# no equilibrium; the decrease maps use the law's partials V_s, V_v, V_t, not V
# itself, so a wrong V (with right partials) is caught by check 1 only (and
# tests/test_laws.py checks the partials against AutoDiff of V).
MUTATIONS = {
    "tracking u: +a v v_n sign": (
        "tracking_law",
        _wrong_a_term_tracking,
        {"trajectory_derivatives", "decrease_maps"},
    ),
    "tracking (58): K_v/2": (
        "tracking_law",
        _wrong_rate_tracking,
        {"trajectory_derivatives", "decrease_maps"},
    ),
    "alarming u: +G' dd/ds": (
        "alarming_law",
        _wrong_sign_alarming,
        {"trajectory_derivatives", "decrease_maps", "stationary_equilibria"},
    ),
    "alarming u: no -a v^2": (
        "alarming_law",
        _wrong_a_term_alarming,
        {"trajectory_derivatives", "decrease_maps"},
    ),
    "alarming (66): c for c/2": (
        "alarming_law",
        _wrong_cross_rate_alarming,
        {"trajectory_derivatives", "decrease_maps", "gain_conditions"},
    ),
    "alarming (60): c M ds v": (
        "alarming_law",
        _wrong_cross_V_alarming,
        {"trajectory_derivatives"},
    ),
    "(73): -G' dd/ds": (
        "alarming_potential",
        _wrong_sign_potential,
        {"stationary_equilibria"},
    ),
}


def _dependent_checks(scenario, offline, stationary: bool = True) -> dict:
    """Checks 1-4 on lean inputs: the tracking law from rest for 1.5 s and the
    alarming law from the case study's first alarm state for 1 s (both
    unsaturated, true obstacle motion), 21 x 15 decrease maps at t = 3.5 s, the
    gain conditions with that alarming run, and check 4 with 20 s runs (the
    expensive one; left out with `stationary=False`).
    Returns {check name: CheckResult}."""
    gains = build_gains(scenario.controller)
    options = L.VerifyOptions()
    tracking = L.run_forced_law(
        scenario, offline, mode="tracking", s0=0.0, v0=0.0, t0=0.0, t_end=1.5
    )
    alarming = L.run_forced_law(
        scenario, offline, mode="alarming", s0=3.91, v0=1.52, t0=3.28, t_end=4.3
    )
    rates = L.LyapunovRates(offline, gains)
    out = {}
    out["trajectory_derivatives"], _ = L.check_trajectories(
        [tracking, alarming], rates, offline, options
    )
    b, _ = L.analysis_bounds(scenario, offline, gains, 12.0)
    radius = L.decrease_radii(gains, b)["radius"]
    motions = [build_obstacle_motion(o) for o in scenario.obstacles]
    alarm = AlarmClassifier(
        offline.path,
        offline.robot.footprint_polygon,
        [build_obstacle_polygon(o) for o in scenario.obstacles],
        build_alarm_params(scenario.controller),
    )
    out["decrease_maps"], _ = L.check_decrease_maps(
        offline,
        gains,
        3.5,
        motions,
        alarm,
        radius,
        dataclasses.replace(options, map_points=(21, 15)),
    )
    out["gain_conditions"] = L.check_gains(
        scenario, offline, gains, 12.0, options, forced=alarming
    )
    if stationary:
        # Runs of 20 s instead of verify's 40 s, ending within 5 cm and
        # 0.1 m/s of an equilibrium (the case study's are at 2.0 cm and
        # 0.045 m/s by then): half the cost, the same pass/fail for every
        # mutation here (those that fail it also fail the law-at-rest test).
        short = dataclasses.replace(
            options, stationary_duration=20.0, convergence_s=0.05, convergence_v=0.1
        )
        out["stationary_equilibria"] = L.check_stationary(
            scenario, offline, gains, short, {}
        )
    return out


@pytest.mark.parametrize("mutation", [None, *MUTATIONS])
def test_mutated_law_fails_every_dependent_check(case_study, monkeypatch, mutation):
    scenario, offline = case_study
    expected, name = set(), None
    if mutation is not None:
        name, replacement, expected = MUTATIONS[mutation]
        monkeypatch.setattr(laws, name, replacement)
    # Check 4 runs the alarming law only (forced on): a tracking-law mutation
    # cannot reach it, so its two 40 s runs are spared there.
    checks = _dependent_checks(scenario, offline, stationary=name != "tracking_law")
    failing = {name for name, c in checks.items() if c.status == L.FAIL}
    assert failing == expected, {n: c.failures for n, c in checks.items()}
    if mutation is None:
        assert all(c.status == L.PASS for c in checks.values())


def _until(scenario, time_limit: float):
    """`scenario` with its run stopped at `time_limit` [s]."""
    sim = dataclasses.replace(scenario.simulator, time_limit=time_limit)
    return dataclasses.replace(scenario, simulator=sim)


# The case study alarms from 3.28 s to 5.27 s (tests/reference/k93_pfs_log):
# a run stopped at 6.5 s has tracking ticks before the alarm (unsaturated)
# and after it (the first ~0.1 s saturated, then 1 s of tracking the
# retimed plan), i.e. every kind of tracking tick that the full 12 s run
# has, at half its cost.
AFTER_THE_ALARM = 6.5  # [s]


def test_mutated_tracking_law_fails_on_the_pfs_run(case_study, monkeypatch):
    # The diagram's controller calls control.laws: the PFS run itself shows it.
    scenario, offline = case_study
    monkeypatch.setattr(laws, "tracking_law", _wrong_a_term_tracking)
    record, _ = L.simulate_pfs(_until(scenario, AFTER_THE_ALARM), offline)
    assert record.t[-1] >= AFTER_THE_ALARM - 0.02 and np.any(record.mode == 1)
    out = _check1(record, offline, build_gains(scenario.controller))
    tracking = out["modes"]["tracking"]
    assert tracking["status"] == L.FAIL
    # The case-study a(s) is small (<= 0.34 kg/m), yet the input error it
    # makes is orders of magnitude above the rounding tolerance 1e-9.
    assert tracking["unsaturated"]["max_rel_analytic_vs_autodiff"] > 1e3 * 1e-9
    assert any("(58) differs" in f for f in out["failures"])
    # The mutated command also breaks the saturated-tick identity.
    assert not tracking["saturated"]["holds"]
    # The FD of the logged V still matches the true derivative: the
    # disagreement is the law's, not the logging's.
    assert tracking["unsaturated"]["fd"]["holds"]


def _check1(record, offline, gains):
    rates = L.LyapunovRates(offline, gains)
    return L.summarize_derivatives(
        L.derivative_series(record, rates, offline.nominal), L.VerifyOptions()
    )


def test_finite_difference_check_fails_for_a_wrong_logged_V(case_study):
    # (c) is the check on the logged V: a V output off by 1% in one segment.
    scenario, offline = case_study
    record = L.run_forced_law(
        scenario, offline, mode="alarming", s0=3.91, v0=1.52, t0=3.28, t_end=3.8
    )
    gains = build_gains(scenario.controller)
    assert _check1(record, offline, gains)["modes"]["alarming"]["unsaturated"]["fd"][
        "holds"
    ]
    bad = dataclasses.replace(record, V=record.V * np.linspace(1.0, 1.01, len(record)))
    out = _check1(bad, offline, gains)
    assert not out["modes"]["alarming"]["unsaturated"]["fd"]["holds"]
    assert out["modes"]["alarming"]["status"] == L.FAIL


# -- check 3 ----------------------------------------------------------------------


def test_gains_violating_61_fail_check3_and_skip_the_rest(case_study):
    scenario, offline = case_study
    b, _ = L.analysis_bounds(scenario, offline, build_gains(scenario.controller), 12.0)
    c = 1.01 * laws.c_upper_bound(
        scenario.controller.K_p, scenario.controller.K_v, b.M_bar
    )
    bad = dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, c=c)
    )
    report = L.verify(bad, offline)
    assert report.failed == ["gain_conditions"]
    check = report.checks["gain_conditions"]
    assert any(f.startswith("(61)") for f in check.failures)
    assert {c.status for n, c in report.checks.items() if n != "gain_conditions"} == {
        L.SKIPPED
    }
    assert "(61)" in L.format_summary(report)


def test_gains_violating_61_are_bad_input_on_the_command_line(tmp_path, capsys):
    # The scenario loader refuses (61) before any work (scenario.check_scenario).
    scenario = tmp_path / "bad.yaml"
    scenario.write_text(_case_study_with("  c: 0.5", "  c: 5.0"))
    out = tmp_path / "out"
    assert main(["verify", str(scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "(61)" in err and err.count("\n") == 1
    assert os.listdir(tmp_path) == ["bad.yaml"]


def test_gains_violating_67_exit_1_naming_the_check(tmp_path, capsys):
    # c = 2 1/s: (61) holds (c_max ~ 3), (67) fails (4 K_v / M_bar = 1.29).
    # On the small case-study variant (conftest.SHORT_CASE_EDITS: the same
    # robot and gains on a 2.3 m path, 5 s): (61) and (67) depend on the
    # gains and the robot's M_bar only (61.06 kg on the case study, 62.0 kg
    # here), so the verdict is the case study's, and the whole command (runs,
    # maps, report, exit code) is exercised at a quarter of the cost.
    scenario = tmp_path / "c2.yaml"
    scenario.write_text(short_case_text().replace("  c: 0.5", "  c: 2.0", 1))
    out = tmp_path / "out"
    assert (
        main(["verify", str(scenario), "--out", str(out), "--stationary-duration", "5"])
        == 1
    )
    text = capsys.readouterr().out
    assert "failed:" in text and "gain_conditions" in text.splitlines()[-2]
    doc = json.loads((out / "lyapunov.json").read_text())
    assert doc["status"] == "fail" and "gain_conditions" in doc["failed_checks"]
    conditions = {
        c["name"].split()[0]: c for c in doc["checks"]["gain_conditions"]["conditions"]
    }
    assert conditions["(61)"]["holds"] and not conditions["(67)"]["holds"]
    # Neither derivation guarantees a decrease: (67) and kappa_v > 0 both fail.
    assert doc["checks"]["gain_conditions"]["decrease_radii"]["radius"] is None


def _bounds(**kw):
    base = dict(
        M_min=60.0,
        M_bar=61.06,
        a_0=0.58,
        S_0=1.11,
        Vbar=0.3,
        V_max=3.05,
        g0=150.0,
        n=1,
        s_f=14.6,
    )
    base.update(kw)
    return L.AnalysisBounds(**base)


def test_derived_decrease_conditions_hold_where_claimed(rng):
    # Gains for which both derivations leave a region; (66) from the
    # production law at random admissible states there must be negative.
    gains = PfsGains(K_p=120.0, K_v=20.0, c=0.8, k_G=10.0, D=1.5, d_0=0.1)
    b = _bounds(g0=gains.k_G * gains.D / gains.d_0)
    radii = L.decrease_radii(gains, b)
    assert radii["paper"] < b.s_f and radii["sharp"] < b.s_f and radii["kappa_v"] > 0
    for variant in ("paper", "sharp"):
        r = radii[variant]
        for _ in range(400):
            ds = -rng.uniform(r, b.s_f) if rng.random() < 0.8 else -r * (1 + 1e-9)
            M, a = rng.uniform(b.M_min, b.M_bar), rng.uniform(-b.a_0, b.a_0)
            v = rng.uniform(-b.V_max, b.V_max)
            d = rng.uniform(0.0, 2.0) if rng.random() < 0.5 else 0.0
            dds = rng.uniform(-b.S_0, b.S_0)
            ddt = rng.uniform(-b.Vbar, b.Vbar)
            Vdot = laws.alarming_law(
                M, a, 0.0, b.s_f + ds, v, b.s_f, [d], [dds], [ddt], gains
            ).Vdot
            assert Vdot < 0, (variant, ds, v, d, dds, ddt)
        samples = L.sample_decrease(gains, b, r, 5000, rng, variant)
        assert samples["holds"] and samples["max_Vdot"] < 0


def test_sharp_decrease_radius_is_tight():
    # At the worst case (d = 0, dd/ds = -S_0, dd/dt = -Vbar, v = 0) (66) equals
    # the bounding quadratic, so it changes sign exactly at r_S.
    gains = PfsGains(K_p=120.0, K_v=20.0, c=0.8, k_G=10.0, D=1.5, d_0=0.1)
    b = _bounds(g0=gains.k_G * gains.D / gains.d_0)
    r = L.decrease_radii(gains, b)["sharp"]
    for factor, sign in ((1 - 1e-3, 1), (1 + 1e-3, -1)):
        Vdot = laws.alarming_law(
            b.M_bar,
            0.0,
            0.0,
            b.s_f - factor * r,
            0.0,
            b.s_f,
            [0.0],
            [-b.S_0],
            [-b.Vbar],
            gains,
        ).Vdot
        assert np.sign(Vdot) == sign


def test_decrease_radii_premises():
    gains = PfsGains(K_p=80.0, K_v=20.0, c=2.0, k_G=50.0, D=1.5, d_0=0.1)
    radii = L.decrease_radii(gains, _bounds())
    assert radii["paper"] is None  # (67): c > 4 K_v / M_bar
    assert radii["sharp"] is None and radii["kappa_v"] < 0
    assert radii["radius"] is None


def test_sample_decrease_reports_a_violation():
    # A radius below the derived one: the worst-case samples must catch it.
    gains = PfsGains(K_p=120.0, K_v=20.0, c=0.8, k_G=10.0, D=1.5, d_0=0.1)
    b = _bounds(g0=gains.k_G * gains.D / gains.d_0)
    r = L.decrease_radii(gains, b)["sharp"]
    out = L.sample_decrease(gains, b, 0.5 * r, 4000, np.random.default_rng(1), "sharp")
    assert not out["holds"] and out["max_Vdot"] > 0


# -- check 4 ----------------------------------------------------------------------


def test_equilibrium_on_a_straight_path_matches_closed_form():
    # Robot box +-0.26 m along x on the x axis, obstacle square +-0.14 m at
    # x = 7: d(s) = 6.6 - s, dd/ds = -1, so (73) reads
    # K_p (s_f - s) = k_G (D - d) / (d + d_0): a quadratic in d.
    path = Path([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    robot = make_robot()
    gains = PfsGains(K_p=20.0, K_v=20.0, c=0.5, k_G=50.0, D=1.5, d_0=0.1)
    square = ConvexPolygon.from_box(0.28, 0.28, "obstacle")
    alarm = AlarmClassifier(path, robot.footprint_polygon, [square], AlarmParams())
    states = [ObstacleMotion((7.0, 0.0), (0.0, 0.0)).state_at(0.0)]
    s_f = path.length
    _, _, found = L.find_equilibria(alarm, states, gains, s_f, num=2001)
    roots = [e for e in found if e["kind"] == "root"]
    # K_p (s_f - 6.6 + d)(d + d_0) - k_G (D - d) = 0
    A = s_f - 6.6
    coeffs = [
        gains.K_p,
        gains.K_p * (A + gains.d_0) + gains.k_G,
        gains.K_p * A * gains.d_0 - gains.k_G * gains.D,
    ]
    d = max(np.roots(coeffs).real)
    assert 0 < d < gains.D
    # The arc-length parametrisation is exact to ~1e-9 m (Path's speed error).
    assert any(abs(e["s"] - (6.6 - d)) < 1e-6 and e["stable"] for e in roots), roots
    assert any(abs(e["s"] - s_f) < 1e-9 for e in roots)  # the goal, beyond D


def test_equilibrium_basin_of_a_double_well():
    s = np.linspace(0.0, 4.0, 4001)
    F = (s - 1.0) * (s - 2.0) * (s - 3.0)  # P has minima at 1 and 3
    lo, hi = L.equilibrium_basin(s, F, 1.0)
    # P(s) - P(1) = (s-1)^2 (s^2 - 6 s + 7)/4 - ... : the barrier is at s = 2,
    # P(2) - P(1) = 1/4; the well's left edge solves P(s) = P(2) below 1.

    def P(x):
        return x**4 / 4 - 2 * x**3 + 11 * x**2 / 2 - 6 * x

    assert hi == pytest.approx(2.0, abs=2e-3)
    assert P(lo) == pytest.approx(P(2.0), abs=5e-3) and lo < 1.0
    assert L.equilibrium_basin(s, F, 2.0) is None  # a maximum


# -- check 5 ----------------------------------------------------------------------


def _toy_record(modes, dt=0.01):
    n = len(modes)
    t = np.arange(n) * dt
    rows = np.tile([[1.0, 1.0, 1.0, 0.5, -0.8, -0.1]], (n, 1, 1))
    rows[:, 0, 0] = np.asarray(modes, float)
    return L.TrajectoryRecord(
        label="toy",
        t=t,
        s=np.linspace(1.0, 2.0, n),
        v=np.full(n, 1.0),
        nominal=np.tile([1.5, 1.0, 0.0], (n, 1)),
        u_cmd=np.zeros(n),
        u=np.zeros(n),
        mode=np.asarray(modes, int),
        V=np.zeros(n),
        Vdot=np.zeros(n),
        rows=rows,
        jump=np.zeros(n - 1, bool),
        true_distance=np.full(n, 0.5),
    )


def test_switching_report_counts_jumps_and_chattering(case_study):
    _, offline = case_study
    gains = PfsGains()
    rates = L.LyapunovRates(offline, gains)
    calm = [0] * 100 + [1] * 150 + [0] * 100
    out = L.switching_report(_toy_record(calm), rates, chatter_rate=5.0)
    assert (
        out["count"] == 2 and not out["chattering"] and out["max_switches_in_1s"] == 1
    )
    first = out["switches"][0]
    M, _, _ = path_coefficients(
        offline.path, offline.robot, float(np.linspace(1, 2, 350)[100])
    )
    s = float(np.linspace(1.0, 2.0, 350)[100])
    # (54) and (60) typed out: 1/2 M (v - v_n)^2 + 1/2 K_p (s - s_n)^2, and
    # 1/2 M v^2 + 1/2 (K_p + c K_v) ds^2 + 1/2 c M ds v + G(d).
    assert first["V_old_mode"] == pytest.approx(
        0.5 * gains.K_p * (s - 1.5) ** 2, rel=1e-12
    )
    ds = s - offline.path.length
    G = float(laws.potential(0.5, gains))
    assert first["V_new_mode"] == pytest.approx(
        0.5 * M
        + 0.5 * (gains.K_p + gains.c * gains.K_v) * ds**2
        + 0.5 * gains.c * M * ds
        + G,
        rel=1e-12,
    )
    assert first["jump"] == pytest.approx(first["V_new_mode"] - first["V_old_mode"])
    # 8 switches within 1 s: chattering at 5 per second, not at 10.
    chatter = ([0] * 10 + [1] * 10) * 4 + [0] * 50
    assert L.switching_report(_toy_record(chatter), rates, 5.0)["chattering"]
    assert not L.switching_report(_toy_record(chatter), rates, 10.0)["chattering"]


# -- the command line and the case study ------------------------------------------


def test_case_study_verifies(verified):
    code, out, doc, _ = verified
    assert code == 0 and doc["status"] == "pass" and doc["failed_checks"] == []
    # The fixture's file: the shipped one with the references' allocation
    # timing and max_step; the written file also names the seed the run used
    # (random_seed, the shipped file's sensor.seed), the controller checked
    # and the verify options used (the defaults here).
    shipped = load_scenario(CASE_STUDY)
    assert load_scenario(str(out / "scenario.yaml")) == dataclasses.replace(
        shipped,
        controller=dataclasses.replace(
            shipped.controller, allocation_timing="after_tick"
        ),
        simulator=dataclasses.replace(shipped.simulator, max_step_size=0.01),
        random_seed=shipped.sensor.seed,
        controller_name="pfs",
        verify=VerifyConfig(),
    )
    checks = doc["checks"]
    assert set(checks) == set(L.CHECK_NAMES)
    assert all(c["status"] in ("pass", "not_applicable") for c in checks.values())
    pfs, forced = checks["trajectory_derivatives"]["records"]
    tracking = pfs["modes"]["tracking"]
    assert tracking["unsaturated_ticks"] > 500 and tracking["saturated_ticks"] > 0
    assert tracking["unsaturated"]["max_rel_analytic_vs_autodiff"] < 1e-12
    assert tracking["unsaturated"]["fd"]["max_zoh_ratio"] <= 2.0
    # Every alarming tick of the case study is saturated: the claim (66) is
    # checked on the unsaturated run of the alarming law instead.
    assert pfs["modes"]["alarming"]["unsaturated"] is None
    assert pfs["modes"]["alarming"]["status"] == "not_applicable"
    assert pfs["modes"]["alarming"]["saturated"]["holds"]
    assert forced["modes"]["alarming"]["status"] == "pass"
    maps = checks["decrease_maps"]["maps"]
    assert maps["tracking"]["max_Vdot"] <= 0 and maps["tracking"]["holds"]
    assert maps["alarming"]["max_rel_chain_rule_vs_formula"] < 1e-9
    gains = {c["name"].split()[0]: c for c in checks["gain_conditions"]["conditions"]}
    assert gains["(61)"]["holds"] and gains["(67)"]["holds"]
    assert checks["gain_conditions"]["bounds"]["M_bar"] == pytest.approx(
        61.06, abs=0.01
    )
    runs = checks["stationary_equilibria"]["runs"]
    assert all(r["converged"] for r in runs) and len(runs) == 2
    assert checks["switching"]["count"] == 2 and not checks["switching"]["chattering"]
    for name in (
        "lyapunov_pfs_tracking",
        "lyapunov_pfs_alarming",
        "lyapunov_forced_alarming",
        "decrease_map_tracking",
        "decrease_map_alarming",
        "gain_conditions",
        "stationary_equilibria",
        "switching",
    ):
        assert os.path.getsize(out / "figures" / f"{name}.png") > 10_000, name
    with open(out / "derivatives_pfs.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == L.TICK_COLUMNS and len(rows) - 1 == pfs["ticks"]
    assert "versions" in doc and doc["versions"]["drake"]


def test_case_study_summary_is_printed(verified):
    code, out, doc, printed = verified
    lines = printed.splitlines()
    assert lines[0] == "kyriakopoulos1993: Lyapunov verification PASS"
    for i, name in enumerate(L.CHECK_NAMES, 1):
        line = next(x for x in lines if x.startswith(f"  {i}. {name}"))
        assert doc["checks"][name]["status"].upper() in line
        assert doc["checks"][name]["summary"] in line
    assert lines[-1].startswith(f"wrote {out}/lyapunov.json")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--map-time", "100"], "--map-time"),
        (["--chatter-rate", "0"], "verify.chatter_rate"),
        (["--stationary-duration", "-1"], "verify.stationary_duration"),
    ],
)
def test_bad_options_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["verify", CASE_STUDY, "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists() and os.listdir(tmp_path) == []


def test_bad_scenario_writes_nothing(tmp_path, capsys):
    scenario = tmp_path / "bad.yaml"
    scenario.write_text(_case_study_with("  mass: 60.0", "  mass: -60.0"))
    out = tmp_path / "out"
    assert main(["verify", str(scenario), "--out", str(out)]) == 2
    assert "robot.mass" in capsys.readouterr().err
    assert os.listdir(tmp_path) == ["bad.yaml"]


def test_options_validation():
    for kw, field in (
        (dict(exact_rtol=0.0), "exact_rtol"),
        (dict(map_points=(3, 50)), "map_points"),
        (dict(decrease_samples=10), "decrease_samples"),
        (dict(stationary_position=(1.0,)), "stationary_position"),
        (dict(convergence_v=-1.0), "convergence_v"),
    ):
        with pytest.raises(ValueError, match=field):
            L.VerifyOptions(**kw)


def test_retimed_nominal_is_the_one_checked(case_study):
    # With `resume: retime` the tracking law tracks the plan at t - tau after
    # the alarm, not the nominal input port: check 1 must use the same.
    scenario, offline = case_study
    retime = dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, resume="retime")
    )
    record, _ = L.simulate_pfs(_until(retime, AFTER_THE_ALARM), offline)
    # About 1 s of tracking the retimed plan after the alarm.
    assert np.count_nonzero((record.tau != 0.0) & (record.mode == 0)) > 50
    out = _check1(record, offline, build_gains(retime.controller))
    assert not out["failures"], out["failures"]
    tracking = out["modes"]["tracking"]
    assert tracking["controller_outputs"]["max_rel_V_logged_vs_recomputed"] <= 1e-12
    assert tracking["unsaturated"]["fd"]["holds"]


def test_strict_fails_when_the_guarantee_misses_alarming_states(case_study):
    # The toy run alarms at s = 1..2 m, |s - s_f| ~ 13 m: inside (70) but short
    # of the case study's guaranteed radius r_S = 13.9 m.
    scenario, offline = case_study
    gains = build_gains(scenario.controller)
    record = _toy_record([1] * 50)
    relaxed = L.check_gains(scenario, offline, gains, 12.0, L.VerifyOptions(), record)
    strict = L.check_gains(
        scenario, offline, gains, 12.0, L.VerifyOptions(strict=True), record
    )
    assert relaxed.data["alarm_ticks_with_guaranteed_decrease"] == 0.0
    assert relaxed.status == L.PASS
    assert strict.status == L.FAIL and any(
        f.startswith("strict") for f in strict.failures
    )
