"""Shared fixtures: a seeded RNG, the case study, and the robots and paths the
tests reuse."""

import contextlib
import io
import json
import os

import numpy as np
import pytest

from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot, Wheel
from pfs_drake.offline.plan import plan_offline
from pfs_drake.scenario import load_scenario

CASE_STUDY = os.path.join(
    os.path.dirname(__file__), "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml"
)

BOX = [[-0.26, -0.15], [0.26, -0.15], [0.26, 0.15], [-0.26, 0.15]]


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
    scenario = load_scenario(CASE_STUDY)
    return scenario, plan_offline(scenario)


@pytest.fixture(scope="session")
def case_study_verified(tmp_path_factory):
    """One `pfs-drake verify` run of the case study (the expensive part),
    shared by the verification tests and the reference-output test:
    (exit code, output folder, lyapunov.json, printed text)."""
    from pfs_drake.app.cli import main

    out = tmp_path_factory.mktemp("verify") / "k93"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["verify", CASE_STUDY, "--out", str(out)])
    return (
        code,
        out,
        json.loads((out / "lyapunov.json").read_text()),
        printed.getvalue(),
    )


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
