"""The per-obstacle splits of the estimator bank's stacked outputs are built
only when something reads them (issue 22, the per-tick cost of the 1-D
diagram).

An unread Demultiplexer is not free: Drake notifies each of its n outputs of
every change of its input (the covariances change with the clock, at every
integrator stage). Leaving the unread ones out must change nothing but the
list of systems: the oracle is the same scene simulated with all four splits
built, as before (`ObstaclePorts.per_obstacle` called for every suffix), whose
log must be equal bit for bit (the same systems compute the same values in the
same order; a Demultiplexer only copies, and none is read in the lazy
diagram, so the arithmetic is identical, on any CPU).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_st_replan_cost import _scene  # the case study + 11 boxes, some crossing

from pfs_drake.sim import diagram as diagram_module
from pfs_drake.sim.diagram import MakePfsDiagram
from pfs_drake.sim.simulate import simulate

SPLITS = ("measurements", "estimates", "statuses", "covariances")


def _splits(diagram) -> set[str]:
    return {
        name for name in SPLITS if diagram.HasSubsystemNamed(f"obstacle_{name}_split")
    }


def _eager(monkeypatch):
    """Makes `AddObstacles` build all four splits (the diagram before)."""
    original = diagram_module.AddObstacles

    def eager(*args, **kwargs):
        ports = original(*args, **kwargs)
        if ports.lazy:
            for suffix in ("measurement", "status", "covariance"):
                ports.per_obstacle(suffix)
        return ports

    monkeypatch.setattr(diagram_module, "AddObstacles", eager)


def test_only_read_splits_are_built(case_study):
    scenario, offline = _scene(case_study)
    for controller in ("pfs", "nominal", "cbf_filter"):
        d, _ = MakePfsDiagram(scenario, controller, offline=offline)
        # `estimate_{j}` is exported per obstacle: its split stays.
        assert _splits(d) == {"estimates"}, controller
        assert d.HasOutputPort("estimate_3")
    # The s-t planner reads every obstacle's estimate, covariance and status
    # (and, with some settings, its measurement): exactly those are split.
    d, _ = MakePfsDiagram(scenario, "st_planner", offline=offline)
    ctrl = d.GetSubsystemByName("pfs_controller")
    read = {
        name
        for name, suffix in zip(
            SPLITS, ("measurement", "estimate", "status", "covariance")
        )
        if ctrl.HasInputPort(f"obstacle_0_{suffix}")
    }
    assert {"estimates", "statuses", "covariances"} <= read
    assert _splits(d) == read
    # With true obstacles there is no estimator bank, so no split at all.
    options = diagram_module.DiagramOptions(true_obstacles=True)
    d, _ = MakePfsDiagram(scenario, "pfs", offline=offline, options=options)
    assert _splits(d) == set()


def test_per_obstacle_ports_split_once(case_study):
    """`per_obstacle` builds a split on its first call and returns the same
    ports afterwards (no second Demultiplexer of the same name)."""
    from pydrake.systems.framework import DiagramBuilder

    from pfs_drake.scenario import build_scenario

    built = build_scenario(*_scene(case_study))
    builder = DiagramBuilder()
    ports = diagram_module.AddObstacles(builder, built, 10.0, False)
    first = ports.per_obstacle("covariance")
    again = ports.per_obstacle("covariance")
    assert first is again and len(first) == len(built.motions)
    assert [p.size() for p in first] == [64] * len(built.motions)


@pytest.mark.parametrize("controller", ["pfs", "nominal"])
def test_unread_splits_change_no_log_value(case_study, monkeypatch, controller):
    scenario, offline = _scene(case_study)
    lazy = simulate(scenario, controller=controller, offline=offline)
    with monkeypatch.context() as m:
        _eager(m)
        eager = simulate(scenario, controller=controller, offline=offline)
    assert _splits(eager.diagram.GetSubsystemByName("pfs")) == set(SPLITS)
    assert _splits(lazy.diagram.GetSubsystemByName("pfs")) == {"estimates"}
    assert lazy.columns == eager.columns
    # Bit for bit, nan where nan (see the module docstring).
    np.testing.assert_array_equal(lazy.log, eager.log)
    assert lazy.summary["alarm_ticks"] == eager.summary["alarm_ticks"]
    if controller == "pfs":  # the scene exercises the alarm
        assert lazy.summary["alarm_ticks"] > 0
