"""Round-off sensitivity of a scenario's results: inputs perturbed at a few ulps.

Two machines (or two BLAS/LAPACK kernels, or two SIMD paths of numpy on one
machine) round differently, so the same scenario gives results that differ by
the round-off of each floating-point step, amplified by the conditioning of
the computation: the quintic spline's fit, the skid programs' solver
tolerance, the integrator, and a switching, saturating controller. How much
they may differ is measured here, not guessed: `perturb_scenario` scales every
physical input of a scenario by `1 + rel * r` with `r` drawn from {-1, +1}
(seeded), so that a run with `rel = 1e-15` (a few ulps) takes a different
rounding path through every kernel, and the spread of a column over a few
seeds is the run's sensitivity to round-off. `analysis/reference_sensitivity.py`
measures it for the case study (and under forced CPU kernels); the reference
tests' tolerances are stated from those measurements
(tests/test_reference_outputs.py).

Only physical inputs are perturbed (the path's waypoints, the robot, the
obstacles, the plan's boundary data and the controller's gains and
thresholds); timing (control period, sensor rate, simulator settings), grid
sizes, seeds and choices are not, since a perturbed period would move every
tick's time stamp instead of its rounding.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from pfs_drake.declarations import FieldError, Range, declaration
from pfs_drake.scenario import Scenario

# Other floating-point paths on one x86-64 machine, as environment overrides
# of a fresh interpreter (None removes the variable): OpenBLAS forced to
# another core's kernels (OPENBLAS_CORETYPE; the machine's environment may
# already force one, "native" removes it so that OpenBLAS picks the CPU's
# own), and numpy's dispatch of AVX-512 (X86_V4 and the AVX512_* groups) and
# AVX2 (X86_V3) disabled (NPY_DISABLE_CPU_FEATURES). Used by
# analysis/reference_sensitivity.py and tests/run_reference_matrix.py.
_NO_AVX512 = "X86_V4 AVX512_ICL AVX512_SPR"
KERNEL_CONFIGS = {
    "native": {"OPENBLAS_CORETYPE": None, "NPY_DISABLE_CPU_FEATURES": None},
    "haswell": {"OPENBLAS_CORETYPE": "Haswell", "NPY_DISABLE_CPU_FEATURES": None},
    "sandybridge-no-avx512": {
        "OPENBLAS_CORETYPE": "Sandybridge",
        "NPY_DISABLE_CPU_FEATURES": _NO_AVX512,
    },
    "sandybridge-no-avx2": {
        "OPENBLAS_CORETYPE": "Sandybridge",
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 " + _NO_AVX512,
    },
}


def kernel_environment(name: str, base: dict | None = None) -> dict:
    """`base` (default: os.environ) with the overrides of KERNEL_CONFIGS[name]."""
    env = dict(os.environ if base is None else base)
    for key, value in KERNEL_CONFIGS[name].items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def openblas_core() -> str:
    """The core whose kernels numpy's OpenBLAS runs, or '?' if it cannot be
    asked (another BLAS, another build)."""
    import ctypes
    import glob

    libs = glob.glob(
        os.path.join(os.path.dirname(np.__file__), "..", "numpy.libs", "*openblas*")
    )
    for path in libs:
        lib = ctypes.CDLL(path)
        for name in (
            "scipy_openblas_get_corename64_",
            "openblas_get_corename64_",
            "openblas_get_corename",
        ):
            f = getattr(lib, name, None)
            if f is not None:
                f.restype = ctypes.c_char_p
                return f().decode()
    return "?"


def numpy_dispatch() -> list[str]:
    """numpy's SIMD dispatch targets active in this interpreter."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return [k for k in __cpu_dispatch__ if __cpu_features__.get(k)]


# The controller fields that are gains or thresholds (perturbed); the others
# are timing or choices.
_CONTROLLER_GAINS = (
    "K_p",
    "K_v",
    "c",
    "k_G",
    "D",
    "d_0",
    "safety_distance",
    "lambda_alarm",
    "mu_alarm",
    "saturation_margin",
    "cbf_alpha_1",
    "cbf_alpha_2",
)
_PLAN_VALUES = ("v_start", "v_goal", "nominal_final_time")


def _perturb_value(value, factor, spec=None):
    """`value` with every float (nested in lists) scaled by `factor()`; a
    scalar whose scaled value would leave its declared `Range` `spec` (a
    value at its bound, e.g. `robot.c1 = 1`) is scaled the other way."""
    if isinstance(value, bool) or value is None or isinstance(value, int | str):
        return value
    if isinstance(value, float):
        f = factor()
        x = float(value * f)
        if isinstance(spec, Range):
            try:
                spec.check("", x)
            except FieldError:
                x = float(value * (2.0 - f))
        return x
    if isinstance(value, list):
        return [_perturb_value(v, factor) for v in value]
    if dataclasses.is_dataclass(value):
        changes = {}
        for f in dataclasses.fields(value):
            decl = declaration(f)
            changes[f.name] = _perturb_value(
                getattr(value, f.name), factor, decl.spec if decl else None
            )
        return dataclasses.replace(value, **changes)
    return value


def perturb_scenario(scenario: Scenario, rel: float, seed: int) -> Scenario:
    """`scenario` with each physical input x replaced by x (1 + rel r), r in
    {-1, +1} drawn from `np.random.default_rng(seed)` in a fixed field order.

    Args:
        scenario: the scenario (not modified).
        rel: the relative perturbation [-], e.g. 1e-15 (a few ulps); 0 returns
            an equal scenario.
        seed: the seed of the signs (the same seed gives the same scenario).

    Zeros stay zero, integers, strings, booleans and None are kept.
    """
    if not np.isfinite(rel) or rel < 0.0 or rel > 1e-6:
        raise ValueError(f"rel: {rel!r} is outside [0, 1e-6]")
    rng = np.random.default_rng(seed)

    def factor():
        return 1.0 + rel * (2.0 * rng.integers(0, 2) - 1.0)

    def section(config, names):
        fields = {f.name: f for f in dataclasses.fields(config)}
        return dataclasses.replace(
            config,
            **{
                name: _perturb_value(
                    getattr(config, name), factor, declaration(fields[name]).spec
                )
                for name in names
            },
        )

    controller = section(scenario.controller, _CONTROLLER_GAINS)
    plan = section(scenario.plan, _PLAN_VALUES)
    path = dataclasses.replace(
        scenario.path, waypoints=_perturb_value(scenario.path.waypoints, factor)
    )
    return dataclasses.replace(
        scenario,
        path=path,
        robot=_perturb_value(scenario.robot, factor),
        obstacles=[_perturb_value(o, factor) for o in scenario.obstacles],
        plan=plan,
        controller=controller,
    )


def row_deviation(rows: np.ndarray, ref_rows: np.ndarray) -> np.ndarray:
    """|rows - ref_rows| element by element, 0 where both are equal (equal
    infinities and two NaNs included) and inf where one is finite and the
    other not [column units]; the shapes must agree."""
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    ref_rows = np.atleast_2d(np.asarray(ref_rows, dtype=float))
    if rows.shape != ref_rows.shape:
        raise ValueError(f"shapes differ: {rows.shape} vs {ref_rows.shape}")
    with np.errstate(invalid="ignore"):
        diff = np.abs(rows - ref_rows)
    same = (rows == ref_rows) | (np.isnan(rows) & np.isnan(ref_rows))
    diff[same] = 0.0
    diff[np.isnan(diff)] = np.inf
    return diff


def column_deviation(rows: np.ndarray, ref_rows: np.ndarray) -> np.ndarray:
    """Per column, the largest |rows - ref_rows| over the rows where both are
    finite (0 for a column with none), or inf where one is finite and the
    other not, or two infinities differ in sign [column units]; the shapes
    must agree."""
    diff = row_deviation(rows, ref_rows)
    return diff.max(axis=0) if len(diff) else np.zeros(diff.shape[1])
