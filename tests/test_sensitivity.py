"""The round-off tooling: input perturbation, deviations, kernel environments
(pfs_drake/verification/sensitivity.py), which the reference tests' stated
tolerances and the CI matrix (tests/run_reference_matrix.py) rest on."""

import math

import numpy as np
import pytest

from pfs_drake.verification.sensitivity import (
    KERNEL_CONFIGS,
    column_deviation,
    kernel_environment,
    perturb_scenario,
    row_deviation,
)


def test_perturbation_is_a_few_ulps_of_the_physical_inputs_only(case_study):
    scenario, _ = case_study
    dut = perturb_scenario(scenario, 1e-15, seed=7)
    # Same seed, same scenario; another seed, another one.
    assert perturb_scenario(scenario, 1e-15, seed=7) == dut
    assert perturb_scenario(scenario, 1e-15, seed=8) != dut
    assert perturb_scenario(scenario, 0.0, seed=7) == scenario
    # Each physical input moved by exactly rel (to rounding), zeros kept.
    pairs = [
        (dut.robot.mass, scenario.robot.mass),
        (dut.robot.friction, scenario.robot.friction),
        (dut.controller.K_p, scenario.controller.K_p),
        (dut.controller.mu_alarm, scenario.controller.mu_alarm),
        (dut.plan.nominal_final_time, scenario.plan.nominal_final_time),
        *zip(np.ravel(dut.path.waypoints), np.ravel(scenario.path.waypoints)),
        *zip(dut.obstacles[0].acceleration, scenario.obstacles[0].acceleration),
    ]
    moved = 0
    for a, b in pairs:
        # 1e-15 relative, within the rounding of the product (one ulp).
        assert abs(abs(a / b - 1.0) - 1e-15) <= 2.3e-16, (a, b)
        moved += a != b
    assert moved == len(pairs)
    assert dut.plan.v_start == 0.0 and dut.obstacles[0].yaw == 0.0
    # Timing, grids, seeds and choices are not inputs to perturb.
    assert dut.controller.period == scenario.controller.period
    assert dut.sensor == scenario.sensor
    assert dut.simulator == scenario.simulator
    assert dut.plan.grid_points == scenario.plan.grid_points
    assert dut.controller.saturation == scenario.controller.saturation


def test_a_value_at_its_bound_is_perturbed_inwards(case_study):
    """robot.c1 = 1 is the top of its declared range (0, 1]: every seed moves
    it down (or keeps it), never out of its envelope."""
    scenario, _ = case_study
    assert scenario.robot.c1 == 1.0
    for seed in range(20):
        c1 = perturb_scenario(scenario, 1e-15, seed).robot.c1
        assert 1.0 - 2e-15 <= c1 <= 1.0, (seed, c1)


@pytest.mark.parametrize("rel", [-1e-15, 1e-3, math.nan, math.inf])
def test_perturbation_refuses_what_is_no_round_off(case_study, rel):
    with pytest.raises(ValueError, match=r"rel: .* is outside \[0, 1e-6\]"):
        perturb_scenario(case_study[0], rel, seed=0)


def test_deviations_treat_infinities_and_nans_as_values():
    a = np.array([[1.0, np.inf, np.nan, 2.0], [0.5, -np.inf, 1.0, np.nan]])
    b = np.array([[1.5, np.inf, np.nan, 2.0], [0.5, np.inf, np.nan, 3.0]])
    np.testing.assert_array_equal(
        row_deviation(a, b), [[0.5, 0.0, 0.0, 0.0], [0.0, np.inf, np.inf, np.inf]]
    )
    np.testing.assert_array_equal(column_deviation(a, b), [0.5, np.inf, np.inf, np.inf])
    with pytest.raises(ValueError, match="shapes differ"):
        column_deviation(a, b[:1])


def test_kernel_environments_force_and_remove():
    base = {"OPENBLAS_CORETYPE": "Haswell", "PATH": "/bin"}
    native = kernel_environment("native", base)
    assert "OPENBLAS_CORETYPE" not in native and native["PATH"] == "/bin"
    no_avx2 = kernel_environment("sandybridge-no-avx2", base)
    assert no_avx2["OPENBLAS_CORETYPE"] == "Sandybridge"
    assert {"X86_V3", "X86_V4"} <= set(no_avx2["NPY_DISABLE_CPU_FEATURES"].split())
    assert base == {"OPENBLAS_CORETYPE": "Haswell", "PATH": "/bin"}
    assert set(KERNEL_CONFIGS) >= {"native", "haswell", "sandybridge-no-avx512"}
