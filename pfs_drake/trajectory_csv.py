"""Reading an obstacle's recorded trajectory from a CSV file (I/O layer).

The file is the one `obstacles[j].trajectory_file` names: a header line
`t,x,y,yaw` and one sample per line, t [s], x [m], y [m], yaw [rad]. Every
refusal is one line naming the file (and the line): missing, a folder, larger
than `MAX_TRAJECTORY_FILE_BYTES`, not UTF-8, a wrong header, a line without
four numbers, more than `MAX_TRAJECTORY_SAMPLES` samples. The samples' times,
speeds and accelerations are checked with the inline ones
(`pfs_drake.model.obstacle.check_trajectory_samples`).
"""

from __future__ import annotations

import csv
import io
import math

from pfs_drake.config import MAX_TRAJECTORY_FILE_BYTES, MAX_TRAJECTORY_SAMPLES
from pfs_drake.scenario_yaml import ScenarioFileError, read_text

HEADER = ["t", "x", "y", "yaw"]


def read_trajectory_csv(filename: str) -> tuple[list[list[float]], list[int]]:
    """(samples [[t, x, y, yaw], ...], the file's line number of each) of a
    trajectory CSV file, or `ScenarioFileError` with one line naming the
    file (and line)."""
    text = read_text(filename, MAX_TRAJECTORY_FILE_BYTES, "trajectory file")
    rows = csv.reader(io.StringIO(text))
    header = next(rows, None)
    if header is None or [h.strip() for h in header] != HEADER:
        raise ScenarioFileError(
            f"{filename}: line 1 must be the header {','.join(HEADER)}, got "
            f"{','.join(header or [])!r}"
        )
    samples, lines = [], []
    for line, row in enumerate(rows, start=2):
        if not row or all(not v.strip() for v in row):
            continue  # a blank line (a trailing newline, a spacer)
        if len(samples) >= MAX_TRAJECTORY_SAMPLES:
            raise ScenarioFileError(
                f"{filename}: more than {MAX_TRAJECTORY_SAMPLES} samples"
            )
        if len(row) != 4:
            raise ScenarioFileError(
                f"{filename}: line {line}: needs 4 values t,x,y,yaw, has {len(row)}"
            )
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise ScenarioFileError(
                f"{filename}: line {line}: {','.join(row)!r} is not four numbers"
            ) from None
        if not all(math.isfinite(v) for v in values):
            raise ScenarioFileError(
                f"{filename}: line {line}: {','.join(row)!r} is not finite"
            )
        samples.append(values)
        lines.append(line)
    return samples, lines
