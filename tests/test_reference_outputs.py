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
"""

import gzip
import io
import json
from pathlib import Path

import numpy as np
import pytest

from pfs_drake.app.cli import PROFILE_COLUMNS, profile_rows
from pfs_drake.sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = Path(__file__).resolve().parent / "reference"
SCENARIO = ROOT / "diagrams" / "scenarios" / "kyriakopoulos1993.yaml"
RTOL = ATOL = 1e-12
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


def assert_table_equal(columns, rows, ref_columns, ref_rows, what):
    assert list(columns) == ref_columns, f"{what}: columns differ"
    assert rows.shape == ref_rows.shape, (
        f"{what}: {rows.shape} rows vs {ref_rows.shape}"
    )
    for k, name in enumerate(ref_columns):
        np.testing.assert_allclose(
            rows[:, k],
            ref_rows[:, k],
            rtol=RTOL,
            atol=ATOL,
            equal_nan=True,
            err_msg=f"{what}: column {name}",
        )


def assert_json_close(value, ref, where="$"):
    if isinstance(ref, dict):
        assert isinstance(value, dict), where
        keys = set(ref) - VOLATILE
        assert keys <= set(value), f"{where}: missing {sorted(keys - set(value))}"
        for key in keys:
            assert_json_close(value[key], ref[key], f"{where}.{key}")
    elif isinstance(ref, list):
        assert isinstance(value, list) and len(value) == len(ref), where
        for i, (a, b) in enumerate(zip(value, ref)):
            assert_json_close(a, b, f"{where}[{i}]")
    elif isinstance(ref, bool) or ref is None or isinstance(ref, str):
        assert value == ref, f"{where}: {value!r} != {ref!r}"
    else:
        assert value == pytest.approx(ref, rel=RTOL, abs=ATOL, nan_ok=True), where


@pytest.fixture(scope="module")
def scenario(case_study):
    return case_study[0]


@pytest.fixture(scope="module")
def offline(case_study):
    return case_study[1]


@pytest.mark.parametrize("controller", ["pfs", "nominal"])
def test_log_matches_reference(scenario, offline, controller):
    dut = simulate(scenario, controller=controller, offline=offline)
    ref_columns, ref_rows = read_csv(
        gzip.decompress((REFERENCE / f"k93_{controller}_log.csv.gz").read_bytes())
    )
    assert_table_equal(
        dut.columns, dut.log, ref_columns, ref_rows, f"{controller} log.csv"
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


def test_verify_report_matches_reference(case_study_verified):
    # The report of `pfs-drake verify` (lyapunov.verify's to_json plus the
    # package versions, which are not part of the behaviour).
    _, _, doc, _ = case_study_verified
    doc = {k: v for k, v in doc.items() if k != "versions"}
    ref = json.loads((REFERENCE / "k93_lyapunov.json").read_text())
    assert_json_close(doc, ref)
