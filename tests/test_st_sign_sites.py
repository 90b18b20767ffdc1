"""analysis/st_sign_sites.py on a hand-made campaign folder: each sign change
of u against the hand count (the metric's, `sim.metrics.sign_changes`) and
its hand classification."""

import collections
import csv

from test_analysis_cli import load

from pfs_drake.sim.metrics import sign_changes

# t, u [N], v [m/s], plan_status: a drive, a small swing while holding a
# speed (qp), a rest one, a row inside the 1 N dead band, a large swing
# (nominal).
ROWS = [
    (0.00, 30.0, 1.0, 0),
    (0.01, -2.0, 1.0, 1),  # large: the previous counted u is 30 N
    (0.02, 1.5, 1.0, 1),  # small: both within 5 N
    (0.03, 0.5, 1.0, 1),  # dead band: skipped
    (0.04, -1.2, 0.0, 1),  # rest
    (0.05, -40.0, 1.0, 0),  # same sign: no change
    (0.06, 50.0, 1.0, 0),  # large
]


def test_sign_sites_against_the_hand_count(tmp_path):
    dut = load("st_sign_sites")
    log = tmp_path / "runs" / "crossing-000" / "st_planner"
    log.mkdir(parents=True)
    with open(log / "log.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "u", "v", "mode", "plan_status"])
        for t, u, v, status in ROWS:
            w.writerow([t, u, v, float(status > 0), status])
    out = dut.run(folder=tmp_path)
    expect = collections.Counter(
        {
            ("qp", "large"): 1,
            ("qp", "small"): 1,
            ("qp", "rest"): 1,
            ("nominal", "large"): 1,
        }
    )
    assert out["total"] == expect
    assert out["runs"] == [(4, "crossing-000", expect)]
    assert out["family"] == {"crossing": collections.Counter(large=2, small=1, rest=1)}
    # The same count as the metric's.
    assert sign_changes([r[1] for r in ROWS]) == 4
