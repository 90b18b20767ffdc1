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
import atexit
import contextlib
import datetime
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
# main before the performance work of issue 11 (the contact model had landed;
# nothing else of it).
BASELINE = "12944d8"


# Where every benchmark writes its JSON by default: the repository's
# out/bench, wherever the script is started from.
OUT = os.path.join(ROOT, "out", "bench")


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (exit 2).
    The same as `pfs_drake.app.cli.OneLineParser`, kept here because these
    scripts also run against an exported older tree (--before), whose
    package may not have it."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _int_at_least(lo: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value

    return parse


# argparse types: a count of rounds, repeats, calls (>= 1); a count where 0
# skips the measurement (>= 0).
positive_int = _int_at_least(1)
non_negative_int = _int_at_least(0)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (a period in seconds)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every now-vs-before benchmark takes: --rounds, --before,
    --no-before, --out, and the hidden --measure/--tree of the child runs."""
    parser.add_argument("--rounds", type=positive_int, default=3)
    parser.add_argument("--before", default=BASELINE)
    parser.add_argument("--no-before", action="store_true")
    parser.add_argument("--out", default=OUT)
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--tree", help=argparse.SUPPRESS)
    add_report_arguments(parser)


def trees(args: argparse.Namespace) -> dict:
    """{"now": this tree} plus {"before": the exported --before commit} unless
    --no-before."""
    out = {"now": ROOT}
    if not args.no_before:
        out["before"] = export_tree(args.before)
    return out


def sides(args: argparse.Namespace) -> str:
    """How the report's header names the measured trees."""
    if args.no_before:
        return "now only (--no-before)"
    return f"now and before ({args.before}) alternating"


def fail(message: str, code: int = 2):
    """Exit with one line on stderr (the script's name, then `message`)."""
    print(f"{os.path.basename(sys.argv[0])}: error: {message}", file=sys.stderr)
    raise SystemExit(code)


def _exit_on_sigterm(signum, frame):
    # SIGTERM (a CI cancel, `timeout`) as an exit, so that atexit removes the
    # exported trees as it does after a normal run or Ctrl-C.
    raise SystemExit(128 + signum)


def export_tree(rev: str = BASELINE) -> str:
    """The files of commit `rev` in a temporary folder (removed at exit, also
    on SIGTERM). Exits with one line (code 2) if `rev` is not a commit."""
    found = subprocess.run(
        ["git", "-C", ROOT, "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
        capture_output=True,
        text=True,
    )
    if found.returncode != 0:
        fail(f"--before {rev}: not a commit of this repository")
    commit = found.stdout.strip()
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _exit_on_sigterm)
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", rev)[:40]
    folder = tempfile.mkdtemp(prefix=f"pfs_drake_{name}_")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    archive = subprocess.run(
        ["git", "-C", ROOT, "archive", "--format=tar", commit],
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
    return folder


def measure(tree: str, script: str, args: list[str]) -> dict:
    """Run `python script --measure ... args` with `tree` importable first;
    returns the JSON object printed on its last stdout line."""
    env = dict(os.environ, PYTHONPATH=tree, MPLBACKEND="Agg")
    run = subprocess.run(
        [sys.executable, script, "--measure", "--tree", tree, *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=tree,
    )
    if run.returncode != 0:
        # The child's own last line says why (its traceback is on stderr).
        lines = [x for x in run.stderr.strip().splitlines() if x.strip()]
        side = "now" if os.path.samefile(tree, ROOT) else f"the tree {tree}"
        fail(
            f"the measurement of {side} failed (exit {run.returncode}): "
            + (lines[-1] if lines else "no output"),
            code=1,
        )
    return json.loads(run.stdout.strip().splitlines()[-1])


def interleaved(trees: dict, script: str, args: list[str], rounds: int) -> dict:
    """{name: [result of each round]}, running the trees alternately, the
    order reversed every other round (the first process of a round pays
    for cold caches: measured, the imports and the off-line plan of the
    tree that always ran first took 35-60 % longer near idle)."""
    results = {name: [] for name in trees}
    for k in range(rounds):
        order = list(trees.items())
        for name, tree in order if k % 2 == 0 else order[::-1]:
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


def add_report_arguments(parser: argparse.ArgumentParser) -> None:
    """`--quick` (fewer repeats and sizes: `make bench-quick`) and `--markdown
    FILE` (also write the report as a docs page: `make bench`)."""
    parser.add_argument(
        "--quick",
        action="store_true",
        help="fewer rounds, repeats and sizes, and no 'before' tree: a check "
        "that the benchmark runs, with rough numbers (labelled quick)",
    )
    parser.add_argument(
        "--markdown",
        metavar="FILE",
        help="also write the report as a Markdown page (docs/results/bench_*.md)",
    )


def parse(parser: argparse.ArgumentParser, argv, quick: dict) -> argparse.Namespace:
    """`parser.parse_args(argv)`; with `--quick`, the options in `quick`
    ({dest: value}) left at their defaults take the quick values (an option
    given on the command line wins)."""
    args = parser.parse_args(argv)
    if getattr(args, "quick", False):
        for dest, value in quick.items():
            if getattr(args, dest) == parser.get_default(dest):
                setattr(args, dest, value)
    return args


def _commit() -> str:
    """The short commit of this tree, with `+changes` if it has uncommitted ones."""
    head = subprocess.run(
        ["git", "-C", ROOT, "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
    )
    if head.returncode != 0:
        return "unknown commit"
    dirty = subprocess.run(
        ["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"],
        capture_output=True,
        text=True,
    ).stdout.strip()
    return head.stdout.strip() + (" +changes" if dirty else "")


class _Tee(io.TextIOBase):
    """Writes to the real stdout and keeps a copy."""

    def __init__(self, stream):
        self.stream, self.copy = stream, io.StringIO()

    def write(self, text):
        self.copy.write(text)
        return self.stream.write(text)

    def flush(self):
        self.stream.flush()


@contextlib.contextmanager
def report(args: argparse.Namespace, name: str, title: str):
    """Print the benchmark's report as usual and, with `--markdown FILE`,
    also write it to FILE as a page: the title, the command, the commit, the
    date and whether it was a quick run, then the printed report verbatim.
    Nothing is written when the benchmark fails (the page keeps its last
    good run)."""
    target = getattr(args, "markdown", None)
    if not target or getattr(args, "measure", False):
        yield
        return
    commit = _commit()  # of the code measured (taken before the run)
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        yield
    argv = [a for a in sys.argv[1:]]
    command = " ".join(["python", f"analysis/{name}.py", *argv])
    kind = (
        "**quick run** (`--quick`: fewer repeats and sizes, no 'before' tree; "
        "rough numbers, a check that the benchmark runs)"
        if args.quick
        else "full run"
    )
    page = [
        f"# {title}",
        "",
        f"Written by `{command}` at commit {commit} on "
        f"{datetime.date.today().isoformat()}, {os.cpu_count()} cores: {kind}. "
        "Regenerate with `make bench` (the full runs) or this command; "
        "what each figure measures: [Benchmarks](../benchmarks.md).",
        "",
        "```text",
        tee.copy.getvalue().rstrip("\n"),
        "```",
        "",
    ]
    os.makedirs(os.path.dirname(os.path.abspath(target)), exist_ok=True)
    with open(target, "w", encoding="utf-8") as f:
        f.write("\n".join(page))
