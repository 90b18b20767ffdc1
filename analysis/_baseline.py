"""Run a benchmark's measurement against another commit of this repository.

The issue's targets compare "now" with "before" in the same run on a shared
machine. `export_tree(rev)` writes the files of commit `rev` (by default
`BASELINE`, the code before the performance work) into a temporary folder,
and `measure(tree, script, args)` runs `script` (a file of *this* tree, so
both sides are measured by the same code) in a fresh interpreter with that
tree first on `sys.path`, returning the JSON it prints on its last line.
Interleaving the two sides round by round (`interleaved`) spreads the load
of other processes over both.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
# main before the performance work of issue 11 (the contact model had landed;
# nothing else of it).
BASELINE = "12944d8"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every now-vs-before benchmark takes: --rounds, --before,
    --no-before, --out, and the hidden --measure/--tree of the child runs."""
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--before", default=BASELINE)
    parser.add_argument("--no-before", action="store_true")
    parser.add_argument("--out", default=os.path.join("out", "bench"))
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--tree", help=argparse.SUPPRESS)


def trees(args: argparse.Namespace) -> dict:
    """{"now": this tree} plus {"before": the exported --before commit} unless
    --no-before."""
    out = {"now": ROOT}
    if not args.no_before:
        out["before"] = export_tree(args.before)
    return out


def export_tree(rev: str = BASELINE) -> str:
    """The files of commit `rev` in a temporary folder (removed at exit)."""
    folder = tempfile.mkdtemp(prefix=f"pfs_drake_{rev}_")
    archive = subprocess.run(
        ["git", "-C", ROOT, "archive", "--format=tar", rev],
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
    import atexit
    import shutil

    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def measure(tree: str, script: str, args: list[str]) -> dict:
    """Run `python script --measure ... args` with `tree` importable first;
    returns the JSON object printed on its last stdout line."""
    env = dict(os.environ, PYTHONPATH=tree, MPLBACKEND="Agg")
    out = subprocess.run(
        [sys.executable, script, "--measure", "--tree", tree, *args],
        check=True,
        capture_output=True,
        text=True,
        env=env,
        cwd=tree,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def interleaved(trees: dict, script: str, args: list[str], rounds: int) -> dict:
    """{name: [result of each round]}, running the trees alternately."""
    results = {name: [] for name in trees}
    for _ in range(rounds):
        for name, tree in trees.items():
            results[name].append(measure(tree, script, args))
    return results


def table(rows: list[tuple]) -> str:
    """The benchmark table: (figure, now, before, target) rows as text."""
    header = ("figure", "now", "before", "target")
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(4)]
    lines = [
        "  ".join(str(c).ljust(w) for c, w in zip(header, widths)),
        "  ".join("-" * w for w in widths),
    ]
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def load_average() -> str:
    """The 1-minute load average and the core count, for the report."""
    try:
        one = os.getloadavg()[0]
    except OSError:
        return "load unknown"
    return f"load average {one:.1f} on {os.cpu_count()} cores"
