"""Sweep: `pfs-drake import` on every CommonRoad XML file of a folder (issue 26).

    python analysis/import_sweep.py FOLDER [--out out/import_sweep] [--jobs 2]
        [--timeout 300] [--manifest FILE.tsv ...] [--markdown FILE.md] [--resume]
        [--in-process]

Every `*.xml` file under FOLDER (recursively, sorted) is imported by the
command line as a user runs it (`python -m pfs_drake.app.cli import FILE
--out DIR --debug`, one fresh process per file, `--debug` so that an
internal error prints its traceback). Recorded per file (results.csv):
the exit code, the one-line message (the stderr line of a refusal; the
obstacle counts of a success), the wall time [s], the recorded and
stationary obstacles written.

The import's contract (issue 26): a file either imports (exit 0) or is
refused with exit 2 and exactly one line on stderr. The sweep fails loudly
(exit 1, every offending file listed) on any other outcome: a traceback
anywhere in the output, an exit code other than 0 or 2, a refusal of more
or fewer than one line, a timeout.

`--manifest` names tab-separated files of how FOLDER was gathered (one row
per blob: repository, blob, path, commit, and `file`, `lfs` or `missing`):
their Git LFS pointers and missing blobs are counted in the summary (they
have no content to import). The summary (summary.md, and `--markdown`)
gives the counts by outcome and the distinct refusal messages, grouped by
their template (the file name, numbers and identifiers replaced).
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COLUMNS = (
    "file",
    "exit_code",
    "outcome",
    "message",
    "wall_s",
    "recorded",
    "stationary",
)
OBSTACLES = re.compile(r"obstacles: (\d+) recorded trajectories, (\d+) stationary")


@dataclass
class FileResult:
    """One file's import: `outcome` is `imported`, `refused` or `broken`
    (the contract violated: `message` says how)."""

    file: str
    exit_code: int
    outcome: str
    message: str
    wall_s: float
    recorded: int | None = None
    stationary: int | None = None


def classify(
    file: str, code: int | None, out: str, err: str, wall_s: float
) -> FileResult:
    """The outcome of one `pfs-drake import` process (`code` None: timed
    out) against the contract in the module docstring."""
    err_lines = [line for line in err.splitlines() if line.strip()]
    result = FileResult(file, -1 if code is None else code, "broken", "", wall_s)
    if code is None:
        result.message = "timed out"
    elif "Traceback (most recent call last)" in out + err:
        tail = err_lines[-1] if err_lines else ""
        result.message = f"traceback: {tail}"
    elif code == 2:
        if len(err_lines) != 1:
            shown = " / ".join(line.strip() for line in err_lines)[:400]
            result.message = f"exit 2 with {len(err_lines)} lines on stderr: {shown}"
        else:
            result.outcome = "refused"
            result.message = err_lines[0].removeprefix("pfs-drake import: error: ")
    elif code == 0:
        found = OBSTACLES.search(out)
        if found is None:
            result.message = "exit 0 without the obstacles line of the report"
        else:
            result.outcome = "imported"
            result.recorded, result.stationary = map(int, found.groups())
            result.message = found.group(0)
    else:
        tail = err_lines[-1] if err_lines else ""
        result.message = f"exit {code}: {tail}"
    return result


def template(message: str, file: str) -> str:
    """A refusal's template: the file name dropped, identifiers, numbers and
    quoted names replaced, so that refusals of one kind group together."""
    text = message.replace(file, "FILE")
    text = re.sub(r"trajectories/[\w.-]+\.csv", "trajectories/NAME.csv", text)
    text = re.sub(r"obstacles\[\d+\]", "obstacles[J]", text)
    text = re.sub(r"'[^']*'", "'NAME'", text)
    text = re.sub(r"(?<![\w.])-?\d+(\.\d+)?(e-?\d+)?", "#", text)
    text = re.sub(r"#(, #)+", "#, ...", text)
    return text


def import_one(file: str, scratch: str, timeout: float) -> FileResult:
    """Run `pfs-drake import FILE` in a fresh process; its output folder is
    a scratch folder, deleted after."""
    env = dict(os.environ, PYTHONPATH=REPO, MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory(dir=scratch) as tmp:
        command = [sys.executable, "-m", "pfs_drake.app.cli", "import", file]
        command += ["--out", os.path.join(tmp, "scene"), "--debug"]
        start = time.perf_counter()
        try:
            done = subprocess.run(
                command, capture_output=True, text=True, timeout=timeout, env=env
            )
        except subprocess.TimeoutExpired:
            return classify(file, None, "", "", time.perf_counter() - start)
        wall = time.perf_counter() - start
    return classify(file, done.returncode, done.stdout, done.stderr, wall)


def import_in_process(file: str, scratch: str, timeout: float) -> FileResult:
    """`import_one` in the calling process: `pfs_drake.app.cli.main` with
    sys.stdout and sys.stderr captured (what Python writes to them: a C
    library writing to the file descriptors directly is not seen), no
    timeout. Saves the interpreter's and the libraries' start per file."""
    import contextlib
    import io

    # This checkout's package, as the fresh processes' PYTHONPATH: an
    # installed (editable) pfs_drake elsewhere would otherwise be imported.
    if sys.path[0] != REPO:
        sys.path.insert(0, REPO)
    from pfs_drake.app.cli import main as cli_main

    if not os.path.abspath(sys.modules["pfs_drake"].__file__).startswith(REPO):
        raise RuntimeError(
            f"import_sweep: pfs_drake was imported from "
            f"{sys.modules['pfs_drake'].__file__}, not from {REPO}"
        )

    out, err = io.StringIO(), io.StringIO()
    with tempfile.TemporaryDirectory(dir=scratch) as tmp:
        argv = ["import", file, "--out", os.path.join(tmp, "scene"), "--debug"]
        start = time.perf_counter()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli_main(argv)
            except SystemExit as e:  # argparse
                code = e.code if isinstance(e.code, int) else 2
        wall = time.perf_counter() - start
    return classify(file, code, out.getvalue(), err.getvalue(), wall)


def read_manifests(names: list[str]) -> dict[str, int]:
    """{status: blobs} over the manifests' rows (status file, lfs, missing)."""
    counts: dict[str, int] = {}
    for name in names:
        with open(name, encoding="utf-8") as f:
            for row in f:
                fields = row.rstrip("\n").split("\t")
                if len(fields) != 5:
                    raise SystemExit(
                        f"import_sweep: --manifest {name}: a row of {len(fields)} "
                        "fields, expected 5 (repository, blob, path, commit, status)"
                    )
                counts[fields[4]] = counts.get(fields[4], 0) + 1
    return counts


def summary(results: list[FileResult], manifest: dict[str, int]) -> str:
    """The Markdown summary: counts by outcome, then the refusal templates."""
    lines = []
    if manifest:
        lines.append(
            "Blobs gathered: "
            + ", ".join(f"{n} {status}" for status, n in sorted(manifest.items()))
            + " (lfs: Git LFS pointers, missing: not in the snapshot; neither "
            "has content to import)."
        )
        lines.append("")
    by = {o: [r for r in results if r.outcome == o] for o in ("imported", "refused")}
    broken = [r for r in results if r.outcome == "broken"]
    walls = sorted(r.wall_s for r in results)
    median = walls[len(walls) // 2] if walls else float("nan")
    lines += [
        "| outcome | files |",
        "| --- | --- |",
        f"| imported (exit 0) | {len(by['imported'])} |",
        f"| refused (exit 2, one line) | {len(by['refused'])} |",
        f"| contract broken | {len(broken)} |",
        f"| total | {len(results)} |",
        "",
        f"Wall time per file: median {median:.1f} s, max "
        f"{max(walls, default=float('nan')):.1f} s. Obstacles of the imported "
        "files: "
        + _range([r.recorded for r in by["imported"]])
        + " recorded, "
        + _range([r.stationary for r in by["imported"]])
        + " stationary.",
        "",
    ]
    lines += _by_folder(results)
    lines += [
        "",
        "| refusal (template) | files | example |",
        "| --- | --- | --- |",
    ]
    groups: dict[str, list[FileResult]] = {}
    for r in by["refused"]:
        groups.setdefault(template(r.message, r.file), []).append(r)
    for key, members in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        example = members[0].message.replace(members[0].file, "FILE")
        lines.append(f"| {_cell(key)} | {len(members)} | {_cell(example)} |")
    for r in broken:
        lines.append(f"\nBROKEN: {r.file}: {r.message}")
    return "\n".join(lines) + "\n"


def _by_folder(results: list[FileResult]) -> list[str]:
    """Rows of outcome counts per folder (the repository a file came from)."""
    folders: dict[str, dict[str, int]] = {}
    for r in results:
        name = os.path.basename(os.path.dirname(r.file))
        counts = folders.setdefault(name, {"imported": 0, "refused": 0, "broken": 0})
        counts[r.outcome] += 1
    rows = ["| folder | imported | refused | broken |", "| --- | --- | --- | --- |"]
    for name, c in sorted(folders.items()):
        rows.append(f"| {name} | {c['imported']} | {c['refused']} | {c['broken']} |")
    return rows


def _range(values) -> str:
    values = [v for v in values if v is not None]
    return f"{min(values)}-{max(values)}" if values else "none"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def read_results(name: str) -> list[FileResult]:
    """The rows of a results.csv written by `run`."""
    with open(name, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    out = []
    for row in rows:
        counts = [int(row[k]) if row[k] else None for k in ("recorded", "stationary")]
        out.append(
            FileResult(
                row["file"],
                int(row["exit_code"]),
                row["outcome"],
                row["message"],
                float(row["wall_s"]),
                *counts,
            )
        )
    return out


def run(
    *,
    folder: str,
    out_dir: str,
    jobs: int = 1,
    timeout: float = 300.0,
    manifests=(),
    resume: bool = False,
    in_process: bool = False,
) -> list[FileResult]:
    """Import every XML file under `folder`; write results.csv (a row as
    each file finishes, so that an interrupted sweep keeps what it did) and
    summary.md to `out_dir`; `resume`: skip the files results.csv already
    has; `in_process`: `import_in_process` in a pool of `jobs` worker
    processes instead of a fresh process per file. Returns the results
    (sorted by file)."""
    files = sorted(
        os.path.join(root, name)
        for root, _, names in os.walk(folder)
        for name in names
        if name.lower().endswith(".xml")
    )
    if not files:
        raise SystemExit(f"import_sweep: no *.xml file under {folder}")
    manifest = read_manifests(list(manifests))
    os.makedirs(out_dir, exist_ok=True)
    table = os.path.join(out_dir, "results.csv")
    done = read_results(table) if resume and os.path.isfile(table) else []
    seen = {r.file for r in done}
    todo = [f for f in files if f not in seen]
    scratch = tempfile.mkdtemp(prefix="import-sweep-")
    with open(table, "a" if done else "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        if not done:
            writer.writeheader()
        pool_type = ProcessPoolExecutor if in_process else ThreadPoolExecutor
        work = import_in_process if in_process else import_one
        with pool_type(max_workers=jobs) as pool:
            futures = [pool.submit(work, x, scratch, timeout) for x in todo]
            for k, future in enumerate(as_completed(futures), 1):
                r = future.result()
                done.append(r)
                writer.writerow(asdict(r) | {"wall_s": f"{r.wall_s:.2f}"})
                f.flush()
                print(
                    f"[{k}/{len(todo)}] {r.outcome} {r.wall_s:.1f} s "
                    f"{os.path.basename(r.file)}",
                    file=sys.stderr,
                    flush=True,
                )
    os.rmdir(scratch)
    done = [r for r in done if r.file in set(files)]
    done.sort(key=lambda r: r.file)
    with open(os.path.join(out_dir, "summary.md"), "w", encoding="utf-8") as f:
        f.write(summary(done, manifest))
    return done


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", help="folder of CommonRoad *.xml files")
    parser.add_argument("--out", default="out/import_sweep", help="output folder")
    parser.add_argument("--jobs", type=_positive_int, default=1)
    parser.add_argument("--timeout", type=float, default=300.0, help="[s] per file")
    parser.add_argument("--manifest", action="append", default=[])
    parser.add_argument("--markdown", help="also write the summary here")
    parser.add_argument(
        "--resume", action="store_true", help="skip the files results.csv has"
    )
    parser.add_argument(
        "--in-process",
        action="store_true",
        help="import in a pool of --jobs processes (faster; no --timeout)",
    )
    args = parser.parse_args(argv)
    if not os.path.isdir(args.folder):
        parser.error(f"{args.folder}: not a folder")
    results = run(
        folder=args.folder,
        out_dir=args.out,
        jobs=args.jobs,
        timeout=args.timeout,
        manifests=args.manifest,
        resume=args.resume,
        in_process=args.in_process,
    )
    text = summary(results, read_manifests(args.manifest))
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as f:
            f.write(text)
    print(text, end="")
    broken = [r for r in results if r.outcome == "broken"]
    if broken:
        print(
            f"import_sweep: {len(broken)} of {len(results)} files broke the import's "
            "contract (listed above)",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
