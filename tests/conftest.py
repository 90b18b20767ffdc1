"""Shared fixtures: a seeded RNG, the case study, and the robots and paths the
tests reuse; and the grouping that lets pytest-xdist run the suite on every
core without computing a shared fixture twice (`pytest_collection_modifyitems`).
"""

import contextlib
import dataclasses
import io
import json
import os

import numpy as np
import pytest

from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot, Wheel
from pfs_drake.scenario import load_scenario, plan_offline

CASE_STUDY = os.path.join(
    os.path.dirname(__file__), "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml"
)

BOX = [[-0.26, -0.15], [0.26, -0.15], [0.26, 0.15], [-0.26, 0.15]]


def with_boxes(scenario, boxes):
    """The case-study `scenario` (allocation none) with its obstacle plus
    copies of it at `boxes`: (name, centre [m] (2,), velocity [m/s] (2,))
    each, at constant velocity (the many-obstacle scenes of the planner's
    and the classifier's closed-loop checks)."""
    box = scenario.obstacles[0]
    extras = [
        dataclasses.replace(
            box,
            name=name,
            position=[float(c) for c in centre],
            velocity=[float(v) for v in velocity],
            acceleration=[0.0, 0.0],
        )
        for name, centre, velocity in boxes
    ]
    return dataclasses.replace(
        scenario,
        obstacles=[box, *extras],
        controller=dataclasses.replace(
            scenario.controller, allocation_formulation="none"
        ),
    )


def make_robot(**overrides) -> Robot:
    """The case-study robot (spec section 4) with a reconstructed 4-wheel layout."""
    params = dict(
        mass=60.0,
        inertia=32.0,
        footprint=BOX,
        wheels=[Wheel((x, y)) for x in (0.2, -0.2) for y in (0.12, -0.12)],
        cog_height=0.0,
        friction=0.12,
        wheel_force_max=35.0,
        wheel_brake_max=15.0,
        top_speed=8.0,
    )
    params.update(overrides)
    return Robot(**params)


def circle_path(
    R: float, sweep: float = 1.5 * np.pi, n: int = 49, terrain=None
) -> Path:
    """A circular arc of radius R [m] through n waypoints, not-a-knot ends."""
    th = np.linspace(0.0, sweep, n)
    return Path(
        np.column_stack([R * np.cos(th), R * np.sin(th)]),
        end_curvature="free",
        terrain=terrain,
    )


# A small, fast variant of the case study for end-to-end CLI runs: a 2.3 m
# path, the time-optimal plan (~2 s), 200 grid points, no wheel allocation.
SHORT_CASE_EDITS = {
    "  waypoints: [[0.5, 0.5], [2.9, 2.3], [5.3, 5.3], [8.91, 7.11], [12.51, 7.71]]": (
        "  waypoints: [[0.5, 0.5], [1.5, 1.0], [2.6, 1.3]]"
    ),
    "  grid_points: 1000": "  grid_points: 200",
    "  nominal_final_time: 12.1753\n": "",
    "    position: [4.0, 7.0]": "    position: [1.6, 2.2]",
    "    velocity: [0.04, -0.075]": "    velocity: [0.0, -0.3]",
    "    acceleration: [0.094, -0.041]": "    acceleration: [0.0, 0.0]",
    "  allocation_formulation: socp": "  allocation_formulation: none",
    "  allocation_period: 0.01\n": "",
    "  time_limit: 30.0": "  time_limit: 5.0",
}


# The reference tests' round-off check (.ci/run): with PFS_TEST_PERTURB_INPUTS
# set to "REL:SEED" (e.g. "1e-15:1"), the case study's physical inputs are
# scaled by 1 +- REL (pfs_drake.verification.sensitivity.perturb_scenario), so
# that every kernel takes another rounding path; the references must still
# match within their stated tolerances (tests/test_reference_outputs.py).
PERTURB_ENV = "PFS_TEST_PERTURB_INPUTS"


def case_study_perturbation() -> tuple[float, int] | None:
    """(rel, seed) from PFS_TEST_PERTURB_INPUTS, or None when it is unset."""
    text = os.environ.get(PERTURB_ENV, "").strip()
    if not text:
        return None
    try:
        rel, seed = text.split(":")
        return float(rel), int(seed)
    except ValueError:
        raise pytest.UsageError(
            f"{PERTURB_ENV}={text!r}: expected REL:SEED, e.g. 1e-15:1"
        ) from None


def load_case_study():
    """The case study's Scenario, perturbed when PFS_TEST_PERTURB_INPUTS asks."""
    scenario = load_scenario(CASE_STUDY)
    perturbation = case_study_perturbation()
    if perturbation is not None:
        from pfs_drake.verification.sensitivity import perturb_scenario

        scenario = perturb_scenario(scenario, *perturbation)
    return scenario


def short_case_text() -> str:
    """The text of the small case-study variant (see SHORT_CASE_EDITS)."""
    text = open(CASE_STUDY).read()
    for a, b in SHORT_CASE_EDITS.items():
        assert a in text, a
        text = text.replace(a, b, 1)
    return text


@pytest.fixture(scope="session")
def case_study():
    """(Scenario, OfflinePlan) of the case study, planned once per test session.

    Shared by every module: tests must not mutate it (use
    `dataclasses.replace` for variants, as they do).
    """
    scenario = load_case_study()
    return scenario, plan_offline(scenario)


@pytest.fixture(scope="session")
def case_study_runs(case_study):
    """{controller: SimulationResult} of `simulate` on the case study as
    shipped, for "nominal" and "pfs", run once per session and shared by the
    diagram tests, the verification's own-run test and the reference-log test
    (read only: nothing may mutate a result)."""
    from pfs_drake.sim.simulate import simulate

    scenario, offline = case_study
    return {
        c: simulate(scenario, controller=c, offline=offline) for c in ("nominal", "pfs")
    }


@pytest.fixture(scope="session")
def case_study_verified(tmp_path_factory):
    """One `pfs-drake verify` run of the case study (the expensive part),
    shared by the verification tests and the reference-output test:
    (exit code, output folder, lyapunov.json, printed text).

    The scenario file is the shipped one with the settings the stored
    reference report was written with (`controller.allocation_timing:
    after_tick`, `simulator.max_step_size: 0.01`), so that the command's report
    is compared with it exactly (tests/test_reference_outputs.py); everything
    else is the shipped file, byte for byte. The shipped timing (with_tick)
    ends the run 5 ms later (12.040 s instead of 12.035 s, MakePfsDiagram),
    which moves the report's samples of the run; max_step_size 0.1 s moves its
    numbers by integrator round-off (tests/test_integrator.py)."""
    from pfs_drake.app.cli import main

    with open(CASE_STUDY) as f:
        text = f.read()
    for old, new in (
        ("\ncontroller:\n", "\ncontroller:\n  allocation_timing: after_tick\n"),
        ("\n  max_step_size: 0.1\n", "\n  max_step_size: 0.01\n"),
    ):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    assert text.count("allocation_timing") == 1
    root = tmp_path_factory.mktemp("verify")
    variant = root / "kyriakopoulos1993.yaml"
    variant.write_text(text)
    perturbation = case_study_perturbation()
    if perturbation is not None:
        from pfs_drake.campaign.spec import dump_scenario
        from pfs_drake.verification.sensitivity import perturb_scenario

        variant.write_text(
            dump_scenario(perturb_scenario(load_scenario(variant), *perturbation))
        )
    out = root / "k93"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["verify", str(variant), "--out", str(out)])
    return (
        code,
        out,
        json.loads((out / "lyapunov.json").read_text()),
        printed.getvalue(),
    )


# -- running on several cores (pytest-xdist, `--dist loadgroup`) -------------------

# Module- and session-scoped fixtures that cost seconds each, heaviest first.
# xdist runs each worker as its own session, so a fixture used by tests on two
# workers is computed twice. Every test using one of these (directly or through
# another fixture) is put in one `xdist_group` with every other test using it
# (or using a fixture of another test of the group), so the group runs on one
# worker and the fixture is computed once. Cheap shared fixtures
# (`case_study`: the off-line plan, ~0.3 s) are left out: they are computed
# once per worker, and the tests using them spread over the workers.
SHARED_FIXTURES = (
    "case_study_verified",
    "soak_totals",
    "run_dir",
    "case_study_runs",
    "runs",
    "friction_run",
    "serial_run",
    "crossing_case",
    "diagram",
    "case_study_out",
    "case_bands",
    "plain",
    "nominal_log",
    "straight",
)


def _shared_fixtures(item) -> list[str]:
    """The SHARED_FIXTURES `item` uses, as `module::name` (two modules may
    each have a module fixture of one name: those are different values)."""
    defs = getattr(item, "_fixtureinfo", None)
    if defs is None:
        return []
    found = []
    for name in item.fixturenames:
        if name in SHARED_FIXTURES and name in defs.name2fixturedefs:
            fixturedef = defs.name2fixturedefs[name][-1]
            if fixturedef.scope in ("module", "session", "package"):
                where = fixturedef.baseid if fixturedef.scope != "session" else ""
                found.append(f"{where}::{name}")
    return found


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark the tests sharing an expensive fixture with one `xdist_group`
    (connected components: tests sharing any such fixture, transitively) and
    move those groups to the front, heaviest first.

    xdist hands work units (a group, or one ungrouped test) to the workers in
    collection order as they free up: the long groups started first leave
    the many short tests to fill the gaps at the end, instead of one worker
    finishing a long group while the other is idle. Without xdist (`-p
    no:xdist`, `-n 0`) the markers are inert and only the order changes.
    """
    parent: dict[str, str] = {}

    def find(x: str) -> str:
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    uses = {id(item): _shared_fixtures(item) for item in items}
    for keys in uses.values():
        for other in keys[1:]:
            parent[find(other)] = find(keys[0])

    def rank(key: str) -> int:
        return SHARED_FIXTURES.index(key.rsplit("::", 1)[1])

    # A group's rank is that of its heaviest fixture.
    group_rank: dict[str, int] = {}
    for keys in uses.values():
        for key in keys:
            root = find(key)
            group_rank[root] = min(
                group_rank.get(root, len(SHARED_FIXTURES)), rank(key)
            )
    order = {}
    for position, item in enumerate(items):
        keys = uses[id(item)]
        if keys:
            root = find(keys[0])
            item.add_marker(pytest.mark.xdist_group(root))
            order[id(item)] = (0, group_rank[root], position)
        else:
            order[id(item)] = (1, 0, position)
    items.sort(key=lambda item: order[id(item)])


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
