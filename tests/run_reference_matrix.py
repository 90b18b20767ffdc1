"""Run the reference tests on other floating-point paths of this machine.

`tests/test_reference_outputs.py` states tolerances from the numerics; this
runs it (in fresh pytest processes) under each forced kernel of
`pfs_drake.verification.sensitivity.KERNEL_CONFIGS` (OpenBLAS cores, numpy's
AVX-512 and AVX2 dispatch disabled) and with the case study's inputs
perturbed at 1e-15 relative (PFS_TEST_PERTURB_INPUTS, three seeds), checks
that each forced kernel took effect, and prints one line per configuration.
`.ci/run` runs it after the test suite; exit 0 when every configuration
passes. Usage:

    python tests/run_reference_matrix.py [--only NAME ...] [-- PYTEST ARGS]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from pfs_drake.verification.sensitivity import (  # noqa: E402
    KERNEL_CONFIGS,
    kernel_environment,
)

PERTURBATIONS = ("1e-15:1", "1e-15:2", "1e-15:3")
_PROBE = (
    "from pfs_drake.verification.sensitivity import openblas_core, numpy_dispatch;"
    "print(openblas_core()); print(' '.join(numpy_dispatch()))"
)


def configurations():
    """(name, environment) of every configuration of the matrix."""
    configs = []
    if platform.machine() in ("x86_64", "AMD64"):
        configs += [(name, kernel_environment(name)) for name in KERNEL_CONFIGS]
    for p in PERTURBATIONS:
        env = dict(os.environ)
        env["PFS_TEST_PERTURB_INPUTS"] = p
        configs.append((f"inputs*(1+-{p.replace(':', ', seed ')})", env))
    return configs


def probe(env) -> tuple[str, list[str]]:
    done = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True
    )
    if done.returncode != 0:
        raise SystemExit(f"probe failed: {done.stderr.strip().splitlines()[-1:]}")
    core, dispatch = (done.stdout.splitlines() + ["", ""])[:2]
    return core.strip(), dispatch.split()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", nargs="*", default=None, help="configuration names")
    args, pytest_args = parser.parse_known_args(argv)
    pytest_args = [a for a in pytest_args if a != "--"]
    failed = []
    for name, env in configurations():
        if args.only is not None and name not in args.only:
            continue
        env.setdefault("MPLBACKEND", "Agg")
        core, dispatch = probe(env)
        # What the configuration forces must show: OpenBLAS on that core, and
        # none of the disabled dispatch targets active.
        overrides = KERNEL_CONFIGS.get(name, {})
        want_core = overrides.get("OPENBLAS_CORETYPE")
        if want_core is not None and core != want_core:
            print(f"{name}: OpenBLAS runs {core}, not {want_core}: FAILED")
            failed.append(name)
            continue
        still = set((overrides.get("NPY_DISABLE_CPU_FEATURES") or "").split())
        still &= set(dispatch)
        if still:
            print(f"{name}: numpy still dispatches {sorted(still)}: FAILED")
            failed.append(name)
            continue
        command = [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            os.path.join(ROOT, "tests", "test_reference_outputs.py"),
            *pytest_args,
        ]
        t0 = time.perf_counter()
        done = subprocess.run(
            command, env=env, cwd=ROOT, capture_output=True, text=True
        )
        wall = time.perf_counter() - t0
        lines = done.stdout.strip().splitlines()
        verdict = lines[-1] if lines else done.stderr.strip()[-200:]
        status = "ok" if done.returncode == 0 else "FAILED"
        print(
            f"{name}: OpenBLAS {core}, numpy dispatch {' '.join(dispatch) or '-'}:"
            f" {verdict} ({wall:.0f} s) {status}",
            flush=True,
        )
        if done.returncode != 0:
            print(done.stdout[-4000:])
            failed.append(name)
    if failed:
        print(f"reference matrix: {len(failed)} configuration(s) failed: {failed}")
        return 1
    print("reference matrix: every configuration passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
