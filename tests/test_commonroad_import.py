"""`pfs-drake import`: a CommonRoad scene as a scenario folder.

The geometry of the mapping is checked against independent computations
(rotation by complex numbers, scipy's convex hull, dense sampling for the
projection, the raw XML read with ElementTree for the obstacles' samples and
shapes), the bad inputs as one-line exit-2 errors, and the part of the
written scenario the current loader reads (everything but the obstacles)
by loading and simulating it. Tests that need the optional extra
(`pip install -e '.[commonroad]'`) skip without it.
"""

from __future__ import annotations

import csv
import importlib
import math
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from pfs_drake.app.cli import main
from pfs_drake.scenes import geometry
from pfs_drake.scenes.commonroad_import import (
    EXTRA_MODULES,
    PIP_COMMAND,
    SceneError,
    require_extra,
)

SCENES = Path(__file__).resolve().parents[1] / "diagrams" / "scenes"
US101 = SCENES / "USA_US101-3_3_T-1.xml"  # NGSIM, 12 recorded cars, 2018b format
TUTORIAL = SCENES / "ZAM_Tutorial-1_2_T-1.xml"  # 2 cars and a static obstacle


def run(capsys, *argv) -> tuple[int, str]:
    code = main(list(map(str, argv)))
    return code, capsys.readouterr().err


def one_line_error(capsys, *argv) -> str:
    code, err = run(capsys, *argv)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


# --- without the extra ------------------------------------------------------


def test_missing_extra_names_the_pip_command(monkeypatch, capsys, tmp_path):
    # A module set to None in sys.modules fails to import, as an absent one.
    for name in EXTRA_MODULES:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(SceneError, match="commonroad"):
        require_extra()
    line = one_line_error(capsys, "import", US101, "--out", tmp_path / "out")
    assert PIP_COMMAND in line and "optional extra" in line
    assert not (tmp_path / "out").exists()


def test_not_commonroad_xml_is_one_line(capsys, tmp_path):
    other = tmp_path / "other.xml"
    other.write_text("<osm version='0.6'><node id='1'/></osm>")
    line = one_line_error(capsys, "import", other, "--out", tmp_path / "a")
    assert "not CommonRoad XML" in line and "<osm>" in line
    broken = tmp_path / "broken.xml"
    broken.write_text("this is not xml <")
    line = one_line_error(capsys, "import", broken, "--out", tmp_path / "b")
    assert "not CommonRoad XML (not XML" in line
    missing = one_line_error(
        capsys, "import", tmp_path / "none.xml", "--out", tmp_path / "c"
    )
    assert "no such file" in missing


def test_rectangle_corners_against_complex_rotation():
    length, width, centre, yaw = 4.2, 1.7, (3.0, -2.0), 0.9
    corners = geometry.rectangle_corners(length, width, centre, yaw)
    turn = complex(math.cos(yaw), math.sin(yaw))
    expected = [
        complex(*centre) + turn * complex(sx * length / 2, sy * width / 2)
        for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    np.testing.assert_allclose(corners[:, 0], [z.real for z in expected], atol=1e-12)
    np.testing.assert_allclose(corners[:, 1], [z.imag for z in expected], atol=1e-12)
    # Counter-clockwise: positive shoelace area, equal to length x width.
    x, y = corners[:, 0], corners[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(length * width, rel=1e-12)


def test_circle_polygon_contains_the_circle():
    r, sides = 0.8, geometry.CIRCLE_SIDES
    poly = geometry.circle_polygon(r, (1.0, 2.0))
    # Every edge is tangent: its distance to the centre is the radius.
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        edge = b - a
        cross = edge[0] * (2.0 - a[1]) - edge[1] * (1.0 - a[0])
        assert abs(cross) / np.linalg.norm(edge) == pytest.approx(r, rel=1e-12)
    assert np.linalg.norm(poly - [1.0, 2.0], axis=1) == pytest.approx(
        r / math.cos(math.pi / sides)
    )


def test_convex_hull_against_scipy():
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(7)
    points = rng.normal(size=(60, 2))
    hull = geometry.convex_hull(points)
    expected = points[ConvexHull(points).vertices]  # counter-clockwise in 2-D
    assert len(hull) == len(expected)
    start = int(np.argmin(np.linalg.norm(expected - hull[0], axis=1)))
    np.testing.assert_allclose(np.roll(expected, -start, axis=0), hull, atol=1e-12)


def test_project_and_crop_against_dense_sampling():
    t = np.linspace(0.0, math.pi, 40)
    route = np.column_stack([10 * np.cos(t), 10 * np.sin(t)])  # a half circle
    cum = geometry.arc_lengths(route)
    dense = np.linspace(0.0, cum[-1], 200_001)
    samples = np.column_stack(
        [np.interp(dense, cum, route[:, 0]), np.interp(dense, cum, route[:, 1])]
    )
    point = np.array([3.0, 12.0])
    s, d = geometry.project(route, point)
    k = int(np.argmin(np.linalg.norm(samples - point, axis=1)))
    # The dense samples are 1.6e-4 m apart: the closest is within that.
    assert s == pytest.approx(dense[k], abs=2e-4)
    assert d == pytest.approx(np.linalg.norm(samples[k] - point), abs=1e-6)
    part = geometry.crop(route, 4.0, 20.0)
    assert geometry.arc_lengths(part)[-1] == pytest.approx(16.0, abs=1e-9)
    np.testing.assert_allclose(part[0], samples[np.searchsorted(dense, 4.0)], atol=1e-3)
    np.testing.assert_allclose(
        part[-1], samples[np.searchsorted(dense, 20.0)], atol=1e-3
    )
    assert geometry.distances_to_polyline(part, route).max() < 1e-12


def test_fit_follows_a_route_and_refuses_a_corner():
    t = np.linspace(0.0, math.pi / 2, 200)
    arc = np.column_stack([30 * np.cos(t), 30 * np.sin(t)])  # radius 30 m
    fit = geometry.fit_path(arc)
    assert fit.error <= geometry.FIT_TOLERANCE
    # The error is the distance to the route: the chord polyline lies inside
    # the circle by at most R (1 - cos(dtheta / 2)) ~ 1.2e-4 m, the spline on it.
    from pfs_drake.model.path import Path as PfsPath

    path = PfsPath(fit.waypoints)
    s = np.linspace(0.0, path.length, 2001)
    radial = np.linalg.norm(path.position(s)[:, :2], axis=1)
    assert np.abs(radial - 30.0).max() <= fit.error + 2e-4
    # A right-angle corner cannot be followed within 1 cm.
    corner = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]])
    with pytest.raises(ValueError, match="strays .* more than the bound 0.01 m"):
        geometry.fit_path(corner, bound=0.01)


# --- with the extra ----------------------------------------------------------


@pytest.fixture(scope="module")
def extra():
    for name in EXTRA_MODULES:
        if os.environ.get("CI"):
            # .ci/run installs the extra: a missing one is a failure there.
            importlib.import_module(name)
        else:
            pytest.importorskip(name, reason=f"the commonroad extra: {PIP_COMMAND}")


@pytest.fixture(scope="module")
def us101(extra, tmp_path_factory):
    out = tmp_path_factory.mktemp("import") / "us101"
    assert main(["import", str(US101), "--out", str(out), "--vehicle", "2"]) == 0
    return out


def raw_obstacles(xml: Path) -> dict:
    """{id: (length, width, [(k, x, y, yaw)])} of the dynamic obstacles,
    read from the XML itself (formats 2018b and 2020a)."""
    root = ET.parse(xml).getroot()
    found = {}
    for o in root:
        if not (
            o.tag == "dynamicObstacle"
            or (o.tag == "obstacle" and o.findtext("role") == "dynamic")
        ):
            continue
        states = [o.find("initialState")] + o.findall("trajectory/state")
        rows = [
            (
                int(st.findtext("time/exact")),
                float(st.findtext("position/point/x")),
                float(st.findtext("position/point/y")),
                float(st.findtext("orientation/exact")),
            )
            for st in states
        ]
        rect = o.find("shape/rectangle")
        found[o.get("id")] = (
            float(rect.findtext("length")),
            float(rect.findtext("width")),
            rows,
        )
    return found


def ego_start(xml: Path) -> np.ndarray:
    node = ET.parse(xml).getroot().find("planningProblem/initialState/position/point")
    return np.array([float(node.findtext("x")), float(node.findtext("y"))])


def test_obstacles_are_the_recorded_samples(us101):
    doc = yaml.safe_load((us101 / "scenario.yaml").read_text())
    raw = raw_obstacles(US101)
    origin = ego_start(US101)
    assert len(doc["obstacles"]) == len(raw) == 12
    dt = 0.1  # the file's timeStepSize
    for entry in doc["obstacles"]:
        oid = entry["name"].rsplit("_", 1)[1]
        length, width, rows = raw[oid]
        with open(us101 / entry["trajectory_file"], encoding="utf-8") as f:
            reader = csv.reader(f)
            assert next(reader) == ["t", "x", "y", "yaw"]
            table = np.array([[float(v) for v in r] for r in reader])
        expected = np.array([(k * dt, x, y, yaw) for k, x, y, yaw in rows])
        np.testing.assert_allclose(table[:, 0], expected[:, 0], atol=1e-9)
        np.testing.assert_allclose(table[:, 1:3], expected[:, 1:3] - origin, atol=1e-4)
        # The yaw is unwrapped: equal modulo 2 pi, and continuous.
        turn = np.angle(np.exp(1j * (table[:, 3] - expected[:, 3])))
        assert np.abs(turn).max() < 1e-5
        assert np.abs(np.diff(table[:, 3])).max() < math.pi
        corners = np.array(entry["footprint"])
        np.testing.assert_allclose(
            np.abs(corners), [[length / 2, width / 2]] * 4, atol=1e-4
        )
        assert entry["trajectory_interpolation"] == "cubic_hermite"
    assert doc["simulator"]["time_limit"] == pytest.approx(
        max(r[-1][0] for _, _, r in raw.values()) * dt
    )


def test_path_runs_from_the_start_to_the_goal_region(us101, extra):
    from commonroad.common.file_reader import CommonRoadFileReader

    doc = yaml.safe_load((us101 / "scenario.yaml").read_text())
    _, problems = CommonRoadFileReader(str(US101)).open()
    problem = problems.planning_problem_dict[396]
    origin = np.asarray(problem.initial_state.position, float)
    waypoints = np.array(doc["path"]["waypoints"])
    # The path starts at the ego's start projected on the route (the ego is
    # 0.16 m off the centre line) and ends inside the goal region.
    assert np.linalg.norm(waypoints[0]) < 0.5
    region = problem.goal.state_list[0].position
    assert region.contains_point(waypoints[-1] + origin)
    assert doc["plan"]["v_start"] == pytest.approx(problem.initial_state.velocity)


def test_robot_is_the_parameter_set(us101, extra):
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    p = parameters_vehicle2()
    robot = yaml.safe_load((us101 / "scenario.yaml").read_text())["robot"]
    fp = np.array(robot["footprint"])
    assert np.ptp(fp[:, 0]) == pytest.approx(p.l)
    assert np.ptp(fp[:, 1]) == pytest.approx(p.w)
    # Centred between the axles, the body origin at the centre of mass.
    assert fp[:, 0].mean() == pytest.approx((p.a - p.b) / 2)
    wheels = np.array([w["position"] for w in robot["wheels"]])
    np.testing.assert_allclose(
        sorted(map(tuple, wheels)),
        sorted(
            [(p.a, p.T_f / 2), (p.a, -p.T_f / 2), (-p.b, p.T_r / 2), (-p.b, -p.T_r / 2)]
        ),
    )
    assert robot["mass"] == pytest.approx(p.m)
    assert robot["inertia_zz"] == pytest.approx(p.I_z)
    lon = p.longitudinal
    assert robot["U2"] / robot["mass"] == pytest.approx(lon.a_max)
    assert robot["U1"] / robot["mass"] == pytest.approx(
        lon.a_max * min(1.0, lon.v_switch / robot["top_speed"])
    )
    assert robot["friction"] * 9.81 == pytest.approx(lon.a_max)


def test_without_obstacles_it_loads_and_simulates(us101, extra, tmp_path, capsys):
    doc = yaml.safe_load((us101 / "scenario.yaml").read_text())
    doc.pop("obstacles")
    name = tmp_path / "scenario.yaml"
    name.write_text(yaml.safe_dump(doc))
    from pfs_drake.scenario import load_scenario

    scenario = load_scenario(str(name))
    assert scenario.robot.mass == pytest.approx(doc["robot"]["mass"])
    code = main(
        [
            "simulate",
            str(name),
            "--controller",
            "nominal",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert (tmp_path / "run" / "log.csv").exists()


def test_static_obstacle_is_stationary(extra, tmp_path):
    from pfs_drake.scenes.commonroad_import import import_commonroad

    scene = import_commonroad(str(TUTORIAL))
    static = [o for o in scene.scenario["obstacles"] if "position" in o]
    assert len(static) == 1 and "trajectory_file" not in static[0]
    assert scene.report.static == 1 and scene.report.dynamic == 2


def _rewrite(extra_change, tmp_path, source=TUTORIAL) -> Path:
    """A copy of `source` changed by `extra_change(scenario, problems)`, written
    with commonroad-io's own writer."""
    from commonroad.common.file_reader import CommonRoadFileReader
    from commonroad.common.file_writer import (
        CommonRoadFileWriter,
        OverwriteExistingFile,
    )

    scenario, problems = CommonRoadFileReader(str(source)).open()
    extra_change(scenario, problems)
    target = tmp_path / "changed.xml"
    CommonRoadFileWriter(scenario, problems, "test", "test", "test").write_to_file(
        str(target), OverwriteExistingFile.ALWAYS
    )
    return target


def test_ambiguous_and_unknown_planning_problems(extra, tmp_path, capsys):
    import copy

    def add_second(scenario, problems):
        second = copy.deepcopy(problems.planning_problem_dict[100])
        second._planning_problem_id = 101
        problems.add_planning_problem(second)

    changed = _rewrite(add_second, tmp_path)
    line = one_line_error(capsys, "import", changed, "--out", tmp_path / "a")
    assert "2 planning problems (IDs 100, 101)" in line and "--planning-problem" in line
    line = one_line_error(
        capsys, "import", changed, "--planning-problem", 7, "--out", tmp_path / "b"
    )
    assert "--planning-problem 7 is not in the file (IDs 100, 101)" in line


def test_set_based_prediction_is_refused(extra, tmp_path, capsys):
    from commonroad.prediction.prediction import Occupancy, SetBasedPrediction

    def set_based(scenario, problems):
        o = scenario.dynamic_obstacles[0]
        occupancies = [
            Occupancy(s.time_step, o.occupancy_at_time(s.time_step).shape)
            for s in o.prediction.trajectory.state_list
        ]
        o.prediction = SetBasedPrediction(occupancies[0].time_step, occupancies)

    changed = _rewrite(set_based, tmp_path)
    line = one_line_error(capsys, "import", changed, "--out", tmp_path / "a")
    assert "SetBasedPrediction" in line and "refused" in line


def test_interval_state_is_refused(extra):
    from commonroad.common.util import Interval
    from commonroad.scenario.state import InitialState

    from pfs_drake.scenes.commonroad_import import check_states

    state = InitialState(
        time_step=3, position=np.array([0.0, 1.0]), orientation=Interval(0.1, 0.2)
    )
    with pytest.raises(SceneError, match="time step 3: orientation is Interval"):
        check_states([state], "dynamic obstacle 5")


def test_no_route_to_a_goal_off_the_map(extra, tmp_path, capsys):
    from commonroad.geometry.shape import Rectangle
    from commonroad.planning.goal import GoalRegion
    from commonroad.scenario.state import CustomState

    def goal_away(scenario, problems):
        problem = problems.planning_problem_dict[100]
        old = problem.goal.state_list[0]
        far = Rectangle(4.0, 4.0, np.array([5000.0, 5000.0]))
        problem.goal = GoalRegion([CustomState(time_step=old.time_step, position=far)])

    changed = _rewrite(goal_away, tmp_path)
    line = one_line_error(capsys, "import", changed, "--out", tmp_path / "a")
    assert "no route" in line
    assert not (tmp_path / "a").exists()


def test_ego_duplicate_is_removed(extra, tmp_path):
    import copy

    from pfs_drake.scenes.commonroad_import import import_commonroad

    def duplicate(scenario, problems):
        ego = problems.planning_problem_dict[100].initial_state
        o = copy.deepcopy(scenario.dynamic_obstacles[0])
        o._obstacle_id = scenario.generate_object_id()
        o.initial_state.position = np.array(ego.position) + [0.3, 0.0]
        o.initial_state.orientation = ego.orientation
        scenario.add_objects(o)

    scene = import_commonroad(str(_rewrite(duplicate, tmp_path)))
    assert scene.report.dropped == {"ego duplicate": 1}
    assert scene.report.dynamic == 2


def test_vehicle_outside_the_sets(extra, tmp_path, capsys):
    from pfs_drake.scenes.commonroad_import import import_commonroad

    with pytest.raises(SystemExit) as stop:
        main(["import", str(TUTORIAL), "--vehicle", "4", "--out", str(tmp_path / "o")])
    assert stop.value.code == 2 and not (tmp_path / "o").exists()
    assert "--vehicle" in capsys.readouterr().err
    with pytest.raises(SceneError, match="--vehicle must be 1, 2 or 3"):
        import_commonroad(str(TUTORIAL), vehicle=4)


def test_over_64_obstacles_keeps_the_nearest(extra, tmp_path):
    import copy

    from pfs_drake.scenes.commonroad_import import MAX_OBSTACLES, import_commonroad

    def crowd(scenario, problems):
        # 70 copies of a recorded car, each 20 m further to the side: the
        # furthest ones (the largest offsets) go.
        base = scenario.dynamic_obstacles[0]
        for k in range(70):
            o = copy.deepcopy(base)
            o._obstacle_id = scenario.generate_object_id()
            shift = np.array([0.0, 40.0 + 20.0 * k])
            for state in [o.initial_state] + o.prediction.trajectory.state_list:
                state.position = np.asarray(state.position) + shift
            scenario.add_objects(o)

    scene = import_commonroad(str(_rewrite(crowd, tmp_path)))
    kept = scene.scenario["obstacles"]
    assert len(kept) == MAX_OBSTACLES
    assert sum(scene.report.dropped.values()) == 2 + 1 + 70 - MAX_OBSTACLES
    offsets = [
        scene.trajectories[o["name"]][0, 2] for o in kept if "trajectory_file" in o
    ]
    assert max(offsets) < 40.0 + 20.0 * 70 - 20.0 * (70 + 3 - MAX_OBSTACLES) + 1e-6


def test_a_scene_whose_scenario_does_not_load_exits_2(extra, capsys, tmp_path):
    """An import either gives a scenario that loads or exits 2 with one line:
    NGSIM Peachtree's car_520 jumps by 48 m/s^2 between two samples (above
    the loader's 30 m/s^2), so the import refuses and writes nothing."""
    out = tmp_path / "peach"
    err = one_line_error(
        capsys, "import", str(SCENES / "USA_Peach-4_8_T-1.xml"), "--out", str(out)
    )
    assert "the imported scene does not load: obstacles[" in err
    assert "trajectories/car_520.csv line 29: an acceleration of 48.25 m/s^2" in err
    assert "pfs-drake-scene-" not in err  # the scratch folder is not named
    assert "--smooth smooths the positions" in err
    assert not out.exists()


def test_smoothing_imports_the_jittered_scene(extra, capsys, tmp_path):
    """With --smooth the same scene imports: every position moved by at
    most the reported displacement (the CSV's 0.1 mm rounding aside), the
    times and yaws as recorded, car_520's acceleration below the bound."""
    from pfs_drake.model.obstacle import MAX_SAMPLE_ACCELERATION
    from pfs_drake.scenes.commonroad_import import import_commonroad

    xml = str(SCENES / "USA_Peach-4_8_T-1.xml")
    out = tmp_path / "peach"
    assert main(["import", xml, "--out", str(out), "--smooth"]) == 0
    printed = capsys.readouterr().out
    assert "smoothing: window 9 samples, degree 2; largest displacement" in printed
    raw = import_commonroad(xml).trajectories
    smoothed = import_commonroad(xml, smooth_window=9)
    for name, table in raw.items():
        written = np.loadtxt(
            out / "trajectories" / f"{name}.csv", delimiter=",", skiprows=1, ndmin=2
        )
        moved = np.linalg.norm(written[:, 1:3] - table[:, 1:3], axis=1).max()
        assert moved <= smoothed.report.smoothed[name] + 1e-4, name
        np.testing.assert_allclose(written[:, [0, 3]], table[:, [0, 3]], atol=1e-4)
    car = smoothed.trajectories["car_520"]
    v = np.diff(car[:, 1:3], axis=0) / np.diff(car[:, 0])[:, None]
    mid = 0.5 * (car[1:, 0] + car[:-1, 0])
    accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / np.diff(mid)
    assert accel.max() < MAX_SAMPLE_ACCELERATION
    assert "smoothed (--smooth 9)" in smoothed.scenario["description"]


def _edited(tmp_path, old: str, new: str, source=TUTORIAL) -> Path:
    """A copy of `source` with the text `old` (once) replaced by `new`."""
    text = source.read_text(encoding="utf-8")
    assert text.count(old) == 1, old
    target = tmp_path / source.name
    target.write_text(text.replace(old, new), encoding="utf-8")
    return target


def test_library_log_records_stay_off_stderr(extra, capsys, tmp_path):
    """commonroad-io logs an unknown scenario tag through Python's
    last-resort handler (a second line on stderr, found by the sweep on its
    own test files); the import silences the libraries' records."""
    changed = _edited(tmp_path, "<critical/>", "<critical/>\n    <original/>")
    code, err = run(capsys, "import", changed, "--out", tmp_path / "out")
    assert code == 0 and err == "", err
    # A refusal of such a file is still exactly one line.
    line = one_line_error(
        capsys, "import", changed, "--out", tmp_path / "b", "--planning-problem", "7"
    )
    assert "--planning-problem 7 is not in the file" in line


def test_goal_speed_gives_a_plan_that_ends_at_rest(extra, tmp_path):
    """A goal with a speed interval (the sweep's NGSIM US-101 scenes: from
    17.4 m/s) gave plan.v_goal > 0, a scenario that loads but whose nominal
    plan cannot be held at the path's end (simulate's internal error); the
    plan now ends at rest and the goal's speed is reported."""
    from commonroad.common.util import Interval

    from pfs_drake.scenario import plan_offline
    from pfs_drake.scenes.commonroad_import import import_commonroad, load_imported

    def goal_speed(scenario, problems):
        for problem in problems.planning_problem_dict.values():
            for state in problem.goal.state_list:
                state.velocity = Interval(5.0, 10.0)

    changed = _rewrite(goal_speed, tmp_path)
    scene = import_commonroad(str(changed))
    assert scene.scenario["plan"]["v_goal"] == 0.0
    assert scene.report.goal_speed == pytest.approx(5.0)
    assert "(the goal admits from 5.000 m/s)" in "\n".join(scene.report.lines())
    nominal = plan_offline(load_imported(scene)).nominal
    held = nominal.held_trajectory(nominal.final_time + 1.0)
    # Held at the path's end at rest after the plan's end (its value and rate).
    t = nominal.final_time + 0.5
    assert held.value(t)[0, 0] == pytest.approx(nominal.profile.s_f)
    assert held.EvalDerivative(t, 1)[0, 0] == pytest.approx(0.0, abs=1e-12)


def test_goal_without_states_or_time_is_one_line():
    """commonroad-io reads the goal of some 2018b files (commonroad-io's
    older ZAM_Tutorial-1_1_T-1, `<goalRegion><state>`) as no state: an
    IndexError before; now a refusal naming the planning problem."""
    from types import SimpleNamespace

    from pfs_drake.scenes.commonroad_import import goal_time_steps

    def problem(*states):
        goal = SimpleNamespace(state_list=list(states))
        return SimpleNamespace(planning_problem_id=7, goal=goal)

    with pytest.raises(SceneError, match="f.xml: planning problem 7's goal has no st"):
        goal_time_steps(problem(), "f.xml")
    with pytest.raises(SceneError, match="no time interval \\(time_step is NoneType"):
        goal_time_steps(problem(SimpleNamespace(time_step=None)), "f.xml")
    interval = SimpleNamespace(start=3, end=9)
    assert goal_time_steps(problem(SimpleNamespace(time_step=interval)), "f") == (3, 9)
    assert goal_time_steps(problem(SimpleNamespace(time_step=5)), "f") == (5, 5)


def test_stretched_plan_is_checked_with_its_time_limit(extra, tmp_path):
    """An ego at rest whose goal's time interval starts late gets a plan
    stretched to that start; it was checked against the document's
    placeholder time limit (1 s) and refused above 10 s (the sweep's
    DEU_Muc-18_1_T-1: 19.4 s). Checked with the recording's end, it loads."""
    from commonroad.common.util import Interval

    from pfs_drake.scenes.commonroad_import import import_commonroad, load_imported

    def late_goal(scenario, problems):
        problem = problems.planning_problem_dict[100]
        problem.initial_state.velocity = 0.0
        for state in problem.goal.state_list:
            state.time_step = Interval(150, 160)

    scene = import_commonroad(str(_rewrite(late_goal, tmp_path)))
    assert scene.scenario["plan"]["nominal_final_time"] == pytest.approx(15.0)
    # The recording (the tutorial's cars) ends at 4 s: 15 s < 10 x 4 s.
    assert scene.scenario["simulator"]["time_limit"] == pytest.approx(4.0)
    assert load_imported(scene).plan.nominal_final_time == pytest.approx(15.0)


def test_unreadable_file_names_its_format(extra, capsys, tmp_path):
    """commonroad-io's reader fails on content it does not expect (the
    sweep: commonroad-io's own minimal test files, without a location):
    one line, with the file's declared format."""
    tiny = tmp_path / "tiny.xml"
    tiny.write_text(
        '<?xml version="1.0" ?>\n<commonRoad benchmarkID="ZAM_test_0-0-1" '
        'commonRoadVersion="2020a" timeStepSize="0.1" author="a" affiliation="b" '
        'source="c" date="2018-10-25">\n  <planningProblem id="1"/>\n</commonRoad>\n'
    )
    line = one_line_error(capsys, "import", tiny, "--out", tmp_path / "o")
    assert "not a readable CommonRoad file (format 2020a; AttributeError" in line
    assert not (tmp_path / "o").exists()


def test_scale_scene_imports_its_54_cars(extra):
    """The shipped scale scene (diagrams/scenes/large/): every recorded car
    kept (54, under the 64 limit), the plan ends at rest although the goal
    admits from 17.4 m/s, the run lasts the recording (16.6 s)."""
    from pfs_drake.scenes.commonroad_import import import_commonroad

    scene = import_commonroad(str(SCENES / "large" / "USA_US101-22_1_T-1.xml"))
    assert scene.report.dynamic == 54 and scene.report.dropped == {}
    assert scene.scenario["plan"]["v_goal"] == 0.0
    assert scene.report.goal_speed == pytest.approx(17.4155, abs=1e-4)
    assert scene.scenario["simulator"]["time_limit"] == pytest.approx(16.6)


def _repeat_initial_state(tmp_path, shift: str = "") -> Path:
    """The tutorial with car 42's initial state repeated as its trajectory's
    first state (as the velocity planner's DEU_GarchingCampus2D-3 does);
    `shift`: text added to the copy's x (a different pose)."""
    text = TUTORIAL.read_text(encoding="utf-8")
    start = text.index('<dynamicObstacle id="42">')
    a = text.index("<initialState>", start) + len("<initialState>")
    b = text.index("</initialState>", a)
    state = text[a:b]
    if shift:
        x = state.index("<x>") + len("<x>")
        state = state[:x] + shift + state[x:]
    at = text.index("<trajectory>", b) + len("<trajectory>")
    target = tmp_path / "repeated.xml"
    target.write_text(text[:at] + "<state>" + state + "</state>" + text[at:])
    return target


def test_initial_state_repeated_in_the_trajectory(extra, capsys, tmp_path):
    """One sample per time step: the repeat is dropped (it gave two rows at
    t = 0, which the loader refuses); two different poses at one time step
    are refused with one line."""
    from pfs_drake.scenes.commonroad_import import import_commonroad

    plain = import_commonroad(str(TUTORIAL)).trajectories
    scene = import_commonroad(str(_repeat_initial_state(tmp_path)))
    for name, table in plain.items():
        np.testing.assert_array_equal(scene.trajectories[name], table)
    other = tmp_path / "other"
    other.mkdir()
    line = one_line_error(
        capsys, "import", _repeat_initial_state(other, "1"), "--out", other / "o"
    )
    assert "dynamic obstacle 42: two different states at time step 0" in line


def test_a_reader_that_does_not_return_is_one_line(
    extra, monkeypatch, capsys, tmp_path
):
    """commonroad-io's reader did not return on one of its own test files
    (test_reading_all.xml, blob 8b23bd284c: the sweep); the import gives it
    READ_BUDGET seconds, then refuses with one line."""
    import time

    from commonroad.common.file_reader import CommonRoadFileReader

    import pfs_drake.scenes.commonroad_import as dut

    monkeypatch.setattr(dut, "READ_BUDGET", 0.2)
    monkeypatch.setattr(CommonRoadFileReader, "open", lambda self: time.sleep(30))
    start = time.perf_counter()
    line = one_line_error(capsys, "import", TUTORIAL, "--out", tmp_path / "o")
    assert time.perf_counter() - start < 20.0
    assert "commonroad-io did not read it within 0.2 s" in line
    assert not (tmp_path / "o").exists()


def test_the_covering_sets_speed_bound_is_the_recorded_fastest(us101, extra):
    """st_planner.obstacle_speed_max = 1.1 x the fastest speed a dynamic
    obstacle of the file records (read here with commonroad-io's reader),
    at least 1.1 x MIN_TOP_SPEED; unmeasured_velocity: confirm."""
    from commonroad.common.file_reader import CommonRoadFileReader

    from pfs_drake.scenes.commonroad_import import MIN_TOP_SPEED

    doc = yaml.safe_load((us101 / "scenario.yaml").read_text())
    scenario, _ = CommonRoadFileReader(str(US101)).open()
    fastest = max(
        abs(float(s.velocity))
        for o in scenario.dynamic_obstacles
        for s in [o.initial_state, *o.prediction.trajectory.state_list]
    )
    assert fastest > MIN_TOP_SPEED  # the floor does not decide here
    # 6 significant digits: the import rounds what it writes.
    assert doc["st_planner"]["obstacle_speed_max"] == pytest.approx(
        1.1 * fastest, rel=1e-5
    )
    # A track still at the road-traffic velocity prior: position term only.
    assert doc["st_planner"]["unmeasured_velocity"] == "confirm"


def test_an_obstacle_without_velocity_fields_is_bounded_by_its_positions(extra):
    """Without velocity fields the speed bound comes from the positions'
    differences (closed form: 3 m, then 4 m over 2 steps of 0.1 s, so 30
    and 20 m/s: 30); with them the recorded velocities decide."""
    from types import SimpleNamespace as NS

    from pfs_drake.scenes.commonroad_import import _speed

    def obstacle(velocity):
        states = [
            NS(position=np.array(p, float), time_step=k, **velocity)
            for p, k in (([0.0, 0.0], 0), ([3.0, 0.0], 1), ([3.0, 4.0], 3))
        ]
        trajectory = NS(state_list=states[1:])
        return NS(initial_state=states[0], prediction=NS(trajectory=trajectory))

    assert _speed(obstacle({}), 0.1) == pytest.approx(30.0, rel=1e-12)
    assert _speed(obstacle({"velocity": 7.0}), 0.1) == 7.0


def test_the_import_writes_the_recordings_process_noise(us101, extra):
    """estimator.jerk_psd and acceleration_psd are the method-of-moments
    values of the written trajectories (`process_noise`), each at least the
    setting's default; the settle rule follows the sensor."""
    from pfs_drake.estimation.process_noise import (
        acceleration_psd_from_samples,
        jerk_psd_from_samples,
    )

    doc = yaml.safe_load((us101 / "scenario.yaml").read_text())
    tables = [
        np.loadtxt(us101 / o["trajectory_file"], delimiter=",", skiprows=1, ndmin=2)
        for o in doc["obstacles"]
    ]
    dt = 1.0 / doc["sensor"]["rate_hz"]
    # The CSV rounds positions to 0.1 mm: differences of order 3 amplify
    # that by <= sqrt(20), far below the recordings' jerk (rel 1e-3).
    assert doc["estimator"]["jerk_psd"] == pytest.approx(
        max(jerk_psd_from_samples(tables, dt), 0.01), rel=1e-3
    )
    assert doc["estimator"]["acceleration_psd"] == pytest.approx(
        max(acceleration_psd_from_samples(tables, dt), 0.1), rel=1e-3
    )
    assert doc["estimator"]["initial_velocity_sigma"] == 40.0
    assert doc["st_planner"]["settle_factor"] == 2.6


def test_recorded_tracks_are_not_reset_with_the_recordings_process_noise(us101, extra):
    """The recorded cars of US101-3_3 through the scene's sensor and
    estimator bank (its seed): with the paper's jerk density the gate
    rejects ten samples in a row and re-initializes most tracks (9 of 12,
    each once in the 3 s: their braking and lane changes); with the
    recording's (the import's), car_363's and the others' tracks run
    without a reset. car_405 still restarts once: its recorded heading
    swings by 0.11 rad in 0.2 s, and the yaw model keeps the paper's
    angular-acceleration density (docs/real_scenes.md)."""
    import dataclasses

    from pfs_drake.build import (
        build_estimator_params,
        build_obstacle_motion,
        build_sensor_params,
    )
    from pfs_drake.config import effective_random_seed
    from pfs_drake.estimation.estimator import EstimatorStatus
    from pfs_drake.estimation.tracking import SimulateBankTracking
    from pfs_drake.scenario import load_scenario

    scenario = load_scenario(str(us101 / "scenario.yaml"))
    names = [o.name for o in scenario.obstacles]
    reinit = EstimatorStatus.get_fields().index("reinitialized")

    def resets(estimator):
        tracks = SimulateBankTracking(
            [build_obstacle_motion(o) for o in scenario.obstacles],
            build_sensor_params(scenario.sensor),
            build_estimator_params(scenario.sensor, estimator),
            t_end=float(scenario.simulator.time_limit),
            seed=effective_random_seed(scenario),
        )
        return dict(zip(names, tracks.status[:, -1, reinit]))

    paper = resets(dataclasses.replace(scenario.estimator, jerk_psd=0.01))
    imported = resets(scenario.estimator)
    assert scenario.estimator.jerk_psd > 100.0  # NGSIM: m^2/s^5
    assert paper["car_363"] == 1 and imported["car_363"] == 0
    assert sum(paper.values()) >= 8
    assert sum(imported.values()) <= 1
