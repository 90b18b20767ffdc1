"""What several `pfs-drake` commands share: the controller names and loading
a scenario with its off-line plan (`load_and_plan`)."""

from __future__ import annotations

from pfs_drake.declarations import CONTROLLER_NAMES as _DECLARED

# The names of `sim.diagram.CONTROLLERS`, declared once in
# `pfs_drake.declarations` (which imports no pydrake, so `--help` stays fast);
# tests/test_campaign.py checks they agree.
CONTROLLER_NAMES = list(_DECLARED)
# The controller of a scenario that names none and of a run without --controller.
DEFAULT_CONTROLLER = "pfs"


def effective_controller(flag: str | None, scenario) -> str:
    """The controller a run uses: the `--controller` flag if given, else the
    scenario's `controller_name`, else pfs."""
    return flag or scenario.controller_name or DEFAULT_CONTROLLER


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
