"""Tests of the wheel-force allocation (spec 3.6, (81)-(82)).

Oracles: closed forms on straight paths (equal split, load transfer, slope),
the path dynamics (21) for the acceleration the program finds, the skid
program (16) for the zero-margin speed, the other formulation for the
closest wheel and for optimality in each other's measure, and the contact
speeds of a circle for the generalized-force coefficients of (23').
"""

import numpy as np
import pytest
from conftest import circle_path, make_robot
from pydrake.systems.analysis import Simulator
from scipy.optimize import brentq

from pfs_drake.control.allocation import (
    AllocationError,
    AllocationProgram,
    WheelAllocation,
    allocation_state_fields,
)
from pfs_drake.model.dynamics import path_acceleration, path_coefficients
from pfs_drake.model.path import Path, PlaneTerrain
from pfs_drake.offline.skid import SkidBoundProgram

G = 9.81
STRAIGHT = Path([[0, 0], [10, 0]])
CURVE = Path([[0, 0], [3, 2], [6, -1], [9, 0]])
# Wheel order of make_robot: front-left, front-right, rear-left, rear-right,
# at x = +-0.2 m, y = +-0.12 m.
FRONT, REAR = [0, 1], [2, 3]
FORMULATIONS = [("socp", None), ("nlp", "snopt"), ("nlp", "ipopt")]

# Tolerances. Clarabel and SNOPT/IPOPT converge to ~1e-8 relative; the
# least-effort tie-break pins the point on an optimal face to ~4e-6 N
# (module TIE_BREAK notes), so per-wheel forces are checked to 1e-4 N.
FORCE_ATOL = 1e-4  # N
# The tie-break's bias on the optimum (measured ~6e-4 N and ~2e-8 N^2; the
# NLP bound also covers SNOPT's ~1e-6 relative optimality tolerance on w ~
# 300 N^2), checked in test_tie_break_bias_is_small.
BIAS = {"socp": 2e-3, "nlp": 1e-2}  # N, N^2


def _curve_states(robot, count=None):
    """(s, v, u) on CURVE: speeds below v_skid, accelerating and braking."""
    skid = SkidBoundProgram(CURVE, robot)
    states = []
    for s in (1.0, 2.5, 4.0, 5.5, 7.0):
        v_skid, _ = skid.solve(s)
        states += [
            (s, 0.5 * v_skid, 10.0),
            (s, 0.8 * v_skid, -20.0),
            (s, 0.6 * v_skid, 30.0),
        ]
    return states[:count]


@pytest.mark.parametrize("formulation, solver", FORMULATIONS)
def test_straight_flat_equal_split(formulation, solver):
    # l = 0, symmetric robot, straight flat path: by symmetry each driven
    # wheel carries u / 4 along t, no side force, F_i = m g / 4, and every
    # margin is the same closed form.
    robot = make_robot()
    dut = AllocationProgram(STRAIGHT, robot, formulation, solver)
    u, m, eta = 40.0, robot.mass, robot.friction
    r = dut.solve(5.0, 1.2, u)
    assert r.feasible and r.status == "kSolutionFound"
    np.testing.assert_allclose(r.u_wheel, u / 4, atol=FORCE_ATOL)
    np.testing.assert_allclose(r.F, m * G / 4, atol=FORCE_ATOL)
    np.testing.assert_allclose(r.f[:, 1], 0.0, atol=FORCE_ATOL)
    np.testing.assert_allclose(r.margin_force, eta * m * G / 4 - u / 4, atol=FORCE_ATOL)
    np.testing.assert_allclose(
        r.margin_squared,
        (eta * m * G / 4) ** 2 - (u / 4) ** 2,
        atol=FORCE_ATOL * 2 * eta * m * G / 4,
    )
    assert r.sdd == pytest.approx(u / m, rel=1e-7)
    np.testing.assert_allclose(r.gen_coeff, 1.0, rtol=1e-9)
    assert not r.skids


@pytest.mark.parametrize("formulation, solver", FORMULATIONS)
@pytest.mark.parametrize("u", [60.0, -40.0])
def test_load_transfer_with_cog_height(formulation, solver, u):
    # Pitch balance about G (no rotation on a straight path): the friction
    # forces act at the contact plane, l below G, and sum to m vdot along t;
    # the moment about the lateral axis is -l m vdot - sum_i x_i F_i = 0. With
    # the front axle at x = +a, the rear at -b (a = b = 0.2 m, wheelbase
    # L = a + b) and F_f + F_r = m g:
    #     F_r = (a m g + l m vdot) / L,   F_f = (b m g - l m vdot) / L,
    # i.e. accelerating moves Delta F = m vdot l / L from the front axle to
    # the rear one (braking the other way).
    l, a, b = 0.3, 0.2, 0.2
    robot = make_robot(cog_height=l)
    m, eta = robot.mass, robot.friction
    dut = AllocationProgram(STRAIGHT, robot, formulation, solver)
    r = dut.solve(5.0, 1.0, u)
    vdot = u / m
    F_rear = (a * m * G + l * m * vdot) / (a + b)
    F_front = (b * m * G - l * m * vdot) / (a + b)
    assert r.F[REAR].sum() - r.F[FRONT].sum() == pytest.approx(
        2 * m * vdot * l / (a + b), abs=FORCE_ATOL
    )
    np.testing.assert_allclose(
        [r.F[FRONT].sum(), r.F[REAR].sum()], [F_front, F_rear], atol=FORCE_ATOL
    )
    # With all margins equalised and no side force the split follows in
    # closed form: SOCP |u_i| = eta F_i - t with t = (eta m g - |u|) / 4; NLP
    # |u_i| = sqrt(eta^2 F_i^2 - w) with w the root of sum_i |u_i| = |u|.
    Fw = np.array([F_front, F_front, F_rear, F_rear]) / 2
    if formulation == "socp":
        t = (eta * m * G - abs(u)) / 4
        expected = eta * Fw - t
    else:
        w = brentq(
            lambda w: np.sum(np.sqrt(eta**2 * Fw**2 - w)) - abs(u),
            -1e4,
            (eta * Fw.min()) ** 2,
        )
        expected = np.sqrt(eta**2 * Fw**2 - w)
    np.testing.assert_allclose(r.u_wheel, np.sign(u) * expected, atol=FORCE_ATOL)
    # The loaded axle takes the larger share of u.
    loaded, unloaded = (REAR, FRONT) if u > 0 else (FRONT, REAR)
    assert np.all(np.abs(r.u_wheel[loaded]) > np.abs(r.u_wheel[unloaded]).max() + 1.0)


def test_slope_closed_form():
    # Straight up an inclined plane (slope 0.05, Omega = 0): the normal load
    # is m g cos(alpha), the program's acceleration is (u - m g z') / m, and the
    # SOCP margin (eta m g cos(alpha) - u) / 4.
    slope = 0.05
    path = Path([[0, 0], [10, 0]], terrain=PlaneTerrain(slope_x=slope))
    robot = make_robot()
    alpha = np.arctan(slope)
    r = AllocationProgram(path, robot, "socp").solve(5.0, 1.0, 40.0)
    m, eta = robot.mass, robot.friction
    assert r.sdd == pytest.approx((40.0 - m * G * np.sin(alpha)) / m, rel=1e-6)
    assert r.sdd == pytest.approx(
        float(path_acceleration(path, robot, 5.0, 1.0, 40.0)), rel=1e-6
    )
    np.testing.assert_allclose(r.F, m * G * np.cos(alpha) / 4, atol=FORCE_ATOL)
    assert r.objective == pytest.approx(
        (eta * m * G * np.cos(alpha) - 40.0) / 4, abs=FORCE_ATOL
    )


@pytest.mark.parametrize("formulation, solver", [("socp", None), ("nlp", "snopt")])
def test_acceleration_is_the_path_dynamics(formulation, solver):
    # With sdd free, (23') fixes it through the Newton-Euler model; on flat
    # ground that must be (21)'s vdot = (u - a v^2 - m g z') / M (module notes).
    # Given that vdot, (23') is redundant: same optimum. A vdot inconsistent
    # with u is infeasible, and says so.
    robot = make_robot(cog_height=0.2)
    dut = AllocationProgram(CURVE, robot, formulation, solver)
    for s, v, u in _curve_states(robot)[::3]:
        free = dut.solve(s, v, u)
        vdot = float(path_acceleration(CURVE, robot, s, v, u))
        assert free.sdd == pytest.approx(vdot, rel=1e-7, abs=1e-9)
        assert free.vdot_path == pytest.approx(vdot, rel=1e-12)
        given = dut.solve(s, v, u, vdot=vdot)
        assert given.feasible
        assert given.objective == pytest.approx(
            free.objective, abs=1e-6 * max(1.0, abs(free.objective))
        )
    bad = dut.solve(4.0, 0.5, 10.0, vdot=1.0)
    assert not bad.feasible
    assert (
        "given vdot = 1 m/s^2" in bad.reason and "kInfeasibleConstraints" in bad.reason
    )


@pytest.mark.parametrize("cog_height", [0.0, 0.2])
def test_formulations_agree_on_closest_wheel(cog_height):
    # Closest wheel = largest friction utilisation |f_i| / (eta F_i). With
    # l = 0 the problem is symmetric under the half-turn about G (wheel 0 <->
    # 3, 1 <-> 2), so utilisations tie in pairs: compare the sets of wheels
    # within 1e-6 of the largest utilisation.
    robot = make_robot(cog_height=cog_height)
    socp = AllocationProgram(CURVE, robot, "socp")
    nlp = AllocationProgram(CURVE, robot, "nlp")
    for s, v, u in _curve_states(robot):
        a, b = socp.solve(s, v, u), nlp.solve(s, v, u)
        top_a = set(np.flatnonzero(a.utilisation >= a.utilisation.max() - 1e-6))
        top_b = set(np.flatnonzero(b.utilisation >= b.utilisation.max() - 1e-6))
        assert top_a & top_b, (s, v, u, a.utilisation, b.utilisation)
        if cog_height > 0:
            assert a.closest_wheel == b.closest_wheel, (s, v, u)


def test_nlp_at_least_as_good_as_socp_in_each_measure():
    # Each formulation's optimum is the best in its own measure: the NLP's w
    # is at least min_i eta^2 F_i^2 - |f_i|^2 at the SOCP solution, and the
    # SOCP's t at least min_i eta F_i - |f_i| at the NLP solution (convex:
    # global). The NLP starts cold here (no warm start) and, as a
    # trajectory, warm: both must reach the same optimum (positive margins:
    # quasi-concave, local = global).
    robot = make_robot(cog_height=0.2)
    socp = AllocationProgram(CURVE, robot, "socp")
    nlp_cold = AllocationProgram(CURVE, robot, "nlp")
    nlp_warm = AllocationProgram(CURVE, robot, "nlp")
    for s, v, u in _curve_states(robot):
        a = socp.solve(s, v, u)
        b = nlp_cold.solve(s, v, u, warm_start=False)
        c = nlp_warm.solve(s, v, u)
        assert b.objective >= a.margin_squared_min - BIAS["nlp"], (s, v, u)
        assert a.objective >= b.margin_force_min - BIAS["socp"], (s, v, u)
        assert c.objective == pytest.approx(b.objective, abs=1e-4), (s, v, u)
        # The objective variable is the smallest margin (the bound is tight).
        assert b.objective == pytest.approx(b.margin_squared_min, abs=1e-4)
        assert a.objective == pytest.approx(a.margin_force_min, abs=1e-6)


@pytest.mark.parametrize("formulation, solver", [("socp", None), ("nlp", "snopt")])
def test_tie_break_bias_is_small(formulation, solver):
    # The least-effort cost must not move the optimum by more than BIAS.
    robot = make_robot(cog_height=0.2)
    dut = AllocationProgram(CURVE, robot, formulation, solver)
    plain = AllocationProgram(CURVE, robot, formulation, solver, tie_break=0.0)
    for s, v, u in _curve_states(robot, count=9):
        biased, exact = dut.solve(s, v, u), plain.solve(s, v, u)
        assert (
            0.0 <= exact.objective - biased.objective + 1e-6 <= BIAS[formulation] + 1e-6
        )


@pytest.mark.parametrize("formulation, solver", [("socp", None), ("nlp", "snopt")])
@pytest.mark.parametrize("path_name", ["circle", "curve"])
def test_margin_vanishes_at_skid_speed(formulation, solver, path_name):
    # v_skid(s) is the largest steady speed with all wheel forces inside the
    # friction cones (16): at v = v_skid and u holding v (vdot = 0, u = a v^2 +
    # m g z'; u = 0 on the circle, where f' = 0) the best margin is zero, and
    # 1 % faster it is negative (reported, not infeasible). Tolerances: v_skid
    # is accurate to ~1e-8 relative in sigma, the margin changes by ~0.35 N
    # (SOCP) or ~12 N^2 (NLP) per 2 % of sigma.
    path = circle_path(3.0) if path_name == "circle" else CURVE
    robot = make_robot(cog_height=0.1)
    skid = SkidBoundProgram(path, robot)
    dut = AllocationProgram(path, robot, formulation, solver)
    tol = {"socp": 1e-5, "nlp": 1e-3}[formulation]
    for s in np.linspace(0.3, 0.7, 3) * path.length:
        v_skid, _ = skid.solve(s)
        assert v_skid < robot.top_speed  # the friction bound, not V_max, binds
        M, a, gz = (float(q) for q in path_coefficients(path, robot, s))
        if path_name == "circle":
            assert abs(a * v_skid**2) < 1e-3
        at = dut.solve(s, v_skid, a * v_skid**2 + gz)
        assert at.margin_min == pytest.approx(0.0, abs=tol), s
        assert at.sdd == pytest.approx(0.0, abs=1e-8)
        over = dut.solve(s, 1.01 * v_skid, a * (1.01 * v_skid) ** 2 + gz)
        assert over.feasible and over.skids and over.margin_min < -100 * tol
        under = dut.solve(s, 0.99 * v_skid, a * (0.99 * v_skid) ** 2 + gz)
        assert under.margin_min > 100 * tol and not under.skids


def test_generalized_force_coefficients_on_a_circle():
    # c_i = |w_i| = sqrt((1 - y_i/R)^2 + (x_i/R)^2) on a left circle of radius
    # R: the outer wheels (y < 0) run faster than the path point, so the
    # largest u the actuators can produce is Ubar1 sum_i c_i, above
    # U1 = 4 Ubar1 (25). Just below it is feasible (and skids), just above
    # it is infeasible.
    R = 3.0
    path = circle_path(R)
    robot = make_robot()
    xy = robot.wheel_positions
    c = np.hypot(1 - xy[:, 1] / R, xy[:, 0] / R)
    dut = AllocationProgram(path, robot, "socp")
    s = 0.5 * path.length
    r = dut.solve(s, 1.0, 10.0)
    np.testing.assert_allclose(r.gen_coeff, c, rtol=1e-6)
    # (23') in the paper's form: sum_i c_i u_i = u for steered wheels.
    assert np.dot(r.gen_coeff, r.u_wheel) == pytest.approx(10.0, abs=1e-6)
    u_max = robot.wheel_force_max * c.sum()
    assert u_max > robot.U1
    assert dut.solve(s, 1.0, u_max - 0.05).feasible
    assert not dut.solve(s, 1.0, u_max + 0.05).feasible


@pytest.mark.parametrize("formulation, solver", FORMULATIONS)
def test_command_beyond_actuators_is_reported(formulation, solver):
    robot = make_robot()
    dut = AllocationProgram(STRAIGHT, robot, formulation, solver)
    # U1 = 4 x 35 N on a straight path is exactly the actuators' sum.
    for u in (robot.U1 + 1.0, -(robot.U2 + 1.0)):
        r = dut.solve(5.0, 1.0, u)
        assert not r.feasible and r.status == "kInfeasibleConstraints"
        assert f"solver {dut.solver_name} returned kInfeasibleConstraints" in r.reason
        assert f"u = {u:g} N" in r.reason
        assert np.all(np.isnan(r.u_wheel)) and np.isnan(r.margin_min)
        assert r.closest_wheel == -1 and not r.skids
    # Within the actuators but beyond friction (eta m g = 70.6 N): feasible,
    # negative margin.
    r = dut.solve(5.0, 1.0, robot.U1 - 1.0)
    assert r.feasible and r.skids
    # Exactly at the actuators' sum (the saturation's U1 = 4 Ubar1, U2 = 4
    # Ubar2): a single feasible point, every wheel at its bound.
    for u, bound in (
        (robot.U1, robot.wheel_force_max),
        (-robot.U2, -robot.wheel_brake_max),
    ):
        r = dut.solve(5.0, 1.0, u, warm_start=False)
        assert r.feasible, r.reason
        np.testing.assert_allclose(r.u_wheel, bound, atol=1e-5)


def test_nlp_recovers_after_a_skidding_tick():
    # Warm-started from a skidding tick's solution (loads piled on a diagonal
    # pair), a local solver can stop at a negative local optimum although the
    # safe optimum is positive; the cold retry must find the positive one, the
    # same as a cold start.
    robot = make_robot(cog_height=0.1)
    path = CURVE
    s = 0.5 * path.length
    v_skid, _ = SkidBoundProgram(path, robot).solve(s)
    M, a, gz = (float(q) for q in path_coefficients(path, robot, s))
    dut = AllocationProgram(path, robot, "nlp")
    skidding = dut.solve(s, 1.01 * v_skid, a * (1.01 * v_skid) ** 2 + gz)
    assert skidding.skids
    safe = dut.solve(s, 0.99 * v_skid, a * (0.99 * v_skid) ** 2 + gz)
    cold = AllocationProgram(path, robot, "nlp").solve(
        s, 0.99 * v_skid, a * (0.99 * v_skid) ** 2 + gz
    )
    assert cold.objective > 0
    assert safe.objective == pytest.approx(cold.objective, abs=1e-4)


def test_solver_failure_raises_with_solver_and_result():
    dut = AllocationProgram(CURVE, make_robot(), "nlp", "ipopt", max_iterations=1)
    with pytest.raises(AllocationError, match=r"solver ipopt returned kIterationLimit"):
        dut.solve(4.0, 0.5, 10.0, warm_start=False)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(formulation="lp"), "formulation"),
        (dict(formulation="socp", solver="ipopt"), "solver"),
        (dict(formulation="nlp", solver="clarabel"), "solver"),
        (dict(max_iterations=0), "max_iterations"),
        (dict(max_iterations=2.5), "max_iterations"),
        (dict(tie_break=-1.0), "tie_break"),
    ],
)
def test_bad_program_arguments(kwargs, field):
    with pytest.raises(ValueError, match=field):
        AllocationProgram(CURVE, make_robot(), **kwargs)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(s=np.nan), "s"),
        (dict(v=np.inf), "v"),
        (dict(u=np.nan), "u"),
        (dict(vdot=np.nan), "vdot"),
        (dict(initial_guess=np.zeros(5)), "initial_guess"),
    ],
)
def test_bad_solve_arguments(kwargs, field):
    dut = AllocationProgram(CURVE, make_robot(), "nlp")
    args = dict(s=2.0, v=0.5, u=5.0) | kwargs
    with pytest.raises(ValueError, match=rf"allocation: {field} must"):
        dut.solve(**args)


def _system_tick(dut, state, u, vdot=None, context=None):
    if context is None:
        context = dut.CreateDefaultContext()
    dut.GetInputPort("state").FixValue(context, state)
    dut.GetInputPort("u").FixValue(context, [u])
    if vdot is not None:
        dut.GetInputPort("vdot").FixValue(context, [vdot])
    dut.CalcForcedDiscreteVariableUpdate(context, context.get_mutable_discrete_state())
    return context


@pytest.mark.parametrize(
    "formulation, measure", [("socp", "force"), ("nlp", "squared")]
)
def test_wheel_allocation_system(formulation, measure):
    robot = make_robot(cog_height=0.2)
    dut = WheelAllocation(
        CURVE, robot, period=0.02, formulation=formulation, margin_measure=measure
    )
    s, v, u = 4.0, 0.4, 25.0
    context = _system_tick(dut, [s, v], u)
    expected = AllocationProgram(CURVE, robot, formulation).solve(s, v, u)
    margin = expected.margin_force if measure == "force" else expected.margin_squared
    # Same program, same inputs: the outputs are the program's result (the
    # NLP here starts cold in both).
    atol = 1e-6 if formulation == "socp" else 1e-4
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_u").Eval(context), expected.u_wheel, atol=atol
    )
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_F").Eval(context), expected.F, atol=atol
    )
    np.testing.assert_allclose(
        dut.GetOutputPort("margin").Eval(context), margin, atol=atol
    )
    np.testing.assert_allclose(
        dut.GetOutputPort("margin_min").Eval(context), [margin.min()], atol=atol
    )
    feasible, sdd, closest = dut.GetOutputPort("status").Eval(context)
    assert feasible == 1.0 and closest == expected.closest_wheel
    assert sdd == pytest.approx(
        float(path_acceleration(CURVE, robot, s, v, u)), rel=1e-7
    )
    # Outputs are held: they depend on the discrete state only, not on the
    # inputs, until the next tick.
    dut.GetInputPort("u").FixValue(context, [0.0])
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_u").Eval(context), expected.u_wheel, atol=atol
    )
    assert dut.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.02
    # The next tick is warm-started from this context's stored solution.
    x = dut.StateView(context.get_discrete_state(0).get_value())
    np.testing.assert_allclose(x[:][-3 * robot.num_wheels :], expected.X, atol=atol)


def test_wheel_allocation_system_vdot_input_and_infeasible_tick():
    robot = make_robot()
    dut = WheelAllocation(STRAIGHT, robot, vdot_input=True)
    assert dut.num_input_ports() == 3
    context = _system_tick(dut, [5.0, 1.0], 40.0, vdot=40.0 / robot.mass)
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_u").Eval(context), 10.0, atol=FORCE_ATOL
    )
    # A command beyond the actuators: NaN forces, feasible = 0, closest = -1.
    _system_tick(
        dut,
        [5.0, 1.0],
        robot.U1 + 5.0,
        vdot=(robot.U1 + 5.0) / robot.mass,
        context=context,
    )
    assert np.all(np.isnan(dut.GetOutputPort("wheel_F").Eval(context)))
    assert np.isnan(dut.GetOutputPort("margin_min").Eval(context)[0])
    status = dut.GetOutputPort("status").Eval(context)
    assert status[0] == 0.0 and np.isnan(status[1]) and status[2] == -1.0
    # Recovers (cold) on the next feasible tick.
    _system_tick(dut, [5.0, 1.0], 20.0, vdot=20.0 / robot.mass, context=context)
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_u").Eval(context), 5.0, atol=FORCE_ATOL
    )


def test_wheel_allocation_initialization_and_periodic_ticks():
    # In a simulator the initialization event fills the outputs at t = 0 and
    # the periodic event refreshes them; with constant inputs they stay put.
    robot = make_robot()
    dut = WheelAllocation(STRAIGHT, robot, period=0.01)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("state").FixValue(context, [5.0, 1.0])
    dut.GetInputPort("u").FixValue(context, [40.0])
    simulator.Initialize()
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_u").Eval(context), 10.0, atol=FORCE_ATOL
    )
    dut.GetInputPort("u").FixValue(context, [-20.0])
    simulator.AdvanceTo(0.025)
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_u").Eval(context), -5.0, atol=FORCE_ATOL
    )


def test_wheel_allocation_stamps_its_sample():
    # With state_size=3 the state's third entry is the sample's time stamp,
    # held with the allocation; otherwise the tick's time. The periodic ticks
    # start at `offset`.
    robot = make_robot()
    dut = WheelAllocation(STRAIGHT, robot, period=0.02, offset=0.005, state_size=3)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("state").FixValue(context, [5.0, 1.0, 7.25])
    dut.GetInputPort("u").FixValue(context, [40.0])
    simulator.Initialize()
    assert dut.GetOutputPort("sample_time").Eval(context)[0] == 7.25
    dut.GetInputPort("state").FixValue(context, [5.0, 1.0, 8.5])
    dut.GetInputPort("u").FixValue(context, [-20.0])
    simulator.AdvanceTo(0.004)  # before the first periodic tick: still held
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_u").Eval(context), 10.0, atol=FORCE_ATOL
    )
    simulator.AdvanceTo(0.006)
    np.testing.assert_allclose(
        dut.GetOutputPort("wheel_u").Eval(context), -5.0, atol=FORCE_ATOL
    )
    assert dut.GetOutputPort("sample_time").Eval(context)[0] == 8.5
    plain = WheelAllocation(STRAIGHT, robot, period=0.02)
    simulator = Simulator(plain)
    context = simulator.get_mutable_context()
    plain.GetInputPort("state").FixValue(context, [5.0, 1.0])
    plain.GetInputPort("u").FixValue(context, [40.0])
    simulator.AdvanceTo(0.05)
    assert plain.GetOutputPort("sample_time").Eval(context)[0] == pytest.approx(
        0.04, abs=1e-12
    )


def test_wheel_allocation_reports_solver_failures_on_request():
    # IPOPT capped at one iteration fails (kIterationLimit, not infeasible).
    robot = make_robot()
    raising = WheelAllocation(
        CURVE, robot, formulation="nlp", solver="ipopt", max_iterations=1
    )
    with pytest.raises(AllocationError, match="kIterationLimit"):
        _system_tick(raising, [4.0, 0.5], 10.0)
    dut = WheelAllocation(
        CURVE,
        robot,
        formulation="nlp",
        solver="ipopt",
        max_iterations=1,
        on_failure="report",
        state_size=3,
    )
    context = _system_tick(dut, [4.0, 0.5, 2.5], 10.0)
    assert np.all(np.isnan(dut.GetOutputPort("wheel_u").Eval(context)))
    assert np.isnan(dut.GetOutputPort("margin_min").Eval(context)[0])
    status = dut.GetOutputPort("status").Eval(context)
    assert status[0] == -1.0 and status[2] == -1.0
    assert dut.GetOutputPort("sample_time").Eval(context)[0] == 2.5
    message = dut.failure_message(context)
    assert "kIterationLimit" in message and "s = 4 m" in message
    assert message == str(
        pytest.raises(AllocationError, _system_tick, raising, [4.0, 0.5], 10.0).value
    )


def test_wheel_allocation_bad_arguments():
    with pytest.raises(ValueError, match="period"):
        WheelAllocation(STRAIGHT, make_robot(), period=0.0)
    with pytest.raises(ValueError, match="margin_measure"):
        WheelAllocation(STRAIGHT, make_robot(), margin_measure="ratio")
    with pytest.raises(ValueError, match="formulation"):
        WheelAllocation(STRAIGHT, make_robot(), formulation="qp")
    with pytest.raises(ValueError, match="offset"):
        WheelAllocation(STRAIGHT, make_robot(), offset=-0.01)
    with pytest.raises(ValueError, match="state_size"):
        WheelAllocation(STRAIGHT, make_robot(), state_size=4)
    with pytest.raises(ValueError, match="on_failure"):
        WheelAllocation(STRAIGHT, make_robot(), on_failure="ignore")
    assert len(allocation_state_fields(4)) == 4 * 3 + 5 + 4 + 12


def test_benchmark_script_runs(tmp_path):
    # A short run of analysis/bench_allocation.py on the case study: every
    # variant times every tick, the nominal plan is feasible at every tick
    # (u clamped to [-U2, U1]), the NLP variants reach the same margins
    # (positive there: quasi-concave, one optimum), and the real-time-factor
    # estimate is the median cost times the ticks per simulated second.
    import importlib.util
    import json
    from pathlib import Path as FsPath

    script = FsPath(__file__).resolve().parents[1] / "analysis" / "bench_allocation.py"
    spec = importlib.util.spec_from_file_location("bench_allocation", script)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    r = bench.run(stride=150, out_dir=tmp_path)
    assert r["ticks"] == 9
    assert json.loads((tmp_path / "bench_allocation.json").read_text())["ticks"] == 9
    nlp_margins = set()
    for name, e in r["variants"].items():
        assert (
            e["calls"] == 9 and e["infeasible_ticks"] == 0 and e["solver_errors"] == 0
        ), name
        assert e["added_wall_s_per_sim_s"] == pytest.approx(e["median_us"] * 1e-6 * 100)
        if name.startswith("nlp"):
            nlp_margins.add(round(e["margin_min"], 3))
    assert len(nlp_margins) == 1 and min(nlp_margins) > 0
    assert r["friction_limits"]["calls"] == 9 and "simulation" not in r
    with pytest.raises(ValueError, match="plan"):
        bench.run(plan="fastest")
    # The measured real-time factor: short simulations with the allocation off
    # and on (the "on" run allocates every tick); the added cost per tick is
    # against the run without allocation. (No timing inequalities: the cores
    # may be shared.)
    r = bench.run(
        stride=150,
        rtf_runs=1,
        rtf_time_limit=0.5,
        rtf_variants=[("near_edge", "none", None), ("near_edge", "socp", None)],
    )
    off, on = r["simulation"]["near_edge/none"], r["simulation"]["near_edge/socp"]
    assert (off["allocation_ticks"], on["allocation_ticks"]) == (0, on["ticks"])
    assert on["ticks"] == off["ticks"] == 50
    assert on["real_time_factor"] == pytest.approx(on["sim_time_s"] / on["wall_s"])
    assert off["added_us_per_tick"] == 0.0
    assert on["added_us_per_tick"] == pytest.approx(
        (on["wall_s"] - off["wall_s"]) / 50 * 1e6
    )
