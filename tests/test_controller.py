import numpy as np
import pytest
from conftest import make_robot
from scipy.integrate import quad

from pfs_drake.control.controller import ControllerState, PfsController
from pfs_drake.control.laws import (
    ALARMING,
    TRACKING,
    PfsGains,
    alarming_law,
    c_upper_bound,
    potential,
    potential_gradient,
)
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.path import Path

PATH = Path([[0, 0], [3, 2], [6, -1], [9, 0]])
ROBOT = make_robot()


def _tick(dut, state, nominal, obstacles):
    context = dut.CreateDefaultContext()
    dut.GetInputPort("state").FixValue(context, state)
    dut.GetInputPort("nominal").FixValue(context, nominal)
    dut.GetInputPort("obstacles").FixValue(context, obstacles)
    dut.CalcForcedDiscreteVariableUpdate(context, context.get_mutable_discrete_state())
    return dut.held_state(context), context


def _no_alarm(n):
    return np.tile([0.0, 1.0, 1.0, 2.0, 0.5, 0.1], n)


def test_tracking_law_and_vdot():
    gains = PfsGains(K_p=12.0, K_v=25.0)
    dut = PfsController(PATH, ROBOT, gains, num_obstacles=2)
    s, v, s_n, v_n, vdot_n = 3.0, 1.2, 3.4, 1.0, 0.3
    x, context = _tick(dut, [s, v], [s_n, v_n, vdot_n], _no_alarm(2))
    M, a, _ = (float(q) for q in path_coefficients(PATH, ROBOT, s))
    expected = -12.0 * (s - s_n) - 25.0 * (v - v_n) + a * v * v_n + M * vdot_n  # (57)
    assert x.mode == TRACKING
    assert x.u_cmd == pytest.approx(expected, rel=1e-12)
    assert x.Vdot == pytest.approx(-25.0 * (v - v_n) ** 2, rel=1e-12)  # (58)
    assert x.V == pytest.approx(0.5 * M * (v - v_n) ** 2 + 6.0 * (s - s_n) ** 2)
    np.testing.assert_allclose(dut.GetOutputPort("u_cmd").Eval(context), [x.u_cmd])
    np.testing.assert_allclose(
        dut.GetOutputPort("lyapunov").Eval(context), [x.V, x.Vdot]
    )


def test_tracking_vdot_matches_time_derivative():
    # (58) against d/dt V along the closed loop by finite differences in time:
    # V(t) = 1/2 M(s)(v - v_n(t))^2 + 1/2 K_p (s - s_n(t))^2 with the law (57).
    gains = PfsGains()
    s, v, t = 4.0, 1.3, 0.0

    def s_n(t):
        return 4.2 + 1.1 * t + 0.15 * t**2

    def v_n(t):
        return 1.1 + 0.3 * t

    dut = PfsController(PATH, ROBOT, gains, num_obstacles=0)

    def V_and_rates(s, v, t):
        x = dut.compute(t, [s, v], [s_n(t), v_n(t), 0.3], [])
        M, a, gz = (float(q) for q in path_coefficients(PATH, ROBOT, s))
        return x, (x.u_cmd - a * v**2 - gz) / M

    x0, vdot = V_and_rates(s, v, t)
    h = 1e-6
    xp, _ = V_and_rates(s + h * v, v + h * vdot, t + h)
    xm, _ = V_and_rates(s - h * v, v - h * vdot, t - h)
    assert (xp.V - xm.V) / (2 * h) == pytest.approx(x0.Vdot, rel=1e-6)


def test_alarming_law_and_vdot_against_time_derivative():
    gains = PfsGains(K_p=10.0, K_v=20.0, c=0.4, k_G=80.0, D=1.5, d_0=0.1)
    s, v = 5.0, 1.1
    d0, dds, ddt = 0.6, -0.8, -0.3  # distance model d(s, t) = d0 + dds (s - s0) + ddt t
    M, a, gz = (float(q) for q in path_coefficients(PATH, ROBOT, s))
    u, V, Vdot, *_ = alarming_law(
        M, a, gz, s, v, PATH.length, [d0], [dds], [ddt], gains
    )
    Gp = float(potential_gradient(d0, gains))
    assert u == pytest.approx(
        -a * v**2 - 10.0 * (s - PATH.length) - 40.0 * v - Gp * dds
    )  # (65)

    def V_of(s_, v_, t_):
        M_, _, _ = (float(q) for q in path_coefficients(PATH, ROBOT, s_))
        ds = s_ - PATH.length
        return (
            0.5 * M_ * v_**2
            + 0.5 * (10.0 + 0.4 * 20.0) * ds**2
            + 0.2 * M_ * ds * v_
            + float(potential(d0 + dds * (s_ - s) + ddt * t_, gains))
        )

    vdot = (u - a * v**2 - gz) / M
    h = 1e-6
    fd = (V_of(s + h * v, v + h * vdot, h) - V_of(s - h * v, v - h * vdot, -h)) / (
        2 * h
    )
    assert fd == pytest.approx(Vdot, rel=1e-6)  # (66)
    assert V == pytest.approx(V_of(s, v, 0.0))


def test_mode_switch_and_nominal_baseline():
    obstacles = _no_alarm(2)
    obstacles[6:12] = [1.0, 2.0, 2.5, 0.4, -0.9, -0.2]  # obstacle 1 alarms
    x, _ = _tick(
        PfsController(PATH, ROBOT, PfsGains(), 2),
        [2.0, 1.0],
        [2.0, 1.0, 0.0],
        obstacles,
    )
    assert x.mode == ALARMING
    x, _ = _tick(
        PfsController(PATH, ROBOT, PfsGains(mode="nominal"), 2),
        [2.0, 1.0],
        [2.0, 1.0, 0.0],
        obstacles,
    )
    assert x.mode == TRACKING


def test_two_alarming_obstacles_add():
    gains = PfsGains()
    M, a, gz = (float(q) for q in path_coefficients(PATH, ROBOT, 2.0))
    u2, V2, *_ = alarming_law(
        M, a, gz, 2.0, 1.0, PATH.length, [0.3, 0.7], [-1.0, 0.5], [0, 0], gains
    )
    u_a, V_a, *_ = alarming_law(
        M, a, gz, 2.0, 1.0, PATH.length, [0.3], [-1.0], [0], gains
    )
    u_b, V_b, *_ = alarming_law(
        M, a, gz, 2.0, 1.0, PATH.length, [0.7], [0.5], [0], gains
    )
    u_0, V_0, *_ = alarming_law(
        M, a, gz, 2.0, 1.0, PATH.length, [5.0], [0.0], [0], gains
    )
    assert u2 - u_0 == pytest.approx((u_a - u_0) + (u_b - u_0))
    assert V2 - V_0 == pytest.approx((V_a - V_0) + (V_b - V_0))


def test_potential_properties():
    gains = PfsGains(k_G=7.0, D=1.2, d_0=0.2)
    d = np.linspace(0.0, 2.0, 401)
    G = potential(d, gains)
    assert np.all(G >= 0) and np.all(np.diff(G) <= 1e-15)
    assert potential(1.2, gains) == pytest.approx(0.0, abs=1e-14)
    assert potential_gradient(0.0, gains) == pytest.approx(-7.0 * 1.2 / 0.2)
    # G' is the derivative of G (quadrature of G' from d to D gives -G(d)).
    for x in (0.0, 0.3, 1.0):
        integral, _ = quad(lambda r: float(potential_gradient(r, gains)), x, 1.2)
        assert -integral == pytest.approx(float(potential(x, gains)), rel=1e-9)


def test_c_bound_rejected_with_message():
    M_bar = float(
        path_coefficients(PATH, ROBOT, np.linspace(0, PATH.length, 2001))[0].max()
    )
    bound = c_upper_bound(10.0, 20.0, M_bar)
    with pytest.raises(
        ValueError,
        match=r"violates the positive-definiteness bound \(61\).*" + f"{bound:.6g}",
    ):
        PfsController(PATH, ROBOT, PfsGains(K_p=10.0, K_v=20.0, c=bound * 1.01), 1)
    # Just below the bound, V_alarm's quadratic part is positive definite at M_bar.
    c = bound * 0.999
    Q = np.array([[10.0 + c * 20.0, 0.5 * c * M_bar], [0.5 * c * M_bar, M_bar]])
    assert np.linalg.eigvalsh(Q).min() > 0
    Q_bad = np.array(
        [
            [10.0 + bound * 1.01 * 20.0, 0.5 * bound * 1.01 * M_bar],
            [0.5 * bound * 1.01 * M_bar, M_bar],
        ]
    )
    assert np.linalg.eigvalsh(Q_bad).min() < 0


@pytest.mark.parametrize(
    "field, value",
    [
        ("K_p", 0.0),
        ("K_v", -1.0),
        ("k_G", np.nan),
        ("D", 0.0),
        ("d_0", -0.1),
        ("mode", "fast"),
    ],
)
def test_bad_gains(field, value):
    with pytest.raises(ValueError, match=f"controller.{field}"):
        PfsGains(**{field: value})


def test_retime_resumes_plan_from_current_position(case_study):
    _, offline = case_study
    plan = offline.nominal
    gains = PfsGains(K_p=80.0, resume="retime")
    dut = PfsController(offline.path, offline.robot, gains, 1, plan=plan)
    alarming = ControllerState([0, ALARMING, 0, 0, 0, 0, 4.9, 0.0, 0, 0, 0])
    t, s, v = 5.0, 8.5, 2.0  # ahead of the plan: t_nom(8.5 m) > 5 s
    x = dut.compute(
        t,
        [s, v],
        [plan.s_n(t), plan.v_n(t), plan.vdot_n(t)],
        _no_alarm(1),
        previous=alarming,
    )
    tau = t - plan.t_of_s(s)
    # Ahead of the plan: the plan is advanced, tau = t - t_nom(s) < 0.
    assert x.mode == TRACKING and x.tau == pytest.approx(tau) and tau < 0
    # The tracked reference is the plan at t - tau, i.e. at the robot's position.
    M, a, gz = (float(q) for q in path_coefficients(offline.path, offline.robot, s))
    v_ref, vdot_ref = plan.v_n(t - tau), plan.vdot_n(t - tau)
    expected = (
        -80.0 * (s - plan.s_n(t - tau))
        - 20.0 * (v - v_ref)
        + a * v * v_ref
        + M * vdot_ref
    )
    assert x.u_cmd == pytest.approx(expected, rel=1e-9)
    # The paper's reading keeps tracking s_n(t) and brakes back to it.
    paper = PfsController(offline.path, offline.robot, PfsGains(K_p=80.0), 1)
    y = paper.compute(
        t,
        [s, v],
        [plan.s_n(t), plan.v_n(t), plan.vdot_n(t)],
        _no_alarm(1),
        previous=alarming,
    )
    assert y.tau == 0.0 and y.u_cmd < x.u_cmd
    with pytest.raises(ValueError, match="needs the nominal plan"):
        PfsController(offline.path, offline.robot, gains, 1)


def test_tick_is_the_law_on_numpy_scalars_bit_for_bit():
    # `compute` feeds the law Python floats of the nominal (faster); the
    # oracle is the law on the numpy scalars the input port holds, as the
    # controller did before: IEEE arithmetic either way, so the same floats
    # (the reference logs depend on it), including the held rows of a tick.
    from pfs_drake.control import laws

    gains = PfsGains(K_p=12.0, K_v=25.0)
    dut = PfsController(PATH, ROBOT, gains, num_obstacles=1)
    rng = np.random.default_rng(2)
    for _ in range(200):
        s, v = rng.uniform(0.0, PATH.length), rng.uniform(0.0, 2.0)
        nominal = np.array([s + rng.normal(), v + rng.normal(), rng.normal()])
        row = _no_alarm(1)
        x, context = _tick(dut, [s, v], nominal, row)
        M, a, gz = (float(q) for q in path_coefficients(PATH, ROBOT, s))
        law = laws.tracking_law(M, a, gz, s, v, *nominal, gains)  # np.float64s
        assert [x.u_cmd, x.V, x.Vdot] == [law.u, law.V, law.Vdot]
        assert [x.s_n, x.v_n, x.vdot_n] == nominal.tolist()
        held = context.get_discrete_state(0).get_value()
        np.testing.assert_array_equal(held[len(ControllerState.get_fields()) :], row)
        # u_cmd and sampled_state are state output ports of their own groups
        # (copies written by the tick): the held values.
        assert dut.GetOutputPort("u_cmd").Eval(context).tolist() == [x.u_cmd]
        sampled = dut.GetOutputPort("sampled_state").Eval(context).tolist()
        assert sampled == [x.s, x.v, x.t]
