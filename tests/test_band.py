"""Tests for pfs_drake.offline.band: exact sigma steps and the feasible velocity band.

The path profiles are built analytically here (no path module): a curvature
bump f(s) on a gentle hill, M = m + I f^2, a = I f f', m g z'(s), and the
point-mass skid bound min(V_max, sqrt(eta g / |f|)).
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from pfs_drake.offline.band import PathProfile, integrate_sigma, velocity_band

MASS, INERTIA, ETA, G = 60.0, 32.0, 0.12, 9.81  # kg, kg m^2, -, m/s^2
U1, U2, V_MAX, LENGTH = 140.0, 60.0, 8.0, 14.6  # N, N, m/s, m
KAPPA = 0.5  # peak curvature of the bump [1/m]: v_skid dips to ~1.53 m/s
GRADE = 0.05  # peak slope z' of the hill [-]: |m g z'| <= 29 N, inside [-U2, U1]


def curvature(s):
    """Smooth bump f = KAPPA sin^2(pi s / L) [1/m] and its derivative [1/m^2]."""
    w = np.pi / LENGTH
    return KAPPA * np.sin(w * s) ** 2, KAPPA * w * np.sin(2.0 * w * s)


def gravity_force(s):
    """m g z'(s) [N] of a hill that rises, then falls: z' = GRADE sin(2 pi s / L)."""
    return MASS * G * GRADE * np.sin(2.0 * np.pi * s / LENGTH)


def skid_bound(s):
    f, _ = curvature(s)
    with np.errstate(divide="ignore", over="ignore"):  # f = 0: no skid limit
        return np.minimum(V_MAX, np.sqrt(ETA * G / np.abs(f)))


def coefficients(s):
    """(M [kg], a [kg/m], m g z' [N]) of the continuous model at s [m]."""
    f, fp = curvature(s)
    return MASS + INERTIA * f**2, INERTIA * f * fp, gravity_force(s)


def bump_profile(n=1000, v_f=0.0, v_0=0.0) -> PathProfile:
    s = np.linspace(0.0, LENGTH, n)
    M, a, gz = coefficients(s)
    return PathProfile(
        s=s,
        M=M,
        a=a,
        gravity_force=gz,
        v_skid=skid_bound(s),
        U1=U1,
        U2=U2,
        v_0=v_0,
        v_f=v_f,
    )


def constant_profile(n, M, a, gz, v_skid=V_MAX, v_f=0.0, length=LENGTH) -> PathProfile:
    s = np.linspace(0.0, length, n)
    one = np.ones(n)
    return PathProfile(
        s=s,
        M=M * one,
        a=a * one,
        gravity_force=gz * one,
        v_skid=v_skid * one,
        U1=U1,
        U2=U2,
        v_f=v_f,
    )


# ---------------------------------------------------------------- validation


def _good_fields():
    s = np.linspace(0.0, 1.0, 5)
    return dict(
        s=s,
        M=np.full(5, 60.0),
        a=np.zeros(5),
        gravity_force=np.zeros(5),
        v_skid=np.full(5, 2.0),
        U1=U1,
        U2=U2,
        v_0=0.0,
        v_f=0.0,
    )


@pytest.mark.parametrize(
    "field, value, named",
    [
        ("s", [0.0, 0.5, 0.5, 0.7, 1.0], "s"),  # not strictly increasing
        ("s", [0.1, 0.3, 0.5, 0.7, 1.0], "s"),  # does not start at 0
        ("s", [0.0, 1.0], "M"),  # the first array that disagrees
        ("s", [0.0], "s"),  # a single point is no grid
        ("M", [60.0, 60.0, 0.0, 60.0, 60.0], "M"),  # non-positive mass
        ("M", [60.0] * 4, "M"),  # wrong length
        ("a", [0.0, np.nan, 0.0, 0.0, 0.0], "a"),  # not finite
        ("v_skid", [2.0, 2.0, -0.1, 2.0, 2.0], "v_skid"),
        ("gravity_force", np.zeros((5, 1)), "gravity_force"),  # not 1-D
        ("U1", 0.0, "U1"),
        ("U2", -60.0, "U2"),
        ("v_0", -1.0, "v_0"),
        ("v_f", 2.5, "v_f"),  # above v_skid at s_f
    ],
)
def test_profile_validation_names_the_field(field, value, named):
    fields = _good_fields()
    fields[field] = value
    with pytest.raises(ValueError, match=rf"^{named}:"):
        PathProfile(**fields)


def test_profile_copies_and_freezes_arrays():
    fields = _good_fields()
    dut = PathProfile(**fields)
    fields["M"][0] = -1.0
    assert dut.M[0] == 60.0
    with pytest.raises(ValueError):
        dut.M[0] = 1.0
    assert dut.s_f == 1.0 and dut.num_points == 5


# ------------------------------------------------------ exact sigma stepping


def _decay_factor(x):
    """(1 - exp(-x)) / x by its power series for |x| < 1, else directly.

    An evaluation independent of the module's expm1 path: 30 terms leave a
    remainder below 1/31! ~ 1e-34 for |x| < 1.
    """
    x = np.asarray(x, dtype=float)
    series = sum((-x) ** k / np.prod(np.arange(1.0, k + 2.0)) for k in range(30))
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = -np.expm1(-x) / x
    return np.where(np.abs(x) < 1.0, series, direct)


@pytest.mark.parametrize("a", [0.0, 1e-9, 1e-4, 0.5, -0.5])
@pytest.mark.parametrize("u", [U1, -U2])
def test_sigma_steps_are_exact_for_constant_coefficients(a, u):
    # With constant M, a, gz the frozen coefficients ARE the model, so composing
    # 200 steps must reproduce the one-shot closed form
    # sigma(d) = sigma0 exp(-B d) + A d (1 - exp(-B d)) / (B d) to round-off;
    # Euler would be off by O(h) (~1e-2 relative for a = 0.5). a = 1e-9 puts
    # B h ~ 5e-13 on the module's series branch, a = 1e-4 just above it.
    M, gz, sigma0 = 60.0, 25.0, 4.0
    dut = constant_profile(200, M=M, a=a, gz=gz)
    A, B = 2.0 * (u - gz) / M, 2.0 * a / M
    d = dut.s
    forward = sigma0 * np.exp(-B * d) + A * d * _decay_factor(B * d)
    d = LENGTH - dut.s  # backwards: the same ODE with s -> -s, i.e. A, B -> -A, -B
    backward = sigma0 * np.exp(B * d) - A * d * _decay_factor(-B * d)
    np.testing.assert_allclose(
        integrate_sigma(dut, u, sigma0, direction="forward"),
        forward,
        rtol=1e-11,
        atol=1e-11,
    )
    np.testing.assert_allclose(
        integrate_sigma(dut, u, sigma0, direction="backward"),
        backward,
        rtol=1e-11,
        atol=1e-11,
    )


def test_forward_and_backward_steps_are_inverse():
    dut = bump_profile(300)
    arc = integrate_sigma(dut, -U2, 30.0, direction="forward")
    back = integrate_sigma(dut, -U2, arc[-1], direction="backward")
    np.testing.assert_allclose(back, arc, rtol=1e-12, atol=1e-11)


def _continuous_arc(u, sigma_end, s_eval):
    """sigma(s) of the continuous model, integrated backwards from s_f (reference)."""

    def rhs(s, sigma):
        M, a, gz = coefficients(s)
        return 2.0 * (u - gz) / M - 2.0 * a / M * sigma

    sol = solve_ivp(
        rhs,
        [LENGTH, 0.0],
        [sigma_end],
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=True,
    )
    return sol.sol(s_eval)[0]


def test_sigma_arc_converges_at_second_order_to_the_continuous_model():
    # Frozen-at-midpoint coefficients make each step a midpoint rule: O(h^3) local,
    # O(h^2) global. Quadrupling N must cut the error by ~16; Euler (first order)
    # would give ~4, so a ratio above 10 separates the two with margin.
    errors = []
    for n in (251, 1001):
        dut = bump_profile(n)
        ours = integrate_sigma(dut, -U2, 1.0, direction="backward")
        reference = _continuous_arc(-U2, 1.0, dut.s)
        errors.append(np.max(np.abs(ours - reference) / reference))
    assert errors[0] / errors[1] > 10.0, errors
    # Relative level on the 1,000-point grid (~6e-7 observed): far below the
    # 0.2 % the planner is held to against toppra.
    assert errors[1] < 2e-6, errors


# ------------------------------------------------------------ band, closed form


@pytest.mark.parametrize("mode", ["controllable", "paper"])
def test_straight_flat_band_matches_closed_form(mode):
    # M = m, a = 0, no gravity: constant decelerations U2/m and U1/m.
    v_f = 1.5
    dut = velocity_band(
        constant_profile(500, M=MASS, a=0.0, gz=0.0, v_f=v_f), v_max_mode=mode
    )
    to_go = LENGTH - dut.s
    v_max = np.minimum(V_MAX, np.sqrt(v_f**2 + 2.0 * U2 / MASS * to_go))
    v_min = np.sqrt(np.maximum(v_f**2 - 2.0 * U1 / MASS * to_go, 0.0))
    # Exact integration with exact coefficients: only round-off remains.
    np.testing.assert_allclose(dut.v_max, v_max, rtol=1e-12)
    np.testing.assert_allclose(dut.v_min, v_min, rtol=1e-12, atol=1e-12)
    assert np.any(dut.v_min > 0.0) and np.any(dut.v_min == 0.0)
    assert dut.v_max_mode == mode


def test_v_min_rises_again_on_a_grade_too_steep_to_climb():
    # m g z' = 200 N > U1: v^2 must drop by 2 (gz - U1)/m per metre even at full
    # thrust, so v_min^2 = v_f^2 + 2 (gz - U1)/m (s_f - s) grows backwards.
    gz, v_f = 200.0, 0.5
    dut = velocity_band(
        constant_profile(200, M=MASS, a=0.0, gz=gz, v_skid=20.0, v_f=v_f, length=3.0)
    )
    expected = np.sqrt(v_f**2 + 2.0 * (gz - U1) / MASS * (3.0 - dut.s))
    np.testing.assert_allclose(dut.v_min, expected, rtol=1e-12)


def test_v_min_with_zero_final_speed_is_zero():
    dut = velocity_band(bump_profile(400, v_f=0.0))
    assert np.all(dut.v_min == 0.0)


# ------------------------------------------------- controllable vs paper


def test_controllable_v_max_restarts_at_the_cap_and_stays_below_the_paper_one():
    profile = bump_profile(1000, v_f=1.0)
    dut = velocity_band(profile, v_max_mode="controllable")
    paper = velocity_band(profile, v_max_mode="paper")
    assert np.all(dut.v_max <= profile.v_skid)
    assert np.all(paper.v_max <= profile.v_skid)
    assert np.all(dut.v_max <= paper.v_max + 1e-12)
    # Near s = 0 the paper's bound is the braking arc from s_f (~5.5 m/s), the
    # controllable one must already be slow enough to brake for the skid dip.
    assert not paper.cap_active[0] and paper.v_max[0] > 5.0
    assert dut.v_max[0] < paper.v_max[0] - 1.0  # ~3.8 against ~5.5 m/s
    # The cap binds at the bottom of the skid dip (a restart), and the braking
    # curve through it is what limits v_max upstream.
    dip = np.argmin(profile.v_skid)
    assert dut.cap_active[dip]
    assert not np.all(dut.cap_active[:dip])
    np.testing.assert_allclose(dut.v_max[-1], 1.0)


def test_band_rejects_an_unknown_mode():
    with pytest.raises(ValueError, match="v_max_mode"):
        velocity_band(bump_profile(50), v_max_mode="optimistic")


def test_band_interpolation_is_linear_in_sigma_and_checks_range():
    dut = velocity_band(bump_profile(200, v_f=1.0))
    mid = 0.5 * (dut.s[10] + dut.s[11])
    assert dut.v_max_at(mid) == pytest.approx(
        np.sqrt(0.5 * (dut.v_max[10] ** 2 + dut.v_max[11] ** 2)), rel=1e-14
    )
    with pytest.raises(ValueError, match="^s:"):
        dut.v_min_at(LENGTH + 0.1)


# --------------------------------------------- property: braking from the band


def test_scalar_lookup_equals_the_array_lookups_to_the_bit():
    # `at` is the per-tick path of the controllers; the oracle is np.interp
    # (v_min_at / v_max_at) on the same point: equal floats, not close ones,
    # so switching a caller between the two cannot change a log.
    dut = velocity_band(bump_profile(200, v_f=1.0))
    rng = np.random.default_rng(7)
    points = np.concatenate(
        [rng.uniform(0.0, LENGTH, 300), dut.s, [0.0, LENGTH, np.nextafter(LENGTH, 0)]]
    )
    for s in points:
        v_min, v_max = dut.at(s)
        assert v_min == float(dut.v_min_at(s)) and v_max == float(dut.v_max_at(s)), s
    for bad in (-1e-9, LENGTH + 1e-9, np.nan):
        with pytest.raises(ValueError, match="^s:"):
            dut.at(bad)


def _brake(s0, v0):
    """Continuous braking at -U2 from (s0, v0) until rest or s_f (reference)."""

    def rhs(t, x):
        M, a, gz = coefficients(x[0])
        return [x[1], (-U2 - a * x[1] ** 2 - gz) / M]

    def stopped(t, x):
        return x[1]

    stopped.terminal, stopped.direction = True, -1

    def arrived(t, x):
        return x[0] - LENGTH

    arrived.terminal = True
    sol = solve_ivp(
        rhs,
        [0.0, 100.0],
        [s0, v0],
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        events=[stopped, arrived],
        dense_output=True,
    )
    assert sol.status == 1, sol.message
    # Resample on a dense s grid: the time steps are far coarser than the dip.
    s_dense = np.linspace(s0, min(sol.y[0, -1], LENGTH), 1500)
    t_dense = np.interp(s_dense, sol.y[0], sol.t)
    return s_dense, sol.sol(t_dense)[1]


# The band is exact for the midpoint-frozen model; against the continuous model
# it is off by the second-order discretisation error (see the convergence test),
# plus v_skid's dip between grid points (h^2/8 max|v_skid''| ~ 2e-6 m/s). At
# h = 1.46 cm the worst overshoot observed over many starts is ~1e-5 m/s
# (~2e-4 m/s at N = 250, i.e. h^2 scaling). 5e-5 m/s leaves a factor 5 and is
# 50,000 times below the paper-mode overshoot the next test finds.
BRAKE_TOL = 5e-5  # m/s
BANDS = {v_f: velocity_band(bump_profile(1000, v_f=v_f)) for v_f in (0.0, 1.0)}


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    s_fraction=st.floats(0.0, 0.995),
    v_fraction=st.floats(0.05, 1.0),
    v_f=st.sampled_from([0.0, 1.0]),
)
def test_braking_from_inside_the_band_never_skids(s_fraction, v_fraction, v_f):
    dut = BANDS[v_f]
    s0 = s_fraction * LENGTH
    v0 = v_fraction * float(dut.v_max_at(s0))
    s, v = _brake(s0, v0)
    assert np.max(v - skid_bound(s)) <= BRAKE_TOL, (s0, v0)
    assert np.max(v - dut.v_max_at(s)) <= BRAKE_TOL, (s0, v0)
    if s[-1] >= LENGTH:
        assert v[-1] <= v_f + BRAKE_TOL


def test_braking_from_the_paper_v_max_skids():
    # The same check on the paper's pointwise-capped arc must fail, by far more
    # than BRAKE_TOL: otherwise the property test above could not fail either.
    profile = bump_profile(1000)
    paper = velocity_band(profile, v_max_mode="paper")
    s, v = _brake(0.0, float(paper.v_max[0]))
    assert np.max(v - skid_bound(s)) > 1.0  # m/s
