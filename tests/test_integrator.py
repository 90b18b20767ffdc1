"""The default integrator settings against a tight-accuracy run (issue 11).

The path dynamics M(s) vdot + a(s) v^2 + m g z'(s) = u are smooth between
control ticks, where u is held (the saturation reads the controller's held
sample), so the error-controlled RK3 takes one step per 10 ms tick: its error
estimate there stays far below the scenario's accuracy (1e-6), and `max_step`
(0.1 s) never binds. Oracle: the same diagram with accuracy 1e-10, where the
error control cuts the steps (about 3x the derivative evaluations).

Bound (stated in the scenario YAML): on the case study, without the wheel
allocation (whose half-period ticks would halve the steps and hide the
choice), |s - s_ref| and |v - v_ref| stay below 1e-7 m, m/s on every row
(measured 2.0e-9 m, 1.7e-9 m/s), the applied u below 1e-5 N (measured
1.3e-7 N), and the discrete decisions (mode, saturation, arrival row) are the
same. 1e-7 m is 5e-6 of the arrival tolerance (2 cm).

The faster alternative a scenario can choose (`integrator: runge_kutta2`,
`max_step` = the control period: Drake's fixed-step explicit midpoint rule,
one step per tick, two derivative evaluations instead of RK3's three or
four; ~10 % less wall time on the case study, `analysis/bench_simulate.py`)
is second order: its local error per 10 ms step is O(h^3). Bound on the same
comparison: |s - s_ref|, |v - v_ref| below 5e-6 m, m/s (measured 5.7e-7 m,
7.2e-7 m/s: 2.5e-4 of the sensor's 2 cm noise), u below 1e-3 N, u_cmd below
1e-2 N (measured 3.7e-5 N and 7.8e-4 N; the command's gain on the distance's
gradient near the obstacle amplifies the state error), and the same discrete
decisions and arrival row.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pfs_drake.scenario import load_scenario, plan_offline
from pfs_drake.sim.simulate import simulate

SCENARIO = (
    Path(__file__).resolve().parents[1]
    / "diagrams"
    / "scenarios"
    / "kyriakopoulos1993.yaml"
)


@pytest.fixture(scope="module")
def case():
    """The case study without allocation, and its off-line plan."""
    base = load_scenario(str(SCENARIO))
    base = dataclasses.replace(
        base,
        controller=dataclasses.replace(base.controller, allocation_formulation="none"),
    )
    return base, plan_offline(base)


@pytest.fixture(scope="module")
def runs(case):
    base, offline = case
    tight = dataclasses.replace(
        base, simulator=dataclasses.replace(base.simulator, accuracy=1e-10)
    )
    return (
        simulate(base, controller="pfs", offline=offline),
        simulate(tight, controller="pfs", offline=offline),
    )


def assert_close_run(dut, ref, **bounds):
    """The columns in `bounds` within their bound of the reference run's on
    every row, and the same discrete decisions and arrival row."""
    assert dut.log.shape == ref.log.shape
    for name, bound in bounds.items():
        err = np.max(np.abs(dut.column(name) - ref.column(name)))
        assert err <= bound, f"{name}: {err:.3g} > {bound:g}"
    for name in ("mode", "saturated"):
        np.testing.assert_array_equal(dut.column(name), ref.column(name))
    assert dut.summary["final_time"] == ref.summary["final_time"]


def test_default_integrator_matches_accuracy_1e_10(runs):
    dut, ref = runs
    assert_close_run(dut, ref, s=1e-7, v=1e-7, u=1e-5, u_cmd=1e-5)


def test_fixed_step_midpoint_at_the_tick_matches_accuracy_1e_10(case, runs):
    base, offline = case
    _, ref = runs
    midpoint = dataclasses.replace(
        base,
        simulator=dataclasses.replace(
            base.simulator,
            integration_scheme="runge_kutta2",
            max_step_size=base.controller.period,
        ),
    )
    dut = simulate(midpoint, controller="pfs", offline=offline)
    assert_close_run(dut, ref, s=5e-6, v=5e-6, u=1e-3, u_cmd=1e-2)
