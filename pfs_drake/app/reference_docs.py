"""`python -m pfs_drake.app.reference_docs --write docs`: the references of
the scenario file (`docs/scenario.md`) and of the campaign spec
(`docs/campaign_spec.md`), generated from the declarations
(`pfs_drake.declarations.setting`); `--check docs` exits 1 when a committed
page is stale (a test runs it, so CI fails then)."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import typing

from pfs_drake.campaign.spec import CampaignSpec
from pfs_drake.config import RENAMED_KEYS, Scenario
from pfs_drake.declarations import reference_markdown

_COMMON = """\
A field left out of a file takes its default; a value outside "allowed" is
refused before any work with a one-line message naming the field by its
dotted path. Lists of sections have their element fields as `name[].field`.
Units are SI (angles in radians) unless the unit column says otherwise.
"""

SCENARIO_INTRO = (
    """\
Every field of a scenario file, generated from the declarations in
`pfs_drake/config.py` (`python -m pfs_drake.app.reference_docs --write docs`;
a test fails when this page is stale). """
    + _COMMON
    + """
`diagrams/scenarios/kyriakopoulos1993.yaml` is a complete example; the
relations between fields (a time limit against the plan, the start pose
clear of the obstacles, the gains against the bound (61), the resource
budget) are checked after the fields, see [usage](usage.md#bad-input).
"""
)

CAMPAIGN_INTRO = (
    """\
Every field of a campaign spec (`pfs-drake campaign SPEC`), generated from
the declarations in `pfs_drake/campaign/spec.py` and
`pfs_drake/faults_config.py`. """
    + _COMMON
    + """
`base` is a scenario without path and obstacles: its fields are those of
the [scenario file reference](scenario.md). `diagrams/campaigns/crossings.yaml`
is a complete example; see [campaigns](campaigns.md).
"""
)


def renamed_keys_markdown() -> str:
    """The renamed keys (`RENAMED_KEYS`) as a Markdown section: the old
    spellings still load, with a one-line notice."""
    hints = typing.get_type_hints(Scenario)
    sections = {hints[f.name]: f.name for f in dataclasses.fields(Scenario)}
    lines = [
        "## Renamed keys",
        "",
        "A file with an old spelling still loads; the loader prints a one-line",
        "notice and reads it under the new name (both in one file: an error).",
        "",
        "| old key | new key |",
        "| --- | --- |",
    ]
    for schema, renames in RENAMED_KEYS.items():
        head = sections[schema]
        for old, new in renames.items():
            lines.append(f"| `{head}.{old}` | `{head}.{new}` |")
    return "\n".join(lines) + "\n"


PAGES = {
    "scenario.md": lambda: (
        reference_markdown(Scenario, "Scenario file reference", SCENARIO_INTRO)
        + "\n"
        + renamed_keys_markdown()
    ),
    "campaign_spec.md": lambda: reference_markdown(
        CampaignSpec, "Campaign spec reference", CAMPAIGN_INTRO, skip=("base",)
    ),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="DOCS_DIR")
    group.add_argument("--check", metavar="DOCS_DIR")
    args = parser.parse_args(argv)
    stale = []
    for name, make in PAGES.items():
        text = make()
        target = os.path.join(args.write or args.check, name)
        if args.write:
            with open(target, "w", encoding="utf-8") as f:
                f.write(text)
            continue
        try:
            with open(target, encoding="utf-8") as f:
                current = f.read()
        except FileNotFoundError:
            current = None
        if current != text:
            stale.append(target)
    if stale:
        print(
            f"stale: {', '.join(stale)}: rerun python -m "
            f"pfs_drake.app.reference_docs --write {args.check}",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
