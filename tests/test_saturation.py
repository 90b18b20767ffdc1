import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pfs_drake.dynamics import path_acceleration
from pfs_drake.offline import plan_offline
from pfs_drake.saturation import BandLimits, BandSaturation
from pfs_drake.scenario import load_scenario

from test_scenario import CASE_STUDY


@pytest.fixture(scope="module")
def offline():
    return plan_offline(load_scenario(CASE_STUDY))


def _eval(dut, u_cmd, s, v):
    context = dut.CreateDefaultContext()
    dut.GetInputPort("u_cmd").FixValue(context, [u_cmd])
    dut.GetInputPort("state").FixValue(context, [s, v, 0.0])
    return (dut.GetOutputPort("u").Eval(context)[0], dut.GetOutputPort("limits").Eval(context),
            dut.GetOutputPort("saturated").Eval(context)[0])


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
        return [x[1], path_acceleration(path, robot, x[0], x[1], limits.edge_inputs(x[0])[1])]

    stop = lambda t, x: x[0] - s1
    stop.terminal = True
    sol = solve_ivp(rhs, [0, 10], [s0, v0], events=stop, max_step=0.01, rtol=1e-9, atol=1e-9)
    v_max = np.array([limits.band_at(s)[1] for s in sol.y[0]])
    # The band is piecewise linear in sigma on a 14.6 mm grid while M, a vary
    # inside an interval: the ride error is second order in the grid step.
    assert np.max(np.abs(sol.y[1] - v_max)) < 2e-3


def test_near_edge_applies_edge_input(offline):
    dut = BandSaturation(BandLimits(offline.path, offline.robot, offline.band, margin=0.05))
    s = 7.0
    _, v_max = dut.band_limits.band_at(s)
    e_min, e_max = dut.band_limits.edge_inputs(s)
    u, limits, sat = _eval(dut, 139.0, s, v_max - 0.01)
    assert u == pytest.approx(min(e_max, 140.0)) and sat == 1.0


def test_paper_reading_forbids_braking_with_zero_v_min(offline):
    # v_f = 0 makes v_min = 0 and u_edge_min = m g z' = 0 on flat ground.
    dut = BandSaturation(BandLimits(offline.path, offline.robot, offline.band, mode="paper"))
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
