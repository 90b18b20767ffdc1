"""Tests for pfs_drake.offline.planner: time-optimal nominal plan and its stretching.

Oracles: toppra (test-only) on the same 1-D dynamics, the bang-bang closed form
on a straight flat path, and the dynamics recomputed from the returned Drake
trajectory. Path profiles are built analytically (no path module): case-study
robot m = 60 kg, I_zz = 32 kg m^2 (spec section 4), curvature f(s), M = m + I f^2,
a = I f f', point-mass skid bound min(V_max, sqrt(eta g / |f|)).
"""

import numpy as np
import pytest
from pydrake.systems.primitives import TrajectorySource

from pfs_drake.offline.band import PathProfile, SigmaSteps
from pfs_drake.offline.planner import NominalPlan, time_optimal_plan
from profile_oracles import (
    LENGTH,
    MASS,
    N_GRID,
    U1,
    U2,
    V_MAX,
    G,
    coefficients,
    make_profile,
    toppra_duration,
)

PLANS = {
    kind: time_optimal_plan(make_profile(kind))
    for kind in ("straight", "arc", "s_curve", "s_curve_hill")
}


# ------------------------------------------------------------------ oracles


@pytest.mark.parametrize("kind", ["straight", "arc", "s_curve", "s_curve_hill"])
def test_minimum_time_matches_toppra(kind):
    dut = PLANS[kind]
    expected = toppra_duration(kind, dut.s_grid)
    # Both solve the same discretised problem on the same grid; they differ in the
    # within-interval model (toppra: constraints at interpolated gridpoints, ours:
    # exact integration with frozen coefficients), an O(h) effect concentrated at
    # the switch points. Observed < 5e-5 relative; the brief allows 0.2 %, but
    # 2e-4 is used so that a wrong a(s) or M(s) (which move the minimum time by
    # ~1e-3 here) cannot pass.
    assert dut.final_time == pytest.approx(expected, rel=2e-4)


@pytest.mark.parametrize(
    "v_0, v_f, v_max",
    [
        (0.0, 0.0, V_MAX),  # pure bang-bang, peak ~4.5 m/s
        (1.0, 0.5, V_MAX),  # nonzero boundary speeds
        (0.0, 0.0, 3.0),  # peak clipped: accelerate, cruise at V_max, brake
    ],
)
def test_straight_flat_path_matches_bang_bang_closed_form(v_0, v_f, v_max):
    a1, a2 = U1 / MASS, U2 / MASS  # m/s^2
    v_peak = np.sqrt(
        (LENGTH + v_0**2 / (2 * a1) + v_f**2 / (2 * a2)) / (1 / (2 * a1) + 1 / (2 * a2))
    )
    if v_peak <= v_max:
        expected = (v_peak - v_0) / a1 + (v_peak - v_f) / a2
    else:
        cruise = (
            LENGTH - (v_max**2 - v_0**2) / (2 * a1) - (v_max**2 - v_f**2) / (2 * a2)
        )
        expected = (v_max - v_0) / a1 + (v_max - v_f) / a2 + cruise / v_max
    dut = time_optimal_plan(
        make_profile("straight", v_0=v_0, v_f=v_f, v_skid=np.full(N_GRID, v_max))
    )
    # Exact on the grid; the only error is the one interval holding each switch,
    # where sigma's corner is replaced by a chord: a time error of order
    # (h / v_peak) (h (a1 + a2) / v_peak^2) ~ 4e-6 s, i.e. < 1e-6 relative.
    # 1e-5 is ten times that and a hundred times below a one-interval slip.
    assert dut.final_time == pytest.approx(expected, rel=1e-5)
    assert dut.s_n(dut.final_time) == pytest.approx(LENGTH)
    assert dut.v_n(dut.final_time) == pytest.approx(v_f, abs=1e-12)
    assert dut.v_n(0.0) == pytest.approx(v_0, abs=1e-12)


# ------------------------------------------------ the returned trajectory


@pytest.mark.parametrize("kind", ["arc", "s_curve_hill"])
def test_trajectory_is_the_constant_acceleration_quadratic(kind, rng):
    dut = PLANS[kind]
    t, s, v = dut.t_grid, dut.s_grid, dut.v_grid
    np.testing.assert_allclose(dut.s_n(t), s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dut.v_n(t), v, rtol=0, atol=1e-11)
    # Random interior times against s_i + v_i tau + acc tau^2 / 2.
    i = rng.integers(0, s.size - 1, 200)
    tau = rng.uniform(0.0, 1.0, 200) * np.diff(t)[i]
    acc = (v[i + 1] - v[i]) / np.diff(t)[i]
    np.testing.assert_allclose(
        dut.s_n(t[i] + tau), s[i] + v[i] * tau + acc * tau**2 / 2, rtol=0, atol=1e-11
    )
    np.testing.assert_allclose(
        dut.v_n(t[i] + tau), v[i] + acc * tau, rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(dut.vdot_n(t[i] + tau), acc, rtol=1e-8, atol=1e-9)
    # acc is also the sigma-chord slope (v_{i+1}^2 - v_i^2) / (2 h).
    np.testing.assert_allclose(acc, np.diff(v**2)[i] / (2 * np.diff(s)[i]), rtol=1e-9)
    # No cubic term left by the Hermite fit.
    third = dut.trajectory.derivative(3).vector_values(t[i] + tau)[0]
    assert np.max(np.abs(third)) < 1e-6 * np.max(np.abs(acc)) / np.min(np.diff(t))
    assert np.all(np.diff(t) > 0)


def _force_tolerance(kind, plan, s, v, vdot):
    """Pointwise allowance [N] for u recomputed from a plan; see its use."""
    h = np.max(np.diff(plan.s_grid))
    d = 1e-6  # m; central differences of smooth analytic coefficients
    dM, da, dgz = (
        np.subtract(*pair) / (2 * d)
        for pair in zip(coefficients(kind, s + d), coefficients(kind, s - d))
    )
    _, a, _ = coefficients(kind, s)
    return (
        h
        * (
            np.abs(dM) * np.abs(vdot)
            + np.abs(da) * v**2
            + 2.0 * np.abs(a) * np.abs(vdot)
            + np.abs(dgz)
        )
        + 1e-6
    )


@pytest.mark.parametrize("kind", ["straight", "arc", "s_curve", "s_curve_hill"])
def test_plan_respects_force_limits_and_band(kind):
    dut = PLANS[kind]
    profile = dut.profile
    # The frozen model: one constant force per interval, within the input set, and
    # bang-bang where the band does not bind.
    assert np.all(dut.interval_force <= U1 + 1e-6)
    assert np.all(dut.interval_force >= -U2 - 1e-6)
    assert np.sum(np.isclose(dut.interval_force, U1, rtol=0, atol=1e-6)) > 50
    assert np.sum(np.isclose(dut.interval_force, -U2, rtol=0, atol=1e-6)) > 50
    # The continuous dynamics recomputed from the Drake trajectory at dense times.
    t = np.linspace(0.0, dut.final_time, 20001)
    s, v, vdot = dut.s_n(t), dut.v_n(t), dut.vdot_n(t)
    M, a, gz = coefficients(kind, s)
    u = M * vdot + a * v**2 + gz
    # Tolerance: inside an interval the recomputed u differs from the frozen
    # constant force by how far M, a, gz have moved from their interval means and
    # by sigma being a chord rather than the exponential arc; to first order, at a
    # distance <= h/2 from the midpoint,
    # (h/2) (|M'| |vdot| + |a'| v^2 + 2 |a| |vdot| + |gz'|), taken pointwise. We
    # allow twice that (observed peaks reach 0.50 of the allowance, i.e. the
    # first-order term is the whole story), plus 1e-6 N of round-off.
    assert np.all(u <= U1 + _force_tolerance(kind, dut, s, v, vdot))
    assert np.all(u >= -U2 - _force_tolerance(kind, dut, s, v, vdot))
    # The band, in the same sigma-linear interpolation the plan uses: exact.
    assert np.all(dut.v_grid <= dut.band.v_max * (1 + 1e-12))
    s_dense = np.linspace(0.0, LENGTH, 5001)
    assert np.all(dut.v_of_s(s_dense) <= dut.band.v_max_at(s_dense) * (1 + 1e-12))
    assert np.all(dut.v_grid <= profile.v_skid * (1 + 1e-12))


def test_t_of_s_and_v_of_s_invert_the_trajectory():
    dut = PLANS["s_curve"]
    s = np.linspace(0.0, LENGTH, 777)
    t = dut.t_of_s(s)
    assert t[0] == 0.0 and t[-1] == pytest.approx(dut.final_time, rel=1e-12)
    np.testing.assert_allclose(dut.s_n(t), s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(dut.v_of_s(s), dut.v_n(t), rtol=0, atol=1e-8)
    assert isinstance(dut.t_of_s(3.0), float)
    with pytest.raises(ValueError, match="^s:"):
        dut.t_of_s(LENGTH + 1e-3)


def test_after_final_time_the_plan_rests_at_the_goal():
    dut = PLANS["arc"]
    T = dut.final_time
    later = np.array([T + 1e-9, T + 1.0, 100.0])
    np.testing.assert_array_equal(dut.s_n(later), LENGTH)
    np.testing.assert_array_equal(dut.v_n(later), 0.0)
    np.testing.assert_array_equal(dut.vdot_n(later), 0.0)
    with pytest.raises(ValueError, match="^t:"):
        dut.s_n(-0.1)


def test_held_trajectory_feeds_a_trajectory_source():
    dut = PLANS["arc"]
    T = dut.final_time
    held = dut.held_trajectory(T + 5.0)
    assert held.end_time() == pytest.approx(T + 5.0)
    source = TrajectorySource(held, output_derivative_order=2)
    context = source.CreateDefaultContext()
    for t in [0.3 * T, 0.8 * T]:
        context.SetTime(t)
        np.testing.assert_allclose(
            source.get_output_port().Eval(context),
            [dut.s_n(t), dut.v_n(t), dut.vdot_n(t)],
            rtol=1e-9,
            atol=1e-9,
        )
    for t in [T + 1e-6, T + 2.5, T + 5.0]:
        context.SetTime(t)
        np.testing.assert_allclose(
            source.get_output_port().Eval(context),
            [LENGTH, 0.0, 0.0],
            rtol=0,
            atol=1e-12,
        )
    with pytest.raises(ValueError, match="t_hold"):
        dut.held_trajectory(T)
    moving = time_optimal_plan(make_profile("straight", v_f=0.5))
    with pytest.raises(ValueError, match="v_f"):
        moving.held_trajectory(moving.final_time + 1.0)


# ------------------------------------------------------------- stretching


@pytest.mark.parametrize("kind", ["arc", "s_curve_hill"])
def test_stretched_plan_ends_at_requested_time_and_is_feasible(kind):
    optimal = PLANS[kind]
    T = 1.37 * optimal.final_time
    dut = time_optimal_plan(optimal.profile, final_time=T)
    assert isinstance(dut, NominalPlan)
    assert dut.final_time == pytest.approx(T, rel=1e-12)
    assert dut.time_optimal_time == optimal.final_time
    assert dut.s_n(T) == pytest.approx(LENGTH)
    k = optimal.final_time / T
    t = np.linspace(0.0, T, 501)
    np.testing.assert_allclose(dut.s_n(t), optimal.s_n(k * t), rtol=0, atol=1e-10)
    np.testing.assert_allclose(dut.v_n(t), k * optimal.v_n(k * t), rtol=0, atol=1e-10)
    # Feasible: recompute u from the stretched trajectory (same allowance as for
    # the optimal plan; it only shrinks with v and vdot).
    s, v, vdot = dut.s_n(t), dut.v_n(t), dut.vdot_n(t)
    M, a, gz = coefficients(kind, s)
    u = M * vdot + a * v**2 + gz
    assert np.all(u <= U1 + _force_tolerance(kind, dut, s, v, vdot))
    assert np.all(u >= -U2 - _force_tolerance(kind, dut, s, v, vdot))
    # In the frozen model the scaling is exact: u_T - gz = k^2 (u - gz) per interval.
    gz_bar = SigmaSteps(dut.profile).gz_bar
    np.testing.assert_allclose(
        dut.interval_force - gz_bar,
        k**2 * (optimal.interval_force - gz_bar),
        rtol=1e-12,
        atol=1e-9,
    )


def test_requested_time_below_optimum_states_both_times():
    optimal = PLANS["straight"]
    with pytest.raises(ValueError) as error:
        time_optimal_plan(optimal.profile, final_time=5.0)
    message = str(error.value)
    assert "5.000 s" in message
    assert f"{optimal.final_time:.3f} s" in message
    # Within display precision the two times still print differently.
    with pytest.raises(ValueError, match="below the time-optimal") as error:
        optimal.stretched(optimal.final_time - 1e-7)
    first, second = [w for w in str(error.value).split() if w[0].isdigit()]
    assert first != second


def test_stretching_fails_where_gravity_alone_exceeds_the_brake():
    # A 1 m stretch of downhill with m g z' = -88 N < -U2 = -60 N: the optimal plan
    # accelerates through it (u >= -U2 suffices), but a slow crossing would need
    # braking beyond U2: u_T = k^2 u + (1 - k^2) m g z' leaves the input set.
    s = np.linspace(0.0, LENGTH, N_GRID)
    bump = np.exp(-0.5 * ((s - 4.0) / 0.3) ** 2)
    gz = -MASS * G * 0.15 * bump
    profile = make_profile("straight", gz=gz)
    optimal = time_optimal_plan(profile)
    assert np.min(gz) < -U2
    assert np.all(optimal.interval_force >= -U2 - 1e-6)
    with pytest.raises(ValueError, match=r"infeasible.*s = 4\.\d+ m"):
        optimal.stretched(2.0 * optimal.final_time)
    # Where m g z' stays inside [-U2, U1] every stretch is feasible.
    for factor in (1.01, 2.0, 10.0):
        hill = PLANS["s_curve_hill"]
        stretched = hill.stretched(factor * hill.final_time)
        assert np.all(stretched.interval_force <= U1 + 1e-6)
        assert np.all(stretched.interval_force >= -U2 - 1e-6)


def test_stretching_needs_zero_boundary_speeds():
    optimal = time_optimal_plan(make_profile("straight", v_0=1.0))
    with pytest.raises(ValueError, match="boundary speeds"):
        optimal.stretched(optimal.final_time + 1.0)
    assert optimal.stretched(optimal.final_time) is optimal


# ------------------------------------------------------------------ errors


def test_infeasible_requests_raise_clear_errors():
    with pytest.raises(ValueError, match=r"^v_0: .* exceeds v_max\(0\)"):
        time_optimal_plan(make_profile("arc", v_0=7.0))
    # v_f = 2 m/s just after a skid dip to 0.3 m/s, 0.3 m before the end: full
    # thrust from 0.3 m/s reaches only sqrt(0.09 + 2 (U1/m) 0.3) ~ 1.2 m/s.
    s = np.linspace(0.0, LENGTH, N_GRID)
    v_skid = np.where(np.abs(s - (LENGTH - 0.3)) < 0.02, 0.3, V_MAX)
    with pytest.raises(ValueError, match="band is empty"):
        time_optimal_plan(make_profile("straight", v_f=2.0, v_skid=v_skid))
    # v_f = 2 m/s needs v_min(0) > 0 on a short path: starting at rest falls short.
    short = PathProfile(
        s=np.linspace(0.0, 0.5, 50),
        M=np.full(50, MASS),
        a=np.zeros(50),
        gravity_force=np.zeros(50),
        v_skid=np.full(50, V_MAX),
        U1=U1,
        U2=U2,
        v_0=0.0,
        v_f=2.0,
    )
    with pytest.raises(ValueError, match=r"^v_0: .* below v_min\(0\)"):
        time_optimal_plan(short)
    # A stretch where the skid bound is zero: the plan would stand still.
    v_skid = np.where(np.abs(s - 7.0) < 0.1, 0.0, V_MAX)
    with pytest.raises(ValueError, match="stalls"):
        time_optimal_plan(make_profile("straight", v_skid=v_skid))


# ------------------------------------------------------------ the benchmark


def test_benchmark_script_runs_and_reports_the_test_s_curve(tmp_path):
    import importlib.util
    import json
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "analysis" / "bench_planner.py"
    spec = importlib.util.spec_from_file_location("bench_planner", script)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    summary = bench.run(repeats=1, out_dir=tmp_path)
    assert json.loads((tmp_path / "bench_planner.json").read_text()) == summary
    # Its S-curve is this module's: the same minimum time to round-off.
    assert summary["ours_minimum_time_s"] == pytest.approx(
        PLANS["s_curve"].final_time, rel=1e-12
    )
    assert abs(summary["minimum_time_relative_difference"]) < 2e-3
    assert summary["ours_median_s"] > 0 and summary["toppra_median_s"] > 0
    with pytest.raises(ValueError, match="repeats"):
        bench.run(repeats=0, out_dir=tmp_path)
