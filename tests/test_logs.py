"""One logger for all of a run's outputs (`sim.logs.LogOutputs`, `OutputLog`).

Oracle: in one diagram, every exported output of the case study's PFS
diagram is also logged by a logger of its own, as `simulate` did before
(one `VectorLogSink` per port); both publish at the same instants and read
the same cached outputs, so the rows of the one log must equal each port's
log bit for bit (the Multiplexer only copies), with the same sample times.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from pfs_drake.sim.diagram import MakePfsDiagram
from pfs_drake.sim.logs import LogOutputs, OutputLog
from pfs_drake.sim.simulate import simulate

T_END = 4.0  # [s]: past the alarm onset (3.28 s), so every output moves


@pytest.fixture(scope="module")
def logged(case_study):
    scenario, offline = case_study
    scenario = dataclasses.replace(
        scenario,
        controller=dataclasses.replace(
            scenario.controller, allocation_formulation="socp"
        ),
    )
    pfs, _ = MakePfsDiagram(scenario, offline=offline, per_obstacle_exports=False)
    builder = DiagramBuilder()
    builder.AddSystem(pfs)
    period = scenario.controller.period
    ports = [pfs.get_output_port(i) for i in range(pfs.num_output_ports())]
    own = {
        p.get_name(): LogVectorOutput(p, builder, publish_period=period) for p in ports
    }
    logger, rows = LogOutputs(builder, ports, period)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(scenario.simulator.drake_config(), simulator)
    simulator.Initialize()
    simulator.AdvanceTo(T_END)
    context = simulator.get_context()
    return own, OutputLog(logger, rows, context), context


def test_one_log_equals_a_logger_per_port(logged):
    own, dut, context = logged
    assert len(own) > 10
    for name, logger in own.items():
        log = logger.FindLog(context)
        times, data = dut.read(name)
        np.testing.assert_array_equal(times, log.sample_times(), err_msg=name)
        np.testing.assert_array_equal(data, log.data(), err_msg=name)
        assert name in dut


def test_log_is_read_only(logged):
    _, dut, _ = logged
    times, data = dut.read("state")
    # The rows are views of one array shared by every port's read.
    with pytest.raises(ValueError):
        data[0, 0] = 1.0
    with pytest.raises(ValueError):
        times[0] = 1.0
    assert "no_such_port" not in dut


def test_run_log_names_a_missing_output(case_study):
    scenario, offline = case_study
    run = simulate(scenario, offline=offline).run
    assert run.has_log("tick") and run.has_log("truth_0")
    assert not run.has_log("wheel_spin")
    with pytest.raises(KeyError, match="wheel_spin"):
        run.log("wheel_spin")
    # The diagram holds one logger, of a Multiplexer of the logged outputs.
    names = [s.get_name() for s in run.diagram.GetSystems()]
    assert names.count("log") == 1 and "log_mux" in names
