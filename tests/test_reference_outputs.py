"""The case study's outputs against stored references (behaviour unchanged).

`tests/reference/` holds the `log.csv` of `pfs-drake simulate` (controllers
`pfs` and `nominal`), the `profiles.csv` and `summary.json` of `pfs-drake
profile`, and the `lyapunov.json` of `pfs-drake verify` on
`diagrams/scenarios/kyriakopoulos1993.yaml`, written by the code before the
package was reorganised into subpackages (commit 6625d34). A refactoring must
reproduce them.

Tolerances: the runs are deterministic (seeded sensor, same solvers, same
integrator), and the refactoring produced byte-identical files; the comparison
allows 1e-12 relative plus 1e-12 absolute (a few ulps of the largest values,
~100 m or ~5e3 J) so that a reordering of floating-point sums does not fail it,
while any change of a law, a limit or an integrator setting (which moves the
trajectory by far more) does. Wall times and library versions are not compared.

The references were written with the simulator settings the scenario had then
(`runge_kutta3`, accuracy 1e-6, `max_step` 0.01 s, `REFERENCE_SIMULATOR`); the
exact comparisons run with those settings explicitly, so that they keep
checking that the code computes the same thing. The scenario's default
`max_step` is now 0.1 s (issue 11: the steps end at every 10 ms tick anyway,
and 0.01 split steps by rounding), which legitimately moves the trajectory by
integrator round-off; `test_log_with_default_simulator_settings` compares that
run with its own, stated tolerance.
"""

import dataclasses
import gzip
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from pfs_drake.app.cli import PROFILE_COLUMNS, profile_rows
from pfs_drake.control.allocation import AllocationProgram
from pfs_drake.sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = Path(__file__).resolve().parent / "reference"
SCENARIO = ROOT / "diagrams" / "scenarios" / "kyriakopoulos1993.yaml"
RTOL = ATOL = 1e-12
_NUMBER = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?")
# The simulator settings the references were written with.
REFERENCE_SIMULATOR = dict(integrator="runge_kutta3", accuracy=1e-6, max_step=0.01)
# Keys whose values are measured, not computed: wall times, speeds, versions.
VOLATILE = {
    "sim_wall_time_s",
    "real_time_factor",
    "skid_profile_time_s",
    "versions",
    "offline_wall_time_s",
    "wall_time_s",
}


def read_csv(data: bytes) -> tuple[list[str], np.ndarray]:
    text = data.decode("utf-8")
    header = text.split("\n", 1)[0].strip().split(",")
    body = np.genfromtxt(io.StringIO(text), delimiter=",", skip_header=1)
    return header, np.atleast_2d(body)


# The wheel allocation's solution columns. The SOCP's optimum (the least
# friction margin, `margin_min`) and the balance are determined to solver
# tolerance, but the split of the forces among four wheels (statically
# indeterminate) is decided inside the optimal face by the small tie-break
# cost, which Clarabel resolves only to its tolerances: since the flat-ground
# balance is formed in closed form (rounding-level changes of its
# coefficients, <= 1.4e-14), the per-wheel forces moved by up to 0.12 N
# (median 2e-7 N), the margins by up to 2.9e-3 N, margin_min by 4.6e-6 N,
# while the sum of the normal forces (an equality) moved by 5e-13 N and
# nothing else in the log moved by more than 3e-15. Tolerances ~4x those.
ALLOCATION_ATOL = {"margin_min": 2e-5}
for _i in range(4):
    ALLOCATION_ATOL |= {f"w{_i}_u": 0.5, f"w{_i}_F": 0.5, f"w{_i}_margin": 0.01}


def assert_table_equal(columns, rows, ref_columns, ref_rows, what, atol=None):
    """Column by column at RTOL/ATOL, or at `atol[name]` [column units]."""
    atol = atol or {}
    assert list(columns) == ref_columns, f"{what}: columns differ"
    assert rows.shape == ref_rows.shape, (
        f"{what}: {rows.shape} rows vs {ref_rows.shape}"
    )
    for k, name in enumerate(ref_columns):
        np.testing.assert_allclose(
            rows[:, k],
            ref_rows[:, k],
            rtol=RTOL if name not in atol else 0.0,
            atol=atol.get(name, ATOL),
            equal_nan=True,
            err_msg=f"{what}: column {name}",
        )
    normal = [ref_columns.index(f"w{i}_F") for i in range(4) if f"w{i}_F" in atol]
    if normal:
        # What the balance fixes: the sum of the normal forces (the weight and
        # the load transfer), to rounding of ~1e3 N.
        np.testing.assert_allclose(
            rows[:, normal].sum(axis=1),
            ref_rows[:, normal].sum(axis=1),
            rtol=0.0,
            atol=1e-9,
            equal_nan=True,
            err_msg=f"{what}: sum of the normal forces",
        )


def assert_json_close(value, ref, where="$", rtol=RTOL, atol=ATOL, skip=()):
    if isinstance(ref, dict):
        assert isinstance(value, dict), where
        keys = set(ref) - VOLATILE - set(skip)
        assert keys <= set(value), f"{where}: missing {sorted(keys - set(value))}"
        for key in keys:
            assert_json_close(value[key], ref[key], f"{where}.{key}", rtol, atol, skip)
    elif isinstance(ref, list):
        assert isinstance(value, list) and len(value) == len(ref), where
        for i, (a, b) in enumerate(zip(value, ref)):
            assert_json_close(a, b, f"{where}[{i}]", rtol, atol, skip)
    elif isinstance(ref, str) and rtol > RTOL:
        # With a tolerance, numbers printed in a text (e.g. "3.0e-16") may
        # differ in their last digits: compare the text around them.
        assert _NUMBER.sub("#", value) == _NUMBER.sub("#", ref), where
    elif isinstance(ref, bool) or ref is None or isinstance(ref, str):
        assert value == ref, f"{where}: {value!r} != {ref!r}"
    else:
        assert value == pytest.approx(ref, rel=rtol, abs=atol, nan_ok=True), where


@pytest.fixture(scope="module")
def default_scenario(case_study):
    return case_study[0]


def with_controller(scenario, **fields):
    """`scenario` with these `controller` fields replaced."""
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, **fields)
    )


@pytest.fixture(scope="module")
def scenario(default_scenario):
    """The case study with the simulator settings and the allocation timing
    of the references (the allocation half a period after each control tick,
    `allocation_timing: after_tick`)."""
    return dataclasses.replace(
        with_controller(default_scenario, allocation_timing="after_tick"),
        simulator=dataclasses.replace(
            default_scenario.simulator, **REFERENCE_SIMULATOR
        ),
    )


@pytest.fixture(scope="module")
def offline(case_study):
    # The off-line stage does not depend on the simulator settings.
    return case_study[1]


def read_log(controller):
    return read_csv(
        gzip.decompress((REFERENCE / f"k93_{controller}_log.csv.gz").read_bytes())
    )


@pytest.mark.parametrize("controller", ["pfs", "nominal"])
def test_log_matches_reference(scenario, offline, controller):
    dut = simulate(scenario, controller=controller, offline=offline)
    ref_columns, ref_rows = read_log(controller)
    assert_table_equal(
        dut.columns,
        dut.log,
        ref_columns,
        ref_rows,
        f"{controller} log.csv",
        atol=ALLOCATION_ATOL,
    )
    if controller == "pfs":
        ref = json.loads((REFERENCE / "k93_pfs_summary.json").read_text())
        doc = json.loads(json.dumps(dut.summary, default=float))
        for key in (
            "arrived",
            "final_time",
            "collided",
            "min_distance",
            "alarm_ticks",
            "saturated_ticks",
            "band_violation_ticks",
        ):
            assert_json_close(doc[key], ref[key], key)


def test_log_with_default_max_step(default_scenario, offline):
    """The scenario's own integrator settings (max_step 0.1 s), with the
    references' allocation timing, against the reference log.

    With `allocation_timing: after_tick` the integrator's steps end at every
    allocation tick, half a control period after each control tick, so
    `max_step` never binds and the trajectory is the same up to round-off:
    measured 1.2e-12 relative on s, v, u and the Lyapunov columns. Tolerance:
    1e-10 relative plus 1e-8 absolute (N, m, J), ~30x those (the allocation's
    solution columns: `ALLOCATION_ATOL`), far below any change of a law or a
    limit (>= 1e-3 here). That the new settings are as accurate as the old is
    tests/test_integrator.py's job (against accuracy 1e-10).
    """
    dut = simulate(
        with_controller(default_scenario, allocation_timing="after_tick"),
        controller="pfs",
        offline=offline,
    )
    ref_columns, ref_rows = read_log("pfs")
    assert list(dut.columns) == ref_columns
    assert dut.log.shape == ref_rows.shape
    for k, name in enumerate(ref_columns):
        np.testing.assert_allclose(
            dut.log[:, k],
            ref_rows[:, k],
            rtol=1e-10 if name not in ALLOCATION_ATOL else 0.0,
            atol=ALLOCATION_ATOL.get(name, 1e-8),
            equal_nan=True,
            err_msg=f"pfs log.csv, default max_step: column {name}",
        )


def test_allocation_with_the_tick_leaves_the_trajectory_alone(
    case_study_runs, default_scenario, offline
):
    """The shipped timing (`allocation_timing: with_tick`): the allocation's
    events coincide with the controller's, so the run with the wheel
    allocation is the run without it, bit for bit, in every column the
    allocation does not write; and every row carries the allocation of its
    own sample: the program solved at the row's (s, v, u) gives the logged
    wheel forces exactly (same program, same inputs, a deterministic solver),
    the last row included (allocated after the run)."""
    dut = case_study_runs["pfs"]
    bare = simulate(
        with_controller(default_scenario, allocation_formulation="none"),
        controller="pfs",
        offline=offline,
    )
    assert dut.columns == bare.columns
    assert dut.log.shape == bare.log.shape
    allocation = {"margin_min", "alloc_status", "alloc_t"} | {
        f"w{i}_{f}" for i in range(4) for f in ("u", "F", "margin")
    }
    for k, name in enumerate(dut.columns):
        if name not in allocation:
            np.testing.assert_array_equal(dut.log[:, k], bare.log[:, k], err_msg=name)
    col = {name: dut.column(name) for name in dut.columns}
    assert np.all(col["alloc_status"] == 1.0)
    np.testing.assert_array_equal(col["alloc_t"], col["t"])
    program = AllocationProgram(offline.path, offline.robot, formulation="socp")
    rows = np.unique(np.r_[np.linspace(0, len(col["t"]) - 1, 12).astype(int), -1])
    for k in rows:
        expected = program.solve(col["s"][k], col["v"][k], col["u"][k])
        for i in range(4):
            assert col[f"w{i}_u"][k] == expected.u_wheel[i], (k, i)
            assert col[f"w{i}_F"][k] == expected.F[i], (k, i)


def test_profile_matches_reference(offline):
    rows = profile_rows(offline)
    ref_columns, ref_rows = read_csv(
        gzip.decompress((REFERENCE / "k93_profiles.csv.gz").read_bytes())
    )
    assert_table_equal(
        PROFILE_COLUMNS,
        np.asarray(rows, dtype=float),
        ref_columns,
        ref_rows,
        "profiles.csv",
    )


def test_verify_command_matches_reference(case_study_verified):
    """The report of `pfs-drake verify` (conftest.case_study_verified: the
    shipped scenario with the references' simulator settings and allocation
    timing) against the stored reference: exact (1e-12). The command runs
    `lyapunov.verify`, so this is also the in-process check. Package
    versions are not behaviour."""
    _, _, doc, _ = case_study_verified
    doc = {k: v for k, v in doc.items() if k != "versions"}
    ref = json.loads((REFERENCE / "k93_lyapunov.json").read_text())
    assert_json_close(doc, ref)
