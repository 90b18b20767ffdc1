"""Every command shown in README.md and the user docs (docs/*.md) works as
written.

The convention (stated in docs/usage.md, "Commands in these pages"):

* A command to be run as written is a line of a fenced ```bash block. Every
  such block is run here, line by line in document order with `bash -e`, in a
  fresh folder per page that holds the repository's inputs (`diagrams/`,
  `analysis/`, the Makefile, ...), so that a later block may use the outputs
  of an earlier one (a rerun of `make demo`'s folder).
* A block whose commands take too long for the test suite (the test suite
  itself, the 7-minute campaign, the benchmarks) is preceded by
  `<!-- docs-test: skip (reason) -->`; its commands are still checked: each
  `pfs-drake` line is parsed by the real argument parser, each `python
  SCRIPT ...` line by the script's own argparse (the script runs up to its
  `parse_args`), and each `make TARGET` line is expanded by `make -n` and
  every command of its recipe checked the same way.
* Inline `pfs-drake SUB ...` spans are synopses (`SCENARIO`, `DIR`, `[...]`):
  their subcommand and every option they name must exist; inline `make X`
  names a target of the Makefile.

A command outside a ```bash block (an indented code block) fails the test:
it would not be checked.
"""

import glob
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass

import pytest

from pfs_drake.app.cli import build_parser

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAGES = ["README.md"] + sorted(
    os.path.relpath(p, REPO) for p in glob.glob(os.path.join(REPO, "docs", "*.md"))
)
# The inputs a documented command may read, linked into the page's folder.
INPUTS = [
    "Makefile",
    "pyproject.toml",
    "mkdocs.yml",
    "diagrams",
    "analysis",
    "docs",
    "tests",
]
BIN = os.path.dirname(sys.executable)
VENV = os.path.dirname(BIN)
SKIP = re.compile(r"<!--\s*docs-test:\s*skip\s*\((.+)\)\s*-->")
FENCE = re.compile(r"^\s*```(\S*)")
# Programs a documented command line may start with.
PROGRAMS = {"pfs-drake", "make", "python", "cmp", "ls", "xdg-open"}


@dataclass
class Block:
    page: str
    line: int
    commands: list[str]
    skip: str | None


def _blocks(page: str) -> list[Block]:
    """The ```bash blocks of `page`, each with its skip reason if marked."""
    lines = open(os.path.join(REPO, page), encoding="utf-8").read().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(1)
        i += 1
        body = []
        while i < len(lines) and not FENCE.match(lines[i]):
            body.append(lines[i])
            i += 1
        i += 1  # the closing fence
        if lang != "bash":
            continue
        previous = next((t for t in reversed(lines[:start]) if t.strip()), "")
        skip = SKIP.search(previous)
        text = "\n".join(body).replace("\\\n", " ")
        commands = [
            c.strip()
            for c in text.splitlines()
            if c.strip() and not c.strip().startswith("#")
        ]
        out.append(Block(page, start + 1, commands, skip.group(1) if skip else None))
    return out


BLOCKS = [b for page in PAGES for b in _blocks(page)]


def _words(command: str) -> list[str]:
    """The command's words without leading VAR=value assignments."""
    words = shlex.split(command, comments=True)
    while words and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*=.*", words[0]):
        words = words[1:]
    return words


def _make(args: list[str]) -> list[str]:
    """`make ARGS` for this test's environment: the virtual environment of
    the interpreter running the tests (`VENV=`), whose set-up stamps are
    never remade (`-o`: the test must not reinstall into it)."""
    stamps = [f"{BIN}/.installed", f"{BIN}/.installed-docs"]
    return ["make", *(f"-o{s}" for s in stamps), f"VENV={VENV}", *args]


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = BIN + os.pathsep + env.get("PATH", "")
    env["PYTHONPATH"] = REPO
    env["MPLBACKEND"] = "Agg"
    return env


# Runs each script of a list up to its argparse `parse_args` and records the
# exit code there (0, or argparse's 2 on bad arguments), so that long
# scripts' arguments are checked without running them, all in one
# interpreter (their imports, pydrake's among them, paid once).
PARSE_ONLY = """
import argparse, json, runpy, sys
parse, parse_known = (
    argparse.ArgumentParser.parse_args,
    argparse.ArgumentParser.parse_known_args,
)
inside = []
def parse_only(self, *a, **k):
    inside.append(1)
    try:
        parse(self, *a, **k)
    finally:
        inside.pop()
    raise SystemExit(0)
def parse_known_only(self, *a, **k):
    result = parse_known(self, *a, **k)
    if not inside:
        raise SystemExit(0)
    return result
argparse.ArgumentParser.parse_args = parse_only
argparse.ArgumentParser.parse_known_args = parse_known_only
codes = []
for argv in json.loads(sys.argv[1]):
    sys.argv = list(argv[1:]) if argv[0] == "-m" else list(argv)
    try:
        if argv[0] == "-m":
            runpy.run_module(argv[1], run_name="__main__", alter_sys=True)
        else:
            runpy.run_path(argv[0], run_name="__main__")
        codes.append("finished without parsing its arguments")
    except SystemExit as e:
        codes.append(e.code)
print(json.dumps(codes))
"""


def _expand(command: str) -> list[str]:
    """`command` itself, or for `make ...` the commands of its recipe
    (`make -n`, which must succeed); the lines of other programs kept as they
    are."""
    words = _words(command)
    if os.path.basename(words[0]) != "make":
        return [command]
    run = subprocess.run(
        _make(["-n", *words[1:]]),
        cwd=REPO,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, f"{command!r}: {run.stderr.strip()}"
    recipe = [line for line in run.stdout.splitlines() if line.strip()]
    assert recipe, f"{command!r}: an empty recipe"
    return recipe


def _check_parse(commands: list[str]) -> None:
    """Assert that every command's arguments are accepted (nothing is run):
    pfs-drake lines by the CLI's parser, python lines by the script's own
    (all scripts in one interpreter)."""
    scripts = {}
    for command in commands:
        words = _words(command)
        if not words:
            continue  # a recipe's comment line
        program = os.path.basename(words[0])
        if program == "pfs-drake":
            try:
                build_parser().parse_args(words[1:])
            except SystemExit as e:
                assert e.code == 0, f"{command!r}: pfs-drake refuses its arguments"
        elif program.startswith("python"):
            if words[1] == "-m" and not words[2].startswith("pfs_drake"):
                continue  # another tool's module (`make test`'s pytest)
            if words[1] != "-m":
                source = open(os.path.join(REPO, words[1]), encoding="utf-8").read()
                # The wrapper stops a script at its argparse: one without would run.
                assert re.search(r"argparse|OneLineParser", source), (
                    f"{command!r}: no argparse to check"
                )
            scripts[command] = words[1:]
        # Other programs (a recipe's echo, cp, mkdocs) are not checked here.
    if not scripts:
        return
    run = subprocess.run(
        [sys.executable, "-c", PARSE_ONLY, json.dumps(list(scripts.values()))],
        cwd=REPO,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr.strip()[-2000:]
    codes = json.loads(run.stdout.strip().splitlines()[-1])
    failed = [(c, code) for c, code in zip(scripts, codes) if code != 0]
    assert not failed, f"refused or unchecked: {failed}\n{run.stderr.strip()[-2000:]}"


@pytest.fixture
def workspace(tmp_path):
    """A folder with the repository's inputs linked in (outputs go to out/)."""
    for name in INPUTS:
        os.symlink(os.path.join(REPO, name), tmp_path / name)
    return tmp_path


def test_commands_are_in_bash_blocks():
    """Commands are found (the convention is used), every fenced command line
    starts with a known program, and no command hides in an indented code
    block, where this test would not see it."""
    assert len([b for b in BLOCKS if b.skip is None]) >= 4
    assert len([b for b in BLOCKS if b.skip is not None]) >= 2
    for block in BLOCKS:
        for command in block.commands:
            program = os.path.basename(_words(command)[0])
            assert program in PROGRAMS, f"{block.page}:{block.line}: {command!r}"
    hidden = re.compile(r"^( {4,}|\t)(make|pfs-drake|python) ")
    for page in PAGES:
        fenced = False
        for n, line in enumerate(open(os.path.join(REPO, page), encoding="utf-8"), 1):
            if FENCE.match(line):
                fenced = not fenced
            assert fenced or not hidden.match(line), (
                f"{page}:{n}: a command outside a ```bash block"
            )


def test_inline_synopses_name_real_options():
    """`pfs-drake SUB [--opt X]` spans: SUB and each --opt exist; `make X`
    spans: X is a target."""
    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.dest == "command"]
    options = {
        name: {s for a in p._actions for s in a.option_strings}
        for name, p in sub.choices.items()
    }
    top = {s for a in parser._actions for s in a.option_strings}
    makefile = open(os.path.join(REPO, "Makefile"), encoding="utf-8").read()
    targets = set(re.findall(r"^([A-Za-z][\w-]*):", makefile, re.M))
    spans = 0
    for page in PAGES:
        text = open(os.path.join(REPO, page), encoding="utf-8").read()
        for span in re.findall(r"`((?:pfs-drake|make) [^`]*)`", text):
            spans += 1
            words = span.replace("\\|", " ").split()
            if words[0] == "make":
                target = next(
                    (w for w in words[1:] if "=" not in w and w[0] != "-"), ""
                )
                if not target:
                    continue
                assert target in targets, f"{page}: `{span}`: no such make target"
                continue
            words = [w for w in words[1:] if w not in top]
            if not words or words[0] in ("...", "--help"):
                continue
            assert words[0] in options, f"{page}: `{span}`: no such subcommand"
            named = {w.strip("[]|").split("=")[0] for w in words if "--" in w}
            unknown = {w for w in named if w.startswith("--")} - options[words[0]]
            assert not unknown, f"{page}: `{span}`: unknown options {unknown}"
    assert spans >= 20


def test_skipped_commands_parse():
    """The blocks too long for the suite: their arguments are checked (make
    lines through their recipes), not run."""
    skipped = [c for b in BLOCKS if b.skip is not None for c in b.commands]
    expanded = [line for c in dict.fromkeys(skipped) for line in _expand(c)]
    _check_parse(list(dict.fromkeys(expanded)))


def test_parse_check_can_fail():
    """The check refuses a wrong option of the CLI and of a script."""
    with pytest.raises(AssertionError, match="refuses"):
        _check_parse(["pfs-drake simulate x.yaml --out o --no-such-flag"])
    with pytest.raises(AssertionError, match="refused"):
        _check_parse(["python analysis/bench_skid.py --no-such-flag"])
    with pytest.raises(AssertionError, match="no rule|Stop"):
        _expand("make no-such-target")


RUN_PAGES = sorted({b.page for b in BLOCKS if b.skip is None})


@pytest.mark.parametrize("page", RUN_PAGES)
def test_page_commands_run(page, workspace):
    """Each runnable block of the page, in order, exits 0."""
    for block in [b for b in BLOCKS if b.page == page and b.skip is None]:
        for command in block.commands:
            words = _words(command)
            if words[0] == "make":
                # The same command, told to use this interpreter's environment.
                prefix = command[: command.index("make")]
                argv = prefix + shlex.join(_make(words[1:]))
            else:
                argv = command
            run = subprocess.run(
                ["bash", "-e", "-c", argv],
                cwd=workspace,
                env=_env(),
                capture_output=True,
                text=True,
                timeout=300,
            )
            assert run.returncode == 0, (
                f"{page}:{block.line}: {command!r} exited {run.returncode}:\n"
                f"{run.stderr.strip()[-2000:]}"
            )
    shutil.rmtree(workspace / "out", ignore_errors=True)
