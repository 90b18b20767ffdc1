"""The soak (issue 14 item 5) in small: 30 generated scenarios, five of each
family, on short paths (2.5-4 m, two segments, 100 grid points, a time limit
of 1.2 T + 0.5 s, no wheel allocation) to keep the suite fast. The scenarios
take the five controllers in turn (scenario i runs controller i mod 5), so
every controller runs on six scenarios and meets every family at least once
(30 runs in all rather than 150: the full cross product took ~110 s here).
The 1,000-scenario soak with every controller on every scenario is
analysis/soak.py on diagrams/campaigns/soak.yaml (README)."""

import copy
import os

import numpy as np
import pytest

from pfs_drake.campaign.soak import (
    allocation_columns,
    check_log,
    read_soak_csv,
    run_soak,
)
from pfs_drake.campaign.spec import PathGenConfig, check_campaign, load_campaign

SHIPPED = "diagrams/campaigns/crossings.yaml"


@pytest.fixture(scope="module")
def soak_totals(tmp_path_factory):
    spec = copy.deepcopy(load_campaign(SHIPPED))
    spec.seed = 14
    # The five controllers this soak was sized for (st_planner, also in the
    # shipped spec, is soaked by analysis/soak.py; its own tests are
    # tests/test_st_planner.py).
    spec.controllers = ["nominal", "pfs", "pfs_retime", "stop_and_go", "cbf_filter"]
    spec.path = PathGenConfig(length=[2.5, 4.0], segments=2, max_turn_deg=30.0)
    for f in spec.families:
        f.count = 5
    spec.base.plan.grid_points = 100
    spec.base.controller.allocation_formulation = "none"
    spec.base.controller.allocation_period = None
    spec.time_limit_factor = 1.2
    spec.time_limit_margin = 0.5
    check_campaign(spec)
    assert len(spec.controllers) == 5
    # Run as a 12-scenario slice, then resumed: the resumed soak runs only
    # the 18 missing scenarios and keeps the slice's rows as they were.
    out = str(tmp_path_factory.mktemp("soak"))
    first = run_soak(spec, out, round_robin=True, limit=12)
    assert (first["scenarios"], first["runs"]) == (12, 12)
    slice_rows = read_soak_csv(os.path.join(out, "soak.csv"))
    totals = run_soak(spec, out, round_robin=True, resume=True)
    rows = read_soak_csv(os.path.join(out, "soak.csv"))
    kept = {(r["index"], r["controller"]): r for r in rows}
    assert all(kept[(r["index"], r["controller"])] == r for r in slice_rows)
    assert totals["spec_digest"] == first["spec_digest"]
    # Another spec is refused, not mixed in.
    other = copy.deepcopy(spec)
    other.seed += 1
    with pytest.raises(ValueError, match="another spec"):
        run_soak(other, out, resume=True, limit=0)
    return totals


def test_soak_30_scenarios_no_exception_no_nan_within_budget(soak_totals):
    t = soak_totals
    assert t["scenarios"] == 30 and t["runs"] == 30
    assert t["controllers"] == sorted(
        ["nominal", "pfs", "pfs_retime", "stop_and_go", "cbf_filter"]
    )
    assert len(t["families"]) == 6
    assert t["problems"] == []
    assert (t["exceptions"], t["runs_with_nan"], t["runs_over_budget"]) == (0, 0, 0)
    assert t["runs_with_nonfinite"] == 0
    # The conflict families collide under the nominal controller by construction.
    assert t["collisions"] >= 1


def test_check_log_counts_what_it_claims():
    columns = ["t", "d_est", "lambda_max", "w0_u", "margin_min", "u"]
    log = np.zeros((3, len(columns)))
    assert check_log(columns, log) == (0, 0)
    log[0, 1] = np.inf  # d_est before the first measurement: allowed
    log[1, 2] = -np.inf  # lambda_max of an empty swept set: allowed
    assert check_log(columns, log) == (0, 0)
    log[2, 5] = np.inf
    assert check_log(columns, log) == (0, 1)
    log[:, 3:5] = np.nan  # allocation columns: counted unless allocation is off
    assert check_log(columns, log) == (6, 1)
    assert check_log(columns, log, allocation=False) == (0, 1)
    log[0, 0] = np.nan
    assert check_log(columns, log, allocation=False) == (1, 1)
    assert allocation_columns(columns) == ["w0_u", "margin_min"]


def test_subnormal_robot_speed_is_rest_in_the_alarm_function():
    """The soak's find: a robot braked to 1e-321 m/s gave lambda_max = NaN
    (the parallel test's bound underflowed to 0, 1 / cross overflowed)."""
    from pfs_drake.model.geometry import ConvexPolygon
    from pfs_drake.prediction.alarm_function import swept_maxima

    robot = ConvexPolygon.from_vertices(
        [[0.72, -1.28], [0.97, -1.74], [1.23, -1.60], [0.98, -1.14]]
    )
    obstacle = ConvexPolygon.from_vertices(
        [[2.25, -1.76], [1.87, -1.78], [1.89, -2.20], [2.27, -2.18]]
    )
    v_obstacle = np.array([-0.543, -0.0216])
    tiny = swept_maxima(
        robot, np.array([-5.781e-322, 1.057e-321]), obstacle, v_obstacle
    )
    rest = swept_maxima(robot, np.zeros(2), obstacle, v_obstacle)
    assert not np.isnan([tiny.lambda_max, tiny.mu_max]).any()
    assert (tiny.lambda_max, tiny.mu_max, tiny.status) == (
        rest.lambda_max,
        rest.mu_max,
        rest.status,
    )


def test_an_interrupted_soak_keeps_its_digest_and_refuses_another_spec(
    tmp_path, monkeypatch
):
    # soak.json (the spec's digest) is written before any run: a soak stopped
    # by Ctrl-C can be resumed by its own spec only; a soak.csv without a
    # soak.json beside it is not adopted.
    from pfs_drake.campaign import soak

    spec = copy.deepcopy(load_campaign(SHIPPED))
    calls = []

    def stub(spec_, index, controllers):
        calls.append(index)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return [
            {
                "index": index,
                "scenario_id": f"s{index}",
                "family": "crossing",
                "controller": c,
                "error": "",
            }
            for c in controllers
        ]

    monkeypatch.setattr(soak, "soak_scenario", stub)
    out = str(tmp_path / "soak")
    with pytest.raises(KeyboardInterrupt):
        run_soak(spec, out, round_robin=True, limit=5)
    assert len(read_soak_csv(os.path.join(out, "soak.csv"))) == 2
    other = copy.deepcopy(spec)
    other.seed += 1
    with pytest.raises(ValueError, match="another spec"):
        run_soak(other, out, round_robin=True, resume=True, limit=5)
    resumed = run_soak(spec, out, round_robin=True, resume=True, limit=5)
    assert resumed["runs"] == 5 and resumed["complete"]
    os.remove(os.path.join(out, "soak.json"))
    with pytest.raises(ValueError, match="no soak.json beside it"):
        run_soak(spec, out, round_robin=True, resume=True, limit=5)


def test_a_generated_scenario_over_the_budget_is_counted_as_over_budget():
    # generate() refuses it (check_scenario); the soak still counts it under
    # runs_over_budget, not only as an exception.
    from pfs_drake.campaign.soak import _totals, soak_scenario

    spec = copy.deepcopy(load_campaign(SHIPPED))
    spec.time_limit_factor = 500.0
    rows = soak_scenario(spec, 0, ["nominal"])
    assert rows[0]["over_budget"] and "resource budget" in rows[0]["error"]
    totals = _totals(rows, 0.0)
    assert totals["runs_over_budget"] == 1 and totals["exceptions"] == 1
