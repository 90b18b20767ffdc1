import numpy as np
import pytest
from conftest import circle_path, make_robot

from pfs_drake.model.path import CallableTerrain, Path, PlaneTerrain
from pfs_drake.offline.skid import (
    ContactModel,
    SkidBoundError,
    SkidBoundProgram,
    skid_bound_profile,
)

G = 9.81


@pytest.mark.parametrize("solver, rtol", [("clarabel", 1e-6), ("scs", 1e-3)])
def test_point_mass_circle(solver, rtol):
    # l = 0, symmetric wheels: the total friction eta m g is the only limit,
    # so sigma / R = eta g. Tolerances: Clarabel's interior point converges to
    # ~1e-8 and the circle's spline curvature is exact to ~1e-7; SCS is a
    # first-order method whose default accuracy is ~1e-4.
    R = 3.0
    path = circle_path(R)
    s = np.linspace(0.3, 0.7, 5) * path.length
    v = skid_bound_profile(path, make_robot(), s, solver=solver)
    np.testing.assert_allclose(v, np.sqrt(0.12 * G * R), rtol=max(rtol, 1e-6))
    assert abs(v[2] / np.sqrt(0.12 * G * R) - 1) < 1e-4


def test_straight_flat_is_top_speed():
    path = Path([[0, 0], [10, 0]])
    np.testing.assert_allclose(
        skid_bound_profile(path, make_robot(), [0.0, 5.0, 10.0]), 8.0, rtol=1e-7
    )


def test_cog_height_only_lowers():
    # Raising l moves load to the outer wheels; once the inner wheels unload
    # (l > half-track / eta = 1 m for this robot) the robot would tip and
    # v_skid must drop.
    path = circle_path(3.0)
    s = [0.5 * path.length]
    heights = [0.0, 0.3, 0.9, 1.5, 3.0]
    v = [skid_bound_profile(path, make_robot(cog_height=l), s)[0] for l in heights]
    assert np.all(np.diff(v) <= 1e-7), v
    assert v[-1] < v[0] * 0.9
    # Tipping limit: sigma / R <= g w / l with w = 0.12 m the half track.
    assert v[-1] == pytest.approx(np.sqrt(G * 0.12 / 3.0 * 3.0), rel=1e-4)


def test_banked_circle_formula():
    # A horizontal circle of radius R on a cone banked at beta (rising
    # outward): v^2 = g R (sin b + eta cos b) / (cos b - eta sin b).
    R, beta = 3.0, np.deg2rad(10.0)
    tb = np.tan(beta)
    cone = CallableTerrain(
        lambda x, y: tb * (np.hypot(x, y) - R),
        lambda x, y: (tb * x / np.hypot(x, y), tb * y / np.hypot(x, y)),
    )
    path = circle_path(R, terrain=cone)
    eta = 0.12
    expected = np.sqrt(
        G
        * R
        * (np.sin(beta) + eta * np.cos(beta))
        / (np.cos(beta) - eta * np.sin(beta))
    )
    v = skid_bound_profile(path, make_robot(), [0.4 * path.length, 0.6 * path.length])
    np.testing.assert_allclose(v, expected, rtol=1e-4)


def test_slope_holdable_and_too_steep():
    # Straight up a slope at rest needs tan(alpha) <= eta.
    robot = make_robot()
    gentle = Path([[0, 0], [10, 0]], terrain=PlaneTerrain(slope_x=0.1))
    np.testing.assert_allclose(skid_bound_profile(gentle, robot, [5.0]), 8.0, rtol=1e-7)
    steep = Path([[0, 0], [10, 0]], terrain=PlaneTerrain(slope_x=0.2))
    with pytest.raises(SkidBoundError, match=r"s = 5 m.*clarabel.*Infeasible"):
        skid_bound_profile(steep, robot, [5.0])


def test_balance_holds_at_optimum():
    path = Path([[0, 0], [3, 2], [6, -1], [9, 0]])
    robot = make_robot(cog_height=0.2)
    dut = SkidBoundProgram(path, robot)
    model = ContactModel(path, robot)
    for s in [2.0, 4.5, 7.0]:
        v, X = dut.solve(s)
        bal = model.balance(s)
        residual = bal.A_f @ X + bal.A_sigma * v**2 - bal.b
        np.testing.assert_allclose(residual, 0.0, atol=1e-5)
        n = robot.num_wheels
        f = X[: 2 * n].reshape(n, 2)
        F = X[2 * n :]
        assert np.all(np.linalg.norm(f, axis=1) <= robot.friction * F + 1e-5)


def test_rolling_compatibility():
    # Ideal rolling (1): every steered wheel's axis passes through the
    # instantaneous centre r(s) + (1/f) j on flat ground.
    path = circle_path(3.0)
    model = ContactModel(path, make_robot())
    s = 0.5 * path.length
    e = model.rolling_directions(s)
    R = path.frame(s)
    centre = path.position(s)[:2] + R[:2, 1] / path.f(s)
    for i, (x, y) in enumerate(make_robot().wheel_positions):
        p = path.position(s)[:2] + x * R[:2, 0] + y * R[:2, 1]
        direction = e[i, 0] * R[:2, 0] + e[i, 1] * R[:2, 1]
        assert abs(np.dot(direction, centre - p)) < 1e-6


def test_bad_solver_name():
    with pytest.raises(ValueError, match="solver"):
        SkidBoundProgram(Path([[0, 0], [1, 0]]), make_robot(), solver="gurobi")


@pytest.mark.parametrize("kwargs", [dict(), dict(cog_height=0.3)])
def test_scalar_flat_balance_matches_vectorised(kwargs):
    from pfs_drake.model.robot import Wheel

    path = Path([[0, 0], [3, 2], [6, -1], [9, 0]], theta_offset=0.2)
    wheels = [
        Wheel((0.2, 0.12)),
        Wheel((0.2, -0.12), steerable=False, steer_angle=0.1),
        Wheel((-0.2, 0.12), driven=False),
        Wheel((-0.2, -0.12)),
    ]
    robot = make_robot(
        inertia=[[3, 0.1, 0], [0.1, 4, 0.2], [0, 0.2, 32]], wheels=wheels, **kwargs
    )
    dut = ContactModel(path, robot)
    for s in [0.0, 1.3, 4.4, 8.0]:
        fast = dut.balance(s)
        slow = [field[0] for field in dut.balances(np.array([s]))]
        # Same formulas from the same spline: agreement to rounding (r'' = f j
        # holds to the arc-length parametrisation's ~1e-9).
        for name, a, b in zip(
            ["A_f", "A_sigma", "A_sdd", "b", "rolling"],
            [fast.A_f, fast.A_sigma, fast.A_sdd, fast.b, fast.rolling],
            slow,
        ):
            np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-7, err_msg=name)


def test_terrain_skid_bound_at_the_path_ends():
    # On terrain the angular rate comes from finite differences; a stencil
    # reaching past the ends would halve it there and collapse v_skid.
    # v_skid varies around a circle on a slope, but continuously: the value at
    # each end must match its neighbour 1 cm inside (it collapsed ~100x before).
    path = circle_path(3.0, terrain=PlaneTerrain(slope_x=0.05))
    L = path.length
    v = skid_bound_profile(path, make_robot(), [0.0, 0.01, L - 0.01, L])
    np.testing.assert_allclose(v[[0, 3]], v[[1, 2]], rtol=0.02)


def _stalling(program, labels=None):
    """Make `program`'s first try stall: Clarabel with one iteration stops at
    MaxIterations (kIterationLimit) on any machine, the stall the retry
    exists for (the soak's was InsufficientProgress on a near-degenerate
    vertex, too dependent on the last bits to reproduce everywhere)."""
    from pydrake.solvers import ClarabelSolver, SolverOptions

    one = SolverOptions()
    one.SetOption(ClarabelSolver.id(), "max_iter", 1)
    program._options = one
    if labels is not None:  # the retries stall too
        program._retries = [(label, one) for label in labels]
    return program


def test_a_stalled_point_is_solved_by_a_retry():
    path = circle_path(3.0)
    s = np.linspace(0.3, 0.7, 4) * path.length
    robot = make_robot()
    expected = SkidBoundProgram(path, robot).profile(s)
    dut = _stalling(SkidBoundProgram(path, robot))
    # The retries solve the same program to Clarabel's ~1e-8 accuracy.
    np.testing.assert_allclose(dut.profile(s), expected, rtol=1e-6)
    assert [p for p, _ in dut.retried_points] == pytest.approx(list(s))
    assert dut.retried_points[0][1] == "equilibrate_enable=False"
    v, _ = dut.solve(s[1])
    assert v == pytest.approx(expected[1], rel=1e-6)


def test_every_try_is_named_when_all_stall():
    path = circle_path(3.0)
    dut = _stalling(SkidBoundProgram(path, make_robot()), labels=["a=1", "b=2"])
    with pytest.raises(SkidBoundError) as e:
        dut.profile([0.5 * path.length])
    message = str(e.value)
    assert "clarabel returned SolutionResult.kIterationLimit" in message
    assert "with a=1: SolutionResult.kIterationLimit" in message
    assert "with b=2: SolutionResult.kIterationLimit" in message
    assert not dut.retried_points


def test_an_infeasible_point_is_not_retried():
    steep = Path([[0, 0], [10, 0]], terrain=PlaneTerrain(slope_x=0.2))
    dut = SkidBoundProgram(steep, make_robot())
    dut._retries = [("never", None)]  # a retry would fail on None options
    with pytest.raises(SkidBoundError, match=r"Infeasible") as e:
        dut.profile([5.0])
    assert "never" not in str(e.value)


def test_the_soak_scenario_that_stalled_generates_here():
    # head_on-144 of the 2,000-scenario soak (soak.yaml, `--count 2000`):
    # Clarabel stalled at s = 4.776 m (InsufficientProgress) on the machine
    # the soak ran on; whether it stalls depends on the coefficients' last
    # bits, so elsewhere this passes without a retry too: a regression check
    # of the scenario, not a test of the retry (the stalling tests above
    # are, on any machine).
    import copy
    import math
    import os

    from pfs_drake.campaign.families import generate, scenario_entry
    from pfs_drake.campaign.spec import load_campaign

    spec = copy.deepcopy(
        load_campaign(
            os.path.join(
                os.path.dirname(__file__), "..", "diagrams", "campaigns", "soak.yaml"
            )
        )
    )
    total = sum(f.count for f in spec.families)
    for f in spec.families:
        f.count = max(1, math.floor(f.count * 2000 / total))
    fi, k, sid = scenario_entry(spec, 1144)
    assert sid == "head_on-144"
    g = generate(spec, fi, k, 1144, sid)
    v_skid = g.offline.profile.v_skid
    assert np.all(np.isfinite(v_skid)) and np.all(v_skid > 0)
