"""What several `pfs-drake` commands share: the controller names and loading
a scenario with its off-line plan (`load_and_plan`)."""

from __future__ import annotations

# The names of `sim.diagram.CONTROLLERS`, spelled out here so that `--help`
# does not import pydrake (tests/test_campaign.py checks they agree).
CONTROLLER_NAMES = [
    "pfs",
    "nominal",
    "pfs_retime",
    "stop_and_go",
    "cbf_filter",
    "st_planner",
]


def load_and_plan(args, command: str):
    """(scenario, offline plan) of `args.scenario`.

    Raises `ScenarioError` for bad input (`main` prints it on one line and
    exits with code 2): the scenario's own errors, and the off-line stage's
    `ValueError`s, which are about the scenario's values (a requested final
    time below the time-optimal one, a plan that stalls).
    """
    from pfs_drake.scenario import ScenarioError, load_scenario, plan_offline

    scenario = load_scenario(args.scenario)
    try:
        return scenario, plan_offline(scenario)
    except ValueError as e:
        raise ScenarioError(f"{args.scenario}: {e}") from None
