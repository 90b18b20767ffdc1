"""Tests of pfs_drake.control.laws: the partials the checks use, broadcasting,
and AutoDiffXd inputs.

Oracles: central finite differences of V(s, v, t) with M(s), the nominal and
the distances moving as the partials assume (affine in s and t), and the scalar
evaluation (for the broadcast one).
"""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from pfs_drake.control import laws

GAINS = laws.PfsGains(K_p=80.0, K_v=20.0, c=0.5, k_G=50.0, D=1.5, d_0=0.1)
S_F = 14.6


def _tracking_V(s, v, t, p):
    # M(s) = M0 + M_s (s - s0); the nominal moves with v_n, vdot_n.
    M = p["M"] + p["M_s"] * (s - p["s"])
    s_n = p["s_n"] + p["v_n"] * t + 0.5 * p["vdot_n"] * t * t
    v_n = p["v_n"] + p["vdot_n"] * t
    return laws.tracking_law(M, 0.0, 0.0, s, v, s_n, v_n, p["vdot_n"], GAINS).V


def _alarming_V(s, v, t, p):
    M = p["M"] + p["M_s"] * (s - p["s"])
    d = p["d"] + p["dd_ds"] * (s - p["s"]) + p["dd_dt"] * t
    return laws.alarming_law(M, 0.0, 0.0, s, v, S_F, d, p["dd_ds"], p["dd_dt"], GAINS).V


@pytest.mark.parametrize("mode", [laws.TRACKING, laws.ALARMING])
def test_partials_match_finite_differences(rng, mode):
    for _ in range(25):
        p = dict(
            M=rng.uniform(60.0, 62.0),
            M_s=rng.uniform(-1.0, 1.0),
            s=rng.uniform(0.5, 14.0),
            v=rng.uniform(-0.5, 3.0),
            s_n=rng.uniform(0.5, 14.0),
            v_n=rng.uniform(0.0, 2.0),
            vdot_n=rng.uniform(-2.0, 2.0),
            # Two obstacles, away from the kinks of G at d = 0 and d = D.
            d=rng.uniform(0.2, 1.3, 2),
            dd_ds=rng.uniform(-1.1, 1.1, 2),
            dd_dt=rng.uniform(-0.5, 0.5, 2),
        )
        if mode == laws.TRACKING:
            V = _tracking_V
            law = laws.tracking_law(
                p["M"], 0.3, 0.0, p["s"], p["v"], p["s_n"], p["v_n"], p["vdot_n"],
                GAINS, M_s=p["M_s"],
            )  # fmt: skip
        else:
            V = _alarming_V
            law = laws.alarming_law(
                p["M"], 0.3, 0.0, p["s"], p["v"], S_F, p["d"], p["dd_ds"],
                p["dd_dt"], GAINS, M_s=p["M_s"],
            )  # fmt: skip
        h = 1e-6
        s, v = p["s"], p["v"]
        fd = [
            (V(s + h, v, 0.0, p) - V(s - h, v, 0.0, p)) / (2 * h),
            (V(s, v + h, 0.0, p) - V(s, v - h, 0.0, p)) / (2 * h),
            (V(s, v, h, p) - V(s, v, -h, p)) / (2 * h),
        ]
        # V ~ 1e3 J: rounding 1e-13 J / 1e-6 m = 1e-7 plus O(h^2) truncation.
        for got, want in zip((law.V_s, law.V_v, law.V_t), fd):
            assert float(got) == pytest.approx(want, rel=1e-6, abs=1e-5)
        assert float(law.V) == pytest.approx(V(s, v, 0.0, p), rel=1e-14)


def test_alarming_law_broadcasts_over_a_grid(rng):
    # A (4, 5) grid of states, 3 obstacles on the last axis: every entry equals
    # the scalar call.
    s = rng.uniform(0.0, 14.0, (4, 5))
    v = rng.uniform(0.0, 3.0, (4, 5))
    M = rng.uniform(60.0, 61.0, (4, 5))
    d = rng.uniform(-0.1, 2.0, (4, 5, 3))
    dds = rng.uniform(-1.0, 1.0, (4, 5, 3))
    ddt = rng.uniform(-0.3, 0.3, (4, 5, 3))
    grid = laws.alarming_law(M, 0.2, 1.0, s, v, S_F, d, dds, ddt, GAINS, M_s=0.4)
    for i in range(4):
        for j in range(5):
            one = laws.alarming_law(
                M[i, j], 0.2, 1.0, s[i, j], v[i, j], S_F,
                list(d[i, j]), list(dds[i, j]), list(ddt[i, j]), GAINS, M_s=0.4,
            )  # fmt: skip
            for a, b in zip(grid, one):
                assert a[i, j] == pytest.approx(float(b), rel=1e-14, abs=1e-12)


def test_autodiff_V_carries_the_distance_derivatives():
    # V_alarm on AutoDiffXd (s, v, d): the gradient is (V_s, V_v) with d moving
    # as d(s) (dd/ds = 0.7), against the float partials.
    s, v, M, d0, dds = 5.0, 1.2, 60.5, 0.4, 0.7
    S, Vel = AutoDiffXd(s, [1.0, 0.0]), AutoDiffXd(v, [0.0, 1.0])
    d = np.array([AutoDiffXd(d0, [dds, 0.0])], dtype=object)
    ad = laws.alarming_law(M, 0.0, 0.0, S, Vel, S_F, d, [dds], [0.0], GAINS).V
    law = laws.alarming_law(M, 0.0, 0.0, s, v, S_F, [d0], [dds], [0.0], GAINS, M_s=0.0)
    assert ad.value() == pytest.approx(float(law.V), rel=1e-15)
    np.testing.assert_allclose(
        ad.derivatives(), [float(law.V_s), float(law.V_v)], rtol=1e-13
    )
    # Beyond D the potential is 0 with zero derivatives; below 0 it is G(0).
    far = laws.potential(AutoDiffXd(2.0, [1.0]), GAINS)
    assert far.value() == 0.0 and far.derivatives()[0] == 0.0
    inside = laws.potential(AutoDiffXd(-0.1, [1.0]), GAINS)
    assert inside.value() == pytest.approx(float(laws.potential(0.0, GAINS)))


def test_alarming_potential_is_the_law_at_rest(rng):
    # (73): P_s = -u at v = 0 on flat ground; P_s is dP/ds.
    for _ in range(10):
        s = rng.uniform(0.0, S_F)
        d, dds = rng.uniform(0.1, 1.4, 2), rng.uniform(-1.0, 1.0, 2)
        P, P_s = laws.alarming_potential(s, S_F, d, dds, GAINS)
        u = laws.alarming_law(61.0, 0.3, 0.0, s, 0.0, S_F, d, dds, [0, 0], GAINS).u
        assert P_s == pytest.approx(-u, rel=1e-14, abs=1e-12)
        h = 1e-6
        Pp, _ = laws.alarming_potential(s + h, S_F, d + dds * h, dds, GAINS)
        Pm, _ = laws.alarming_potential(s - h, S_F, d - dds * h, dds, GAINS)
        assert (Pp - Pm) / (2 * h) == pytest.approx(P_s, rel=1e-6, abs=1e-5)
