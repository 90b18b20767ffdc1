"""Generate the bad-scenario corpus in this folder from the case study.

    python tests/corpus/make_corpus.py          # (re)write the files
    python tests/corpus/make_corpus.py --check  # exit 1 if any file is stale

Each case is one malformed or nonsensical scenario derived from
`diagrams/scenarios/kyriakopoulos1993.yaml`, one per class of issue 14
(type errors below the top level, values accepted then crashing deep inside,
hangs and memory exhaustion, nonsense accepted, messages that blamed the wrong
field, YAML-level attacks) and per field kind (number, integer, flag, choice,
text, list length, list element, section, optional number). `CASES` lists,
for each, the class, the text the one-line error must contain (the field's
dotted name, where there is a field) and the exit code; `tests/test_corpus.py`
runs every file through `pfs-drake simulate` and checks them. The generated
files are committed, and the test fails if they differ from this script's
output.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass

HERE = os.path.dirname(os.path.abspath(__file__))
CASE_STUDY = os.path.join(
    HERE, "..", "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml"
)

WAYPOINTS = (
    "  waypoints: [[0.5, 0.5], [2.9, 2.3], [5.3, 5.3], [8.91, 7.11], [12.51, 7.71]]"
)
OBSTACLE_FOOTPRINT = (
    "    footprint: [[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], [-0.14, 0.14]]"
)
WHEELS = """  wheels:
    - {position: [0.20, 0.12]}
    - {position: [0.20, -0.12]}
    - {position: [-0.20, 0.12]}
    - {position: [-0.20, -0.12]}
"""


def sub(old: str, new: str) -> Callable[[str], str]:
    """An edit replacing the single occurrence of `old` by `new`."""

    def edit(text: str) -> str:
        if text.count(old) != 1:
            raise ValueError(f"{old!r} occurs {text.count(old)} times")
        return text.replace(old, new)

    return edit


def section(key: str, body: str) -> Callable[[str], str]:
    """An edit replacing the top-level section `key:` (up to the next
    top-level key or comment) by `body`."""

    def edit(text: str) -> str:
        lines = text.splitlines(keepends=True)
        start = next(i for i, ln in enumerate(lines) if ln.startswith(f"{key}:"))
        end = next(
            (
                i
                for i in range(start + 1, len(lines))
                if lines[i][:1] not in (" ", "\n", "")
            ),
            len(lines),
        )
        return "".join(lines[:start]) + body + "".join(lines[end:])

    return edit


def append(extra: str) -> Callable[[str], str]:
    return lambda text: text + extra


def chain(*edits) -> Callable[[str], str]:
    def edit(text: str) -> str:
        for e in edits:
            text = e(text)
        return text

    return edit


def obstacles(n: int) -> str:
    """`n` obstacles far from the path (a grid of small squares at y >= 20 m)."""
    body = "obstacles:\n"
    for j in range(n):
        body += (
            f"  - name: o{j}\n"
            "    footprint: [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]]\n"
            f"    position: [{j % 10:.1f}, {20.0 + j // 10:.1f}]\n"
        )
    return body


def alias_bomb() -> str:
    """Nine levels of ten aliases each: 10^9 waypoint coordinates once expanded."""
    lines = ["bomb:", "  - &a0 [0.5, 0.5]"]
    for level in range(1, 10):
        refs = ", ".join([f"*a{level - 1}"] * 10)
        lines.append(f"  - &a{level} [{refs}]")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Case:
    name: str
    klass: str  # the class of issue 14 it belongs to
    expect: str  # text the one-line error message must contain
    edit: Callable[[str], str] | None = None
    raw: Callable[[], bytes] | None = None  # the whole file, bytes
    exit_code: int = 2


TYPE = "type error below the top level"
CRASH = "value accepted, then a crash deep inside"
HANG = "hang or memory exhaustion"
NONSENSE = "nonsense accepted"
BLAME = "message not naming the field, or the wrong one"
YAML = "file and YAML level"

CASES = [
    # -- type errors below the top level ------------------------------------
    Case(
        "robot_scalar", TYPE, "wrong type for 'robot'", section("robot", "robot: 5\n")
    ),
    Case("robot_null", TYPE, "wrong type for 'robot'", section("robot", "robot:\n")),
    Case(
        "obstacles_mapping",
        TYPE,
        "wrong type for 'obstacles'",
        section("obstacles", "obstacles: {name: x}\n"),
    ),
    Case(
        "terrain_list",
        TYPE,
        "wrong type for 'path.terrain'",
        sub("  terrain:\n    type: flat\n", "  terrain: [flat]\n"),
    ),
    Case(
        "wheels_mapping",
        TYPE,
        "wrong type for 'robot.wheels'",
        sub(WHEELS, "  wheels: {position: [0.2, 0.12]}\n"),
    ),
    Case(
        "wheels_list_of_lists",
        TYPE,
        "wrong type for 'robot.wheels[0]'",
        sub(WHEELS, "  wheels: [[0.2, 0.12], [0.2, -0.12]]\n"),
    ),
    Case("top_key_number", TYPE, "key 1", append("1: one\n")),
    Case(
        "nested_brackets",
        TYPE,
        "nesting deeper than",
        sub(
            "description: >-", "tags: " + "[" * 2000 + "]" * 2000 + "\ndescription: >-"
        ),
    ),
    Case(
        "mass_string",
        TYPE,
        "wrong type for 'robot.mass'",
        sub("  mass: 60.0", "  mass: heavy"),
    ),
    Case(
        "waypoint_element_string",
        TYPE,
        "wrong type for 'path.waypoints[1][1]'",
        sub("[2.9, 2.3]", "[2.9, north]"),
    ),
    Case(
        "wheel_position_string",
        TYPE,
        "wrong type for 'robot.wheels[2].position[0]'",
        sub("    - {position: [-0.20, 0.12]}", "    - {position: [left, 0.12]}"),
    ),
    Case(
        "obstacle_position_null",
        TYPE,
        "wrong type for 'obstacles[0].position'",
        sub("    position: [4.0, 7.0]", "    position:"),
    ),
    Case(
        "dropouts_number",
        TYPE,
        "wrong type for 'sensor.dropouts'",
        sub("  seed: 0", "  seed: 0\n  dropouts: 5"),
    ),
    Case(
        "flag_number",
        TYPE,
        "wrong type for 'plan.skid_sdd_free'",
        sub("  skid_solver: clarabel", "  skid_solver: clarabel\n  skid_sdd_free: 1"),
    ),
    Case(
        "name_number",
        TYPE,
        "wrong type for 'name'",
        sub("name: kyriakopoulos1993", "name: 1993"),
    ),
    Case(
        "grid_points_fraction",
        TYPE,
        "wrong type for 'plan.grid_points'",
        sub("  grid_points: 1000", "  grid_points: 1000.5"),
    ),
    Case(
        "choice_list",
        TYPE,
        "wrong type for 'controller.saturation'",
        sub("  saturation: near_edge", "  saturation: [near_edge]"),
    ),
    Case(
        "optional_string",
        TYPE,
        "wrong type for 'robot.U1'",
        sub("  U1: 140.0", "  U1: lots"),
    ),
    # -- values accepted, then a crash deep inside ---------------------------
    Case(
        "mass_huge",
        CRASH,
        "robot.mass: 1e+308 kg is outside (0, 100000]",
        sub("  mass: 60.0", "  mass: 1e308"),
    ),
    Case("mass_inf", CRASH, "robot.mass: inf kg", sub("  mass: 60.0", "  mass: .inf")),
    Case("mass_nan", CRASH, "robot.mass: nan kg", sub("  mass: 60.0", "  mass: .nan")),
    Case(
        "top_speed_huge",
        CRASH,
        "robot.top_speed",
        sub("  top_speed: 8.0", "  top_speed: 1e308"),
    ),
    Case(
        "sigma_xy_huge",
        CRASH,
        "sensor.sigma_xy",
        sub("  sigma_xy: 0.02", "  sigma_xy: 1e308"),
    ),
    Case(
        "obstacle_acceleration_huge",
        CRASH,
        "obstacles[0].acceleration[0]",
        sub("    acceleration: [0.094, -0.041]", "    acceleration: [1e308, -0.041]"),
    ),
    Case(
        "time_limit_huge",
        CRASH,
        "simulator.time_limit",
        sub("  time_limit: 30.0", "  time_limit: 1e308"),
    ),
    Case(
        "nominal_final_time_huge",
        CRASH,
        "plan.nominal_final_time",
        sub("  nominal_final_time: 12.1753", "  nominal_final_time: 1e308"),
    ),
    Case("seed_negative", CRASH, "sensor.seed", sub("  seed: 0", "  seed: -1")),
    Case("seed_huge", CRASH, "sensor.seed", sub("  seed: 0", f"  seed: {2**70}")),
    Case(
        "inertia_zero",
        CRASH,
        "robot.inertia_zz",
        sub("  inertia_zz: 32.0", "  inertia_zz: 0.0"),
    ),
    Case(
        "wheel_radius_negative",
        CRASH,
        "robot.wheels[1].radius",
        sub(
            "    - {position: [0.20, -0.12]}",
            "    - {position: [0.20, -0.12], radius: -0.05}",
        ),
    ),
    Case(
        "steer_angle_nan",
        CRASH,
        "robot.wheels[0].steer_angle",
        sub(
            "    - {position: [0.20, 0.12]}",
            "    - {position: [0.20, 0.12], steerable: false, steer_angle: .nan}",
        ),
    ),
    Case(
        "footprint_vertex_huge",
        CRASH,
        "robot.footprint[1][0]",
        sub("[0.26, -0.15], [0.26, 0.15]", "[1e308, -0.15], [0.26, 0.15]"),
    ),
    Case(
        "start_heading_huge",
        CRASH,
        "path.start_heading",
        sub("  end_curvature: zero", "  end_curvature: zero\n  start_heading: 1e308"),
    ),
    Case(
        "obstacle_velocity_huge",
        CRASH,
        "obstacles[0].velocity[1]",
        sub("    velocity: [0.04, -0.075]", "    velocity: [0.04, -1e3]"),
    ),
    Case(
        "yaw_rate_huge",
        CRASH,
        "obstacles[0].yaw_rate",
        sub("    yaw_rate: 0.0", "    yaw_rate: 1e308"),
    ),
    Case(
        "friction_huge",
        CRASH,
        "robot.friction",
        sub("  friction: 0.12", "  friction: 1e6"),
    ),
    Case("U1_negative", CRASH, "robot.U1", sub("  U1: 140.0", "  U1: -140.0")),
    Case(
        "mass_tiny",
        BLAME,
        "robot.mass",
        sub("  mass: 60.0", "  mass: 1e-300"),
    ),
    # -- hangs and memory exhaustion ----------------------------------------
    Case(
        "alias_bomb",
        HANG,
        "refused before expanding",
        append(alias_bomb()),
    ),
    Case(
        "period_tiny",
        HANG,
        "controller.period",
        sub("  period: 0.01", "  period: 1e-9"),
    ),
    Case(
        "rate_hz_huge",
        HANG,
        "sensor.rate_hz",
        sub("  rate_hz: 20.0", "  rate_hz: 1e308"),
    ),
    Case(
        "path_12km",
        HANG,
        "path.waypoints",
        sub(
            WAYPOINTS, "  waypoints: [[0.5, 0.5], [4000, 300], [8000, 0], [9000, 7000]]"
        ),
    ),
    Case(
        "waypoint_1e6",
        HANG,
        "path.waypoints[4][0]",
        sub("[12.51, 7.71]", "[1e6, 7.71]"),
    ),
    Case(
        "plane_slope_huge",
        HANG,
        "path.terrain.slope_x",
        sub("    type: flat", "    type: plane\n    slope_x: 1e6"),
    ),
    Case(
        "grid_points_1e7",
        HANG,
        "plan.grid_points: 10000000 is outside [10, 100000]",
        sub("  grid_points: 1000", "  grid_points: 1e7"),
    ),
    Case(
        "budget_ticks",
        HANG,
        "controller.period",
        chain(
            sub("  time_limit: 30.0", "  time_limit: 3000.0"),
            sub("  period: 0.01", "  period: 0.001"),
            sub("  allocation_period: 0.01", "  allocation_period: 0.001"),
        ),
    ),
    Case(
        "budget_obstacle_ticks",
        HANG,
        "use fewer obstacles",
        chain(
            section("obstacles", obstacles(40)),
            sub("  time_limit: 30.0", "  time_limit: 200.0"),
        ),
    ),
    Case(
        "budget_sensor_events",
        HANG,
        "sensor.rate_hz",
        chain(
            sub("  rate_hz: 20.0", "  rate_hz: 1000.0"),
            sub("  time_limit: 30.0", "  time_limit: 300.0"),
        ),
    ),
    Case(
        "budget_grid_obstacles",
        HANG,
        "plan.grid_points",
        chain(
            section("obstacles", obstacles(30)),
            sub("  grid_points: 1000", "  grid_points: 100000"),
        ),
    ),
    Case(
        "too_many_obstacles",
        HANG,
        "obstacles: has 65 obstacles",
        section("obstacles", obstacles(65)),
    ),
    # -- nonsense accepted ----------------------------------------------------
    Case("K_p_huge", NONSENSE, "controller.K_p", sub("  K_p: 80.0", "  K_p: 1e308")),
    Case(
        "lambda_alarm_inf",
        NONSENSE,
        "controller.lambda_alarm",
        sub("  lambda_alarm: 4.0", "  lambda_alarm: .inf"),
    ),
    Case(
        "period_50s",
        NONSENSE,
        "controller.period",
        chain(
            sub("  period: 0.01", "  period: 50.0"),
            sub("  allocation_period: 0.01", "  allocation_period: 50.0"),
        ),
    ),
    Case(
        "nominal_T_beyond_time_limit",
        NONSENSE,
        "plan.nominal_final_time = 1000 s is more than 10 times simulator.time_limit",
        sub("  nominal_final_time: 12.1753", "  nominal_final_time: 1000.0"),
    ),
    Case(
        "arrival_tolerance_s_huge",
        NONSENSE,
        "simulator.arrival_tolerance_s",
        sub("  arrival_tolerance_s: 0.02", "  arrival_tolerance_s: 1e9"),
    ),
    Case(
        "arrival_tolerance_v_huge",
        NONSENSE,
        "simulator.arrival_tolerance_v",
        sub("  arrival_tolerance_v: 0.02", "  arrival_tolerance_v: 1e9"),
    ),
    Case(
        "path_10um",
        NONSENSE,
        "path.waypoints",
        sub(
            WAYPOINTS, "  waypoints: [[0.5, 0.5], [0.500005, 0.500005], [0.50001, 0.5]]"
        ),
    ),
    Case(
        "obstacle_on_start",
        NONSENSE,
        "obstacles[0].position",
        chain(
            sub("    position: [4.0, 7.0]", "    position: [0.6, 0.5]"),
            sub("    velocity: [0.04, -0.075]", "    velocity: [0.0, 0.0]"),
            sub("    acceleration: [0.094, -0.041]", "    acceleration: [0.0, 0.0]"),
        ),
    ),
    Case(
        "underscore_top_key",
        NONSENSE,
        "_defaults",
        append("_defaults: {mass: 70.0}\n"),
    ),
    Case(
        "underscore_nested_key",
        NONSENSE,
        "robot._note",
        sub("  mass: 60.0", "  mass: 60.0\n  _note: heavy"),
    ),
    Case(
        "duplicate_key",
        NONSENSE,
        "duplicate key 'mass'",
        sub("  mass: 60.0", "  mass: 60.0\n  mass: 70.0"),
    ),
    Case(
        "duplicate_section",
        NONSENSE,
        "duplicate key 'sensor'",
        append("sensor:\n  rate_hz: 10.0\n"),
    ),
    Case(
        "quoted_number",
        NONSENSE,
        "wrong type for 'robot.mass': expected a number [kg], got the quoted string",
        sub("  mass: 60.0", '  mass: "60.0"'),
    ),
    Case(
        "waypoints_1um_apart",
        NONSENSE,
        "path.waypoints[2]",
        sub("[2.9, 2.3], [5.3, 5.3]", "[2.9, 2.3], [2.900001, 2.3], [5.3, 5.3]"),
    ),
    Case(
        "drop_probability_2",
        NONSENSE,
        "sensor.drop_probability",
        sub("  seed: 0", "  seed: 0\n  drop_probability: 2.0"),
    ),
    Case(
        "dropout_reversed",
        NONSENSE,
        "sensor.dropouts[0]",
        sub("  seed: 0", "  seed: 0\n  dropouts: [[5.0, 2.0]]"),
    ),
    Case(
        "safety_distance_negative",
        NONSENSE,
        "controller.safety_distance",
        sub("  safety_distance: 0.05", "  safety_distance: -1.0"),
    ),
    Case(
        "description_too_long",
        NONSENSE,
        "description",
        section("description", "description: " + "x" * 10_001 + "\n"),
    ),
    Case(
        "too_many_wheels",
        NONSENSE,
        "robot.wheels: has 40 wheels",
        sub(
            WHEELS,
            "  wheels:\n"
            + "".join(
                f"    - {{position: [0.2, {0.005 * i - 0.1:.3f}]}}\n" for i in range(40)
            ),
        ),
    ),
    Case(
        "inertia_2x2",
        NONSENSE,
        "robot.inertia[0]",
        sub("  inertia_zz: 32.0", "  inertia_zz: 32.0\n  inertia: [[1, 0], [0, 1]]"),
    ),
    Case(
        "grid_terrain_steep",
        NONSENSE,
        "path.terrain.grid_z",
        sub(
            "    type: flat",
            "    type: grid\n    grid_x: [0, 7, 14]\n    grid_y: [0, 9]\n"
            "    grid_z: [[0, 0], [0, 900], [0, 0]]",
        ),
    ),
    # -- messages that named no field or the wrong one ------------------------
    Case(
        "cusp",
        BLAME,
        "path.waypoints[1]",
        sub(
            WAYPOINTS, "  waypoints: [[0.5, 0.5], [4.0, 0.5], [2.0, 0.52], [6.0, 3.0]]"
        ),
    ),
    Case("v_goal_100", BLAME, "plan.v_goal", sub("  v_goal: 0.0", "  v_goal: 100.0")),
    Case(
        "v_goal_above_top_speed",
        BLAME,
        "plan.v_goal = 20 m/s is above robot.top_speed",
        sub("  v_goal: 0.0", "  v_goal: 20.0"),
    ),
    Case(
        "waypoint_pair_short",
        BLAME,
        "path.waypoints[1]: needs exactly 2 coordinates, has 1",
        sub("[2.9, 2.3]", "[2.9]"),
    ),
    Case(
        "footprint_two_vertices",
        BLAME,
        "robot.footprint: needs at least 3 vertices",
        sub(
            "  footprint: [[-0.26, -0.15], [0.26, -0.15], [0.26, 0.15], [-0.26, 0.15]]",
            "  footprint: [[-0.26, -0.15], [0.26, -0.15]]",
        ),
    ),
    Case(
        "obstacle_nonconvex",
        BLAME,
        "obstacles[0].footprint: non-convex",
        sub(
            OBSTACLE_FOOTPRINT,
            "    footprint: [[0, 0], [1, 0], [0.5, 0.1], [1, 1], [0, 1]]",
        ),
    ),
    Case(
        "allocation_period_not_multiple",
        BLAME,
        "controller.allocation_period",
        sub("  allocation_period: 0.01", "  allocation_period: 0.025"),
    ),
    Case(
        "alarm_mode_unknown",
        BLAME,
        "controller.alarm_mode",
        sub("  alarm_mode: paper", "  alarm_mode: eager"),
    ),
    Case(
        "integrator_unknown",
        BLAME,
        "simulator.integration_scheme",
        sub("  integration_scheme: runge_kutta3", "  integration_scheme: rk99"),
    ),
    Case("c_bound", BLAME, "controller.c = 50", sub("  c: 0.5", "  c: 50.0")),
    Case(
        "nominal_T_below_optimal",
        BLAME,
        "5.000 s",
        sub("  nominal_final_time: 12.1753", "  nominal_final_time: 5.0"),
    ),
    # -- file and YAML level --------------------------------------------------
    Case(
        "unknown_key",
        YAML,
        "unknown key(s) robot.colour",
        sub("  mass: 60.0", "  mass: 60.0\n  colour: red"),
    ),
    Case("unknown_section", YAML, "unknown key(s) obstacle", append("obstacle: {}\n")),
    Case(
        "non_utf8",
        YAML,
        "not UTF-8 text: byte 0xe9 at line",
        raw=lambda: (
            open(CASE_STUDY, "rb")
            .read()
            .replace(b"name: kyriakopoulos1993", b"name: caf\xe9")
        ),
    ),
    Case("syntax_error", YAML, "malformed YAML", sub("[2.9, 2.3]", "[2.9, 2.3")),
    Case("tab_indent", YAML, "malformed YAML", sub("  mass: 60.0", "\tmass: 60.0")),
    Case(
        "top_level_list", YAML, "top level must be a mapping", raw=lambda: b"- 1\n- 2\n"
    ),
    Case("empty_file", YAML, "top level must be a mapping", raw=lambda: b""),
    Case("two_documents", YAML, "malformed YAML", append("---\nname: second\n")),
    Case(
        "python_tag",
        YAML,
        "malformed YAML",
        sub("  mass: 60.0", "  mass: !!python/object/apply:os.system [echo]"),
    ),
    Case(
        "undefined_alias",
        YAML,
        "malformed YAML",
        sub("  mass: 60.0", "  mass: *nowhere"),
    ),
]


def file_name(index: int, case: Case) -> str:
    return f"{index:02d}_{case.name}.yaml"


def generate() -> dict[str, bytes]:
    """{file name: content} of every case, plus manifest.json."""
    base = open(CASE_STUDY, encoding="utf-8").read()
    out = {}
    manifest = []
    for i, case in enumerate(CASES, start=1):
        data = case.raw() if case.raw else case.edit(base).encode("utf-8")
        name = file_name(i, case)
        out[name] = data
        manifest.append(
            {
                "file": name,
                "class": case.klass,
                "expect": case.expect,
                "exit_code": case.exit_code,
            }
        )
    out["manifest.json"] = (json.dumps(manifest, indent=1) + "\n").encode()
    return out


def main(argv: list[str]) -> int:
    files = generate()
    if "--check" in argv:
        stale = [
            n
            for n, data in files.items()
            if not os.path.exists(os.path.join(HERE, n))
            or open(os.path.join(HERE, n), "rb").read() != data
        ]
        if stale:
            print(f"stale corpus files: {', '.join(stale)}", file=sys.stderr)
            return 1
        return 0
    for old in os.listdir(HERE):
        if old.endswith(".yaml") or old == "manifest.json":
            os.remove(os.path.join(HERE, old))
    for name, data in files.items():
        with open(os.path.join(HERE, name), "wb") as f:
            f.write(data)
    print(f"wrote {len(CASES)} cases and manifest.json to {HERE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
