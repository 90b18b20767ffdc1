"""How far the case study's reference outputs move under round-off.

The stored references (tests/reference/) were written on one machine; another
machine, another BLAS/LAPACK kernel or another numpy SIMD path rounds
differently. This script measures by how much, so that the reference tests'
tolerances (tests/test_reference_outputs.py) follow the numerics:

* kernels: the same computation in fresh interpreters with OpenBLAS forced
  to other cores (`OPENBLAS_CORETYPE`: the machine's own, Haswell,
  Sandybridge) and numpy's dispatch of AVX-512 and AVX2 disabled
  (`NPY_DISABLE_CPU_FEATURES`);
* inputs: every physical input of the scenario scaled by 1 +- 1e-15
  (`pfs_drake.verification.sensitivity.perturb_scenario`, seeded), which
  takes every kernel through another rounding path.

Each configuration computes the off-line profile (`profiles.csv`), the
references' `pfs` and `nominal` logs, the `pfs` log with the scenario's own
`max_step`, and (with `--verify`) the `verify` report, and prints per column
the largest deviation from the stored reference, the discrete outcomes (mode
switch ticks, alarm and saturated tick counts, arrival and final time) and
the smallest margin of each threshold crossing. Usage:

    python analysis/reference_sensitivity.py [--seeds 3] [--verify] [--out DIR]

writes `sensitivity.json` and `sensitivity.md` (the tables) to `--out`
(default `out/sensitivity`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "tests"))
sys.path.insert(0, ROOT)

from pfs_drake.verification.sensitivity import (  # noqa: E402
    KERNEL_CONFIGS,
    kernel_environment,
    numpy_dispatch,
    openblas_core,
)

# (name, environment overrides; None removes the variable). The machine's
# own environment may already force a core (OPENBLAS_CORETYPE is set on some
# machines): "native" removes it so that OpenBLAS picks the CPU's own kernels.
# How many of the largest row deviations a log's column records.
TOP_ROWS = 6


def flatten(doc, where="$") -> dict[str, float]:
    """The numbers of a JSON document by their path (booleans and strings
    left out: they are compared exactly by the tests)."""
    out = {}
    if isinstance(doc, dict):
        for k, v in doc.items():
            out |= flatten(v, f"{where}.{k}")
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out |= flatten(v, f"{where}[{i}]")
    elif isinstance(doc, int | float) and not isinstance(doc, bool):
        out[where] = float(doc)
    return out


def discrete(columns, log) -> dict:
    """The discrete outcomes of a log and the margins of its crossings."""
    col = {n: log[:, i] for i, n in enumerate(columns)}
    mode = col["mode"]
    switches = np.flatnonzero(np.diff(mode) != 0) + 1
    gap = np.minimum(
        np.abs(col["u_cmd"] - col["u_hi"]), np.abs(col["u_cmd"] - col["u_lo"])
    )
    return {
        "rows": int(len(log)),
        "mode_switch_rows": switches.tolist(),
        "alarm_ticks": int(np.sum(mode == 1)),
        "saturated_ticks": int(np.sum(col["saturated"] == 1)),
        "final_time": float(col["t"][-1]),
        "min_saturation_gap_N": float(np.min(gap)),
    }


def child(seeds: int, rel: float, with_verify: bool) -> dict:
    """One configuration: deviations from the references for the unperturbed
    inputs (seed None) and `seeds` perturbed ones."""
    import gzip

    from test_reference_outputs import (
        REFERENCE,
        read_csv,
        read_log,
        reference_settings,
        with_controller,
    )

    from pfs_drake.app.cli import PROFILE_COLUMNS, profile_rows
    from pfs_drake.scenario import load_scenario, plan_offline
    from pfs_drake.sim.simulate import simulate
    from pfs_drake.verification import lyapunov
    from pfs_drake.verification.sensitivity import (
        column_deviation,
        perturb_scenario,
        row_deviation,
    )

    shipped = load_scenario(
        os.path.join(ROOT, "diagrams", "scenarios", "kyriakopoulos1993.yaml")
    )
    ref_profile = read_csv(
        gzip.decompress((REFERENCE / "k93_profiles.csv.gz").read_bytes())
    )[1]
    ref_logs = {c: read_log(c)[1] for c in ("pfs", "nominal")}
    ref_verify = json.loads((REFERENCE / "k93_lyapunov.json").read_text())
    runs = []
    for seed in [None, *range(1, seeds + 1)]:
        default = shipped if seed is None else perturb_scenario(shipped, rel, seed)
        offline = plan_offline(default)
        reference = reference_settings(default)
        run = {"seed": seed, "deviation": {}, "top": {}, "discrete": {}}
        profile = np.asarray(profile_rows(offline), dtype=float)
        run["deviation"]["profile"] = dict(
            zip(PROFILE_COLUMNS, column_deviation(profile, ref_profile).tolist())
        )
        variants = {
            "pfs": (reference, "pfs", "pfs"),
            "nominal": (reference, "nominal", "nominal"),
            "pfs_default_max_step": (
                with_controller(default, allocation_timing="after_tick"),
                "pfs",
                "pfs",
            ),
        }
        for name, (scenario, controller, ref_name) in variants.items():
            dut = simulate(scenario, controller=controller, offline=offline)
            ref = ref_logs[ref_name]
            if dut.log.shape != ref.shape:
                run["deviation"][name] = {"shape": [list(dut.log.shape)]}
            else:
                run["deviation"][name] = dict(
                    zip(dut.columns, column_deviation(dut.log, ref).tolist())
                )
                # The largest deviations row by row: a threshold crossing
                # that moved by a tick shows as a few rows far above the rest.
                top = -np.sort(-row_deviation(dut.log, ref), axis=0)[:TOP_ROWS]
                run["top"][name] = dict(zip(dut.columns, top.T.tolist()))
            run["discrete"][name] = discrete(dut.columns, dut.log)
        if with_verify:
            doc = lyapunov.verify(reference, offline).to_json()
            got, want = flatten(doc), flatten(ref_verify)
            run["deviation"]["verify"] = {
                k: abs(got[k] - want[k])
                for k in want
                if k in got and not k.startswith("$.versions")
            }
        runs.append(run)
    return {
        "openblas": openblas_core(),
        "numpy_dispatch": numpy_dispatch(),
        "runs": runs,
    }


def run_config(name, args) -> dict:
    env = kernel_environment(name)
    env.setdefault("MPLBACKEND", "Agg")
    command = [sys.executable, __file__, "--child", "--seeds", str(args.seeds)]
    command += ["--rel", repr(args.rel)] + (["--verify"] if args.verify else [])
    t0 = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{name}: the child failed:\n{done.stderr[-3000:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    result["wall_time_s"] = time.perf_counter() - t0
    return result


def worst(results, quantity):
    """Per column, the largest deviation over every configuration and seed,
    over the unperturbed inputs (the kernels alone), and over the perturbed
    seeds."""
    table: dict[str, list[float]] = {}
    for result in results.values():
        for run in result["runs"]:
            for k, v in run["deviation"].get(quantity, {}).items():
                if isinstance(v, list):
                    raise SystemExit(f"{quantity}: rows differ: {v}")
                row = table.setdefault(k, [0.0, 0.0, 0.0])
                row[0] = max(row[0], v)
                row[1 if run["seed"] is None else 2] = max(
                    row[1 if run["seed"] is None else 2], v
                )
    return table


def stated_tolerance(quantity, column) -> tuple[float, float]:
    """(atol, rtol) that tests/test_reference_outputs.py states for a column."""
    from test_reference_outputs import LOG_TOLERANCE, PROFILE_TOLERANCE

    table = PROFILE_TOLERANCE if quantity == "profile" else LOG_TOLERANCE
    return table.get(column, (1e-12, 1e-12))


def rows_beyond(results, quantity, column) -> str:
    """The most rows of one run whose deviation exceeds the column's stated
    absolute tolerance (of the TOP_ROWS recorded; "" for the profile). With
    a relative part the count is an upper bound."""
    if quantity == "profile":
        return ""
    atol = stated_tolerance(quantity, column)[0]
    most = 0
    for result in results.values():
        for run in result["runs"]:
            top = run["top"].get(quantity, {}).get(column, [])
            most = max(most, sum(1 for v in top if v > atol))
    return f">= {most}" if most == TOP_ROWS else str(most)


def markdown(results, args) -> str:
    lines = [
        "# Round-off sensitivity of the case study's references",
        "",
        f"`python analysis/reference_sensitivity.py --seeds {args.seeds}"
        + (" --verify" if args.verify else "")
        + f"` (inputs perturbed at {args.rel:g} relative).",
        "",
        'Deviations are from the stored references (tests/reference/). "Rows'
        ' beyond it" counts, in the worst single run, the rows whose deviation'
        f" exceeds the stated absolute tolerance (of the {TOP_ROWS} largest"
        " recorded; an upper bound where a relative part is stated): the"
        " tests let the input-following columns exceed it on at most"
        " FLIP_ROWS = 8 rows of a pfs run, none of a nominal run.",
        "",
        "| configuration | OpenBLAS core | numpy dispatch | wall time [s] |",
        "| --- | --- | --- | --- |",
    ]
    for name, r in results.items():
        dispatch = " ".join(r["numpy_dispatch"]) or "(baseline only)"
        lines.append(
            f"| {name} | {r['openblas']} | {dispatch} | {r['wall_time_s']:.1f} |"
        )
    for quantity in ("profile", "pfs", "nominal", "pfs_default_max_step", "verify"):
        table = worst(results, quantity)
        if not table:
            continue
        verify = quantity == "verify"
        lines += [
            "",
            f"## {quantity}: largest deviation from the reference"
            + (" (absolute, the value's units)" if verify else " [column units]"),
            "",
            "| column | all runs | kernels alone | perturbed inputs |"
            + ("" if verify else " stated tolerance | rows beyond it, one run |"),
            "| --- | --- | --- | --- |" + ("" if verify else " --- | --- |"),
        ]
        rows = sorted(table.items(), key=lambda kv: -kv[1][0])
        if verify:
            rows = rows[:15]
        for k, (a, kern, p) in rows:
            if a > 0.0:
                tol = ""
                if not verify:
                    atol, rtol = stated_tolerance(quantity, k)
                    tol = f" {atol:g}" + (f" + {rtol:g} rel" if rtol else "")
                    tol += f" | {rows_beyond(results, quantity, k)} |"
                lines.append(f"| `{k}` | {a:.3g} | {kern:.3g} | {p:.3g} |{tol}")
    lines += ["", "## Discrete outcomes", ""]
    lines += [
        "| configuration | seed | run | switch rows | alarm ticks | saturated ticks"
        " | final time [s] | min gap to a limit [N] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in results.items():
        for run in r["runs"]:
            for which, d in run["discrete"].items():
                lines.append(
                    f"| {name} | {run['seed']} | {which} | {d['mode_switch_rows']} |"
                    f" {d['alarm_ticks']} | {d['saturated_ticks']} |"
                    f" {d['final_time']:.2f} | {d['min_saturation_gap_N']:.4g} |"
                )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--rel", type=float, default=1e-15)
    parser.add_argument("--verify", action="store_true")
    parser.add_argument("--out", default=os.path.join(ROOT, "out", "sensitivity"))
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if not 0 <= args.seeds <= 50:
        parser.error(f"--seeds {args.seeds} is outside [0, 50]")
    if args.child:
        print(json.dumps(child(args.seeds, args.rel, args.verify)))
        return 0
    results = {}
    for name in KERNEL_CONFIGS:
        print(f"{name} ...", file=sys.stderr, flush=True)
        results[name] = run_config(name, args)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "sensitivity.json"), "w") as f:
        json.dump(results, f, indent=1)
    text = markdown(results, args)
    with open(os.path.join(args.out, "sensitivity.md"), "w") as f:
        f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
