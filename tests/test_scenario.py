import copy
import dataclasses
import os

import numpy as np
import pytest

from pfs_drake.scenario import ScenarioError, effective_random_seed, load_scenario

CASE_STUDY = os.path.join(
    os.path.dirname(__file__), "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml"
)


# Lines of the case-study file that the bad-input tests replace.
WAYPOINTS = (
    "  waypoints: [[0.5, 0.5], [2.9, 2.3], [5.3, 5.3], [8.91, 7.11], [12.51, 7.71]]"
)
OBSTACLE_FOOTPRINT = (
    "    footprint: [[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], [-0.14, 0.14]]"
)


def _write(tmp_path, text):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return str(p)


def _case_study_with(replace: str, by: str) -> str:
    text = open(CASE_STUDY).read()
    assert replace in text, replace
    return text.replace(replace, by, 1)


def _case_study_with_text(text: str, replace: str, by: str) -> str:
    assert replace in text, replace
    return text.replace(replace, by, 1)


def test_case_study_loads():
    dut = load_scenario(CASE_STUDY)
    assert dut.robot.mass == 60.0 and dut.robot.U1 == 140.0 and dut.robot.U2 == 60.0
    assert dut.plan.nominal_final_time == 12.1753
    np.testing.assert_allclose(dut.obstacles[0].position, [4.0, 7.0])
    np.testing.assert_allclose(dut.obstacles[0].acceleration, [0.094, -0.041])


@pytest.mark.parametrize(
    "replace, by, message",
    [
        ("  mass: 60.0", "  mass: -60.0", "robot.mass"),
        ("  mass: 60.0", "  mass: heavy", "wrong type for 'robot.mass'"),
        (
            "  friction: 0.12",
            "  friction: 0.12\n  colour: red",
            r"unknown key\(s\) robot.colour",
        ),
        (
            "    - {position: [0.20, 0.12]}",
            "    - {position: [0.20, 0.12], size: 1}",
            r"unknown key\(s\) robot.wheels\[0\].size",
        ),
        (
            "    - {position: [0.20, 0.12]}",
            "    - {position: [0.20, oops]}",
            r"wrong type for 'robot.wheels\[0\].position\[1\]'",
        ),
        (
            WAYPOINTS,
            "  waypoints: [[0.5, 0.5]]",
            "at least 2 waypoints",
        ),
        (
            WAYPOINTS,
            "  waypoints: [[0.5, 0.5], [2.9, 2.3], [2.9, 2.3], [12.51, 7.71]]",
            "repeated",
        ),
        (
            OBSTACLE_FOOTPRINT,
            "    footprint: [[0, 0], [1, 0], [0.5, 0.1], [1, 1], [0, 1]]",
            r"obstacles\[0\].footprint: non-convex",
        ),
        ("  grid_points: 1000", "  grid_points: 3", "plan.grid_points"),
        ("  skid_solver: clarabel", "  skid_solver: mosek", "plan.skid_solver"),
        (
            "  integration_scheme: runge_kutta3",
            "  integration_scheme: rk99",
            "simulator.integration_scheme",
        ),
        (
            WAYPOINTS,
            "  waypoints: [[0.5, 0.5], [2.9], [5.3, 5.3]]",
            r"path.waypoints\[1\]: needs exactly 2 coordinates, has 1",
        ),
        ("  alarm_mode: paper", "  alarm_mode: eager", "controller.alarm_mode"),
        ("  lambda_alarm: 4.0", "  lambda_alarm: -1.0", "controller.lambda_alarm"),
        ("  sigma_xy: 0.02", "  sigma_xy: -0.02", "sensor.sigma_xy"),
        ("  saturation: near_edge", "  saturation: grip", "controller.saturation"),
        (
            "  allocation_formulation: socp",
            "  allocation_formulation: qp",
            "controller.allocation_formulation",
        ),
        (
            "  allocation_formulation: socp",
            "  allocation_formulation: socp\n  allocation_solver: ipopt",
            "controller.allocation_solver",
        ),
        (
            "  allocation_formulation: socp",
            "  allocation_formulation: none\n  allocation_solver: snopt",
            "controller.allocation_solver",
        ),
        (
            "  allocation_period: 0.01",
            "  allocation_period: -0.01",
            "controller.allocation_period",
        ),
        (
            "  allocation_period: 0.01",
            "  allocation_period: 0.005",
            "controller.allocation_period",
        ),
        (
            "  allocation_period: 0.01",
            "  allocation_period: 0.025",
            "controller.allocation_period",
        ),
        (
            "  allocation_period: 0.01",
            "  allocation_period: fast",
            "wrong type for 'controller.allocation_period'",
        ),
        # Every step ends after max_step at the latest: 3e10 steps.
        (
            "  max_step_size: 0.1",
            "  max_step_size: 1.0e-9",
            "integrator steps.*simulator.max_step_size",
        ),
        # Drake lists CENIC, which needs a MultibodyPlant named "plant".
        (
            "  arrival_tolerance_v: 0.02",
            "  arrival_tolerance_v: 0.02\n  publish_every_time_step: true",
            "simulator.publish_every_time_step: true would add a row to every log",
        ),
        (
            "  integration_scheme: runge_kutta3",
            "  integration_scheme: cenic",
            "simulator.integration_scheme 'cenic' cannot integrate this diagram",
        ),
    ],
)
def test_bad_scenarios_name_the_field(tmp_path, replace, by, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_write(tmp_path, _case_study_with(replace, by)))


@pytest.mark.parametrize(
    "lines, period, formulation, solver",
    [
        ("  allocation_formulation: socp", None, "socp", None),
        (
            "  allocation_period: 0.03\n  allocation_formulation: nlp\n"
            "  allocation_solver: ipopt",
            0.03,
            "nlp",
            "ipopt",
        ),
        ("  allocation_formulation: none", None, "none", None),
    ],
)
def test_allocation_options_load(tmp_path, lines, period, formulation, solver):
    from pfs_drake.scenario import allocation_period

    text = _case_study_with("  saturation: near_edge", "  saturation: friction")
    text = _case_study_with_text(
        text, "  allocation_formulation: socp\n  allocation_period: 0.01", lines
    )
    dut = load_scenario(_write(tmp_path, text)).controller
    assert (
        dut.saturation,
        dut.allocation_period,
        dut.allocation_formulation,
        dut.allocation_solver,
    ) == ("friction", period, formulation, solver)
    assert allocation_period(dut) == (period or dut.period)


def test_missing_and_malformed(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(str(tmp_path / "nope.yaml"))
    with pytest.raises(ScenarioError, match="malformed YAML"):
        load_scenario(_write(tmp_path, "path: [unclosed\n"))
    with pytest.raises(ScenarioError, match="mapping"):
        load_scenario(_write(tmp_path, "- 1\n- 2\n"))


def test_every_field_has_a_declared_envelope():
    from pfs_drake.config import ENVELOPE, Scenario
    from pfs_drake.envelope import field_patterns

    patterns = field_patterns(Scenario)
    missing = [p for p in patterns if p not in ENVELOPE]
    assert not missing, (
        f"declare these fields with pfs_drake.declarations.setting: {missing}"
    )
    stale = [p for p in ENVELOPE if p not in patterns]
    assert not stale, f"ENVELOPE entries for fields that do not exist: {stale}"


def test_defaults_and_case_study_are_inside_the_envelope():
    from pfs_drake.envelope import check_values
    from pfs_drake.scenario import Scenario

    case = load_scenario(CASE_STUDY)
    check_values(case)
    # The defaults, given the required fields (waypoints, footprint, wheels).
    defaults = Scenario()
    defaults.path.waypoints = case.path.waypoints
    defaults.robot.footprint = case.robot.footprint
    defaults.robot.wheels = case.robot.wheels
    check_values(defaults)


@pytest.mark.parametrize(
    "replace, by, message",
    [
        ("  mass: 60.0", "  mass: 1e308", r"robot.mass: 1e\+308 kg is outside \(0, "),
        ("  mass: 60.0", '  mass: "60"', "got the quoted string '60'"),
        ("  mass: 60.0", "  mass: 60.0\n  mass: 61.0", "duplicate key 'mass'"),
        ("[2.9, 2.3]", "[2.9, 2.3, 1.0]", r"path.waypoints\[1\]: needs exactly 2"),
        ("  seed: 0", "  seed: 4294967296", "sensor.seed: 4294967296 is outside"),
    ],
)
def test_envelope_messages(tmp_path, replace, by, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_write(tmp_path, _case_study_with(replace, by)))


def test_yaml_12_numbers_and_integral_floats_load(tmp_path):
    # 1e3 is a float in YAML 1.2 (and in Drake's loader), a string in PyYAML's
    # YAML 1.1; 1e3 for an integer field is the integer 1000.
    text = _case_study_with("  grid_points: 1000", "  grid_points: 1e3")
    text = _case_study_with_text(text, "  accuracy: 1.0e-6", "  accuracy: 1e-6")
    dut = load_scenario(_write(tmp_path, text))
    assert dut.plan.grid_points == 1000 and isinstance(dut.plan.grid_points, int)
    assert dut.simulator.accuracy == 1e-6


def test_random_seed_and_its_old_name(tmp_path):
    # random_seed is the diagram's seed; sensor.seed (its old name) is used
    # when it is absent, and the two must not disagree.
    seeded = _case_study_with("  seed: 0", "  seed: 3")
    assert effective_random_seed(load_scenario(_write(tmp_path, seeded))) == 3
    both = seeded + "\nrandom_seed: 3\n"
    assert effective_random_seed(load_scenario(_write(tmp_path, both))) == 3
    with pytest.raises(ScenarioError, match="random_seed = 4 and sensor.seed = 3"):
        load_scenario(_write(tmp_path, seeded + "\nrandom_seed: 4\n"))


def test_a_slow_run_within_the_budget_is_announced():
    from pfs_drake.scenario import budget_note

    case = load_scenario(CASE_STUDY)
    assert budget_note(case) is None
    many = dataclasses.replace(case, obstacles=case.obstacles * 50)
    assert "50 obstacles x 3000 control ticks" in budget_note(many)


def test_equal_path_configs_share_one_path_and_any_change_builds_another():
    # build_path caches by the exact inputs (a Path is immutable): equal
    # configurations give the same object, a waypoint moved by 1e-12 m or
    # another terrain a new one, and the cache stays bounded.
    from pfs_drake.build import _PATH_CACHE, _PATH_CACHE_SIZE, build_path

    config = load_scenario(CASE_STUDY).path
    first = build_path(config)
    assert build_path(copy.deepcopy(config)) is first
    moved = copy.deepcopy(config)
    moved.waypoints[1][0] += 1e-12
    other = build_path(moved)
    assert other is not first and other.length != first.length
    sloped = copy.deepcopy(config)
    sloped.terrain.type, sloped.terrain.slope_x = "plane", 0.01
    assert build_path(sloped) is not first
    for k in range(_PATH_CACHE_SIZE + 3):
        c = copy.deepcopy(config)
        c.waypoints[-1][1] += 1e-3 * (k + 1)
        build_path(c)
    assert len(_PATH_CACHE) == _PATH_CACHE_SIZE


def test_path_cache_is_safe_across_threads():
    # Several threads building and evicting (more configs than the cache
    # holds) at once: no error, and every path equals a fresh build.
    from concurrent.futures import ThreadPoolExecutor

    from pfs_drake.build import _PATH_CACHE_SIZE, PathConfig, build_path
    from pfs_drake.model.path import Path

    configs = [
        PathConfig(waypoints=[[0.0, 0.0], [1.0 + 0.1 * (k % 24), 0.5]])
        for k in range(4 * _PATH_CACHE_SIZE)
    ]
    with ThreadPoolExecutor(max_workers=8) as pool:
        paths = list(pool.map(build_path, configs))
    for config, path in zip(configs, paths):
        assert path.length == Path(np.asarray(config.waypoints)).length


def test_every_setting_is_declared_once_with_a_doc():
    """Each field of a scenario and of a campaign spec (with its faults) is
    one `setting` declaration (pfs_drake.declarations): it carries its
    envelope (or is a section) and a one-line doc. (The defaults inside the
    envelope: test_defaults_and_case_study_are_inside_the_envelope.)"""
    import dataclasses

    from pfs_drake.campaign.spec import CampaignSpec
    from pfs_drake.declarations import declaration, walk
    from pfs_drake.scenario import Scenario

    for schema in (Scenario, CampaignSpec):
        undocumented = [
            pattern
            for pattern, decl, _ in walk(schema)
            if not pattern.endswith("[]") and (decl is None or not decl.doc.strip())
        ]
        assert not undocumented, (schema.__name__, undocumented)

    def sections(schema):
        for f in dataclasses.fields(schema):
            assert declaration(f) is not None, f"{schema.__name__}.{f.name}"
            if dataclasses.is_dataclass(f.type) and not isinstance(f.type, str):
                yield from sections(f.type)
        yield schema

    list(sections(Scenario))
    list(sections(CampaignSpec))


def test_reference_pages_are_current():
    """docs/scenario.md and docs/campaign_spec.md are generated from the
    declarations; a change of a declaration without regenerating them fails
    here (and so CI)."""
    from pfs_drake.app.reference_docs import main

    docs = os.path.join(os.path.dirname(CASE_STUDY), "..", "..", "docs")
    assert main(["--check", docs]) == 0


def test_declared_choices_are_the_implemented_ones():
    """The choice tuples are declared once (pfs_drake.declarations); the
    modules that implement the options accept exactly those."""
    from pfs_drake import declarations as d
    from pfs_drake.control import allocation, saturation
    from pfs_drake.offline import skid
    from pfs_drake.prediction.alarm_common import AlarmMode

    assert skid.SKID_SOLVERS == d.SKID_SOLVERS
    assert saturation.SATURATION_MODES == d.SATURATION_MODES
    assert allocation.FORMULATIONS == d.FORMULATIONS
    assert allocation.ALLOCATION_TIMINGS == d.ALLOCATION_TIMINGS
    assert tuple(m.value for m in AlarmMode) == d.ALARM_MODES


@pytest.mark.parametrize("name", ["lambda_alarm", "mu_alarm", "k_G"])
def test_a_zero_that_the_systems_refuse_is_refused_by_the_declaration(name):
    """The declaration and the system agree: 0 s horizons and a 0 N gain
    (which AlarmParams and PfsGains refuse) are outside the envelope, with
    the envelope's message naming the field."""
    from pfs_drake.envelope import check_values

    scenario = load_scenario(CASE_STUDY)
    scenario.controller = dataclasses.replace(scenario.controller, **{name: 0.0})
    with pytest.raises(ValueError, match=rf"^controller\.{name}: 0 .*is outside \(0, "):
        check_values(scenario)


# The case study's whole `robot:` section (up to the `plan:` section).
_CASE_TEXT = open(CASE_STUDY).read()
_ROBOT_SECTION = _CASE_TEXT[
    _CASE_TEXT.index("\nrobot:\n") : _CASE_TEXT.index("\nplan:\n")
]


@pytest.mark.parametrize(
    "old, new, message",
    [
        # A typo gets the closest valid key.
        (
            "  nominal_final_time: 12.1753",
            "  nominal_final_tme: 12.1753",
            r"unknown key\(s\) plan\.nominal_final_tme \(did you mean "
            r"'nominal_final_time'\?\)$",
        ),
        # Another word gets no guess.
        ("  friction: 0.12", "  friction: 0.12\n  colour: red", r"robot\.colour$"),
        # A missing section is named as such, with what it needs.
        (
            _ROBOT_SECTION,
            "\n",
            r"section 'robot' is missing: it needs robot\.footprint, "
            r"robot\.wheels \(see docs/scenario\.md\)$",
        ),
        (
            "  footprint: [[-0.26, -0.15], [0.26, -0.15], [0.26, 0.15], "
            "[-0.26, 0.15]]\n",
            "",
            r"robot\.footprint: required, not given$",
        ),
        # Inside a list of sections too.
        (
            "    footprint: [[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], "
            "[-0.14, 0.14]]\n",
            "",
            r"obstacles\[0\]\.footprint: required, not given$",
        ),
    ],
)
def test_missing_and_misspelt_keys_are_named(tmp_path, old, new, message):
    text = open(CASE_STUDY).read()
    assert old in text
    text = text.replace(old, new, 1)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_write(tmp_path, text))


def test_a_spin_in_degrees_is_refused(tmp_path):
    """yaw_rate is in rad/s: 10 (meant as deg/s) is more than a turn per
    second, refused with its unit and range."""
    text = open(CASE_STUDY).read().replace("    yaw_rate: 0.0", "    yaw_rate: 10.0", 1)
    with pytest.raises(
        ScenarioError,
        match=r"obstacles\[0\]\.yaw_rate: 10 rad/s is outside \[-6\.28319, 6\.28319\]$",
    ):
        load_scenario(_write(tmp_path, text))


def test_the_simulator_section_is_drakes_simulator_config():
    """`simulator:` holds every field of Drake's SimulatorConfig under
    Drake's name and type (start_time excepted: runs start at t = 0), the
    defaults it does not restate are Drake's, and `drake_config()` copies
    each field (Drake's own typed YAML dump of it matches the section)."""
    from pydrake.common.yaml import yaml_dump_typed
    from pydrake.systems.analysis import SimulatorConfig as Drake

    from pfs_drake.config import SimulatorConfig

    ours = {f.name: f for f in dataclasses.fields(SimulatorConfig)}
    drake_default = Drake()
    for field in Drake.__fields__:
        if field.name == "start_time":
            assert field.name not in ours
            continue
        assert field.name in ours, field.name
        assert ours[field.name].type is field.type, field.name
        if field.name != "accuracy":  # the one default restated (tighter)
            assert getattr(SimulatorConfig(), field.name) == getattr(
                drake_default, field.name
            ), field.name
    section = SimulatorConfig(
        integration_scheme="runge_kutta2",
        max_step_size=0.005,
        accuracy=1e-3,
        use_error_control=False,
        target_realtime_rate=0.5,
        publish_every_time_step=True,
    )
    config = section.drake_config()
    for field in Drake.__fields__:
        if field.name != "start_time":
            assert getattr(config, field.name) == getattr(section, field.name)
    assert "integration_scheme: runge_kutta2" in yaml_dump_typed(config)
    assert section.drake_config(realtime_rate=2.0).target_realtime_rate == 2.0


def test_the_old_simulator_keys_load_with_a_notice(tmp_path, capsys):
    """`simulator.integrator` and `simulator.max_step` (the names before the
    section took Drake's) load as the new keys, with one notice line each;
    both spellings of one setting are refused."""
    text = open(CASE_STUDY).read()
    old = text.replace(
        "  integration_scheme: runge_kutta3", "  integrator: runge_kutta2"
    )
    old = old.replace("  max_step_size: 0.1", "  max_step: 0.01")
    scenario = load_scenario(_write(tmp_path, old))
    assert scenario.simulator.integration_scheme == "runge_kutta2"
    assert scenario.simulator.max_step_size == 0.01
    notices = capsys.readouterr().err.strip().splitlines()
    assert len(notices) == 2
    assert notices[0].startswith("notice: ") and notices[0].endswith(
        "simulator.integrator is now simulator.integration_scheme (Drake's "
        "SimulatorConfig name); read as such"
    )
    assert "simulator.max_step is now simulator.max_step_size" in notices[1]
    both = text.replace("  max_step_size: 0.1", "  max_step_size: 0.1\n  max_step: 0.1")
    with pytest.raises(
        ScenarioError,
        match=r"simulator\.max_step and simulator\.max_step_size are one setting",
    ):
        load_scenario(_write(tmp_path, both))


GUIDE = os.path.join(os.path.dirname(__file__), "..", "docs", "scenario_guide.md")
MINIMAL = os.path.join(os.path.dirname(CASE_STUDY), "minimal.yaml")


def _yaml_blocks(text: str) -> list[str]:
    blocks, inside = [], None
    for line in text.splitlines(keepends=True):
        if inside is None and line.startswith("```yaml"):
            inside = []
        elif inside is not None and line.startswith("```"):
            blocks.append("".join(inside))
            inside = None
        elif inside is not None:
            inside.append(line)
    return blocks


def test_the_scenario_guide_matches_the_declarations(tmp_path):
    """docs/scenario_guide.md shows diagrams/scenarios/minimal.yaml as it is
    (and it loads), names exactly the declared required fields, and its
    obstacle example is a valid obstacle; its unit-slip examples are refused
    as it says."""
    import yaml

    from pfs_drake.config import Scenario
    from pfs_drake.declarations import walk

    text = open(GUIDE).read()
    minimal, obstacle = _yaml_blocks(text)
    assert minimal == open(MINIMAL).read()
    load_scenario(MINIMAL)
    required = [p for p, d, _ in walk(Scenario) if d is not None and d.required]
    section = text.split("## What must be given")[1].split("##")[0]
    named = [line.split("`")[1] for line in section.splitlines() if line[:3] == "* `"]
    assert named[: len(required)] == required
    doc = yaml.safe_load(open(MINIMAL).read())
    doc["obstacles"] = yaml.safe_load(obstacle)["obstacles"]
    doc["simulator"] = {"time_limit": 20.0}
    load_scenario(_write(tmp_path, yaml.safe_dump(doc)))
    doc["obstacles"][0]["yaw"] = 45.0
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.yaw: 45 rad"):
        load_scenario(_write(tmp_path, yaml.safe_dump(doc)))
