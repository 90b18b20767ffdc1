"""Campaign reports: summary.json, summary.md and the figures, from results.csv rows.

Per family and controller (and over all families, and per nominal kind):
collision rate over the avoidable scenarios (the reference found a
contact-free profile) with a 95 % Wilson interval, arrival rate, median and
90th percentile of final_time / T_star (runs that arrived without a
collision, scenarios with a finite T_star) and of final_time / T_nominal
(same runs), and quantiles of the minimum clearance. Figures: ECDF of
final_time / T_star per controller, histogram of the minimum clearance,
collision rate per family with intervals, and the s-t figure of each
controller's worst run (re-simulated: every run is seeded). Per controller
also the decision-stability metrics (`pfs_drake.campaign.stability`).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from pfs_drake.campaign.stability import stability_stats, stability_table

Z95 = 1.959963984540054  # standard normal 97.5 % quantile


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (lo, hi) of a proportion k / n (NaNs if n = 0)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def error_bar(rate: float, lo: float, hi: float) -> tuple[float, float, float]:
    """(bar height, extent below, extent above) of a rate with its interval
    [lo, hi], for matplotlib's `yerr` (which refuses negative extents).

    The Wilson interval holds the rate only up to rounding: at k = n its upper
    end is 1 - 1 ulp for some n, at k = 0 its lower end may exceed 0 by as
    much, so the extents are clipped at 0. A group without avoidable
    scenarios (rate NaN) is a bar of height 0 without extents."""
    if not np.isfinite(rate):
        return 0.0, 0.0, 0.0
    below = rate - lo if np.isfinite(lo) else 0.0
    above = hi - rate if np.isfinite(hi) else 0.0
    return float(rate), max(0.0, below), max(0.0, above)


def _float(x: str) -> float:
    return float(x) if x not in ("", None) else math.nan


def _bool(x: str):
    return {"True": True, "False": False}.get(x)


def typed(rows: list[dict]) -> list[dict]:
    """results.csv text rows with numbers and booleans parsed."""
    out = []
    for r in rows:
        t = dict(r)
        for c in (
            "min_clearance",
            "final_time",
            "T_nominal",
            "T_opt",
            "T_star",
            "max_penetration",
            "nominal_stretch",
            "sim_wall_time_s",
            "plan_wall_time_s",
            "reference_wall_time_s",
            "skid_ticks",
            "alarm_ticks",
            "cbf_infeasible_ticks",
            "reversing_ticks",
            "v_min",
            "final_approach_time",
        ):
            t[c] = _float(r.get(c, ""))
        for c in ("collided", "arrived", "unavoidable"):
            t[c] = _bool(r.get(c, ""))
        t["index"] = int(r["index"])
        t["ok"] = not r.get("error")
        t["nominal_kind"] = (
            "time_optimal"
            if t["nominal_stretch"] == 1.0
            else (f"stretched x{t['nominal_stretch']:g}" if t["ok"] else "")
        )
        out.append(t)
    return out


def _quantile(x, q):
    x = np.asarray([v for v in x if np.isfinite(v)], dtype=float)
    return float(np.quantile(x, q)) if len(x) else math.nan


def group_stats(rows: list[dict]) -> dict:
    """The statistics of one group of typed rows (see the module docstring)."""
    ok = [r for r in rows if r["ok"]]
    avoidable = [r for r in ok if r["unavoidable"] is False]
    collided = sum(1 for r in avoidable if r["collided"])
    lo, hi = wilson_interval(collided, len(avoidable))
    arrived = [r for r in ok if r["arrived"]]
    # Time ratios over the runs that arrived without a collision: a run that
    # drove through an obstacle is not an arrival to compare with T*.
    clean = [r for r in arrived if not r["collided"]]
    ratio_star = [
        r["final_time"] / r["T_star"] for r in clean if np.isfinite(r["T_star"])
    ]
    ratio_nom = [r["final_time"] / r["T_nominal"] for r in clean]
    clearance = [r["min_clearance"] for r in ok]
    return {
        "runs": len(rows),
        "errors": len(rows) - len(ok),
        "avoidable": len(avoidable),
        "collisions_avoidable": collided,
        "collision_rate": collided / len(avoidable) if avoidable else math.nan,
        "collision_rate_ci95": [lo, hi],
        "collisions_all": sum(1 for r in ok if r["collided"]),
        "arrival_rate": len(arrived) / len(ok) if ok else math.nan,
        "ratio_T_star_median": _quantile(ratio_star, 0.5),
        "ratio_T_star_p90": _quantile(ratio_star, 0.9),
        "ratio_T_nominal_median": _quantile(ratio_nom, 0.5),
        "ratio_T_nominal_p90": _quantile(ratio_nom, 0.9),
        "clearance_p10": _quantile(clearance, 0.1),
        "clearance_median": _quantile(clearance, 0.5),
        "clearance_p90": _quantile(clearance, 0.9),
        "max_penetration": _quantile([r["max_penetration"] for r in ok], 1.0),
        "cbf_infeasible_ticks": int(
            np.nansum([r["cbf_infeasible_ticks"] for r in ok]) if ok else 0
        ),
        "skid_ticks_median": _quantile([r["skid_ticks"] for r in ok], 0.5),
        # The finish: reversing ticks summed over the runs, the runs with any,
        # the least speed, and the time over the last 0.3 m of the arrivals.
        "reversing_ticks": int(
            np.nansum([r["reversing_ticks"] for r in ok]) if ok else 0
        ),
        "reversing_runs": sum(1 for r in ok if r["reversing_ticks"] > 0),
        "v_min": _quantile([r["v_min"] for r in ok], 0.0),
        "final_approach_time_median": _quantile(
            [r["final_approach_time"] for r in arrived], 0.5
        ),
        "final_approach_time_max": _quantile(
            [r["final_approach_time"] for r in arrived], 1.0
        ),
    }


def _nan_to_none(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    return x


def summarize(rows: list[dict], spec) -> dict:
    """summary.json's content for the typed `rows` of a campaign `spec`."""
    controllers = spec.controllers
    families = list(dict.fromkeys(f.family for f in spec.families))
    by_scenario = {}
    for r in rows:
        by_scenario.setdefault(r["index"], r)
    scen = list(by_scenario.values())
    out = {
        "campaign": spec.name,
        "scenarios": len(scen),
        "runs": len(rows),
        "errors": sum(1 for r in rows if not r["ok"]),
        "reference": {
            "unavoidable": sum(1 for r in scen if r["unavoidable"] is True),
            "no_arrival": sum(
                1
                for r in scen
                if r["unavoidable"] is False and not np.isfinite(r["T_star"])
            ),
            "avoidable": sum(1 for r in scen if r["unavoidable"] is False),
        },
        "controllers": {},
        "stability": {},
        "families": {},
        "nominal": {},
    }
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        out["controllers"][c] = group_stats(mine)
        out["stability"][c] = stability_stats(mine)
        for fam in families:
            out["families"].setdefault(fam, {})[c] = group_stats(
                [r for r in mine if r["family"] == fam]
            )
        for kind in sorted({r["nominal_kind"] for r in mine if r["nominal_kind"]}):
            out["nominal"].setdefault(kind, {})[c] = group_stats(
                [r for r in mine if r["nominal_kind"] == kind]
            )
    return _nan_to_none(out)


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def _num(x, digits=2) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _table(groups: dict) -> list[str]:
    lines = [
        "| controller | collisions / avoidable | rate [95 % CI] | arrived | "
        "T/T* median (p90) | T/T_nom median (p90) | clearance p10 / median [m] | "
        "reversing ticks (runs) | last 0.3 m median (max) [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c, g in groups.items():
        lo, hi = g["collision_rate_ci95"]
        ci = "" if lo is None else f" [{_pct(lo)}, {_pct(hi)}]"
        lines.append(
            f"| {c} | {g['collisions_avoidable']} / {g['avoidable']} | "
            f"{_pct(g['collision_rate'])}{ci} | {_pct(g['arrival_rate'])} | "
            f"{_num(g['ratio_T_star_median'])} ({_num(g['ratio_T_star_p90'])}) | "
            f"{_num(g['ratio_T_nominal_median'])} ({_num(g['ratio_T_nominal_p90'])}) | "
            f"{_num(g['clearance_p10'], 3)} / {_num(g['clearance_median'], 3)} | "
            f"{g['reversing_ticks']} ({g['reversing_runs']}) | "
            f"{_num(g['final_approach_time_median'])} "
            f"({_num(g['final_approach_time_max'])}) |"
        )
    return lines


def summary_markdown(summary: dict) -> str:
    """summary.md: the tables of `summary` (see `summarize`)."""
    ref = summary["reference"]
    lines = [
        f"# Campaign `{summary['campaign']}`",
        "",
        f"{summary['scenarios']} scenarios, {summary['runs']} runs, "
        f"{summary['errors']} errors. Optimal reference: {ref['avoidable']} avoidable "
        f"({ref['no_arrival']} of them without any collision-free arrival), "
        f"{ref['unavoidable']} unavoidable. Collision rates are over the avoidable "
        "scenarios; T* is the reference's earliest collision-free arrival; time "
        "ratios are over the runs that arrived without a collision.",
        "",
        "## All families",
        "",
        *_table(summary["controllers"]),
    ]
    if summary.get("stability"):
        lines += [
            "",
            "## Decision stability",
            "",
            *stability_table(summary["stability"]),
        ]
    for kind, groups in summary["nominal"].items():
        lines += ["", f"## Nominal: {kind}", "", *_table(groups)]
    for fam, groups in summary["families"].items():
        lines += ["", f"## Family: {fam}", "", *_table(groups)]
    return "\n".join(lines) + "\n"


def write_summary(out: str, rows_text: list[dict], spec, extra: dict | None = None):
    """Write summary.json and summary.md into `out`; returns the summary."""
    summary = summarize(typed(rows_text), spec)
    if extra:
        summary.update(extra)
    with open(os.path.join(out, "summary.json"), "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(out, "summary.md"), "w", encoding="utf-8") as f:
        f.write(summary_markdown(summary))
    return summary


def worst_runs(rows: list[dict], controllers) -> dict:
    """Per controller, the typed row of its worst avoidable run: the smallest
    minimum clearance (ties: the lowest index)."""
    worst = {}
    for c in controllers:
        mine = [
            r
            for r in rows
            if r["controller"] == c
            and r["ok"]
            and r["unavoidable"] is False
            and np.isfinite(r["min_clearance"])
        ]
        if mine:
            worst[c] = min(mine, key=lambda r: (r["min_clearance"], r["index"]))
    return worst


def write_figures(
    out: str, rows_text: list[dict], spec, traces: dict | None = None
) -> list[str]:
    """The campaign figures into out/figures/ (PNG and SVG); returns their names.

    `traces`: `runner.run_campaign`'s worst-run traces; an s-t figure whose
    worst run is there is drawn from it (no new simulation or search), the
    others (e.g. rows of a resumed campaign) simulate the run again."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pfs_drake.sim.plots import save

    rows = typed(rows_text)
    folder = os.path.join(out, "figures")
    names = []
    controllers = spec.controllers
    families = list(dict.fromkeys(f.family for f in spec.families))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for c in controllers:
        x = np.sort(
            [
                r["final_time"] / r["T_star"]
                for r in rows
                if r["controller"] == c
                and r["ok"]
                and r["arrived"]
                and not r["collided"]
                and np.isfinite(r["T_star"])
                and r["unavoidable"] is False
            ]
        )
        n_all = sum(
            1
            for r in rows
            if r["controller"] == c and r["ok"] and np.isfinite(r["T_star"])
        )
        if len(x) and n_all:
            ax.step(x, np.arange(1, len(x) + 1) / n_all, where="post", label=c)
    ax.axvline(1.0, color="k", lw=0.8)
    ax.set(
        xlabel="final_time / T* (runs that arrived without a collision)",
        ylabel="fraction of scenarios with a finite T*",
        title=f"{spec.name}: arrival time against the optimal reference",
    )
    ax.grid(alpha=0.3)
    ax.legend()
    save(fig, folder, "ecdf_T_star")
    names.append("ecdf_T_star")

    fig, ax = plt.subplots(figsize=(7, 4.5))
    values = [
        [r["min_clearance"] for r in rows if r["controller"] == c and r["ok"]]
        for c in controllers
    ]
    finite = [v for vs in values for v in vs if np.isfinite(v)]
    if finite:
        bins = np.linspace(min(finite), max(finite), 40)
        for c, v in zip(controllers, values):
            ax.hist(v, bins=bins, histtype="step", lw=1.5, label=c)
    ax.axvline(0.0, color="r", lw=0.8, label="contact")
    ax.axvline(
        spec.base.controller.safety_distance,
        color="k",
        ls="--",
        lw=0.8,
        label="safety distance",
    )
    ax.set(
        xlabel="minimum clearance over the run [m] (negative: penetration)",
        ylabel="runs",
        title=f"{spec.name}: minimum clearance",
    )
    ax.grid(alpha=0.3)
    ax.legend()
    save(fig, folder, "clearance_histogram")
    names.append("clearance_histogram")

    fig, ax = plt.subplots(figsize=(max(7, 1.3 * len(families) + 2), 4.5))
    width = 0.8 / len(controllers)
    for i, c in enumerate(controllers):
        rates, los, his = [], [], []
        for fam in families:
            g = group_stats(
                [r for r in rows if r["controller"] == c and r["family"] == fam]
            )
            rate, below, above = error_bar(
                g["collision_rate"], *g["collision_rate_ci95"]
            )
            rates.append(rate)
            los.append(below)
            his.append(above)
        x = np.arange(len(families)) + (i - (len(controllers) - 1) / 2) * width
        ax.bar(x, rates, width, yerr=[los, his], capsize=2, label=c)
    ax.set_xticks(np.arange(len(families)), families)
    ax.set(
        ylabel="collision rate (avoidable scenarios)",
        ylim=(0, 1.05),
        title=f"{spec.name}: collisions per family, 95 % Wilson intervals",
    )
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    save(fig, folder, "collision_rates")
    names.append("collision_rates")

    # One generation, plan and reference per scenario, shared by the
    # controllers whose worst run it is.
    prepared = {}
    for c, r in worst_runs(rows, controllers).items():
        trace = (traces or {}).get(c)
        # The trace of another run (resumed rows), or a reference without a
        # profile (the static shortcut: the figure draws the search's wait).
        if trace is not None and (
            trace["index"] != r["index"]
            or trace.get("reference") is None
            or len(trace["reference"]["t"]) < 2
        ):
            trace = None
        key = (r["index"], trace is None)
        if key not in prepared:
            prepared[key] = st_prepare(spec, r["index"], search=trace is None)
        fig = st_figure(spec, r["index"], c, prepared[key], trace)
        name = f"st_worst_{c}"
        save(fig, folder, name)
        names.append(name)
    return names


def st_prepare(spec, index: int, search: bool = True) -> dict:
    """What the s-t figures of scenario `index` share whatever the
    controller: the generated scenario, and the distance table of its
    obstacles (filled by the figure as far as it draws) with, if `search`,
    the optimal reference that computed it."""
    from pfs_drake.campaign.families import generate, scenario_entry
    from pfs_drake.campaign.reference import reference_table, scenario_reference
    from pfs_drake.scenario import build_obstacles

    fi, k, sid = scenario_entry(spec, index)
    g = generate(spec, fi, k, index, sid)
    obstacles = build_obstacles(g.scenario)
    if not search:
        table = reference_table(
            g.offline, obstacles, g.scenario.simulator.time_limit, spec.reference
        )
        return {"sid": sid, "generated": g, "reference": None, "table": table}
    ref = scenario_reference(
        g.scenario, g.offline, spec.reference, obstacles, keep_table=True
    )
    trace = {"t": ref.t, "s": ref.s, "T_star": ref.T_star, "arrived": ref.arrived}
    return {"sid": sid, "generated": g, "reference": trace, "table": ref.table}


def st_figure(
    spec,
    index: int,
    controller: str,
    prepared: dict | None = None,
    trace: dict | None = None,
):
    """The s-t figure of scenario `index` under `controller`: the obstacles'
    occupancy (contact, and closer than the safety distance), the nominal
    plan, the optimal reference and the simulated s(t). `prepared`:
    `st_prepare(spec, index)` if the caller has it (with `search=False` when
    `trace` gives the reference); `trace`: the run's log and reference traces
    from the campaign (`runner.run_campaign`), else the run is simulated."""
    import matplotlib.pyplot as plt

    from pfs_drake.sim.simulate import simulate

    prepared = prepared or st_prepare(spec, index, search=trace is None)
    sid, g = prepared["sid"], prepared["generated"]
    scenario, offline = g.scenario, g.offline
    if trace is not None:
        run, ref = trace["run"], trace["reference"]
        t, s, d = run["t"], run["s"], run["d"]
    else:
        result = simulate(scenario, controller=controller, offline=offline)
        t, s = result.column("t"), result.column("s")
        d = result.column("d")
        ref = prepared["reference"]
    table = prepared["table"]
    t_end = max(float(t[-1]), ref["t"][-1], offline.nominal.final_time) + 1.0
    rows = slice(0, int(np.searchsorted(table.t, t_end, side="right")))
    table.fill(rows.stop)  # the rows drawn (the search filled fewer or more)
    fig, ax = plt.subplots(figsize=(8, 5))
    safety = scenario.controller.safety_distance
    ax.contourf(
        table.t[rows],
        table.s,
        table.d[rows].T,
        levels=[-1e9, 0.0, safety],
        colors=["#d62728", "#ff9896"],
        alpha=0.8,
    )
    tn = np.linspace(0.0, offline.nominal.final_time, 400)
    ax.plot(tn, offline.nominal.s_n(tn), "k--", lw=1, label="nominal plan s_n(t)")
    if len(ref["t"]) > 1:
        label = (
            f"optimal reference (T* = {ref['T_star']:.2f} s)"
            if ref["arrived"]
            else "optimal reference (no collision-free arrival)"
        )
        ax.plot(ref["t"], ref["s"], "g-", lw=1.2, label=label)
    ax.plot(t, s, "b-", lw=1.5, label=f"{controller} s(t)")
    hit = d < 0
    if np.any(hit):
        ax.plot(t[hit], s[hit], "r.", ms=3, label="contact")
    ax.set(
        xlim=(0, t_end),
        ylim=(0, offline.path.length * 1.02),
        xlabel="t [s]",
        ylabel="s [m]",
        title=(
            f"{sid} ({g.family}, T/T_opt = {g.nominal_stretch:g}) under {controller}: "
            f"min clearance {np.min(d):.3f} m\n"
            "red: the robot at s would touch an obstacle at t; pink: closer than "
            f"d^0 = {safety} m"
        ),
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    return fig
