"""`pfs-drake replay RUN_DIR`: replay.html of a simulate output folder."""

from __future__ import annotations

import os

import numpy as np


def cmd_replay(args) -> int:
    """`pfs-drake replay RUN_DIR`: replay.html of a simulate output folder."""
    from pfs_drake.app import replay
    from pfs_drake.scenario import ScenarioError

    if not (args.rate > 0 and np.isfinite(args.rate)):
        raise ScenarioError(f"--rate must be positive, got {args.rate}")
    try:
        scenario, columns, rows = replay.load_run(args.run_dir)
    except (FileNotFoundError, ValueError) as e:
        # Bad input (exit 2): a missing file, an unreadable log.
        raise ScenarioError(str(e)) from None
    target = os.path.join(args.run_dir, "replay.html")
    # Written beside and renamed: no half-written replay.html on a failure.
    tmp = target + ".tmp"
    try:
        frames = replay.write_replay(
            tmp,
            scenario,
            columns,
            rows,
            rate=args.rate,
            title=f"pfs-drake replay: {scenario.name}",
            controller=replay.run_controller(args.run_dir),
        )
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    print(f"wrote {target} ({frames} frames at {args.rate:g} Hz)")
    return 0
