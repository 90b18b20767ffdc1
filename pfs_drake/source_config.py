"""The scenario's `source:` section: where an imported scene came from.

`pfs-drake import` writes it; `pfs-drake export` reads it to write a run
back in the source's own format (a CommonRoad solution at the scene's time
step, in its frame). A hand-written scenario has none (the section is null
and left out of the run folder's scenario.yaml).

Why a declared section and not a sidecar file next to scenario.yaml: the
run folder's scenario.yaml is the effective scenario, dumped from the loaded
one (`outputs.write_scenario`, the campaign's `--keep-runs`), so a declared
section reaches every run folder by itself; a sidecar would have to be
copied by every command that writes one.

(No `from __future__ import annotations`: pydrake's typed YAML loader reads
the field types at run time.)
"""

from dataclasses import dataclass

from pfs_drake.declarations import POINT, Choice, Range, Text, setting

SOURCE_FORMATS = ("commonroad",)


@dataclass
class SourceConfig:
    """An imported scene's origin (written by `pfs-drake import`)."""

    format: str = setting("commonroad", Choice(SOURCE_FORMATS), "the source's format")
    file: str = setting(
        "",
        Text(4096),
        "the source file, relative to the scenario file's folder or absolute "
        "(the loader makes it absolute, so that a run folder's copy names it)",
    )
    sha256: str = setting("", Text(64), "the source file's SHA-256 (hex)")
    benchmark_id: str = setting("", Text(200), "the source scene's ID")
    planning_problem: int = setting(
        0, Range("", 0, 2**62), "the planning problem imported (its ID)"
    )
    vehicle: int = setting(
        2, Range("", 1, 3), "the vehicle parameter set (1, 2, 3) of the robot"
    )
    time_step: float = setting(
        0.1, Range("s", 0.0, 60.0, lo_open=True), "the source's time step"
    )
    initial_time_step: int = setting(
        0, Range("", 0, 2**31), "the source's time step at the run's t = 0"
    )
    shift: list[float] = setting(
        lambda: [0.0, 0.0],
        POINT,
        "[dx, dy] [m]: scenario coordinates = source coordinates + shift",
        items=(Range("m", -1e8, 1e8),),
    )
