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
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pfs_drake.offline.plan import plan_offline
from pfs_drake.scenario import load_scenario
from pfs_drake.sim.simulate import simulate

SCENARIO = (
    Path(__file__).resolve().parents[1]
    / "diagrams"
    / "scenarios"
    / "kyriakopoulos1993.yaml"
)


@pytest.fixture(scope="module")
def runs():
    base = load_scenario(str(SCENARIO))
    base = dataclasses.replace(
        base,
        controller=dataclasses.replace(base.controller, allocation_formulation="none"),
    )
    tight = dataclasses.replace(
        base, simulator=dataclasses.replace(base.simulator, accuracy=1e-10)
    )
    offline = plan_offline(base)
    return (
        simulate(base, controller="pfs", offline=offline),
        simulate(tight, controller="pfs", offline=offline),
    )


def test_default_integrator_matches_accuracy_1e_10(runs):
    dut, ref = runs
    assert dut.log.shape == ref.log.shape
    for name, bound in (("s", 1e-7), ("v", 1e-7), ("u", 1e-5), ("u_cmd", 1e-5)):
        err = np.max(np.abs(dut.column(name) - ref.column(name)))
        assert err <= bound, f"{name}: {err:.3g} > {bound:g}"
    for name in ("mode", "saturated"):
        np.testing.assert_array_equal(dut.column(name), ref.column(name))
    assert dut.summary["final_time"] == ref.summary["final_time"]
