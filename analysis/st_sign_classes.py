"""Where and why the s-t planner's applied force changes sign in closed loop
(issue 23, docs/results/st_planner_sticky.md, "The sign changes by cause").

    python analysis/st_sign_classes.py SPEC [--per-family N] [--set KEY=VALUE ...]

Generates the first N scenarios of each family of the campaign SPEC and
simulates `st_planner` on each in this process, recording at every control
tick what the controller computed: the tracked reference (s_r, v_r, a_r),
the tracking law's feed-forward u_ff = a v v_r + M a_r + m g z' and
feedback u - u_ff, the never-reverse floor, the drive hysteresis' coasting,
the plan status and whether a replan ran. Each sign change the metric counts
(`pfs_drake.sim.metrics.sign_changes` on the log's applied u: consecutive
rows with |u| >= 1 N of opposite sign) is put into the first class that
applies, at the row where the new sign appears (i) and the previous counted
row (i0):

- `brake`: the plan status at i or i0 is braking or the fail-safe;
- `arc`: the final braking arc is tracked at i or i0;
- `saturation`: the applied u has another sign than the controller's
  (and differs by > 0.5 N) at i or i0: the near-edge saturation at the
  band's edge turned it (a clip at U1 or U2 of the same sign is not);
- `floor`: the controller's u at i is the never-reverse floor;
- `rest`: the robot is at rest at i or i0 (v < 0.01 m/s: a waiting robot
  moved on and stopped again);
- `coast_end`: the drive hysteresis coasted between i0 and i (a drive
  after a coast that followed a brake: the hysteresis' own switch);
- `plan_ff` / `replan_ff`: the feed-forward changed sign with u (both
  feed-forwards have their u's sign) without / with a replan in (i0, i]:
  the plan's own acceleration and braking / a new plan's;
- `feedback`: the feed-forward kept its sign; the law's correction of a
  tracking error turned u;
- `other`.

Each class is split by the plan status at i (nominal, qp, dp) and by the
swing (`small`: both u within 5 N; `large`). `--set` overrides
`st_planner:` options of the base scenario (e.g. `--set qp_w_a1=0.5`).
Prints the counts and the median sign changes (the metric's, from the
summary, and the classified total, which agree).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses

import numpy as np
import yaml

from pfs_drake.campaign.families import entry_family, generate, scenario_entry
from pfs_drake.campaign.spec import load_campaign
from pfs_drake.control.baselines import braking_input
from pfs_drake.control.st_controller import StPlannerController
from pfs_drake.control.st_planner.params import PLAN_STATUS_NAMES
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.sim.metrics import U_DEADBAND

_REST = 0.01  # m/s
_SMALL = 5.0  # N: a few 0.01 m/s^2 on the campaign's 60 kg robot
_SAT = 0.5  # N: the saturation changed u
CLASSES = (
    "brake",
    "arc",
    "saturation",
    "floor",
    "rest",
    "coast_end",
    "plan_ff",
    "replan_ff",
    "feedback",
    "other",
)

_TRACE: list[dict] = []
_original_compute = StPlannerController.compute


def _recording_compute(self, t, state, nominal, obstacles, estimates, previous):
    """`StPlannerController.compute`, recording the tick (module docstring)."""
    last = float(np.asarray(previous)[self._o_book])
    x = _original_compute(self, t, state, nominal, obstacles, estimates, previous)
    s, v = float(state[0]), float(state[1])
    s_r, v_r, a_r = (float(c) for c in x[8:11])
    M, a, gz = (float(c) for c in path_coefficients(self._path, self._robot, s))
    u_ff = a * v * v_r + M * a_r + gz
    guard = float(braking_input(M, a, gz, v, self.period))
    ref = self._reference(x, t, nominal)
    on_arc = bool(self.final_arc.takes_over(s, ref[0], ref[1], ref[2]))
    _TRACE.append(
        {
            "t": float(t),
            "u": float(x[0]),
            "u_ff": u_ff,
            "guard": guard,
            "status": int(x[self._o_info]),
            "replanned": bool(x[self._o_book] != last),
            "v": v,
            "arc": on_arc,
        }
    )
    return x


@contextlib.contextmanager
def recording():
    """`StPlannerController.compute` records every tick into `_TRACE`
    inside the block (restored after it)."""
    StPlannerController.compute = _recording_compute
    try:
        yield _TRACE
    finally:
        StPlannerController.compute = _original_compute


def classify(
    log_t, log_u, log_v, trace: list[dict], verbose: bool = False
) -> list[tuple[str, str, str]]:
    """(class, status, swing) of each counted sign change of the log's
    applied u (times log_t [s]) against the controller's per-tick `trace`."""
    tt = np.array([r["t"] for r in trace])

    def tick(t):
        # The controller's last update at or before the log row's time.
        k = int(np.searchsorted(tt, t + 1e-9, side="right")) - 1
        return trace[max(k, 0)], max(k, 0)

    idx = np.flatnonzero(np.abs(log_u) >= U_DEADBAND)
    signs = np.sign(log_u[idx])
    out = []
    for k in np.flatnonzero(signs[1:] != signs[:-1]) + 1:
        i, i0 = idx[k], idx[k - 1]
        r, ki = tick(log_t[i])
        r0, k0 = tick(log_t[i0])
        between = trace[k0 + 1 : ki + 1]
        status = PLAN_STATUS_NAMES.get(r["status"], "?")
        swing = "small" if max(abs(log_u[i]), abs(log_u[i0])) < _SMALL else "large"
        brake_like = {"brake", "failsafe"}
        statuses = {PLAN_STATUS_NAMES.get(x["status"], "?") for x in (r, r0)}
        if statuses & brake_like:
            c = "brake"
        elif r["arc"] or r0["arc"]:
            c = "arc"
        elif any(
            abs(lu - x["u"]) > _SAT and np.sign(lu) != np.sign(x["u"])
            for lu, x in ((log_u[i], r), (log_u[i0], r0))
        ):
            c = "saturation"
        elif abs(r["u"] - r["guard"]) < 1e-9 and r["u"] < 0:
            c = "floor"
        elif log_v[i] < _REST or log_v[i0] < _REST:
            c = "rest"
        elif any(x["u"] == 0.0 and x["u_ff"] + 1e-12 > 0.0 for x in between[:-1]):
            c = "coast_end"
        elif np.sign(r["u_ff"]) == np.sign(log_u[i]) and np.sign(r0["u_ff"]) == np.sign(
            log_u[i0]
        ):
            # The tick where the feed-forward took the new sign: a replan's?
            turn = [
                y
                for x, y in zip(trace[k0:ki], trace[k0 + 1 : ki + 1])
                if np.sign(y["u_ff"]) != np.sign(x["u_ff"])
            ]
            c = "replan_ff" if turn and turn[-1]["replanned"] else "plan_ff"
        elif np.sign(r["u_ff"]) == np.sign(r0["u_ff"]):
            c = "feedback"
        else:
            c = "other"
        out.append((c, status, swing))
        if verbose:
            print(
                f"    t {log_t[i]:6.2f} {c:10s} {status:8s} u {log_u[i0]:7.2f} -> "
                f"{log_u[i]:7.2f} (ctrl {r['u']:7.2f}, ff {r0['u_ff']:7.2f} -> "
                f"{r['u_ff']:7.2f}) v {log_v[i]:.3f} gap {log_t[i] - log_t[i0]:.2f} s"
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("spec")
    ap.add_argument("--per-family", type=int, default=5)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--families", nargs="*", default=None)
    ap.add_argument("--verbose", action="store_true", help="print each sign change")
    args = ap.parse_args()
    from pfs_drake.campaign.families import scenario_count
    from pfs_drake.sim.simulate import simulate

    spec = load_campaign(args.spec)
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = yaml.safe_load(value)
    seen = collections.Counter()
    totals = collections.Counter()
    per_family = collections.defaultdict(list)
    counts, metric_counts, rows = [], [], []
    for index in range(scenario_count(spec)):
        fi, k, sid = scenario_entry(spec, index)
        family = entry_family(spec, fi)
        if args.families and family not in args.families:
            continue
        if seen[family] >= args.per_family:
            continue
        seen[family] += 1
        g = generate(spec, fi, k, index, sid)
        scenario = g.scenario
        if overrides:
            scenario = dataclasses.replace(
                scenario,
                st_planner=dataclasses.replace(scenario.st_planner, **overrides),
            )
        with recording() as trace:
            trace.clear()
            result = simulate(scenario, controller="st_planner", offline=g.offline)
        found = classify(
            result.column("t"),
            result.column("u"),
            result.column("v"),
            list(_TRACE),
            args.verbose,
        )
        summ = result.summary
        totals.update(found)
        counts.append(len(found))
        metric_counts.append(int(summ["u_sign_changes"]))
        per_family[family].append(len(found))
        by_class = collections.Counter(c for c, _, _ in found)
        rows.append((sid, len(found), by_class, summ))
        print(
            f"{sid:18s} {int(summ['u_sign_changes']):3d} "
            f"T {summ['final_time']:.2f} arrived {summ['arrived']} "
            f"collided {summ['collided']} brake {summ['brake_ticks']} "
            + ", ".join(f"{c} {n}" for c, n in by_class.most_common()),
            flush=True,
        )
    print(f"== {len(counts)} runs, overrides {overrides or 'none'}")
    print(
        f"median sign changes {np.median(metric_counts)} (classified "
        f"{np.median(counts)}), total {sum(metric_counts)}, largest "
        f"{max(metric_counts)}, runs <= 3: "
        f"{sum(1 for n in metric_counts if n <= 3)}"
    )
    print("distribution:", dict(sorted(collections.Counter(metric_counts).items())))
    by_class = collections.Counter()
    for (c, st, sw), n in totals.items():
        by_class[c] += n
    for c, n in by_class.most_common():
        parts = sorted(
            ((st, sw, m) for (cc, st, sw), m in totals.items() if cc == c),
            key=lambda x: -x[2],
        )
        print(
            f"  {c:10s} {n:4d} ({100 * n / max(sum(by_class.values()), 1):4.1f} %)  "
            + ", ".join(f"{st}/{sw} {m}" for st, sw, m in parts)
        )
    for fam, ns in per_family.items():
        print(f"  family {fam:14s} median {np.median(ns)} {ns}")
    ticks = sum(int(r[3]["ticks"]) for r in rows)
    brake = sum(int(r[3]["brake_ticks"] or 0) for r in rows)
    print(f"brake share {100 * brake / max(ticks, 1):.2f} % of {ticks} ticks")


if __name__ == "__main__":
    main()
