import numpy as np
import pytest
from conftest import circle_path, make_robot
from scipy.integrate import solve_ivp

from pfs_drake.control.allocation import AllocationProgram
from pfs_drake.control.saturation import BandLimits, BandSaturation, FrictionLimits
from pfs_drake.model.dynamics import path_acceleration
from pfs_drake.model.path import Path

# Clarabel solves the friction-limit SOCP to ~1e-8 relative (measured error
# of the closed forms below: <= 6e-8 N on 60-140 N).
FRICTION_RTOL = 1e-6


@pytest.fixture(scope="module")
def offline(case_study):
    return case_study[1]


def _eval(dut, u_cmd, s, v):
    context = dut.CreateDefaultContext()
    dut.GetInputPort("u_cmd").FixValue(context, [u_cmd])
    dut.GetInputPort("state").FixValue(context, [s, v, 0.0])
    return (
        dut.GetOutputPort("u").Eval(context)[0],
        dut.GetOutputPort("limits").Eval(context),
        dut.GetOutputPort("saturated").Eval(context)[0],
    )


def test_far_below_edge_only_actuator_range(offline):
    dut = BandSaturation(BandLimits(offline.path, offline.robot, offline.band))
    s = 7.0
    _, v_max = dut.band_limits.band_at(s)
    u, limits, sat = _eval(dut, 500.0, s, 0.5 * v_max)
    assert (u, sat) == (140.0, 1.0)
    np.testing.assert_allclose(limits, [-60.0, 140.0])
    u, _, sat = _eval(dut, -20.0, s, 0.5 * v_max)
    assert (u, sat) == (-20.0, 0.0)


def test_edge_input_rides_the_edge(offline):
    # Starting on v_max with u = u_edge_max held per interval, the exact ODE
    # stays on v_max: the edge input is the one that rides the band edge.
    limits = BandLimits(offline.path, offline.robot, offline.band)
    path, robot = offline.path, offline.robot
    s0, s1 = 4.0, 9.0
    v0 = limits.band_at(s0)[1]

    def rhs(t, x):
        return [
            x[1],
            path_acceleration(path, robot, x[0], x[1], limits.edge_inputs(x[0])[1]),
        ]

    def stop(t, x):
        return x[0] - s1

    stop.terminal = True
    sol = solve_ivp(
        rhs, [0, 10], [s0, v0], events=stop, max_step=0.01, rtol=1e-9, atol=1e-9
    )
    v_max = np.array([limits.band_at(s)[1] for s in sol.y[0]])
    # The band is piecewise linear in sigma on a 14.6 mm grid while M, a vary
    # inside an interval: the ride error is second order in the grid step.
    assert np.max(np.abs(sol.y[1] - v_max)) < 2e-3


def test_near_edge_applies_edge_input(offline):
    dut = BandSaturation(
        BandLimits(offline.path, offline.robot, offline.band, margin=0.05)
    )
    s = 7.0
    _, v_max = dut.band_limits.band_at(s)
    e_min, e_max = dut.band_limits.edge_inputs(s)
    u, limits, sat = _eval(dut, 139.0, s, v_max - 0.01)
    assert u == pytest.approx(min(e_max, 140.0)) and sat == 1.0


def test_paper_reading_forbids_braking_with_zero_v_min(offline):
    # v_f = 0 makes v_min = 0 and u_edge_min = m g z' = 0 on flat ground.
    dut = BandSaturation(
        BandLimits(offline.path, offline.robot, offline.band, mode="paper")
    )
    u, limits, _ = _eval(dut, -30.0, 7.0, 1.0)
    assert u == pytest.approx(0.0, abs=1e-9)
    assert limits[0] == pytest.approx(0.0, abs=1e-9)


def test_paper_reading_by_sign_of_command(offline):
    # At s = 0 v_max(s) is a braking arc, so u_edge_max < 0: (80) as printed
    # turns a positive command into that (negative) edge input.
    limits = BandLimits(offline.path, offline.robot, offline.band, mode="paper")
    e_min, e_max = limits.edge_inputs(0.0)
    assert e_max < 0
    dut = BandSaturation(limits)
    u, _, sat = _eval(dut, 50.0, 0.0, 0.0)
    assert u == pytest.approx(max(e_max, -60.0)) and sat == 1.0


def test_bad_options(offline):
    with pytest.raises(ValueError, match="saturation.mode"):
        BandLimits(offline.path, offline.robot, offline.band, mode="clip")
    with pytest.raises(ValueError, match="saturation.margin"):
        BandLimits(offline.path, offline.robot, offline.band, margin=-1.0)


@pytest.mark.parametrize("cog_height", [0.0, 0.15])
@pytest.mark.parametrize("friction", [0.12, 1.0])
def test_friction_limits_straight_closed_form(cog_height, friction):
    # Straight flat path: the balance gives sum F_i = m g and sum f_it = u
    # (any load transfer from l > 0 keeps the total normal force), and each
    # wheel's |f_it| <= eta F_i and its actuator bound, so the producible u
    # is [-min(4 Ubar2, eta m g), min(4 Ubar1, eta m g)]. With the paper's
    # eta = 0.12 friction binds above (eta m g = 70.6 N < U1 = 140 N), not
    # below (U2 = 60 N); with eta = 1 the actuators bind both ways.
    robot = make_robot(cog_height=cog_height, friction=friction)
    dut = FrictionLimits(Path([[0, 0], [10, 0]]), robot)
    eta_m_g = friction * robot.mass * robot.gravity
    expected = (-min(robot.U2, eta_m_g), min(robot.U1, eta_m_g))
    for v in (0.0, 1.0, 3.0):
        np.testing.assert_allclose(
            dut.limits(5.0, v), expected, rtol=FRICTION_RTOL, err_msg=f"v = {v}"
        )


@pytest.mark.parametrize("utilisation", [0.9, 0.5])
def test_friction_utilisation_scales_the_cones(utilisation):
    # The straight closed form with a share k of eta F_i: u_fric_max =
    # min(4 Ubar1, k eta m g); and a second oracle on a curve: the limits with
    # share k are those of the same robot with friction k eta (the only
    # place eta enters the program is the cones).
    import dataclasses

    # No CoG height on the straight: equal loads, so each wheel's actuator
    # bound and its share of friction compare wheel by wheel as in total.
    dut = FrictionLimits(Path([[0, 0], [10, 0]]), make_robot(), utilisation)
    robot = make_robot(cog_height=0.15)
    k_eta_m_g = utilisation * robot.friction * robot.mass * robot.gravity
    assert make_robot().mass == robot.mass
    expected = (-min(robot.U2, k_eta_m_g), min(robot.U1, k_eta_m_g))
    np.testing.assert_allclose(dut.limits(5.0, 1.0), expected, rtol=FRICTION_RTOL)
    curve = Path([[0, 0], [3, 2], [6, -1], [9, 0]])
    scaled = dataclasses.replace(robot, friction=utilisation * robot.friction)
    a = FrictionLimits(curve, robot, utilisation).limits(4.0, 0.5)
    b = FrictionLimits(curve, scaled).limits(4.0, 0.5)
    np.testing.assert_allclose(a, b, rtol=FRICTION_RTOL)
    # Below the edge: strictly inside the full-friction limits.
    full = FrictionLimits(curve, robot).limits(4.0, 0.5)
    assert full[0] < a[0] < 0.0 < a[1] < full[1]


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.2, float("nan")])
def test_friction_utilisation_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match="friction utilisation"):
        FrictionLimits(Path([[0, 0], [10, 0]]), make_robot(), bad)


def test_friction_limits_are_where_the_allocation_margin_vanishes():
    # Second oracle: the allocation (81) at fixed u (max margin t, a different
    # program) has margin ~0 at u_fric_max, positive just below, negative
    # just above. No tie-break, so its optimum is exactly the margin.
    robot = make_robot(cog_height=0.2)
    path = Path([[0, 0], [3, 2], [6, -1], [9, 0]])
    dut = FrictionLimits(path, robot)
    allocation = AllocationProgram(path, robot, "socp", tie_break=0.0)
    for s, v in ((4.0, 0.5), (1.0, 1.5), (7.0, 1.0)):
        lo, hi = dut.limits(s, v)
        # eta m g = 70.6 N: friction, not the actuators (4 x 35 N), binds.
        assert lo < 0.0 < hi < 0.9 * robot.U1
        # 1e-3 N either side moves the optimum margin by ~1e-4 N (measured),
        # far above the solvers' ~1e-7 N.
        assert abs(allocation.solve(s, v, hi).margin_min) < 1e-6
        assert allocation.solve(s, v, hi - 1e-3).margin_min > 1e-5
        assert allocation.solve(s, v, hi + 1e-3).margin_min < -1e-5


def test_friction_limits_undefined_beyond_the_maximum_velocity():
    # On a 3 m circle at 10 m/s the centripetal force m v^2 / R = 2000 N is
    # far beyond eta m g: no wheel forces hold the path, whatever u.
    dut = FrictionLimits(circle_path(3.0), make_robot())
    assert np.all(np.isnan(dut.limits(2.0, 10.0)))


def test_friction_mode_clamps_to_what_friction_allows(offline):
    # Far below the band edge near_edge leaves [-U2, U1]; friction mode cuts
    # the command to the friction limits at the sampled state.
    dut = BandSaturation(
        BandLimits(offline.path, offline.robot, offline.band, mode="friction")
    )
    friction = FrictionLimits(offline.path, offline.robot)
    for s in (1.0, 7.0, 12.0):
        v = 0.5 * dut.band_limits.band_at(s)[1]
        f_lo, f_hi = friction.limits(s, v)
        u, limits, sat = _eval(dut, 500.0, s, v)
        assert u == pytest.approx(min(140.0, f_hi), rel=1e-9) and sat == 1.0
        assert u < 140.0  # the paper's U1 exceeds what friction gives
        u, _, _ = _eval(dut, -500.0, s, v)
        assert u == pytest.approx(max(-60.0, f_lo), rel=1e-9)


def test_friction_mode_limits_stay_within_friction(offline, rng):
    # Anywhere in the band (also near its edges, where near_edge applies the
    # edge inputs) the limits lie inside [u_fric_min, u_fric_max] and inside
    # near_edge's own limits wherever the two ranges overlap.
    friction = BandLimits(offline.path, offline.robot, offline.band, mode="friction")
    near_edge = BandLimits(offline.path, offline.robot, offline.band, mode="near_edge")
    for _ in range(40):
        s = rng.uniform(0.0, offline.path.length)
        v_min, v_max = near_edge.band_at(s)
        v = rng.choice([v_max, v_max - 0.02, rng.uniform(v_min, v_max)])
        lo, hi = friction.limits(s, v)
        f_lo, f_hi = friction.friction.limits(s, v)
        b_lo, b_hi = near_edge.limits(s, v)
        if np.isnan(f_lo):
            # Only on the upper edge: the band, linear in sigma between grid
            # points, overshoots v_skid(s) there by up to ~2e-5 m/s (seen at
            # s = 1.80 m), beyond what friction holds even with sdd free. The
            # band limits then stay.
            assert v >= v_max - 1e-3, (s, v)
            assert (lo, hi) == (b_lo, b_hi)
            continue
        assert f_lo - 1e-9 <= lo <= hi <= f_hi + 1e-9, (s, v)
        if max(b_lo, f_lo) <= min(b_hi, f_hi):
            np.testing.assert_allclose(
                [lo, hi],
                [max(b_lo, f_lo), min(b_hi, f_hi)],
                atol=1e-9,
                err_msg=f"s = {s}, v = {v}",
            )


@pytest.mark.parametrize("mode", ["near_edge", "paper"])
def test_past_the_goal_keeps_the_actuator_range(offline, mode):
    # Beyond s_f the band is undefined; both readings let the robot drive back.
    limits = BandLimits(offline.path, offline.robot, offline.band, mode=mode)
    s = offline.path.length + 0.1
    assert limits.limits(s, 0.0) == (-60.0, 140.0)
    assert limits.apply(-30.0, s, 0.0)[0] == -30.0
    assert limits.apply(30.0, s, 0.0)[0] == 30.0


@pytest.mark.parametrize("mode", ["near_edge", "paper"])
def test_record_is_the_three_ports(offline, mode):
    # `record` is what MakePfsDiagram reads (split in C++): the same clamp by
    # the same function, so the same floats as u, limits and saturated, at
    # commands inside, on and beyond the limits and past the goal.
    dut = BandSaturation(
        BandLimits(offline.path, offline.robot, offline.band, mode=mode)
    )
    rng = np.random.default_rng(22)
    length = offline.path.length
    for s in [0.0, 3.0, 7.0, length - 0.01, length + 0.5]:
        v_min, v_max = dut.band_limits.band_at(s)
        for v in (0.0, v_min, 0.5 * v_max, v_max, v_max + 0.1):
            for u_cmd in [*rng.uniform(-200.0, 200.0, 3), 0.0, 140.0, -60.0]:
                context = dut.CreateDefaultContext()
                dut.GetInputPort("u_cmd").FixValue(context, [u_cmd])
                dut.GetInputPort("state").FixValue(context, [s, v, 0.0])
                u, limits, sat = _eval(dut, u_cmd, s, v)
                record = dut.GetOutputPort("record").Eval(context)
                assert record.tolist() == [u, *limits.tolist(), sat], (s, v, u_cmd)
