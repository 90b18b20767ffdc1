"""Writing a run's outputs: the versions stamp, full-precision CSV, the
`--out` folder check and the staged output folder (`OutputDir`, published
only on success), the effective scenario.yaml, and the rows of profiles.csv.

The configuration-and-I/O layer below the command line: the commands
(`pfs_drake.app.cli`) and the campaign runner use it; it imports neither
the simulation, the campaigns, the verification nor the app.
"""

from __future__ import annotations

import csv
import os
import platform
import shutil
import tempfile
from importlib import metadata

import numpy as np

PROFILE_COLUMNS = [
    "s",
    "x",
    "y",
    "z",
    "heading",
    "curvature",
    "f",
    "M",
    "a",
    "v_skid",
    "v_max",
    "v_min",
    "v_nominal",
    "t_nominal",
]


def versions() -> dict:
    """Versions of this package, Python and the numerical dependencies."""
    out = {"python": platform.python_version()}
    for dist in ("pfs-drake", "drake", "numpy", "scipy", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


def write_csv(filename: str, columns: list[str], rows: np.ndarray, empty=()) -> None:
    """Write `rows` (n, len(columns)) with a header, full float precision;
    in the columns named in `empty`, a NaN is written as an empty cell (a
    value that does not exist, e.g. the distance to an absent obstacle)."""
    empty = set(empty)
    blank = [name in empty for name in columns]
    with open(filename, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            writer.writerow(
                ["" if b and v != v else repr(float(v)) for v, b in zip(row, blank)]
            )


# Log columns that measure the computer rather than the run (the s-t planner's
# wall time per replan, `sim.simulate.plan_columns`): they differ between two
# runs of one scenario, so `write_log` puts them in timing.csv and log.csv
# repeats byte for byte.
WALL_CLOCK_COLUMNS = ("plan_solve_ms",)


def write_log(folder: str, columns: list[str], rows: np.ndarray, empty=()) -> list[str]:
    """log.csv of a run in `folder`, without the `WALL_CLOCK_COLUMNS`, which
    go with the time column `t` into timing.csv (only when the log has any);
    `empty`: the columns whose NaN is an empty cell (`write_csv`). Returns
    the names of the files written."""
    clock = [i for i, c in enumerate(columns) if c in WALL_CLOCK_COLUMNS]
    keep = [i for i in range(len(columns)) if i not in clock]
    rows = np.asarray(rows).reshape(-1, len(columns))
    write_csv(
        os.path.join(folder, "log.csv"),
        [columns[i] for i in keep],
        rows[:, keep],
        empty=empty,
    )
    if not clock:
        return ["log.csv"]
    timing = [columns.index("t"), *clock]
    write_csv(
        os.path.join(folder, "timing.csv"),
        [columns[i] for i in timing],
        rows[:, timing],
    )
    return ["log.csv", "timing.csv"]


class BadOutput(Exception):
    """The `--out` folder cannot receive the outputs (exit 2, before any work)."""


def _existing_ancestor(path: str) -> str:
    """The nearest existing ancestor of the absolute `path` (itself if it exists)."""
    while not os.path.lexists(path):
        parent = os.path.dirname(path)
        if parent == path:
            break
        path = parent
    return path


def check_output_dir(out: str) -> None:
    """Raise `BadOutput` unless the outputs can later be published into `out`.

    Called before any work: `out` must be non-empty; if it exists it must be a
    folder we can write in; otherwise its nearest existing ancestor must be a
    writable folder. Writability is probed by creating (and at once removing)
    a temporary folder, which also catches read-only file systems and /proc.
    Nothing is left behind.
    """
    if not out or not out.strip():
        raise BadOutput("--out: the output folder name is empty")
    path = os.path.abspath(out)
    ancestor = _existing_ancestor(path)
    if ancestor == path and not os.path.isdir(path):
        raise BadOutput(f"--out {out}: exists and is not a folder")
    if not os.path.isdir(ancestor):
        raise BadOutput(f"--out {out}: {ancestor} is a file, not a folder")
    try:
        probe = tempfile.mkdtemp(prefix=".pfs-drake-probe-", dir=ancestor)
        os.rmdir(probe)
    except OSError as e:
        raise BadOutput(f"--out {out}: cannot write in {ancestor}: {e.strerror}")


class OutputDir:
    """Write into a temporary folder; publish into `out` only on success, so a
    failed run leaves neither `out` nor the staging folder behind.

    The staging folder lives in the nearest existing ancestor of `out` (so the
    final moves stay on one file system and no folder is created before the
    run succeeded).
    """

    def __init__(self, out: str):
        check_output_dir(out)
        self.out = os.path.abspath(out)
        self.tmp = tempfile.mkdtemp(
            prefix=".pfs-drake-", dir=_existing_ancestor(self.out)
        )

    def path(self, *parts: str) -> str:
        """A file path inside the staging folder (its folders are created)."""
        p = os.path.join(self.tmp, *parts)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        return p

    def publish(self) -> None:
        """Move every staged file into `out` (replacing same-named files); the
        staging folder is removed even if a move fails."""
        try:
            for root, _, files in os.walk(self.tmp):
                rel = os.path.relpath(root, self.tmp)
                target = os.path.normpath(os.path.join(self.out, rel))
                os.makedirs(target, exist_ok=True)
                for name in files:
                    os.replace(os.path.join(root, name), os.path.join(target, name))
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def discard(self) -> None:
        """Delete the staging folder; `out` is left as it was."""
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self) -> OutputDir:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Publish only what a run finished writing; anything else is dropped.
        if exc_type is None:
            self.publish()
        else:
            self.discard()


def write_scenario(out: OutputDir, scenario) -> None:
    """scenario.yaml: the effective scenario (defaults filled in) by Drake's
    `yaml_dump_typed`, so that a run can be repeated from its folder alone
    (`pfs-drake simulate OUT/scenario.yaml` gives the same log.csv). The
    seed the run used is written as `random_seed` (the dump leaves out null
    fields, so a scenario giving only the older `sensor.seed` would not show
    it)."""
    import dataclasses

    from pydrake.common.yaml import yaml_dump_typed

    from pfs_drake.config import effective_random_seed

    if getattr(scenario, "random_seed", 0) is None:
        scenario = dataclasses.replace(
            scenario, random_seed=effective_random_seed(scenario)
        )
    with open(out.path("scenario.yaml"), "w", encoding="utf-8") as f:
        f.write(yaml_dump_typed(scenario))


def profile_rows(offline) -> np.ndarray:
    """The rows of profiles.csv for an `OfflinePlan`, columns `PROFILE_COLUMNS`."""
    path, profile, band, nominal = (
        offline.path,
        offline.profile,
        offline.band,
        offline.nominal,
    )
    s = profile.s
    p = path.position(s)
    return np.column_stack(
        [
            s,
            p[:, 0],
            p[:, 1],
            p[:, 2],
            path.heading(s),
            path.curvature(s),
            path.f(s),
            profile.M,
            profile.a,
            profile.v_skid,
            band.v_max,
            band.v_min,
            nominal.v_of_s(s),
            nominal.t_of_s(s),
        ]
    )
