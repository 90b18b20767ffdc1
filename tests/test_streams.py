"""The sensors' random streams in one system (`estimation.streams`, issue 22)
against Drake's `RandomSource`, which they replace in `run_diagram`.

Oracles: Drake itself. Each stream must equal, value for value and bit for
bit, what a `RandomSource` of the same distribution and size holds after
`SetRandomContext` and after each of its periodic updates (both are
deterministic code on the same machine: a 32-bit Mersenne Twister, the same
IEEE operations, the same C library `log`). Then the closed loop: a scene
with noise, random drops and random outliers simulated by `simulate` (one
`SensorStreams`) and by the plain diagram (two or three RandomSources per
obstacle, seeded by `SetRandomContext`) must give the same log bit for bit.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import RandomSource
from test_st_replan_cost import _scene  # the case study + 11 boxes, some crossing

from pfs_drake.estimation.bank import STREAMS_NAME
from pfs_drake.estimation.streams import (
    SensorStreams,
    gaussian_draws,
    uniform_draws,
)
from pfs_drake.scenario import effective_random_seed
from pfs_drake.sim import simulate as simulate_module
from pfs_drake.sim.diagram import MakePfsDiagram
from pfs_drake.sim.simulate import simulate

PERIOD = 0.05

# SensorStreams reproduces libstdc++'s distributions, which Drake's Linux
# wheels sample through; its macOS wheels use libc++, whose
# std::normal_distribution and generate_canonical are different algorithms,
# so RandomSource's values differ there (the streams themselves do not).
libstdcxx = pytest.mark.skipif(
    sys.platform != "linux",
    reason="Drake's RandomSource samples through libstdc++ only on Linux",
)


def _drake_stream(
    distribution, size: int, seed: int, samples: int, t0: float = 0.0
) -> np.ndarray:
    """What a RandomSource seeded with `SetRandomContext(RandomGenerator(seed))`
    holds at time t0 + (k + 1/2) period, k = 0, 1, ..., after starting at t0:
    (samples, size)."""
    source = RandomSource(distribution, size, PERIOD)
    simulator = Simulator(source)
    context = simulator.get_mutable_context()
    context.SetTime(t0)
    source.SetRandomContext(context, RandomGenerator(seed))
    simulator.Initialize()
    values = []
    for k in range(samples):
        simulator.AdvanceTo(t0 + (k + 0.5) * PERIOD)
        values.append(context.get_discrete_state_vector().CopyToVector())
    return np.array(values)


def _seeding_sample(distribution, size: int, seed: int) -> np.ndarray:
    """What the RandomSource holds right after `SetRandomContext`."""
    source = RandomSource(distribution, size, PERIOD)
    context = source.CreateDefaultContext()
    source.SetRandomContext(context, RandomGenerator(seed))
    return context.get_discrete_state_vector().CopyToVector()


@libstdcxx
@pytest.mark.parametrize("seed", [0, 1, 5489, 2**32 - 1])
@pytest.mark.parametrize(
    "distribution, draws, size",
    [
        (RandomDistribution.kGaussian, gaussian_draws, 3),
        (RandomDistribution.kUniform, uniform_draws, 1),
        (RandomDistribution.kUniform, uniform_draws, 3),
    ],
)
def test_draws_equal_drakes_random_source(distribution, draws, size, seed):
    expected = np.concatenate(
        [
            _seeding_sample(distribution, size, seed),
            _drake_stream(distribution, size, seed, 250).reshape(-1),
        ]
    )
    # The source's seed is one draw of the generator it is given.
    mine = draws(RandomGenerator(seed)(), len(expected))
    np.testing.assert_array_equal(mine, expected)


@pytest.mark.parametrize("t0", [0.0, 0.02, 0.35])
def test_sensor_streams_hold_each_sources_values(t0):
    """Between the update instants k period (from the start time t0 on, t0
    included when it is one) the system shows what each source holds (at an
    instant itself, what the source holds after its update, which the sensor
    bank's update of that instant reads: the closed-loop test below)."""
    kinds = [
        ("noise", 3, RandomDistribution.kGaussian),
        ("drop_draw", 1, RandomDistribution.kUniform),
    ]
    n, horizon = 3, t0 + 2.0
    dut = SensorStreams(kinds, n, PERIOD, horizon)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    context.SetTime(t0)
    with pytest.raises(RuntimeError, match="not seeded"):
        dut.GetOutputPort("noise").Eval(context)
    with pytest.raises(ValueError, match="seeds: expected 6"):
        dut.SetSeeds(context, [1, 2])
    seeds = [11, 12, 13, 14, 15, 16]
    # SetSeeds takes the sources' own seeds: one draw of each generator.
    dut.SetSeeds(context, [RandomGenerator(s)() for s in seeds])
    samples = 30
    streams = {
        (j, name): _drake_stream(dist, size, seeds[2 * j + k], samples, t0)
        for j in range(n)
        for k, (name, size, dist) in enumerate(kinds)
    }
    simulator.Initialize()
    for i in range(samples):
        simulator.AdvanceTo(t0 + (i + 0.5) * PERIOD)
        for name, size, _ in kinds:
            got = dut.GetOutputPort(name).Eval(context).reshape(n, size)
            for j in range(n):
                np.testing.assert_array_equal(got[j], streams[j, name][i])
    with pytest.raises(RuntimeError, match="horizon"):
        simulator.AdvanceTo(horizon + 1.0)
        dut.GetOutputPort("noise").Eval(context)


def _noisy(scenario):
    """`scenario` with random drops and random outliers (the third stream)."""
    sensor = dataclasses.replace(
        scenario.sensor, drop_probability=0.2, outlier_rate_hz=1.5
    )
    return dataclasses.replace(scenario, sensor=sensor)


@libstdcxx
@pytest.mark.parametrize("noisy", [False, True])
def test_simulation_equals_the_diagram_with_random_sources(
    case_study, monkeypatch, noisy
):
    scenario, offline = _scene(case_study)
    if noisy:
        scenario = _noisy(scenario)
    fast = simulate(scenario, controller="pfs", offline=offline)
    assert fast.diagram.GetSubsystemByName("pfs").HasSubsystemNamed(STREAMS_NAME)
    with monkeypatch.context() as m:
        m.setattr(
            simulate_module,
            "MakePfsDiagram",
            lambda *a, **k: MakePfsDiagram(*a, **{**k, "sensor_streams": False}),
        )
        plain = simulate(scenario, controller="pfs", offline=offline)
    pfs = plain.diagram.GetSubsystemByName("pfs")
    assert not pfs.HasSubsystemNamed(STREAMS_NAME)
    assert pfs.HasSubsystemNamed("sensor_3_drop_draw")
    assert fast.columns == plain.columns
    np.testing.assert_array_equal(fast.log, plain.log)
    # The scene exercises the streams: estimates move with the noise.
    assert fast.summary["alarm_ticks"] > 0
    if noisy:
        # Another seed gives other numbers (the streams follow the seed).
        other = simulate(
            dataclasses.replace(
                scenario, random_seed=effective_random_seed(scenario) + 1
            ),
            controller="pfs",
            offline=offline,
        )
        assert not np.array_equal(other.log, fast.log)
