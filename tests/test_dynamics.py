import numpy as np
import pytest
from conftest import make_robot
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from pfs_drake.model.dynamics import PathDynamics, path_coefficients
from pfs_drake.model.path import Path, PlaneTerrain


def test_time_derivatives_on_curved_path():
    path = Path([[0, 0], [3, 2], [6, -1], [9, 0]])
    robot = make_robot()
    dut = PathDynamics(path, robot)
    context = dut.CreateDefaultContext()
    for s, v, u in [(2.0, 1.5, 30.0), (5.5, 0.7, -20.0), (8.0, 2.0, 0.0)]:
        context.SetContinuousState([s, v])
        dut.get_input_port(0).FixValue(context, [u])
        xdot = dut.EvalTimeDerivatives(context).CopyToVector()
        f, df = path.f(s), path.f_prime(s)
        M = robot.mass + robot.I_zz * f**2
        a = robot.I_zz * f * df  # (21) with I_c' = 0
        np.testing.assert_allclose(xdot, [v, (u - a * v**2) / M], rtol=1e-12)
        # a = M'/2: check against a finite difference of M.
        h = 1e-5
        M_plus, _, _ = path_coefficients(path, robot, s + h)
        M_minus, _, _ = path_coefficients(path, robot, s - h)
        assert a == pytest.approx((M_plus - M_minus) / (4 * h), rel=1e-5, abs=1e-8)
        px, py, theta = dut.GetOutputPort("pose").Eval(context)
        np.testing.assert_allclose([px, py], path.position(s)[:2])
        assert theta == pytest.approx(path.heading(s))


def test_energy_balance_on_slope():
    # Straight slope, u = 0: M = m, a = 0, so v^2 = v0^2 - 2 g dz exactly.
    slope = 0.1
    path = Path([[0, 0], [20, 0]], terrain=PlaneTerrain(slope_x=slope))
    robot = make_robot()
    builder = DiagramBuilder()
    plant = builder.AddSystem(PathDynamics(path, robot, s0=0.0, v0=3.0))
    zero = builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Connect(zero.get_output_port(), plant.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    simulator.AdvanceTo(2.0)
    s, v = (
        plant.GetMyContextFromRoot(simulator.get_context())
        .get_continuous_state_vector()
        .CopyToVector()
    )
    dz = path.z(s) - path.z(0.0)
    assert v**2 == pytest.approx(9.0 - 2 * robot.gravity * dz, rel=1e-7)
    # Closed form: constant deceleration g sin(alpha).
    g_along = robot.gravity * slope / np.sqrt(1 + slope**2)
    assert v == pytest.approx(3.0 - g_along * 2.0, rel=1e-7)


def test_bad_initial_state():
    with pytest.raises(ValueError, match="v0"):
        PathDynamics(Path([[0, 0], [1, 0]]), make_robot(), v0=np.nan)


def test_autodiff_plant_is_the_float_plant_differentiated():
    # PathDynamics is a TemplateSystem: ToAutoDiffXd gives the same values,
    # and d(sdot, vdot)/d(s, v) and the pose's d/ds against central
    # differences of the float plant, on a curved path over a plane.
    path = Path(
        [[0, 0], [3, 2], [6, -1], [9, 0]], terrain=PlaneTerrain(0.05, -0.03, 0.0)
    )
    robot = make_robot()
    dut = PathDynamics(path, robot, s0=1.0, v0=0.5)
    ad = dut.ToAutoDiffXd()
    assert ad.CreateDefaultContext().get_continuous_state_vector()[0].value() == 1.0
    ctx, ad_ctx = dut.CreateDefaultContext(), ad.CreateDefaultContext()

    def xdot(s, v, u):
        ctx.SetContinuousState([s, v])
        dut.get_input_port(0).FixValue(ctx, [u])
        return dut.EvalTimeDerivatives(ctx).CopyToVector()

    def pose(s):
        ctx.SetContinuousState([s, 0.0])
        return dut.GetOutputPort("pose").Eval(ctx)

    for s, v, u in [(2.0, 1.5, 30.0), (5.5, 0.7, -20.0), (8.0, 2.0, 0.0)]:
        ad_ctx.SetContinuousState([AutoDiffXd(s, [1, 0]), AutoDiffXd(v, [0, 1])])
        ad.get_input_port(0).FixValue(ad_ctx, [AutoDiffXd(u, [0, 0])])
        got = ad.EvalTimeDerivatives(ad_ctx).CopyToVector()
        np.testing.assert_array_equal([x.value() for x in got], xdot(s, v, u))
        h = 1e-6
        d_ds = (xdot(s + h, v, u) - xdot(s - h, v, u)) / (2 * h)
        d_dv = (xdot(s, v + h, u) - xdot(s, v - h, u)) / (2 * h)
        jac = np.array([x.derivatives() for x in got])
        # Central differences: O(h^2) ~ 1e-12 plus rounding 1e-16 / 1e-6.
        np.testing.assert_allclose(jac, np.column_stack([d_ds, d_dv]), atol=1e-8)
        q = ad.GetOutputPort("pose").Eval(ad_ctx)
        dpose = (pose(s + h) - pose(s - h)) / (2 * h)
        np.testing.assert_allclose([x.value() for x in q], pose(s), rtol=1e-15)
        np.testing.assert_allclose([x.derivatives()[0] for x in q], dpose, atol=1e-8)
