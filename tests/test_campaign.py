"""Campaigns: family generators, the optimal reference, the runner and the CLI.

Oracles: shapely for every collision claim (generators and the reference's
replayed profile), the planner's T_opt and hand-solvable cases for the
reference, a closed-form 1-D projection for the CBF filter's QP, and the
campaign itself under other schedulers (process pool, Dask) and resumed.
Campaigns here are tiny (short paths, coarse grids, two controllers).
"""

import concurrent.futures
import copy
import csv
import dataclasses
import os
import shutil

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import shapely
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from shapely.affinity import rotate, translate

from pfs_drake.app import plots
from pfs_drake.app.cli import CONTROLLER_NAMES, main
from pfs_drake.campaign import families, pool, report, runner
from pfs_drake.campaign.families import CONFLICT_FAMILIES, generate, scenario_list
from pfs_drake.campaign.reference import _cell_leaders, _Dynamics, optimal_reference
from pfs_drake.campaign.report import (
    error_bar,
    st_figure,
    typed,
    wilson_interval,
    worst_runs,
)
from pfs_drake.campaign.spec import (
    CampaignSpec,
    FamilyConfig,
    PathGenConfig,
    ReferenceConfig,
    check_campaign,
    load_campaign,
)
from pfs_drake.control.baselines import CBF_INFEASIBLE, CbfFilterController
from pfs_drake.model.dynamics import PathDynamics, path_coefficients
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.prediction.classifier import ObstacleAlarm
from pfs_drake.scenario import (
    ObstacleConfig,
    Scenario,
    build_gains,
    build_obstacles,
    build_path,
    load_scenario,
    plan_offline,
)
from pfs_drake.sim.diagram import CONTROLLERS
from pfs_drake.sim.simulate import simulate

SHIPPED = os.path.join(
    os.path.dirname(__file__), "..", "diagrams", "campaigns", "crossings.yaml"
)
BOX = [[-0.26, -0.15], [0.26, -0.15], [0.26, 0.15], [-0.26, 0.15]]
WHEELS = [[0.2, 0.12], [0.2, -0.12], [-0.2, 0.12], [-0.2, -0.12]]


def small_base() -> Scenario:
    """The case-study robot with a coarse grid and no wheel allocation (fast)."""
    spec = load_campaign(SHIPPED)
    base = copy.deepcopy(spec.base)
    base.plan.grid_points = 150
    base.controller.allocation_formulation = "none"
    base.controller.allocation_period = None
    return base


def small_spec(families, controllers=("nominal", "pfs"), seed=3) -> CampaignSpec:
    return CampaignSpec(
        name="tiny",
        seed=seed,
        controllers=list(controllers),
        base=small_base(),
        path=PathGenConfig(length=[5.0, 6.0], segments=3, max_turn_deg=20.0),
        families=families,
        time_limit_factor=1.5,
        time_limit_margin=3.0,
    )


def shapely_polygon(vertices, x, y, yaw):
    p = shapely.Polygon(vertices)
    return translate(rotate(p, yaw, origin=(0, 0), use_radians=True), x, y)


def shapely_plan_distance(offline, scenario, t):
    """min over obstacles of the shapely distance (0 when they intersect) of the
    robot on the nominal plan at times t."""
    s = offline.nominal.s_n(t)
    x, y, th = offline.path.pose_2d(s)
    d = np.full(len(t), np.inf)
    for o in scenario.obstacles:
        motion = ObstacleMotion(o.position, o.velocity, o.acceleration, o.yaw)
        pose = motion.pose_at(t)
        for k in range(len(t)):
            robot = shapely_polygon(BOX, x[k], y[k], th[k])
            obs = shapely_polygon(o.footprint, *pose[k])
            d[k] = min(d[k], robot.distance(obs))
    return d


def test_cli_lists_every_registered_controller(capsys):
    """The CLI's names are the registry's, and `--help` lists each."""
    assert sorted(CONTROLLER_NAMES) == sorted(CONTROLLERS)
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"Controllers C (--controller): {', '.join(CONTROLLER_NAMES)}." in text


def test_shipped_campaign_loads_with_all_families_and_controllers():
    spec = load_campaign(SHIPPED)
    assert len(scenario_list(spec)) >= 200
    assert {f.family for f in spec.families} == {
        "crossing",
        "two_crossings",
        "head_on",
        "slower_ahead",
        "stationary",
        "near_miss",
    }
    # Every registered controller (the six, st_planner included).
    assert sorted(spec.controllers) == sorted(CONTROLLERS)


@pytest.mark.parametrize("family", list(CONFLICT_FAMILIES) + ["near_miss"])
@pytest.mark.parametrize("shape", ["box", "polygon"])
def test_family_generators_do_what_they_claim(family, shape):
    fam = FamilyConfig(family=family, count=2, nominal_stretch=[1.0, 1.6], shape=shape)
    spec = small_spec([fam])
    for k in range(2):
        g = generate(spec, 0, k, k, f"{family}-{k:03d}")
        assert g.nominal_stretch == [1.0, 1.6][k]
        T = g.offline.nominal.final_time
        assert T == pytest.approx(g.nominal_stretch * g.offline.optimal.final_time)
        t = np.arange(0.0, T, 0.02)
        d = shapely_plan_distance(g.offline, g.scenario, t)
        if family == "near_miss":
            # shapely's distance is unsigned: the nominal plan never touches it,
            # and keeps the requested clearance (1 mm: the 20 ms shapely grid is
            # coarser than the generator's 10 ms one).
            assert d.min() >= fam.min_nominal_clearance - 1e-3
        else:
            assert d.min() == 0.0  # they intersect: the nominal plan collides
        for o in g.scenario.obstacles:
            p = shapely.Polygon(o.footprint)
            assert p.is_valid and p.convex_hull.area == pytest.approx(p.area)
            assert len(o.footprint) == 4 if shape == "box" else len(o.footprint) >= 4
        if family == "stationary":
            assert not np.any(g.scenario.obstacles[0].velocity)
        if family == "two_crossings":
            assert len(g.scenario.obstacles) == 2


def test_generation_is_deterministic_and_independent_of_other_families():
    a = small_spec([FamilyConfig(family="crossing", count=2)])
    b = small_spec(
        [
            FamilyConfig(family="crossing", count=3),
            FamilyConfig(family="stationary", count=1),
        ]
    )
    ga, gb = generate(a, 0, 1, 1, "x"), generate(b, 0, 1, 1, "x")
    assert ga.seed == gb.seed
    assert ga.scenario.obstacles == gb.scenario.obstacles
    assert ga.scenario.path.waypoints == gb.scenario.path.waypoints


def straight_case(obstacles, length=6.0):
    """A straight path along x with the base robot, and its off-line plan."""
    sc = small_base()
    sc.plan.grid_points = 200
    sc.path.waypoints = [[0.0, 0.0], [length / 2, 0.0], [length, 0.0]]
    sc.obstacles = obstacles
    return sc, plan_offline(sc)


def test_reference_without_obstacles_reproduces_the_planners_T_opt():
    spec = small_spec([FamilyConfig(family="crossing", count=1)])
    g = generate(spec, 0, 0, 0, "c")
    cfg = ReferenceConfig()
    ref = optimal_reference(g.offline, [], 30.0, cfg)
    h = cfg.layer_dt / cfg.substeps
    M_max = float(g.offline.profile.M.max())
    # The stated bound (reference.py): stopping at v <= 0.02 m/s instead of 0
    # saves at most tol_v M_max / U2; the sub-step integration adds O(h).
    bound = 2 * h + 0.02 * M_max / g.offline.robot.U2
    assert not ref.unavoidable and ref.arrived
    assert abs(ref.T_star - g.offline.optimal.final_time) <= bound


def replay(offline, ref, dt=0.002):
    """The reference's inputs replayed through PathDynamics in a Drake
    Simulator: the constant input of each sub-step that gives its speed change."""
    t, s, v = ref.t, ref.s, ref.v
    h = np.diff(t)
    M, a, gz = path_coefficients(offline.path, offline.robot, s[:-1])
    u = M * np.diff(v) / h + a * v[:-1] ** 2 + gz
    # Within the actuator range up to the search's frozen coefficients: it
    # takes M, a at the nearest 2 cm grid point (M varies by < 1 % there on
    # these paths) and rides the band's edge between sub-steps. The last
    # layer (5 sub-steps) of an arrival is excluded: it ends on s_f, where
    # the clamp to v_max(s) = sqrt(2 b (s_f - s)) brakes up to ~40 % harder
    # than U2 over a sub-step (reference.py; it shortens T* by less than a
    # sub-step, inside the stated T_opt bound).
    inner = u[:-5] if ref.arrived else u
    assert np.all(inner <= offline.robot.U1 * 1.01)
    assert np.all(inner >= -offline.robot.U2 * 1.01)
    builder = DiagramBuilder()
    plant = builder.AddSystem(PathDynamics(offline.path, offline.robot))
    source = builder.AddSystem(
        TrajectorySource(
            PiecewisePolynomial.ZeroOrderHold(t, np.append(u, u[-1])[None, :])
        )
    )
    builder.Connect(source.get_output_port(), plant.GetInputPort("u"))
    logger = LogVectorOutput(plant.GetOutputPort("state"), builder, dt)
    sim = Simulator(builder.Build())
    sim.get_mutable_integrator().set_maximum_step_size(1e-3)
    sim.AdvanceTo(t[-1])
    log = logger.FindLog(sim.get_context())
    return log.sample_times(), log.data()[0]


def min_shapely_distance(offline, scenario, t, s):
    x, y, th = offline.path.pose_2d(np.clip(s, 0.0, offline.path.length))
    best = np.inf
    for o in scenario.obstacles:
        motion = ObstacleMotion(o.position, o.velocity, o.acceleration, o.yaw)
        pose = motion.pose_at(t)
        for k in range(len(t)):
            robot = shapely_polygon(BOX, x[k], y[k], th[k])
            obs = shapely_polygon(o.footprint, *pose[k])
            best = min(best, robot.distance(obs))
    return best


def test_reference_profile_replayed_is_collision_free():
    spec = small_spec([FamilyConfig(family="crossing", count=1)])
    g = generate(spec, 0, 0, 0, "c")
    ref = optimal_reference(g.offline, build_obstacles(g.scenario), 20.0)
    assert ref.arrived and ref.T_star > g.offline.optimal.final_time
    t, s = replay(g.offline, ref)
    # The replay follows the search's own integration to a few mm ...
    assert np.max(np.abs(s - np.interp(t, ref.t, ref.s))) < 5e-3
    # ... and never touches the obstacle (shapely: distance 0 when touching).
    assert min_shapely_distance(g.offline, g.scenario, t, s) > 0.0


def test_reference_stops_before_a_stationary_obstacle():
    box = [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]
    sc, offline = straight_case([ObstacleConfig(footprint=box, position=[3.0, 0.0])])
    obstacles = build_obstacles(sc)
    for keep in (False, True):  # the static shortcut and the full search agree
        ref = optimal_reference(offline, obstacles, 12.0, keep_table=keep)
        assert not ref.arrived and not ref.unavoidable
    # The search's furthest state at rest is short of the obstacle: the
    # robot's front (0.26 m ahead of its origin) behind its rear face at 2.8 m.
    assert ref.s.max() < 3.0 - 0.2 - 0.26
    assert ref.s.max() > 1.5  # it does approach it
    assert ref.v[-1] <= 1e-6


def test_reference_waits_for_a_crossing_only_a_stop_avoids():
    # A wide box crosses the path at x = 1.2 m from the side, entering the
    # robot's lane (|y| < 0.15 + 0.3) at 0.25 s, long before the robot could
    # pass, and leaving it at 9.25 s: the robot must hold its front behind
    # x = 0.9 m for 9 s, then go.
    box = [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]
    obstacle = ObstacleConfig(footprint=box, position=[1.2, -0.5], velocity=[0, 0.1])
    sc, offline = straight_case([obstacle])
    ref = optimal_reference(offline, build_obstacles(sc), 25.0)
    t_enter, t_leave = (-0.45 + 0.5) / 0.1, (0.45 + 0.5) / 0.1
    assert ref.arrived and not ref.unavoidable
    inside = (ref.t >= t_enter) & (ref.t <= t_leave)
    assert ref.s[inside].max() < 1.2 - 0.3 - 0.26
    assert ref.v[inside].min() <= 0.2  # it comes (nearly) to rest
    # Bounds: not before the lane is free; and no later than resting, then
    # the time-optimal run from ~0.6 m (at most T_opt) plus a layer.
    assert t_leave < ref.T_star <= t_leave + offline.optimal.final_time + 0.05
    t, s = replay(offline, ref)
    assert min_shapely_distance(offline, sc, t[::5], s[::5]) > 0.0


def test_reference_unavoidable_when_hit_at_rest():
    # An obstacle driving at the robot along the path from ahead, faster than
    # the robot can flee (it cannot reverse): every profile is hit.
    box = [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]
    obstacle = ObstacleConfig(footprint=box, position=[2.0, 0.0], velocity=[-1.0, 0])
    sc, offline = straight_case([obstacle], length=8.0)
    ref = optimal_reference(offline, build_obstacles(sc), 10.0)
    assert ref.unavoidable and not ref.arrived


def test_reference_cell_merge_equals_the_lexsort_definition():
    # The merge's definition, with numpy's lexsort (as the search first did):
    # per cell the first state by (-s, -v, index) and by (v, -s, index).
    rng = np.random.default_rng(7)
    for n, small in ((1, True), (300, True), (5000, True), (5000, False)):
        cell = rng.integers(0, 40 if n > 1 else 1, n)
        # Few distinct values, so that ties in s, in v and in both are common.
        s = rng.integers(0, 6, n) * 0.1
        v = rng.integers(0, 4, n) * 0.2
        order = np.lexsort((-v, -s, cell))
        _, first = np.unique(cell[order], return_index=True)
        slow = np.lexsort((-s, v, cell))
        _, first_slow = np.unique(cell[slow], return_index=True)
        expected = np.union1d(order[first], slow[first_slow])
        np.testing.assert_array_equal(_cell_leaders(cell, s, v, small), expected)


def test_reference_step_zero_floor_shortcut_equals_the_general_band():
    # v_min = 0 on the campaign's bands: the shortcut must give the general
    # path's numbers bit for bit (it only skips 0 = sqrt(0) and max(x, 0)).
    spec = small_spec([FamilyConfig(family="crossing", count=1)])
    g = generate(spec, 0, 0, 0, "c")
    L = g.offline.path.length
    fast = _Dynamics(g.offline, np.linspace(0.0, L, 301))
    general = _Dynamics(g.offline, np.linspace(0.0, L, 301))
    assert fast.zero_floor
    general.zero_floor = False
    rng = np.random.default_rng(1)
    s = rng.uniform(0.0, L, 2000)
    v = rng.uniform(0.0, 1.2, 2000) * fast.v_hi(s)  # some above the band
    u = rng.choice([-60.0, 140.0, 40.0], 2000)
    a, b = fast.step(s, v, u, 0.01), general.step(s, v, u, 0.01)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2] is None and np.all(b[2])


def test_collision_rate_error_bars_are_never_negative():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # k = 0 of 3 and k = n = 10: the Wilson interval misses the rate by
    # one rounding step, so raw extents are negative and matplotlib refuses
    # them ("'yerr' must not contain negative values"), the campaign's crash.
    cases = [(0, 3), (10, 10), (3, 7)]
    raw = []
    for k, n in cases:
        lo, hi = wilson_interval(k, n)
        raw.append((k / n - lo, hi - k / n))
    assert min(min(r) for r in raw) < 0.0
    fig, ax = plt.subplots()
    with pytest.raises(ValueError, match="negative"):
        ax.bar(range(3), [k / n for k, n in cases], yerr=np.array(raw).T)
    bars = [error_bar(k / n, *wilson_interval(k, n)) for k, n in cases]
    assert all(below >= 0.0 and above >= 0.0 for _, below, above in bars)
    assert bars[2][1] > 0.1 and bars[2][2] > 0.1  # a real interval is kept
    assert error_bar(float("nan"), float("nan"), float("nan")) == (0.0, 0.0, 0.0)
    rates, below, above = zip(*bars)
    ax.bar(range(3), rates, yerr=[below, above])  # does not raise
    plt.close(fig)


def test_cbf_filter_qp_matches_the_closed_form_projection():
    sc, offline = straight_case([])
    ctrl = CbfFilterController(
        offline.path,
        offline.robot,
        build_gains(sc.controller),
        1,
        band=offline.band,
        alpha_1=1.0,
        alpha_2=2.0,
        period=0.01,
        plan=offline.nominal,
    )
    M, a, gz = (float(x) for x in path_coefficients(offline.path, offline.robot, 1.0))
    rng = np.random.default_rng(0)
    for _ in range(30):
        s, v = 1.0, rng.uniform(0.2, 1.0)
        d, dd_ds, dd_dt = rng.uniform(0.1, 1.5), -rng.uniform(0.2, 1.0), 0.0
        u_track = rng.uniform(-60, 140)
        alarm = ObstacleAlarm([0, 0, 0, d, dd_ds, dd_dt])
        u, mode = ctrl.filter(s, v, u_track, [alarm])
        # Closed form: the barrier row is an upper bound on u (dd/ds < 0).
        h, hdot = d - sc.controller.safety_distance, dd_ds * v + dd_dt
        rhs = dd_ds * (a * v * v + gz) / M - 3.0 * hdot - 2.0 * h
        u_bar = rhs * M / dd_ds
        v_hi = float(offline.band.v_max_at(s))
        lo = max(-60.0, M * (0.0 - v) / 0.01 + a * v * v + gz)
        hi = min(140.0, M * (v_hi - v) / 0.01 + a * v * v + gz, u_bar)
        if lo <= hi:
            # Clarabel's interior point: 1e-5 N relative to inputs of ~100 N.
            assert mode != CBF_INFEASIBLE
            assert u == pytest.approx(np.clip(u_track, lo, hi), abs=1e-4)
        else:
            assert mode == CBF_INFEASIBLE and u == pytest.approx(lo)


def tiny_campaign_spec():
    return small_spec(
        [
            FamilyConfig(family="crossing", count=1),
            FamilyConfig(family="near_miss", count=1, nominal_stretch=[1.6]),
        ]
    )


def strip_wall(rows):
    return [{k: v for k, v in r.items() if k not in runner.WALL_COLUMNS} for r in rows]


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("serial"))
    result = runner.run_campaign(tiny_campaign_spec(), out, workers=1, progress=False)
    return out, runner.read_results(os.path.join(out, "results.csv")), result


def test_results_have_the_contract_columns_and_one_row_per_run(serial_run):
    out, rows, _ = serial_run
    with open(os.path.join(out, "results.csv")) as f:
        header = next(csv.reader(f))
    contract = (
        "scenario_id family seed controller collided min_clearance arrived "
        "final_time T_nominal T_opt T_star unavoidable alarm_ticks "
        "max_penetration skid_ticks sim_wall_time_s error"
    ).split()
    assert set(contract) <= set(header)
    assert len(rows) == 2 * 2 and not any(r["error"] for r in rows)
    nominal = [r for r in rows if r["controller"] == "nominal"]
    # The crossing collides under the nominal controller, the near miss not.
    assert [r["collided"] for r in nominal] == ["True", "False"]


def test_same_rows_with_a_process_pool_and_with_dask(serial_run, tmp_path):
    _, rows, _ = serial_run
    spec = tiny_campaign_spec()
    runner.run_campaign(spec, str(tmp_path / "pool"), workers=2, progress=False)
    pool = runner.read_results(str(tmp_path / "pool" / "results.csv"))
    assert strip_wall(pool) == strip_wall(rows)
    runner.run_campaign(spec, str(tmp_path / "dask"), dask_local=2, progress=False)
    dask = runner.read_results(str(tmp_path / "dask" / "results.csv"))
    assert strip_wall(dask) == strip_wall(rows)


def test_resume_runs_only_the_missing_rows(serial_run, tmp_path, monkeypatch):
    out, rows, _ = serial_run
    spec = tiny_campaign_spec()
    partial = rows[:3]  # scenario 0 complete, scenario 1 missing "pfs"
    runner.write_results(str(tmp_path / "results.csv"), partial, spec.controllers)
    shutil.copy(os.path.join(out, "campaign.json"), tmp_path / "campaign.json")
    calls = []
    real = runner.run_scenario

    def counting(spec, index, controllers, runs_dir):
        calls.append((index, list(controllers)))
        return real(spec, index, controllers, runs_dir)

    monkeypatch.setattr(runner, "run_scenario", counting)
    runner.run_campaign(
        spec, str(tmp_path), workers=1, resume=True, progress=False, in_process=True
    )
    assert calls == [(1, ["pfs"])]
    resumed = runner.read_results(str(tmp_path / "results.csv"))
    assert resumed[:3] == partial  # kept byte for byte, wall times included
    assert strip_wall(resumed) == strip_wall(rows)


def test_worst_run_figures_from_the_campaigns_traces_equal_a_rerun(serial_run):
    # The s-t figure of each controller's worst run drawn from the traces
    # the campaign kept equals the one that simulates and searches again.
    _, rows, result = serial_run
    spec = tiny_campaign_spec()
    worst = worst_runs(typed(rows), spec.controllers)
    assert set(result["traces"]) == set(worst) == set(spec.controllers)
    for c, r in worst.items():
        trace = result["traces"][c]
        assert trace["index"] == r["index"]
        drawn = st_figure(spec, r["index"], c, trace=trace)
        again = st_figure(spec, r["index"], c)
        a, b = drawn.axes[0], again.axes[0]
        assert a.get_title() == b.get_title()
        assert [line.get_label() for line in a.lines] == [
            line.get_label() for line in b.lines
        ]
        for la, lb in zip(a.lines, b.lines):
            np.testing.assert_array_equal(la.get_xydata(), lb.get_xydata())
        plt.close(drawn)
        plt.close(again)


def test_failing_run_is_a_row_and_interrupt_leaves_valid_results(tmp_path, monkeypatch):
    spec = tiny_campaign_spec()
    real = runner._simulate_row

    def flaky(scenario, offline, controller, runs_dir, sid):
        if controller == "pfs":
            raise RuntimeError("solver exploded")
        return real(scenario, offline, controller, runs_dir, sid)

    monkeypatch.setattr(runner, "_simulate_row", flaky)
    real_scenario = runner.run_scenario

    def interrupted(spec, index, controllers, runs_dir):
        if index == 1:
            raise KeyboardInterrupt
        return real_scenario(spec, index, controllers, runs_dir)

    monkeypatch.setattr(runner, "run_scenario", interrupted)
    with pytest.raises(KeyboardInterrupt):
        runner.run_campaign(
            spec, str(tmp_path), workers=1, progress=False, in_process=True
        )
    rows = runner.read_results(str(tmp_path / "results.csv"))
    assert [(r["index"], r["controller"]) for r in rows] == [
        ("0", "nominal"),
        ("0", "pfs"),
    ]
    assert rows[0]["error"] == "" and rows[0]["final_time"]
    assert rows[1]["error"] == "RuntimeError: solver exploded"


def test_a_scenario_that_cannot_be_generated_is_error_rows_not_a_crash(tmp_path):
    # No draw keeps 50 m from a 5-6 m path: the near_miss scenario fails to
    # generate; its rows carry the error, the crossing's are complete, and the
    # summary is written over both.
    spec = small_spec(
        [
            FamilyConfig(family="crossing", count=1),
            FamilyConfig(family="near_miss", count=1, min_nominal_clearance=50.0),
        ]
    )
    result = runner.run_campaign(spec, str(tmp_path), workers=1, progress=False)
    rows = runner.read_results(str(tmp_path / "results.csv"))
    assert [(r["index"], r["scenario_id"], r["controller"]) for r in rows] == [
        ("0", "crossing-000", "nominal"),
        ("0", "crossing-000", "pfs"),
        ("1", "near_miss-000", "nominal"),
        ("1", "near_miss-000", "pfs"),
    ]
    assert not rows[0]["error"] and rows[0]["final_time"]
    for r in rows[2:]:
        assert r["family"] == "near_miss" and r["final_time"] == ""
        assert "no valid obstacle draw" in r["error"]
    summary = report.write_summary(str(tmp_path), result["rows"], spec)
    assert summary is not None and (tmp_path / "summary.md").is_file()


def test_a_generated_scenario_beyond_the_budget_is_an_error_row(tmp_path):
    # time_limit = 500 T + 3 s is more control ticks than `simulate` allows:
    # refused as `pfs-drake simulate` would refuse its kept file.
    spec = dataclasses.replace(
        small_spec([FamilyConfig(family="crossing", count=1)], ("nominal",)),
        time_limit_factor=500.0,
    )
    check_campaign(spec)  # the spec itself is valid: T is known only once planned
    runner.run_campaign(spec, str(tmp_path), workers=1, progress=False)
    (row,) = runner.read_results(str(tmp_path / "results.csv"))
    assert "fails its checks" in row["error"] and "resource budget" in row["error"]


def test_scenario_entry_equals_the_campaign_list():
    # The per-task lookup against the list it replaces: family order, repeated
    # family names (suffixed with their index) and faults varying fastest.
    from pfs_drake.campaign.spec import FaultConfig

    spec = small_spec(
        [
            FamilyConfig(family="crossing", count=3),
            FamilyConfig(family="head_on", count=2),
            FamilyConfig(family="crossing", count=2),
        ]
    )
    faulted = dataclasses.replace(
        spec, faults=[FaultConfig(name="none"), FaultConfig(name="d", dropout=0.5)]
    )
    for s in (spec, faulted):
        entries = scenario_list(s)
        assert [families.scenario_entry(s, i) for i in range(len(entries))] == entries
        with pytest.raises(IndexError):
            families.scenario_entry(s, len(entries))


def test_polygon_draws_are_bounded():
    # The spec caps the vertex count; the sampler itself gives up after
    # MAX_POLYGON_DRAWS instead of looping (200 vertices: ~1e-19 per draw).
    with pytest.raises(
        ValueError, match=r"polygon_vertices: \[4, 17\] is outside \[3, 16\]"
    ):
        check_campaign(
            small_spec(
                [FamilyConfig(family="crossing", count=1, polygon_vertices=[4, 17])]
            )
        )
    fam = FamilyConfig(family="crossing", count=1, shape="polygon")
    fam.polygon_vertices = [200, 200]
    with pytest.raises(ValueError, match="no 200-vertex polygon"):
        families.random_footprint(np.random.default_rng(0), fam)
    fam.polygon_vertices = [16, 16]
    assert len(families.random_footprint(np.random.default_rng(0), fam)) == 16


def test_keep_runs_writes_scenarios_that_simulate_reproduces(tmp_path, monkeypatch):
    spec = small_spec([FamilyConfig(family="crossing", count=1)], ("pfs",))
    runner.run_campaign(spec, str(tmp_path), workers=1, keep_runs=True, progress=False)
    row = runner.read_results(str(tmp_path / "results.csv"))[0]
    folder = tmp_path / "runs" / row["scenario_id"]
    scenario = load_scenario(str(folder / "scenario.yaml"))
    assert (folder / "pfs" / "log.csv").is_file()
    assert (folder / "pfs" / "summary.json").is_file()
    again = simulate(scenario, "pfs").summary
    assert repr(again["final_time"]) == row["final_time"]
    assert build_path(scenario.path).length == float(row["path_length"])
    # The controller's folder alone repeats its log (its scenario.yaml names
    # the controller), figures closed undrawn.
    monkeypatch.setattr(plots, "save", lambda fig, *_: plots.plt.close(fig))
    rerun = ["simulate", str(folder / "pfs" / "scenario.yaml"), "--out"]
    assert main([*rerun, str(tmp_path / "again")]) == 0
    log = (tmp_path / "again" / "log.csv").read_bytes()
    assert log == (folder / "pfs" / "log.csv").read_bytes()


@pytest.mark.parametrize(
    "edit, field",
    [
        (("families[0].family", "zigzag"), "families[0].family"),
        (("controllers", "[pfs, teleport]"), "controllers[1]"),
        (("families[0].count", "0"), "families[0].count"),
        (("families[0].speed", "[1.0, 0.5]"), "families[0].speed"),
        (("base.robot.mass", "-1.0"), "mass"),
    ],
)
def test_bad_spec_exits_2_naming_the_field_and_writes_nothing(
    tmp_path, capsys, edit, field
):
    import yaml

    with open(SHIPPED) as f:
        doc = yaml.safe_load(f)
    key, value = edit
    target, parts = doc, key.replace("]", "").replace("[", ".").split(".")
    for p in parts[:-1]:
        target = target[int(p)] if p.isdigit() else target[p]
    target[parts[-1]] = yaml.safe_load(value)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    assert main(["campaign", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert field in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def write_cli_spec(path):
    """A one-scenario campaign spec file (nominal and cbf_filter) at `path`."""
    import yaml

    spec = {
        "name": "cli",
        "seed": 5,
        "controllers": ["nominal", "cbf_filter"],
        "path": {"length": [5.0, 6.0], "segments": 3, "max_turn_deg": 20.0},
        "families": [{"family": "crossing", "count": 1}],
        "time_limit_factor": 1.5,
        "time_limit_margin": 3.0,
        "base": {
            "robot": {
                "footprint": BOX,
                "wheels": [{"position": p} for p in WHEELS],
                "U1": 140.0,
                "U2": 60.0,
            },
            "plan": {"grid_points": 150},
            "controller": {"K_p": 80.0, "allocation_formulation": "none"},
        },
    }
    path.write_text(yaml.safe_dump(spec))
    return path


def test_campaign_cli_writes_summary_and_figures(tmp_path, capsys):
    path = write_cli_spec(tmp_path / "spec.yaml")
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 0
    for name in ("results.csv", "summary.json", "summary.md"):
        assert (out / name).is_file()
    for name in ("ecdf_T_star", "clearance_histogram", "collision_rates"):
        assert (out / "figures" / f"{name}.png").is_file()
    assert (out / "figures" / "st_worst_nominal.png").is_file()
    assert "| nominal |" in (out / "summary.md").read_text()


def test_resume_refuses_a_folder_it_cannot_match_and_writes_nothing(
    serial_run, tmp_path
):
    out, rows, _ = serial_run
    spec = tiny_campaign_spec()
    results = tmp_path / "results.csv"
    runner.write_results(str(results), rows[:3], spec.controllers)
    before = results.read_bytes()
    # No campaign.json: a results.csv of unknown origin is not adopted.
    with pytest.raises(runner.CampaignSetupError, match="no campaign.json"):
        runner.run_campaign(spec, str(tmp_path), resume=True, progress=False)
    shutil.copy(os.path.join(out, "campaign.json"), tmp_path / "campaign.json")
    bad_rows = [
        ({**rows[0], "index": "7"}, "index 7 is not a scenario of this spec"),
        ({**rows[0], "index": "x"}, "index 'x' is not an integer"),
        ({**rows[0], "controller": "st_planner"}, "controller 'st_planner' is not"),
    ]
    for row, message in bad_rows:
        with open(results, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            w.writeheader()
            w.writerow(row)
        with pytest.raises(runner.CampaignSetupError, match=message):
            runner.run_campaign(spec, str(tmp_path), resume=True, progress=False)
    results.write_bytes(b"\xff\xfe not utf-8 \x80")
    with pytest.raises(runner.CampaignSetupError, match="unreadable"):
        runner.run_campaign(spec, str(tmp_path), resume=True, progress=False)
    results.write_text("scenario_id,controller\ncrossing-000,nominal\n")
    with pytest.raises(runner.CampaignSetupError, match="no index column"):
        runner.run_campaign(spec, str(tmp_path), resume=True, progress=False)
    # Each refusal left the folder as it was: only what the test wrote.
    assert sorted(os.listdir(tmp_path)) == ["campaign.json", "results.csv"]
    runner.write_results(str(results), rows[:3], spec.controllers)
    assert results.read_bytes() == before


def test_unreachable_dask_scheduler_is_exit_2_and_keeps_the_old_results(
    serial_run, tmp_path, capsys
):
    # A finished campaign's folder; a rerun with a malformed scheduler address
    # must fail before it removes or truncates anything.
    out, _, _ = serial_run
    folder = tmp_path / "done"
    shutil.copytree(out, folder)
    before = {p: (folder / p).read_bytes() for p in ("results.csv", "campaign.json")}
    spec = write_cli_spec(tmp_path / "spec.yaml")
    code = main(["campaign", str(spec), "--out", str(folder), "--dask", "not a url"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "--dask not a url: cannot connect" in err
    for name, data in before.items():
        assert (folder / name).read_bytes() == data
    code = main(["campaign", str(spec), "--out", str(tmp_path / "new"), "--dask", "x"])
    assert code == 2 and not (tmp_path / "new").exists()


def test_usage_errors_are_one_line(capsys):
    for argv in (
        ["campaign", "s.yaml", "--out", "o", "--dask", "a", "--dask-local", "1"],
        ["campaign", "s.yaml", "--out", "o", "--workers", "two"],
        ["campaign", "s.yaml"],
    ):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        err = capsys.readouterr().err.strip()
        assert exit_.value.code == 2 and len(err.splitlines()) == 1, err
        assert err.startswith("pfs-drake campaign: error: ")


class _FakePool:
    """A stand-in one-process ProcessPoolExecutor running tasks in-process:
    task `dies` (the task index, args[1] of `run_scenario`'s arguments)
    fails with BrokenProcessPool (its worker killed under it) while
    `deaths_left` > 0; every other task finishes."""

    made = 0
    dies, deaths_left = None, 0

    def __init__(self, **kw):
        assert kw["max_workers"] == 1  # one process per worker
        _FakePool.made += 1
        self.submitted = 0

    def submit(self, fn, *args):
        fut = concurrent.futures.Future()
        self.submitted += 1
        if len(args) > 1 and args[1] == _FakePool.dies and _FakePool.deaths_left:
            _FakePool.deaths_left -= 1
            fut.set_exception(pool.BrokenProcessPool("a worker died"))
        else:
            fut.set_result(fn(*args))
        return fut

    def shutdown(self, wait=True, cancel_futures=False):
        pass


@pytest.mark.parametrize("deaths", [2, runner.MAX_POOL_RESTARTS + 1])
def test_a_dead_worker_is_replaced_and_its_task_not_turned_into_an_error_row(
    monkeypatch, deaths
):
    _FakePool.made, _FakePool.dies, _FakePool.deaths_left = 0, 2, deaths
    monkeypatch.setattr(pool, "ProcessPoolExecutor", _FakePool)

    def fake_run(spec, index, controllers, runs_dir):
        return {"index": index, "rows": [{"index": str(index)}]}

    monkeypatch.setattr(runner, "run_scenario", fake_run)
    tasks = [(i, ["nominal"]) for i in range(7)]
    got = []
    source = runner._local_pool(None, tasks, 2, None)
    if deaths <= runner.MAX_POOL_RESTARTS:
        got = [r["index"] for r in source]
        # Task 2 runs again on a fresh worker after each death; every task
        # exactly once, no error rows. Two workers, one new per death.
        assert sorted(got) == list(range(7)) and _FakePool.made == 2 + deaths
    else:
        with pytest.raises(runner.WorkerPoolError, match="; 1 tasks were not run"):
            for r in source:
                got.append(r["index"])
        # The other worker's tasks kept their results, task 6 included,
        # which finished together with the death one too many.
        assert sorted(got) == [0, 1, 3, 4, 5, 6]


def test_workers_are_recycled_one_by_one_after_tasks_per_worker_tasks(monkeypatch):
    """Worker recycling: 9 tasks on 2 workers at 2 tasks per worker run in
    5 one-process pools (a new process for each worker every 2 tasks), each
    task exactly once."""
    pools = []

    def make(**kw):
        pools.append(_FakePool(**kw))
        return pools[-1]

    monkeypatch.setattr(pool, "ProcessPoolExecutor", make)
    got = list(
        runner.restarting_pool(
            lambda i: i, {i: (i,) for i in range(9)}, 2, None, tasks_per_worker=2
        )
    )
    assert sorted(got) == list(range(9))
    assert [p.submitted for p in pools] == [2, 2, 2, 2, 1]
    with pytest.raises(ValueError, match="tasks_per_worker must be >= 1"):
        list(runner.restarting_pool(len, {0: ("a",)}, 1, None, tasks_per_worker=0))


def test_a_recycled_worker_is_a_new_process():
    """With one task per worker, two tasks run in two processes (real
    spawn-context pools: the recycling that bounds pydrake's retained
    diagrams)."""
    pids = list(
        runner.restarting_pool(os.getpid, {0: (), 1: ()}, 1, None, tasks_per_worker=1)
    )
    assert len(set(pids)) == 2 and os.getpid() not in pids


def test_a_worker_does_not_wait_for_the_others_to_be_recycled(tmp_path):
    """Real processes, one task per worker, 2 workers: task 0 waits (up to
    120 s) for a file that task 3 creates. Task 3 can only run while task 0
    is still running if the free worker is replaced and takes the next
    tasks without waiting for task 0's worker (a pool of both workers
    replaced whole ran tasks 2 and 3 only after task 0 ended)."""
    import subprocess

    flag = str(tmp_path / "flag")
    wait_for = (
        f"for i in $(seq 1200); do [ -e {flag} ] && exit 0; sleep 0.1; done; exit 1"
    )
    tasks = {
        0: (["sh", "-c", wait_for],),
        1: (["true"],),
        2: (["true"],),
        3: (["touch", flag],),
    }
    done = list(
        runner.restarting_pool(subprocess.run, tasks, 2, None, tasks_per_worker=1)
    )
    by_args = {tuple(r.args): r.returncode for r in done}
    # Task 0's exit 0 is the proof: it saw task 3's file while it was still
    # running. (Its completion order is not asserted: task 0 ends within
    # 0.1 s of task 3, and two futures in one wait() set come back in slot
    # order, so "task 0 last" depended on the load.)
    assert by_args[tuple(tasks[0][0])] == 0, "task 0 never saw task 3's file"
    assert len(done) == 4 and set(by_args.values()) == {0}


@pytest.fixture(scope="module")
def crossing_case():
    spec = small_spec([FamilyConfig(family="crossing", count=1)])
    g = generate(spec, 0, 0, 0, "c")
    return g.scenario, g.offline


@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
def test_every_registered_controller_runs_in_the_diagram(crossing_case, controller):
    scenario, offline = crossing_case
    result = simulate(scenario, controller, offline)
    mode = result.column("mode")
    assert np.all(np.isfinite(result.column("u")))
    if controller in ("nominal", "pfs", "pfs_retime", "stop_and_go", "cbf_filter"):
        assert result.summary["arrived"]
    if controller == "nominal":
        assert result.summary["collided"] and not np.any(mode > 0.5)
    if controller in ("stop_and_go", "cbf_filter"):
        # The crossing is avoided (the nominal run collides, above), and the
        # baseline acted on some ticks.
        assert not result.summary["collided"] and np.any(mode > 0.5)
    if controller == "stop_and_go":
        # While alarming it brakes (at -U2 until the last tick before rest)
        # and never reverses.
        u_cmd, v = result.column("u_cmd"), result.column("v")
        alarming = mode > 0.5
        assert np.all(u_cmd[alarming] <= 1e-9)
        assert np.any(u_cmd[alarming] == -offline.robot.U2)
        assert np.all(v >= -1e-6)


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            {"seed": 2**63},
            r"^seed: 9223372036854775808 is outside \[0, 9223372036854775807\]$",
        ),
        ({"faults": "150"}, r"^faults: has 150 faults, more than 100$"),
    ],
)
def test_spec_envelopes_compare_integers_exactly_and_bound_lists(changes, message):
    """Seeds are compared as integers (2^63 - 1 passes, 2^63 does not), and
    a list's declared size is checked (the faults too)."""
    from pfs_drake.campaign.spec import load_campaign, replace
    from pfs_drake.faults_config import FaultConfig

    spec = load_campaign(SHIPPED)
    check_campaign(replace(spec, seed=2**63 - 1))
    if changes.get("faults") == "150":
        changes = {"faults": [FaultConfig(name=f"f{i}") for i in range(150)]}
    with pytest.raises(ValueError, match=message):
        check_campaign(replace(spec, **changes))


def _imported(names):
    import sys

    return [name in sys.modules for name in names]


def test_a_fresh_worker_has_the_campaign_modules_imported():
    """The workers are forked from a server that imported `WORKER_PRELOAD`
    (where the platform has forkserver): a task's first call finds them
    loaded, in a new process each time."""
    if pool.worker_start_method() != "forkserver":
        pytest.skip("no forkserver here (or not Linux): the workers are spawned")
    names = list(pool.WORKER_PRELOAD)
    got = list(
        pool.restarting_pool(
            _imported, {0: (names,), 1: (names,)}, 1, None, tasks_per_worker=1
        )
    )
    assert got == [[True] * len(names)] * 2
    assert pool.worker_context().get_start_method() == "forkserver"


def test_the_forkserver_is_used_on_linux_only(monkeypatch):
    """Forking from a server that imported pydrake and numpy is not
    fork-safe on macOS (CPython's reason for spawn there): forkserver on
    Linux only, where the platform lists it."""
    import multiprocessing
    import sys

    methods = ["fork", "spawn", "forkserver"]
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: methods)
    for platform, expected in [
        ("linux", "forkserver"),
        ("darwin", "spawn"),
        ("win32", "spawn"),
    ]:
        with monkeypatch.context() as m:
            m.setattr(sys, "platform", platform)
            assert pool.worker_start_method() == expected, platform
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    assert pool.worker_start_method() == "spawn"  # a Linux without forkserver


def test_restarting_pool_with_spawned_workers(monkeypatch):
    """Where the workers are spawned (not Linux), `restarting_pool` works
    end to end: real spawned processes, 3 tasks on 2 workers recycled after
    each task, each task in a new process of a spawn context."""
    methods = []
    real = pool.ProcessPoolExecutor

    def recording(**kw):
        methods.append(kw["mp_context"].get_start_method())
        return real(**kw)

    monkeypatch.setattr(pool, "worker_start_method", lambda: "spawn")
    monkeypatch.setattr(pool, "ProcessPoolExecutor", recording)
    pids = list(pool.restarting_pool(os.getpid, {k: () for k in range(3)}, 2, None, 1))
    assert methods == ["spawn"] * 3
    assert len(set(pids)) == 3 and os.getpid() not in pids


def test_the_forkserver_preload_is_set_once_per_process(monkeypatch):
    """The forkserver is process-wide: `worker_context` sets its preload
    list once, so that later calls do not overwrite a list that another
    user of the forkserver (Dask) has set since."""
    import multiprocessing.context

    calls = []
    monkeypatch.setattr(pool, "_preload_set", False)
    monkeypatch.setattr(pool, "worker_start_method", lambda: "forkserver")
    monkeypatch.setattr(
        multiprocessing.context.ForkServerContext,
        "set_forkserver_preload",
        lambda self, names: calls.append(names),
    )
    for _ in range(3):
        assert pool.worker_context().get_start_method() == "forkserver"
    assert calls == [list(pool.WORKER_PRELOAD)]
