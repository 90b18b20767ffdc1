"""Soak a campaign spec (issue 14 item 5): every scenario x controller,
each log checked for NaN / non-finite values, each scenario against the
resource budget, exceptions counted (pfs_drake.campaign.soak).

    .venv/bin/python analysis/soak.py diagrams/campaigns/soak.yaml \
        --out out/soak --workers 2 [--count N]

`--count N` keeps the first N scenarios of each family in proportion (a
smaller soak, stated as such in its soak.json). Prints the totals.
"""

import argparse
import copy
import json
import math
import sys

from pfs_drake.campaign.soak import run_soak
from pfs_drake.campaign.spec import check_campaign, load_campaign


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec")
    parser.add_argument("--out", required=True)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--count", type=int, default=None)
    args = parser.parse_args(argv)
    spec = load_campaign(args.spec)
    if args.count is not None:
        total = sum(f.count for f in spec.families)
        spec = copy.deepcopy(spec)
        for f in spec.families:
            f.count = max(1, math.floor(f.count * args.count / total))
        check_campaign(spec)
    totals = run_soak(
        spec,
        args.out,
        workers=args.workers,
        log=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(json.dumps({k: v for k, v in totals.items() if k != "problems"}, indent=2))
    for p in totals["problems"][:20]:
        print(p)


if __name__ == "__main__":
    main()
