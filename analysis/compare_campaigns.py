"""Compare two campaigns' `results.csv` cell by cell, wall times aside.

A refactoring that claims "behaviour unchanged" reruns the shipped campaign
(`make campaign`) before and after and compares the rows:

    python analysis/compare_campaigns.py BEFORE/results.csv AFTER/results.csv

prints the rows and cells compared and the first differing cells; exit 0
when every cell outside the wall-time columns (`WALL_COLUMNS`) is equal as
text, 1 otherwise, 2 for unreadable input.
"""

from __future__ import annotations

import argparse
import csv
import sys

# Measured, not computed: the only columns that may differ between two runs.
WALL_COLUMNS = ("sim_wall_time_s", "plan_wall_time_s", "reference_wall_time_s")


def read(filename: str) -> list[list[str]]:
    with open(filename, newline="", encoding="utf-8") as f:
        return list(csv.reader(f))


def compare(before: list[list[str]], after: list[list[str]], show: int = 5) -> int:
    """The number of differing cells (headers and row counts must agree)."""
    if before[0] != after[0]:
        print("the headers differ")
        return 1 if not before[0] else len(before[0])
    if len(before) != len(after):
        print(f"{len(before) - 1} rows vs {len(after) - 1}")
        return abs(len(before) - len(after))
    header = before[0]
    skip = {i for i, name in enumerate(header) if name in WALL_COLUMNS}
    differing = 0
    for k, (a, b) in enumerate(zip(before[1:], after[1:]), start=1):
        for i, (x, y) in enumerate(zip(a, b)):
            if i not in skip and x != y:
                differing += 1
                if differing <= show:
                    print(f"row {k}, {header[i]}: {x!r} vs {y!r}")
    cells = (len(before) - 1) * (len(header) - len(skip))
    print(
        f"{len(before) - 1} rows x {len(header) - len(skip)} columns "
        f"(wall times aside): {cells} cells compared, {differing} differing"
    )
    return differing


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("before")
    parser.add_argument("after")
    args = parser.parse_args(argv)
    try:
        before, after = read(args.before), read(args.after)
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        print(f"compare_campaigns: error: {e}", file=sys.stderr)
        return 2
    if not before or not after:
        print("compare_campaigns: error: an empty results.csv", file=sys.stderr)
        return 2
    return 0 if compare(before, after) == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
