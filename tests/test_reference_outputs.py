"""The case study's outputs against stored references (behaviour unchanged).

`tests/reference/` holds the `log.csv` of `pfs-drake simulate` (controllers
`pfs` and `nominal`), the `profiles.csv` and `summary.json` of `pfs-drake
profile`, and the `lyapunov.json` of `pfs-drake verify` on
`diagrams/scenarios/kyriakopoulos1993.yaml`, written by the code before the
package was reorganised into subpackages (commit 6625d34). A change of the
code must reproduce them.

Tolerances follow the numerics, not one CPU. The same scenario, seed,
machine and library build give the same bytes (`test_corpus.py` checks a
byte-identical `log.csv`); another machine, another BLAS/LAPACK kernel or
another SIMD path of numpy rounds differently, and the computation amplifies
that round-off: the quintic spline's fit (curvature), the skid programs'
solver tolerance (v_skid near the top speed), the integrator, and a
switching, saturating controller. `analysis/reference_sensitivity.py`
measures it: the case study in fresh interpreters with OpenBLAS forced to
its native, Haswell and Sandybridge kernels and numpy's AVX-512 and AVX2
dispatch disabled, each with the unperturbed inputs and three seeds of every
physical input scaled by 1 +- 1e-15 (16 runs; "measured" below is the
largest deviation from the reference over them). Each tolerance is stated
beside its column with the measured value, ~5-10x above it, and far below
what a change of a law, a limit or a model moves (the mutation tests at the
end show that such changes still fail).

Discrete outcomes are compared exactly where they are robust and within a
stated number of ticks where a threshold crossing may move by one tick:

* the alarm's switches (rows 328 and 528): exact; the crossing quantities
  (mu_max at the onset, lambda_max at the end) are farther from their
  thresholds at the neighbouring ticks than 10x their tolerance (checked
  here from the reference log: a one-tick move would need a deviation the
  other checks would catch);
* the near-edge saturation (`saturation: near_edge`, docs/equations.md):
  where v runs along v_max - margin (after 10 s of the case study) the upper
  limit alternates between U1 and -U2 from tick to tick, so a deviation of
  1e-5 m/s in v can move one alternation by a tick: measured, 4 rows of
  `u_hi`, `u` and `saturated` differ (2 pairs, each a toggle shifted by one
  tick), and the velocity on the next 2 rows by up to 0.0099 m/s, which the
  tracking law removes within a tick. Columns that follow the applied input
  (`SWITCHED`) may differ beyond their tolerance on at most `FLIP_ROWS`
  rows, 2x the measured 4, for the pfs runs; the nominal run has no
  near-edge saturation and no such row is allowed; the saturated tick count
  within `FLIP_ROWS`;
* arrival and collision exact; the final time within one control tick.

The references were written with the simulator settings the scenario had then
(`runge_kutta3`, accuracy 1e-6, `max_step` 0.01 s, `REFERENCE_SIMULATOR`); the
comparisons run with those settings explicitly. The scenario's default
`max_step` is now 0.1 s (issue 11: the steps end at every tick anyway), which
moves the trajectory by integrator round-off only (measured 1.2e-12 relative
on one machine): `test_log_with_default_max_step` compares that run with the
same tolerances.

With PFS_TEST_PERTURB_INPUTS=REL:SEED the whole module runs on the perturbed
case study (tests/conftest.py); `.ci/run` runs it so and under the forced
kernels.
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
from pfs_drake.control import laws
from pfs_drake.control.allocation import AllocationProgram
from pfs_drake.scenario import plan_offline
from pfs_drake.sim.simulate import simulate
from pfs_drake.verification import lyapunov

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = Path(__file__).resolve().parent / "reference"
SCENARIO = ROOT / "diagrams" / "scenarios" / "kyriakopoulos1993.yaml"
# Columns not listed below: computed exactly whatever the rounding (times,
# the obstacle's motion, flags), 1e-12 relative plus 1e-12 absolute.
RTOL = ATOL = 1e-12
_NUMBER = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?")
# The simulator settings the references were written with.
REFERENCE_SIMULATOR = dict(
    integration_scheme="runge_kutta3", accuracy=1e-6, max_step_size=0.01
)
# Keys whose values are measured, not computed: wall times, speeds, versions.
VOLATILE = {
    "sim_wall_time_s",
    "real_time_factor",
    "skid_profile_time_s",
    "versions",
    "offline_wall_time_s",
    "wall_time_s",
}

# -- profiles.csv: (atol, rtol) [column units] ------------------------------------
# The waypoints are exact; the quintic spline's fit and its re-parametrisation
# by arc length amplify round-off: 1e-15 on the waypoints moves the curvature
# by 4.6e-9 1/m (relative to the largest curvature, 0.18 1/m, a condition
# number of ~2.5e7), the heading by 6.7e-12 rad, the position by 2.5e-14 m.
# v_skid comes from one SOCP per grid point solved to Clarabel's default
# tolerances (1e-8), steep where v_skid approaches the 8 m/s top speed:
# measured 1.6e-4 m/s; the band and the nominal plan inherit it (v_max 5.1e-5,
# v_nominal 3.2e-5 m/s, t_nominal 1.4e-7 s).
PROFILE_TOLERANCE = {
    "s": (2e-13, 0.0),  # measured 2.5e-14 m
    "x": (2e-13, 0.0),
    "y": (2e-13, 0.0),
    "heading": (5e-11, 0.0),  # measured 6.7e-12 rad
    "curvature": (5e-8, 0.0),  # measured 4.6e-9 1/m
    "f": (5e-8, 0.0),
    "M": (5e-8, 0.0),  # measured 5.6e-9 kg
    "a": (1e-5, 0.0),  # measured 1.5e-6 kg/m
    "v_skid": (1e-3, 0.0),  # measured 1.6e-4 m/s
    "v_max": (5e-4, 0.0),  # measured 5.1e-5 m/s
    "v_nominal": (3e-4, 0.0),  # measured 3.2e-5 m/s
    "t_nominal": (1e-6, 0.0),  # measured 1.4e-7 s
}

# -- log.csv: (atol, rtol) [column units] -----------------------------------------
# The state moves by the round-off of the plan and the integrator amplified
# along the run: measured s 1.4e-4 m, v 1.1e-4 m/s (off the flipped rows).
LOG_TOLERANCE = {
    "s": (1e-3, 0.0),  # measured 1.4e-4 m
    "v": (1e-3, 0.0),  # measured 1.1e-4 m/s (0.0099 on the flipped rows)
    "s_n": (2e-6, 0.0),  # measured 2.2e-7 m
    "v_n": (3e-4, 0.0),  # measured 3.0e-5 m/s
    # The nominal acceleration jumps at the time-optimal plan's switching
    # points: measured 3.7e-3 m/s^2 on one row, 8.9e-4 elsewhere.
    "vdot_n": (2e-2, 0.0),
    "u_cmd": (1.0, 0.0),  # measured 0.22 N (of up to 800 N)
    "u": (0.5, 0.0),  # measured 0.063 N off the flipped rows
    "u_lo": (1e-9, 0.0),  # measured 6.4e-14 N
    "u_hi": (0.5, 0.0),  # measured 0.063 N off the flipped rows
    "saturated": (0.0, 0.0),
    "mode": (0.0, 0.0),
    "F_a": (0.0, 0.0),
    # Times to the predicted conflict: measured 2.0e-4 relative off the
    # flipped rows, 1.2e-5 s where lambda_max crosses 0 (row 527).
    "lambda_max": (1e-4, 2e-3),
    "mu_max": (5e-4, 0.0),  # measured 6.1e-5 s
    "d": (1e-3, 0.0),  # measured 1.0e-4 m
    "d_est": (1e-3, 0.0),
    "dd_ds": (1e-3, 0.0),  # measured 1.2e-4
    "dd_dt": (1e-3, 0.0),  # measured 1.1e-4 m/s
    "V": (0.1, 0.0),  # measured 0.015 J (of up to 5e3 J) off the flipped rows
    "Vdot": (0.5, 0.0),  # measured 0.052 W (of up to 2.4e3 W)
    "x": (1e-3, 0.0),  # measured 1.4e-4 m
    "y": (2e-4, 0.0),  # measured 2.5e-5 m
    "heading": (5e-5, 0.0),  # measured 6.9e-6 rad
    "obs0_d": (1e-3, 0.0),
    # The wheel allocation: the SOCP's optimum (the least friction margin) is
    # determined to solver tolerance, the split of the forces among four
    # wheels (statically indeterminate) by the small tie-break cost, which
    # Clarabel resolves only to its tolerances: measured off the flipped rows
    # margin_min 0.014 N, wheel forces u_i 0.054 N, normal forces F_i 1.3 N,
    # margins 0.025 N; spin rates follow v (0.0023 rad/s), steering angles
    # the path (7.5e-7 rad).
    "margin_min": (0.1, 0.0),
}
for _i in range(4):
    LOG_TOLERANCE |= {
        f"w{_i}_u": (0.5, 0.0),
        f"w{_i}_F": (5.0, 0.0),
        f"w{_i}_margin": (0.1, 0.0),
        f"w{_i}_spin": (0.02, 0.0),
        f"w{_i}_steer": (5e-6, 0.0),
    }
# Columns that follow the applied input or a threshold on it: on a row where
# the near-edge saturation toggles a tick earlier or later they take another
# branch (see the module docstring). At most FLIP_ROWS rows of each may
# exceed its tolerance in a pfs run (measured 4), none in a nominal run.
SWITCHED = {
    "v",
    "u",
    "u_hi",
    "saturated",
    "lambda_max",
    "V",
    "Vdot",
    "margin_min",
} | {f"w{i}_{q}" for i in range(4) for q in ("u", "F", "margin", "spin")}
FLIP_ROWS = 8
# What the flat-ground balance fixes: the sum of the normal forces is the
# weight, m g = 588.6 N, to solver tolerance (measured 5e-13 N).
NORMAL_SUM_ATOL = 1e-9  # [N]
# Per summary key: (atol, rtol); the others are compared exactly.
SUMMARY_TOLERANCE = {
    "final_time": (0.01 + 1e-9, 0.0),  # one control tick [s]
    "min_distance": (1e-3, 0.0),  # as d [m]
    "saturated_ticks": (FLIP_ROWS, 0.0),
    # band_violation_ticks: exact (0 in all 16 runs and 5 more perturbed
    # seeds: the near-edge toggles keep v inside the band).
}

# -- lyapunov.json: classes of numbers (relative to the value unless stated) --
# Measured over the 16 runs: every report number other than those below
# within 5.5e-4 relative or 3e-7 absolute (V at the alarm's onset, 5e-4 J);
# the finite-difference diagnostics ("fd": ratios of differences of logged
# samples) within 2.5e-2 relative; the agreement of two exact derivative
# computations (`max_rel_*_vs_autodiff`, `max_rel_chain_rule_vs_formula`)
# is round-off itself (1e-16 to 1e-15, varying by 100 %) and is checked to
# stay at round-off; the times of those round-off maxima (`at_t`) are
# round-off's choice (they moved by up to 6.3 s) and are checked to lie in
# the run.
VERIFY_RTOL, VERIFY_ATOL = 1e-3, 1e-5
VERIFY_FD_RTOL = 0.1
VERIFY_ROUNDOFF = 1e-12  # [-] the bound of a round-off-level residual
_ROUNDOFF_KEY = re.compile(r"max_rel_\w+_vs_(autodiff|formula)$")


def read_csv(data: bytes) -> tuple[list[str], np.ndarray]:
    text = data.decode("utf-8")
    header = text.split("\n", 1)[0].strip().split(",")
    body = np.genfromtxt(io.StringIO(text), delimiter=",", skip_header=1)
    return header, np.atleast_2d(body)


def read_log(controller):
    return read_csv(
        gzip.decompress((REFERENCE / f"k93_{controller}_log.csv.gz").read_bytes())
    )


def _beyond(values, ref, atol, rtol) -> np.ndarray:
    """Rows where `values` is not within atol + rtol |ref| of `ref` (equal
    values, infinities of one sign and two NaNs match)."""
    values, ref = np.asarray(values, float), np.asarray(ref, float)
    same = (values == ref) | (np.isnan(values) & np.isnan(ref))
    with np.errstate(invalid="ignore"):
        close = np.abs(values - ref) <= atol + rtol * np.abs(ref)
    return ~(same | close)


def table_mismatches(
    columns, rows, ref_columns, ref_rows, tolerance, switched=(), flip_rows=0
) -> list[str]:
    """What differs between a table and its reference, one line per column
    ([] when they agree): columns in `tolerance` within their (atol, rtol),
    the others within RTOL/ATOL; a column in `switched` may exceed its
    tolerance on at most `flip_rows` rows."""
    if list(columns) != list(ref_columns):
        return [f"columns differ: {list(columns)} vs {list(ref_columns)}"]
    found = []
    if rows.shape != ref_rows.shape:
        # Reported, and the common rows compared too: what moved is told.
        found.append(f"rows: {rows.shape} vs {ref_rows.shape}")
        n = min(len(rows), len(ref_rows))
        rows, ref_rows = rows[:n], ref_rows[:n]
    for k, name in enumerate(ref_columns):
        atol, rtol = tolerance.get(name, (ATOL, RTOL))
        bad = np.flatnonzero(_beyond(rows[:, k], ref_rows[:, k], atol, rtol))
        allowed = flip_rows if name in switched else 0
        if len(bad) > allowed:
            worst = bad[
                np.argmax(
                    np.nan_to_num(np.abs(rows[bad, k] - ref_rows[bad, k]), nan=np.inf)
                )
            ]
            found.append(
                f"column {name}: {len(bad)} rows beyond atol {atol:g}, rtol {rtol:g}"
                f" (allowed {allowed}), e.g. row {worst}: {rows[worst, k]!r} vs"
                f" {ref_rows[worst, k]!r}"
            )
    normal = [
        ref_columns.index(f"w{i}_F") for i in range(4) if f"w{i}_F" in ref_columns
    ]
    if normal:
        bad = np.flatnonzero(
            _beyond(
                rows[:, normal].sum(axis=1),
                ref_rows[:, normal].sum(axis=1),
                NORMAL_SUM_ATOL,
                0.0,
            )
        )
        if len(bad):
            found.append(f"sum of the normal forces: {len(bad)} rows beyond 1e-9 N")
    return found


def log_mismatches(dut, controller) -> list[str]:
    """`table_mismatches` of a run's log against the reference log of
    `controller` with the log tolerances, and its alarm switch rows (exact)."""
    ref_columns, ref_rows = read_log(controller)
    found = table_mismatches(
        dut.columns,
        dut.log,
        ref_columns,
        ref_rows,
        LOG_TOLERANCE,
        SWITCHED,
        FLIP_ROWS if controller == "pfs" else 0,
    )
    if list(dut.columns) == ref_columns:
        mode = ref_columns.index("mode")
        got = np.flatnonzero(np.diff(dut.log[:, mode]) != 0) + 1
        want = np.flatnonzero(np.diff(ref_rows[:, mode]) != 0) + 1
        if not np.array_equal(got, want):
            found.append(f"alarm switch rows {got.tolist()} vs {want.tolist()}")
    return found


def summary_mismatches(summary, ref) -> list[str]:
    found = []
    for key in (
        "arrived",
        "final_time",
        "collided",
        "min_distance",
        "alarm_ticks",
        "saturated_ticks",
        "band_violation_ticks",
    ):
        atol, rtol = SUMMARY_TOLERANCE.get(key, (0.0, 0.0))
        value, want = summary[key], ref[key]
        if isinstance(want, bool) or want is None:
            ok = value == want
        else:
            ok = abs(float(value) - float(want)) <= atol + rtol * abs(float(want))
        if not ok:
            found.append(f"summary {key}: {value!r} vs {want!r} (atol {atol:g})")
    return found


def verify_class(where: str, ref: float) -> str:
    """The tolerance class of a number of lyapunov.json (see VERIFY_RTOL)."""
    if where.endswith(".at_t"):
        return "at_t"
    if _ROUNDOFF_KEY.search(where) and abs(ref) < VERIFY_ROUNDOFF:
        return "roundoff"
    if ".fd." in where:
        return "fd"
    return "value"


def json_mismatches(value, ref, where="$", span=None) -> list[str]:
    """What differs between a lyapunov.json document and its reference: the
    structure, every string and boolean exactly, the numbers by class
    (`verify_class`); `span` = (t0, t1) [s] bounds the `at_t` entries."""
    if isinstance(ref, dict):
        if not isinstance(value, dict):
            return [f"{where}: not a mapping"]
        keys = set(ref) - VOLATILE
        missing = keys - set(value)
        found = [f"{where}: missing {sorted(missing)}"] if missing else []
        for key in sorted(keys - missing):
            found += json_mismatches(value[key], ref[key], f"{where}.{key}", span)
        return found
    if isinstance(ref, list):
        if not isinstance(value, list) or len(value) != len(ref):
            return [f"{where}: list of another length"]
        found = []
        for i, (a, b) in enumerate(zip(value, ref)):
            found += json_mismatches(a, b, f"{where}[{i}]", span)
        return found
    if isinstance(ref, str):
        # Numbers printed in a message (e.g. "3.0e-16") may differ in their
        # last digits: the text around them must not.
        if not isinstance(value, str) or _NUMBER.sub("#", value) != _NUMBER.sub(
            "#", ref
        ):
            return [f"{where}: {value!r} != {ref!r}"]
        return []
    if isinstance(ref, bool) or ref is None:
        return [] if value == ref else [f"{where}: {value!r} != {ref!r}"]
    if isinstance(value, bool) or not isinstance(value, int | float):
        return [f"{where}: {value!r} is not a number"]
    kind = verify_class(where, ref)
    if kind == "at_t":
        t0, t1 = span if span is not None else (-np.inf, np.inf)
        ok = t0 <= value <= t1
    elif kind == "roundoff":
        ok = 0.0 <= value < VERIFY_ROUNDOFF
    else:
        rtol = VERIFY_FD_RTOL if kind == "fd" else VERIFY_RTOL
        ok = abs(value - ref) <= VERIFY_ATOL + rtol * abs(ref)
    return [] if ok else [f"{where} ({kind}): {value!r} vs {ref!r}"]


@pytest.fixture(scope="module")
def default_scenario(case_study):
    return case_study[0]


def with_controller(scenario, **fields):
    """`scenario` with these `controller` fields replaced."""
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, **fields)
    )


def reference_settings(scenario):
    """`scenario` with the simulator settings and the allocation timing of the
    references (the allocation half a period after each control tick,
    `allocation_timing: after_tick`)."""
    return dataclasses.replace(
        with_controller(scenario, allocation_timing="after_tick"),
        simulator=dataclasses.replace(scenario.simulator, **REFERENCE_SIMULATOR),
    )


@pytest.fixture(scope="module")
def scenario(default_scenario):
    return reference_settings(default_scenario)


@pytest.fixture(scope="module")
def offline(case_study):
    # The off-line stage does not depend on the simulator settings.
    return case_study[1]


@pytest.mark.parametrize("controller", ["pfs", "nominal"])
def test_log_matches_reference(scenario, offline, controller):
    dut = simulate(scenario, controller=controller, offline=offline)
    assert log_mismatches(dut, controller) == []
    if controller == "pfs":
        ref = json.loads((REFERENCE / "k93_pfs_summary.json").read_text())
        doc = json.loads(json.dumps(dut.summary, default=float))
        assert summary_mismatches(doc, ref) == []


def test_alarm_switches_are_robust():
    """The exact comparison of the alarm's switch rows is justified: at each
    switch of the reference log, every quantity that crosses its threshold
    (mu_max against mu_alarm at the onset, lambda_max against 0 at the end)
    is farther from it, on both neighbouring rows, than 10x its tolerance, so
    no deviation within the tolerances moves the switch by a tick. (The rule
    itself, `prediction/classifier.py`, is tested in test_classifier.py.)"""
    columns, rows = read_log("pfs")
    col = {n: rows[:, i] for i, n in enumerate(columns)}
    switches = np.flatnonzero(np.diff(col["mode"]) != 0) + 1
    assert switches.tolist() == [328, 528]
    thresholds = {"mu_max": (4.0,), "lambda_max": (0.0, 4.0)}
    for k in switches:
        crossing = []
        for name, levels in thresholds.items():
            for level in levels:
                before, after = col[name][k - 1] - level, col[name][k] - level
                if np.sign(before) != np.sign(after):
                    atol, rtol = LOG_TOLERANCE[name]
                    tol = atol + rtol * abs(level)
                    margin = min(abs(before), abs(after))
                    crossing.append(name)
                    assert margin > 10 * tol, (k, name, margin, tol)
        assert crossing, f"row {k}: no quantity crosses a threshold"


def test_log_with_default_max_step(default_scenario, offline):
    """The scenario's own integrator settings (max_step 0.1 s), with the
    references' allocation timing, against the reference log, with the same
    tolerances: with `allocation_timing: after_tick` the integrator's steps
    end at every allocation tick, half a control period after each control
    tick, so `max_step` never binds and the trajectory is the same up to
    round-off (measured 1.2e-12 relative on one machine). That the new
    settings are as accurate as the old is tests/test_integrator.py's job."""
    dut = simulate(
        with_controller(default_scenario, allocation_timing="after_tick"),
        controller="pfs",
        offline=offline,
    )
    assert log_mismatches(dut, "pfs") == []


def test_allocation_with_the_tick_leaves_the_trajectory_alone(
    case_study_runs, default_scenario, offline
):
    """The shipped timing (`allocation_timing: with_tick`): the allocation's
    events coincide with the controller's, so the run with the wheel
    allocation is the run without it, bit for bit, in every column the
    allocation does not write; and every row carries the allocation of its
    own sample: the program solved at the row's (s, v, u) gives the logged
    wheel forces exactly (same program, same inputs, a deterministic solver
    on one machine), the last row included (allocated after the run)."""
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


def read_profile():
    return read_csv(gzip.decompress((REFERENCE / "k93_profiles.csv.gz").read_bytes()))


def profile_mismatches(offline) -> list[str]:
    ref_columns, ref_rows = read_profile()
    rows = np.asarray(profile_rows(offline), dtype=float)
    return table_mismatches(
        PROFILE_COLUMNS, rows, ref_columns, ref_rows, PROFILE_TOLERANCE
    )


def test_profile_matches_reference(offline):
    assert profile_mismatches(offline) == []


def test_verify_command_matches_reference(case_study_verified):
    """The report of `pfs-drake verify` (conftest.case_study_verified: the
    shipped scenario with the references' simulator settings and allocation
    timing) against the stored reference, with the classes of tolerance of
    `json_mismatches`. The command runs `lyapunov.verify`, so this is also
    the in-process check. Package versions are not behaviour."""
    _, _, doc, _ = case_study_verified
    doc = {k: v for k, v in doc.items() if k != "versions"}
    ref = json.loads((REFERENCE / "k93_lyapunov.json").read_text())
    # The `at_t` entries lie in the run: [0, simulator.time_limit].
    assert json_mismatches(doc, ref, span=(0.0, 30.0)) == []


# -- the tolerances still catch real changes ---------------------------------------


def _feedforward_one_percent_short(
    M, a, gravity_force, s, v, s_n, v_n, vdot_n, gains, M_s=None
):
    """Law (57) with its model feedforward M vdot_n 1 % short."""
    law = _TRACKING_LAW(M, a, gravity_force, s, v, s_n, v_n, vdot_n, gains, M_s)
    return law._replace(u=law.u - 0.01 * M * vdot_n)


def _damping_one_percent_short(
    M, a, gravity_force, s, v, s_f, d, dd_ds, dd_dt, gains, M_s=None
):
    """Law (65) with its damping 2 K_v v and rate (66) 1 % short."""
    law = _ALARMING_LAW(M, a, gravity_force, s, v, s_f, d, dd_ds, dd_dt, gains, M_s)
    dK = 0.01 * 2.0 * gains.K_v
    return law._replace(u=law.u + dK * v, Vdot=law.Vdot + dK * v**2)


_TRACKING_LAW = laws.tracking_law
_ALARMING_LAW = laws.alarming_law


@pytest.mark.parametrize(
    "controller, mutation, columns",
    [
        # The nominal run is the tracking law alone; its errors are ~1e-5,
        # so a gain change is invisible, a wrong feedforward is not.
        ("nominal", ("tracking_law", _feedforward_one_percent_short), {"s", "u"}),
        # The case study's alarming ticks are all saturated: u does not move,
        # the law's Lyapunov rate does.
        ("pfs", ("alarming_law", _damping_one_percent_short), {"Vdot"}),
        # The near-edge saturation's margin 0.05 -> 0.06 m/s.
        ("pfs", ("saturation_margin", 0.06), {"u", "u_hi", "saturated"}),
    ],
    ids=["tracking-feedforward", "alarming-damping", "saturation-margin"],
)
def test_a_mutated_law_fails_the_log_comparison(
    scenario, offline, monkeypatch, controller, mutation, columns
):
    """A change of a law or a limit by 1 % (20 % for the margin) moves the
    log beyond the tolerances: the comparison reports (at least) the named
    columns."""
    name, value = mutation
    if callable(value):
        monkeypatch.setattr(laws, name, value)
        mutated = scenario
    else:
        mutated = with_controller(scenario, **{name: value})
    found = log_mismatches(
        simulate(mutated, controller=controller, offline=offline), controller
    )
    named = {line.split(":")[0].removeprefix("column ") for line in found}
    assert columns <= named, found


@pytest.mark.parametrize(
    "edit, columns",
    [
        # Friction 1 % more: the skid bound and everything built on it.
        (
            lambda s: {
                "robot": dataclasses.replace(s.robot, friction=s.robot.friction * 1.01)
            },
            {"v_skid", "v_nominal"},
        ),
        # One waypoint moved by 1 mm: the path's shape.
        (
            lambda s: {
                "path": dataclasses.replace(
                    s.path,
                    waypoints=[
                        s.path.waypoints[0],
                        [s.path.waypoints[1][0] + 1e-3, s.path.waypoints[1][1]],
                        *s.path.waypoints[2:],
                    ],
                )
            },
            {"curvature", "x", "heading"},
        ),
    ],
)
def test_a_mutated_plan_fails_the_profile_comparison(default_scenario, edit, columns):
    mutated = dataclasses.replace(default_scenario, **edit(default_scenario))
    found = profile_mismatches(plan_offline(mutated))
    named = {line.split(":")[0].removeprefix("column ") for line in found}
    assert columns <= named, found


def test_a_mutated_gain_fails_the_verify_comparison(scenario, offline):
    """K_p 1 % more: the report's gain conditions, bounds and run move beyond
    the report's tolerances."""
    mutated = with_controller(scenario, K_p=scenario.controller.K_p * 1.01)
    doc = lyapunov.verify(mutated, offline).to_json()
    ref = json.loads((REFERENCE / "k93_lyapunov.json").read_text())
    found = json_mismatches(doc, ref, span=(0.0, 30.0))
    assert any("gain_conditions" in line for line in found), found
    assert any("switching" in line for line in found), found


def test_the_comparisons_find_a_single_changed_value():
    """The comparators themselves: one element changed by 10x its tolerance
    is found, in a log column, a profile column and a report number; a
    switched column's rows are counted against FLIP_ROWS."""
    columns, rows = read_log("pfs")
    k = columns.index("s")
    bad = rows.copy()
    bad[500, k] += 10 * LOG_TOLERANCE["s"][0]
    assert table_mismatches(columns, bad, columns, rows, LOG_TOLERANCE)[0].startswith(
        "column s:"
    )
    u = columns.index("u")
    flipped = rows.copy()
    flipped[1000 : 1000 + FLIP_ROWS, u] += 200.0
    assert (
        table_mismatches(
            columns, flipped, columns, rows, LOG_TOLERANCE, SWITCHED, FLIP_ROWS
        )
        == []
    )
    flipped[1000 + FLIP_ROWS, u] += 200.0
    assert table_mismatches(
        columns, flipped, columns, rows, LOG_TOLERANCE, SWITCHED, FLIP_ROWS
    )
    ref_columns, ref_rows = read_profile()
    c = ref_columns.index("curvature")
    bad = ref_rows.copy()
    bad[10, c] += 10 * PROFILE_TOLERANCE["curvature"][0]
    assert table_mismatches(ref_columns, bad, ref_columns, ref_rows, PROFILE_TOLERANCE)
    ref = json.loads((REFERENCE / "k93_lyapunov.json").read_text())
    doc = json.loads(json.dumps(ref))
    doc["checks"]["stationary_equilibria"]["equilibria"][0]["dF_ds"] *= 1.01
    assert len(json_mismatches(doc, ref)) == 1
    assert json_mismatches(ref, ref) == []
