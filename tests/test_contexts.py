"""Two contexts of one diagram do not interfere (issue 9).

Systems keep nothing in Python attributes between calls: per-tick values live
in the context (discrete state, cache entries), and the solver programs the
systems hold are workspaces whose coefficients are all overwritten before
every solve. Oracle: the same diagram simulated in two contexts (different
sensor seeds), advanced alternately in short chunks, must log exactly what
each context logs when simulated alone. The run covers the alarm onset
(3.28 s), the wheel allocation with the NLP warm-started from the context's
previous tick, and the friction saturation (two SOCPs per tick).
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from pfs_drake.scenario import load_scenario, plan_offline
from pfs_drake.sim.diagram import MakePfsDiagram

SCENARIO = (
    Path(__file__).resolve().parents[1]
    / "diagrams"
    / "scenarios"
    / "kyriakopoulos1993.yaml"
)
T_END, CHUNK = 3.6, 0.15
SEEDS = (0, 7)


@pytest.fixture(scope="module")
def diagram():
    base = load_scenario(str(SCENARIO))
    scenario = dataclasses.replace(
        base,
        controller=dataclasses.replace(
            base.controller, allocation_formulation="nlp", saturation="friction"
        ),
    )
    pfs, _ = MakePfsDiagram(scenario, offline=plan_offline(scenario))
    # Every exported output logged at the control period, as `simulate` does.
    builder = DiagramBuilder()
    builder.AddSystem(pfs)
    loggers = {}
    for i in range(pfs.num_output_ports()):
        port = pfs.get_output_port(i)
        loggers[port.get_name()] = LogVectorOutput(
            port, builder, publish_period=scenario.controller.period
        )
    return scenario, builder.Build(), loggers


def _simulator(scenario, diagram, seed):
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator.drake_config(), simulator)
    diagram.SetRandomContext(simulator.get_mutable_context(), RandomGenerator(seed))
    simulator.Initialize()
    return simulator


def _logs(loggers, simulator):
    context = simulator.get_context()
    return {
        name: logger.FindLog(context).data().copy() for name, logger in loggers.items()
    }


def test_two_contexts_interleaved_equal_separate_runs(diagram):
    scenario, dut, loggers = diagram
    # Both ways advance through the same times (AdvanceTo ends an integrator
    # step), so they differ only in the interleaving.
    stops = [CHUNK * k for k in range(1, round(T_END / CHUNK) + 1)]
    separate = []
    for seed in SEEDS:
        simulator = _simulator(scenario, dut, seed)
        for t in stops:
            simulator.AdvanceTo(t)
        separate.append(_logs(loggers, simulator))
    simulators = [_simulator(scenario, dut, seed) for seed in SEEDS]
    for t in stops:
        for simulator in simulators:
            simulator.AdvanceTo(t)
    interleaved = [_logs(loggers, simulator) for simulator in simulators]
    # The seeds give different runs (else the test could not see a leak) ...
    assert not np.array_equal(separate[0]["estimate_0"], separate[1]["estimate_0"])
    assert np.any(separate[0]["mode"] > 0.5), "the run must reach the alarm"
    assert np.any(np.isfinite(separate[0]["allocation_margin_min"]))
    for alone, mixed in zip(separate, interleaved):
        assert alone.keys() == mixed.keys()
        for name in alone:
            # ... and each context's logs are exactly those of its own run.
            np.testing.assert_array_equal(mixed[name], alone[name], err_msg=name)
