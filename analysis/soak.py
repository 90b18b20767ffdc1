"""Soak a campaign spec (issue 14 item 5): every scenario x controller,
each log checked for NaN / non-finite values, each scenario against the
resource budget, exceptions counted (pfs_drake.campaign.soak).

    .venv/bin/python analysis/soak.py diagrams/campaigns/soak.yaml \
        --out out/soak --workers 2 --resume [--limit N] [--count N]

The full soak is that command without `--limit` (1,000 scenarios x 5
controllers). `--resume` keeps the rows of an earlier run into the same
folder (same spec) and runs only what is missing, so an interrupted soak, or
a `--limit 100` slice, is continued by the same command. `--limit N` runs
the first N scenarios of the soak order (the families interleaved).
`--round-robin` runs scenario i with controller i mod (number of
controllers) only (a quick soak that still runs every controller and
family; `--resume` without it adds the other controllers later).
`--count N` rescales the families' counts to about N in all, in
proportion, rounded down but at least one per family (another spec: a
different digest, not resumable into the full one). Bad input (a spec that fails its
checks, a --resume into another spec's folder, --out a file, counts below
1) is one line and exit 2; Ctrl-C saves soak.csv and exits 130. Prints
the totals; the exit status is 1 if any run had an exception, a NaN, a
non-finite value or exceeded the budget.

Memory: the scenarios run in `--workers` processes (also for 1) replaced
every `TASKS_PER_WORKER` scenarios (`--in-process`: in this process, not
replaced); after each scenario its process's resident set is recorded
(soak.csv's `worker_pid`, `worker_task`, `rss_mb`; DIR/soak_memory.csv in
completion order), and the totals' "memory" gives the peak, the peak of
each pool generation, their slope per 1,000 scenarios (constant memory:
~0) and what one process retains per scenario; `--memory-of` prints the
same from DIR/soak.csv (every call that wrote it, an interrupted or
resumed soak included) and runs nothing. A 2,000-scenario soak with the
six controllers (~12,000 runs: 2-3 h on 2 idle cores, from the median run
times of the 1,000-scenario soak in docs/reliability.md; resumable):

    .venv/bin/python analysis/soak.py diagrams/campaigns/soak.yaml \
        --out out/soak2000 --workers 2 --count 2000 --resume
"""

import copy
import json
import math
import os
import sys

from pfs_drake.campaign.memory import TASKS_PER_WORKER
from pfs_drake.campaign.runner import CampaignSetupError
from pfs_drake.campaign.soak import memory_of_rows, read_soak_csv, run_soak
from pfs_drake.campaign.spec import check_campaign, load_campaign
from pfs_drake.scenario import ScenarioError

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _baseline  # noqa: E402


def main(argv=None):
    parser = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec")
    parser.add_argument("--out", required=True)
    parser.add_argument("--workers", type=_baseline.positive_int, default=2)
    parser.add_argument("--limit", type=_baseline.positive_int, default=None)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--count", type=_baseline.positive_int, default=None)
    parser.add_argument("--in-process", action="store_true")
    parser.add_argument("--round-robin", action="store_true")
    parser.add_argument("--memory-of", action="store_true")
    args = parser.parse_args(argv)
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        _baseline.fail(f"--out {args.out} exists and is not a folder")
    try:
        spec = load_campaign(args.spec)
        if args.count is not None:
            total = sum(f.count for f in spec.families)
            spec = copy.deepcopy(spec)
            for f in spec.families:
                f.count = max(1, math.floor(f.count * args.count / total))
            check_campaign(spec)
    except (ScenarioError, ValueError) as e:
        _baseline.fail(str(e))
    if args.memory_of:  # report DIR/soak.csv's memory, run nothing
        return _memory_of(args)
    try:
        totals = run_soak(
            spec,
            args.out,
            workers=args.workers,
            limit=args.limit,
            round_robin=args.round_robin,
            resume=args.resume,
            in_process=args.in_process,
            log=lambda line: print(line, file=sys.stderr, flush=True),
        )
    except CampaignSetupError as e:  # --resume into a folder it cannot match
        _baseline.fail(str(e))
    except KeyboardInterrupt:
        print(
            f"soak.py: interrupted; {args.out}/soak.csv holds the finished runs; "
            "rerun with --resume to complete it",
            file=sys.stderr,
        )
        return 130
    print(json.dumps({k: v for k, v in totals.items() if k != "problems"}, indent=2))
    for p in totals["problems"][:20]:
        print(p)
    bad = (
        totals["exceptions"]
        + totals["runs_with_nan"]
        + totals["runs_with_nonfinite"]
        + totals["runs_over_budget"]
    )
    return 1 if bad else 0


def _memory_of(args) -> int:
    """Print the memory profile of the soak in --out (its soak.csv: all the
    calls that wrote it, resumed ones included)."""
    csv_file = os.path.join(args.out, "soak.csv")
    if not os.path.isfile(csv_file):
        _baseline.fail(f"--memory-of: {csv_file} does not exist")
    window = TASKS_PER_WORKER * (1 if args.in_process else args.workers)
    profile = memory_of_rows(read_soak_csv(csv_file), window)
    print(json.dumps(profile, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
