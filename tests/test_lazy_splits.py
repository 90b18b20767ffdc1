"""The per-obstacle ports of the obstacles' stacked outputs (the estimator
bank's, the true poses, the presences) are built only when something reads
them, and the true poses come from one source per group of obstacles with
equal trajectory breaks (issue 22, the per-tick cost of the diagram).

An unread Demultiplexer or export is not free: Drake notifies each of its n
outputs of every change of its input (the covariances and the true poses
change with the clock, at every integrator stage), and so is a time-dependent
source per obstacle. Leaving the unread ones out and stacking the sources
must change nothing but the list of systems: the oracle is the same scene
simulated the plain way, with every split built, every per-obstacle port
exported and one true-pose source per obstacle (`_plain`), whose log must be
equal bit for bit (the same systems compute the same values in the same
order; a Demultiplexer or Selector only copies, and a stacked
`PiecewisePolynomial` evaluates each entry with its own polynomial, so the
arithmetic is identical, on any CPU). The logged true poses are also checked
against each obstacle's own trajectory evaluated at the logged times.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_st_replan_cost import _scene  # the case study + 11 boxes, some crossing

from pfs_drake.scenario import build_scenario
from pfs_drake.sim import diagram as diagram_module
from pfs_drake.sim import obstacle_ports
from pfs_drake.sim import simulate as simulate_module
from pfs_drake.sim.diagram import MakePfsDiagram
from pfs_drake.sim.simulate import simulate

SPLITS = ("measurements", "estimates", "statuses", "covariances")


def _splits(diagram) -> set[str]:
    return {
        name for name in SPLITS if diagram.HasSubsystemNamed(f"obstacle_{name}_split")
    }


def _recorded(scenario):
    """`scenario` with two recorded obstacles that appear and vanish, with
    breaks of their own (so the true poses come from three sources put in
    order by a Selector, and the presences are stacked too)."""
    template = scenario.obstacles[0]
    rows = {
        "rec_1": [[1.0, 6.0, 3.0, 0.0], [2.0, 6.2, 2.6, 0.1], [7.0, 6.8, -1.0, 0.3]],
        "rec_2": [[0.0, 9.0, -2.0, 0.0], [3.0, 9.1, -1.0, 0.0], [9.0, 9.3, 1.5, 0.1]],
    }
    extra = [
        dataclasses.replace(template, name=name, trajectory=samples)
        for name, samples in rows.items()
    ]
    obstacles = list(scenario.obstacles)
    return dataclasses.replace(
        scenario, obstacles=obstacles[:2] + extra[:1] + obstacles[2:6] + extra[1:]
    )


def _per_obstacle_groups(trajectories):
    """`bank.stack_by_breaks` with every trajectory in a group of its own:
    one source per obstacle, as before the stacking."""
    return [(np.array([j]), traj) for j, traj in enumerate(trajectories)]


def _plain(monkeypatch):
    """Makes the diagrams the plain way: every split built, every
    per-obstacle port exported, one true-pose source per obstacle."""
    original = diagram_module.AddObstacles

    def eager(*args, **kwargs):
        ports = original(*args, **kwargs)
        for suffix in list(ports.lazy):
            ports.per_obstacle(suffix)
        return ports

    monkeypatch.setattr(diagram_module, "AddObstacles", eager)
    monkeypatch.setattr(obstacle_ports, "stack_by_breaks", _per_obstacle_groups)
    monkeypatch.setattr(
        simulate_module,
        "MakePfsDiagram",
        lambda *a, **k: MakePfsDiagram(*a, **{**k, "per_obstacle_exports": True}),
    )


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
    # Without the per-obstacle exports (`run_diagram`'s diagram) nothing is
    # split, and the boxes' true poses (equal breaks) come from one source.
    d, _ = MakePfsDiagram(scenario, "pfs", offline=offline, per_obstacle_exports=False)
    assert _splits(d) == set()
    assert not d.HasSubsystemNamed("obstacle_truths_split")
    assert not any(d.HasOutputPort(f"{p}_3") for p in ("truth", "estimate"))
    assert d.HasOutputPort("truths") and d.HasOutputPort("estimates")
    names = {s.get_name() for s in d.GetSystems()}
    assert {n for n in names if n.startswith("obstacle_truths")} == {
        "obstacle_truths_0"
    }
    # The default diagram keeps every per-obstacle export, split from them.
    d, _ = MakePfsDiagram(_recorded(scenario), "pfs", offline=offline)
    n = len(_recorded(scenario).obstacles)
    for prefix in ("truth", "estimate", "present"):
        assert all(d.HasOutputPort(f"{prefix}_{j}") for j in range(n)), prefix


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


@pytest.mark.parametrize(
    "controller, recorded", [("pfs", False), ("nominal", False), ("pfs", True)]
)
def test_stacked_ports_change_no_log_value(
    case_study, monkeypatch, controller, recorded
):
    scenario, offline = _scene(case_study)
    if recorded:
        scenario = _recorded(scenario)
    fast = simulate(scenario, controller=controller, offline=offline)
    with monkeypatch.context() as m:
        _plain(m)
        plain = simulate(scenario, controller=controller, offline=offline)
    plain_pfs, fast_pfs = (r.diagram.GetSubsystemByName("pfs") for r in (plain, fast))
    assert _splits(plain_pfs) == set(SPLITS)
    assert plain_pfs.HasOutputPort("truth_3") and not fast_pfs.HasOutputPort("truth_3")
    assert _splits(fast_pfs) == set()
    assert fast.columns == plain.columns
    # Bit for bit, nan where nan (see the module docstring).
    np.testing.assert_array_equal(fast.log, plain.log)
    assert fast.summary["alarm_ticks"] == plain.summary["alarm_ticks"]
    if controller == "pfs":  # the scene exercises the alarm
        assert fast.summary["alarm_ticks"] > 0
    # The logged true poses are each obstacle's trajectory at the logged time.
    built = build_scenario(scenario, offline)
    times, truths = fast.run.log("truths")
    for j, motion in enumerate(built.motions):
        trajectory = motion.trajectory(fast.handles.t_end)
        expected = np.column_stack([trajectory.value(t)[:, 0] for t in times])
        np.testing.assert_array_equal(truths[3 * j : 3 * j + 3], expected)
        np.testing.assert_array_equal(fast.run.log(f"truth_{j}")[1], expected)
    if recorded:
        present = fast.run.log("presents")[1]
        assert set(np.unique(present)) == {0.0, 1.0}
