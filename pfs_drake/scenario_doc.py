"""`python -m pfs_drake.scenario_doc --write docs/scenario.md`: the scenario
reference, generated from the declarations (`pfs_drake.declarations`);
`--check FILE` exits 1 when FILE is stale (a test runs it)."""

from __future__ import annotations

import argparse
import sys

from pfs_drake.config import Scenario
from pfs_drake.declarations import reference_markdown

INTRO = """\
Every field of a scenario file, generated from the declarations in
`pfs_drake/config.py` (`python -m pfs_drake.scenario_doc --write
docs/scenario.md`; a test fails when this page is stale). A field left out
of a file takes its default; a value outside "allowed" is refused before
any work with a one-line message naming the field by its dotted path.
Lists of sections (`robot.wheels`, `obstacles`) have their element fields
as `robot.wheels[].radius`. Units are SI; angles are in radians.
"""


def scenario_reference() -> str:
    """The Markdown reference of every scenario field."""
    return reference_markdown(Scenario, "Scenario file reference", INTRO)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="FILE")
    group.add_argument("--check", metavar="FILE")
    args = parser.parse_args(argv)
    text = scenario_reference()
    if args.write:
        with open(args.write, "w", encoding="utf-8") as f:
            f.write(text)
        return 0
    try:
        with open(args.check, encoding="utf-8") as f:
            current = f.read()
    except FileNotFoundError:
        current = None
    if current != text:
        print(
            f"{args.check} is stale: rerun python -m pfs_drake.scenario_doc "
            f"--write {args.check}",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
