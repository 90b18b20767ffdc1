"""Recorded scenes in a campaign: the spec's `scenes:` (CommonRoad XML files
or globs) instead of generated families.

Each scene is imported on the fly, in its campaign task, by the rules of
`pfs-drake import` (`scenes.commonroad_import`: vehicle parameter set 2,
the file's only planning problem) into a temporary folder, loaded with the
scenario loader and planned; its scenario is the import's as it is (robot,
sensor, controller scaled to the car, time limit at the end of the
recording): the spec's base scenario and time-limit settings are not used.
Why on the fly and not pre-imported scenario folders: a run is then always
of the XML file as listed (no stale import beside it), and the import is a
few seconds against tens of seconds of simulation per scene.

A scene that cannot be imported is a row with its `error` (as a family
scenario that fails to generate), the campaign goes on.
"""

from __future__ import annotations

import glob
import os

from pfs_drake.scenario import ScenarioError


def expand_scenes(patterns: list[str], spec_file: str) -> list[str]:
    """The absolute, sorted files of `patterns` (files or globs, relative to
    the spec file's folder); ScenarioError naming `scenes[i]` for a pattern
    that matches nothing, and for two scenes with one file name (their
    scenario_id)."""
    base = os.path.dirname(os.path.abspath(spec_file))
    files = []
    for i, pattern in enumerate(patterns):
        full = os.path.join(base, os.path.expanduser(pattern))
        found = sorted(glob.glob(full)) if glob.has_magic(full) else [full]
        found = [f for f in found if os.path.isfile(f)]
        if not found:
            raise ScenarioError(f"{spec_file}: scenes[{i}]: no file matches {pattern}")
        files += [
            os.path.normpath(f) for f in found if os.path.normpath(f) not in files
        ]
    ids = [scene_id(f) for f in files]
    for f, sid in zip(files, ids):
        if ids.count(sid) > 1:
            raise ScenarioError(
                f"{spec_file}: scenes: two files named {os.path.basename(f)} (the "
                "scenario_id is the file name)"
            )
    return files


def scene_id(filename: str) -> str:
    """A recorded scene's scenario_id: its file name without .xml."""
    name = os.path.basename(filename)
    return name[:-4] if name.lower().endswith(".xml") else name


def load_scene(spec, k: int):
    """(scenario, offline plan) of scene k of `spec.scenes`, imported and
    loaded (the scenario named `<campaign>-<scene id>`). ValueError (a
    row's error) when the import or the loader refuses the file."""
    from pfs_drake.scenario import check_budget, plan_offline
    from pfs_drake.scenes.commonroad_import import import_commonroad, load_imported

    scenario = load_imported(import_commonroad(spec.scenes[k]))
    check_budget(scenario)
    scenario.name = f"{spec.name}-{scene_id(spec.scenes[k])}"
    return scenario, plan_offline(scenario)
