"""The case study on the multibody robot against the 1-D path dynamics (issue 25).

    python analysis/multibody_case_study.py [--scenario FILE]
        [--markdown docs/results/multibody_case_study.md]
        [--figure docs/figures/multibody_case_study] [--out out/multibody]

Runs the scenario (default: diagrams/scenarios/kyriakopoulos1993.yaml) six
times in one process, controller pfs: with `plant.model` path_dynamics and
multibody, each with the scenario's own saturation ("default"), with
`controller.saturation: friction` and `plan.band_limits: friction`
("friction"), and with those held to `plan.friction_utilisation` =
`--utilisation` (0.9) of each wheel's friction ("friction k=0.9";
`--utilisation 1` skips it). Reported per run: arrival, final time,
collision and least distance, the wall time and real-time factor (same
process, same load: the ratio multibody / path dynamics is the number that
travels between machines), the max |lateral error| and |heading error|, the
slip ticks (some wheel's contact slipping faster than `plant.slip_speed`)
and the largest slip speed, and the allocation's predicted friction-
exceeding ticks (`skid_ticks`: the allocation (81) of the applied u has a
negative margin). For each multibody run also: how many of its slip ticks
the allocation predicted (its own log's margins), and how many slip ticks
fall where the allocation's margin is within 1 N of the friction edge. The
figure compares s(t), v(t), the lateral error and the slip against the
allocation's predicted margin.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from pfs_drake.plant_config import PlantConfig  # noqa: E402
from pfs_drake.scenario import load_scenario  # noqa: E402
from pfs_drake.sim.simulate import SKID_TOLERANCE, simulate  # noqa: E402

CASE_STUDY = os.path.join(ROOT, "diagrams", "scenarios", "kyriakopoulos1993.yaml")
# A tick is "near the friction edge" when the allocation's margin is below
# this [N] (the friction saturation rides at 0).
EDGE = 1.0
# The friction utilisation of the third pair of runs (plan.friction_utilisation).
UTILISATION = 0.9


def variants(scenario, utilisation: float | None = UTILISATION):
    """{(saturation label, plant model): Scenario}: the scenario's own
    saturation ("default"), the friction saturation and band ("friction"),
    and with `utilisation` the friction saturation and band held to that
    share of eta F_i (`plan.friction_utilisation`, "friction k=...")."""

    def friction(share):
        return dataclasses.replace(
            scenario,
            controller=dataclasses.replace(scenario.controller, saturation="friction"),
            plan=dataclasses.replace(
                scenario.plan, band_limits="friction", friction_utilisation=share
            ),
        )

    bases = [("default", scenario), ("friction", friction(1.0))]
    if utilisation is not None and utilisation != 1.0:
        bases.append((f"friction k={utilisation:g}", friction(utilisation)))
    out = {}
    for label, base in bases:
        out[(label, "path_dynamics")] = base
        out[(label, "multibody")] = dataclasses.replace(
            base, plant=PlantConfig(model="multibody")
        )
    return out


def _slipping(result, threshold: float) -> np.ndarray:
    slips = [c for c in result.columns if c.endswith("_slip")]
    if not slips:
        return np.zeros(len(result.log), dtype=bool)
    return np.any(np.array([result.column(c) for c in slips]) > threshold, axis=0)


def run(
    *,
    scenario: str = CASE_STUDY,
    out_dir: str | None = None,
    utilisation: float | None = UTILISATION,
) -> dict:
    """Simulate the variants; returns {key: (SimulationResult, row)}."""
    base = load_scenario(scenario)
    results = {}
    for key, sc in variants(base, utilisation).items():
        print(f"running {key} ...", flush=True)
        result = simulate(sc)
        s = result.summary
        row = {
            "arrived": s["arrived"],
            "final_time": s["final_time"],
            "collided": s["collided"],
            "min_distance": s["min_distance"],
            "wall": s["sim_wall_time_s"],
            "rtf": s["real_time_factor"],
            "skid_ticks": s["skid_ticks"],
        }
        if key[1] == "multibody":
            threshold = sc.plant.slip_speed
            slip = _slipping(result, threshold)
            margin = result.column("margin_min")
            row.update(
                max_lateral_error=s["max_lateral_error"],
                max_heading_error=s["max_heading_error"],
                slip_ticks=s["slip_ticks"],
                max_slip_speed=s["max_slip_speed"],
                slip_predicted=int(np.count_nonzero(slip & (margin < -SKID_TOLERANCE))),
                slip_near_edge=int(np.count_nonzero(slip & (margin < EDGE))),
            )
        results[key] = (result, row)
        if out_dir:
            os.makedirs(out_dir, exist_ok=True)
            np.savetxt(
                os.path.join(out_dir, f"log_{key[0].replace(' ', '_')}_{key[1]}.csv"),
                result.log,
                delimiter=",",
                header=",".join(result.columns),
                comments="",
            )
    return results


def markdown(results: dict, scenario: str) -> str:
    """The results page."""
    name = os.path.relpath(scenario, ROOT)
    lines = [
        "# Results: the case study on the multibody robot",
        "",
        f"Written by `python analysis/multibody_case_study.py` on `{name}`,"
        " controller pfs; see [the multibody robot](../multibody.md) for the model"
        " and the reading. The physics are deterministic; the wall times are"
        " this machine's at its load of the moment: only the same-process ratios"
        " carry.",
        "",
        "| saturation | plant | arrived | final time [s] | collided | min d [m] "
        "| wall [s] | real time | skid ticks (allocation) | max lat. err. [m] "
        "| max head. err. [rad] | slip ticks | max slip [m/s] | slip ticks predicted "
        f"| slip ticks within {EDGE:g} N of the edge |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- "
        "| --- | --- | --- |",
    ]
    for (label, model), (_, r) in results.items():

        def f(name, fmt):
            value = r.get(name)
            return "" if value is None else format(value, fmt)

        lines.append(
            f"| {label} | {model} | {r['arrived']} | {r['final_time']:.3f} "
            f"| {r['collided']} | {f('min_distance', '.3f')} | {r['wall']:.1f} "
            f"| {r['rtf']:.2f}x | {r['skid_ticks']} | {f('max_lateral_error', '.4f')} "
            f"| {f('max_heading_error', '.4f')} | {f('slip_ticks', 'd')} "
            f"| {f('max_slip_speed', '.3f')} | {f('slip_predicted', 'd')} "
            f"| {f('slip_near_edge', 'd')} |"
        )
    lines.append("")
    for label in _labels(results):
        one_d = results[(label, "path_dynamics")][1]
        body = results[(label, "multibody")][1]
        lines.append(
            f"- {label}: final time {body['final_time']:.3f} s against "
            f"{one_d['final_time']:.3f} s "
            f"({100 * (body['final_time'] / one_d['final_time'] - 1):+.2f} %); "
            f"wall time ratio multibody / path dynamics "
            f"{body['wall'] / one_d['wall']:.1f}"
        )
    return "\n".join(lines) + "\n"


def _labels(results: dict) -> list:
    return list(dict.fromkeys(label for label, _ in results))


def figure(results: dict, stem: str, title: str) -> None:
    """s(t), v(t), lateral error and slip against the predicted margin."""
    import matplotlib.pyplot as plt

    labels = _labels(results)
    fig, axes = plt.subplots(
        4, len(labels), figsize=(6 * len(labels), 10), sharex=True, squeeze=False
    )
    for col, label in enumerate(labels):
        one_d = results[(label, "path_dynamics")][0]
        body = results[(label, "multibody")][0]
        ax = axes[:, col]
        for r, name, style in (
            (one_d, "path dynamics", "-"),
            (body, "multibody", "--"),
        ):
            ax[0].plot(r.column("t"), r.column("s"), style, label=name)
            ax[1].plot(r.column("t"), r.column("v"), style, label=name)
        t = body.column("t")
        ax[2].plot(t, 100 * body.column("lateral_error"), label="lateral error")
        ax[2].plot(t, np.degrees(body.column("heading_error")), label="heading error")
        slips = [c for c in body.columns if c.endswith("_slip")]
        for c in slips:
            ax[3].plot(t, body.column(c), lw=0.8, label=c)
        twin = ax[3].twinx()
        twin.plot(
            one_d.column("t"),
            one_d.column("margin_min"),
            "k:",
            lw=0.8,
            label="1-D allocation margin",
        )
        twin.set_ylabel("allocation margin [N]")
        twin.legend(loc="upper right", fontsize=7)
        ax[0].set_title(f"{title}: saturation {label}")
        ax[0].set_ylabel("s [m]")
        ax[1].set_ylabel("v [m/s]")
        ax[2].set_ylabel("lateral [cm], heading [deg]")
        ax[3].set_ylabel("contact slip speed [m/s]")
        ax[3].set_xlabel("t [s]")
        for a in ax[:3]:
            a.legend(fontsize=7)
        ax[3].legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(f"{stem}.png", dpi=110)  # docs/figures holds PNGs only
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default=CASE_STUDY)
    parser.add_argument("--markdown", help="write the results page here")
    parser.add_argument("--figure", help="write the figure here (stem: .png)")
    parser.add_argument("--out", help="write the logs here")
    parser.add_argument(
        "--utilisation",
        type=float,
        default=UTILISATION,
        help="plan.friction_utilisation of the third pair of runs (1: none)",
    )
    args = parser.parse_args()
    results = run(
        scenario=args.scenario, out_dir=args.out, utilisation=args.utilisation
    )
    text = markdown(results, args.scenario)
    print(text)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text)
    if args.figure:
        figure(results, args.figure, os.path.basename(args.scenario))


if __name__ == "__main__":
    main()
