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
