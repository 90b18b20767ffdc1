"""`pfs-drake campaign`: generated scenario families x controllers (results.csv,
summary.json, summary.md, figures/)."""

from __future__ import annotations

import os
import sys


def cmd_campaign(args) -> int:
    """`pfs-drake campaign`: many generated scenarios x controllers; exit code
    0 (done), 2 (bad input: nothing written), 1 (worker processes kept
    dying), 130 (interrupted; in both, results.csv holds the finished
    scenarios: rerun with --resume)."""
    from pfs_drake.campaign import report, runner
    from pfs_drake.campaign.spec import load_campaign
    from pfs_drake.scenario import ScenarioError

    def bad(message: str) -> int:
        print(f"pfs-drake campaign: error: {message}", file=sys.stderr)
        return 2

    try:
        spec = load_campaign(args.spec)
    except ScenarioError as e:
        return bad(str(e))
    if args.workers is not None and args.workers < 1:
        return bad(f"--workers must be >= 1, got {args.workers}")
    if args.dask_local is not None and args.dask_local < 1:
        return bad(f"--dask-local must be >= 1, got {args.dask_local}")
    if args.in_process and (args.workers or 1) > 1:
        return bad(f"--in-process runs here: not with --workers {args.workers}")
    if args.in_process and (args.dask is not None or args.dask_local is not None):
        return bad("--in-process runs here: not with --dask/--dask-local")
    out = args.out
    if not out:
        return bad("--out must name a folder")
    if os.path.exists(out) and not os.path.isdir(out):
        return bad(f"--out {out} exists and is not a folder")
    workers = 1 if args.in_process else args.workers or os.cpu_count() or 1
    try:
        result = runner.run_campaign(
            spec,
            out,
            workers=workers,
            dask_address=args.dask,
            dask_local=args.dask_local,
            keep_runs=args.keep_runs,
            resume=args.resume,
            in_process=args.in_process,
        )
    except runner.CampaignSetupError as e:
        return bad(str(e))
    except runner.WorkerPoolError as e:
        print(f"pfs-drake campaign: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        rows = runner.read_results(os.path.join(out, "results.csv"))
        print(
            f"\npfs-drake campaign: interrupted; {out}/results.csv holds {len(rows)} "
            "rows of finished scenarios; rerun with --resume to complete it",
            file=sys.stderr,
        )
        return 130
    rows = result["rows"]
    summary = report.write_summary(out, rows, spec)
    figures = report.write_figures(out, rows, spec, traces=result.get("traces"))
    print(report.summary_markdown(summary).split("\n## Nominal")[0].strip())
    print(
        f"wrote {out}/results.csv ({len(rows)} rows), summary.json, summary.md, "
        f"figures/ ({', '.join(figures)})" + (", runs/" if args.keep_runs else "")
    )
    return 0
