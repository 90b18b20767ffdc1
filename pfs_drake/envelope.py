"""The declared envelope of every scenario field, and the checks that use it.

`ENVELOPE` maps each field's dotted pattern (list elements as `[]`:
`obstacles[].position[]`) to what the field may hold: a `Range` (a finite
number with its unit and a physically meaningful interval), a `Size` (a
list's length), a `Choice`, a `Text` or a `Flag`. A test walks the schema and
fails for any field without an entry, so a new field cannot skip it.

Two checks use it, both before any work:

* `check_document(schema, raw)` walks the plain data read from the file
  (`scenario_yaml.read_document`) against the dataclass schema: unknown keys,
  keys that are not strings or start with `_`, wrong types (a mapping where a
  number is due, a quoted number, null for a required section), each named by
  its full dotted path with list indices (`robot.wheels[2].position[0]`). It
  returns the data normalised for the typed loader (ints where ints are due).
* `check_values(scenario)` checks every value of a loaded `Scenario`
  (including defaults) against its `Range`/`Size`/`Choice`/`Text`, e.g.
  "robot.mass: 1e+308 kg is outside (0, 100000]".

The bounds are generous physical limits (a mobile robot: up to 100 t, 50 m/s,
a 1 km path), not tuning: they exist so that a value is either meaningful or
refused with its range, instead of overflowing deep inside a solver.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass

from pfs_drake.control.allocation import ALLOCATION_TIMINGS, FORMULATIONS
from pfs_drake.control.saturation import SATURATION_MODES
from pfs_drake.offline.skid import SKID_SOLVERS
from pfs_drake.prediction.alarm_function import AlarmMode
from pfs_drake.scenario_yaml import QuotedStr


class FieldError(ValueError):
    """A field of the scenario is wrong; `path` is its dotted name."""

    def __init__(self, path: str, message: str):
        super().__init__(message)
        self.path = path


def _num(x: float) -> str:
    """A bound or value for messages: integers in full, others with %g."""
    x = float(x)
    if math.isfinite(x) and x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return f"{x:g}"


@dataclass(frozen=True)
class Range:
    """A finite number in [lo, hi] (open ends as flagged), in `unit`."""

    unit: str
    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False

    @property
    def interval(self) -> str:
        return (
            ("(" if self.lo_open else "[")
            + f"{_num(self.lo)}, {_num(self.hi)}"
            + (")" if self.hi_open else "]")
        )

    def _unit(self) -> str:
        return f" {self.unit}" if self.unit else ""

    def check(self, path: str, value) -> None:
        x = float(value)
        inside = math.isfinite(x) and (
            (x > self.lo if self.lo_open else x >= self.lo)
            and (x < self.hi if self.hi_open else x <= self.hi)
        )
        if not inside:
            raise FieldError(
                path, f"{path}: {_num(x)}{self._unit()} is outside {self.interval}"
            )


@dataclass(frozen=True)
class Size:
    """A list of `lo` to `hi` elements (`what` words one element)."""

    lo: int
    hi: int
    what: str = "elements"

    def check(self, path: str, value) -> None:
        n = len(value)
        if self.lo == self.hi and n != self.lo:
            need = f"needs exactly {self.lo} {self.what}, has {n}"
        elif n < self.lo:
            need = f"needs at least {self.lo} {self.what}, has {n}"
        elif n > self.hi:
            need = f"has {n} {self.what}, more than {self.hi}"
        else:
            return
        raise FieldError(path, f"{path}: {need}")


@dataclass(frozen=True)
class Choice:
    """One of the listed strings."""

    values: tuple[str, ...]

    def check(self, path: str, value) -> None:
        if value not in self.values:
            allowed = ", ".join(repr(v) for v in self.values)
            raise FieldError(path, f"{path}: {value!r} is not one of {allowed}")


@dataclass(frozen=True)
class Text:
    """Free text of at most `max_length` characters."""

    max_length: int

    def check(self, path: str, value) -> None:
        if len(value) > self.max_length:
            raise FieldError(
                path,
                f"{path}: {len(value)} characters, more than {self.max_length}",
            )


@dataclass(frozen=True)
class Flag:
    """true or false."""

    def check(self, path: str, value) -> None:
        pass


# Angles are bounded at 10 rad (more than a turn either way): any larger value
# is a unit mistake (degrees), not an orientation.
ANGLE = Range("rad", -10.0, 10.0)
POINT = Size(2, 2, "coordinates")
VERTICES = Size(3, 64, "vertices")
# Positions in a 10 km square; footprints within 100 m of their reference.
COORD = Range("m", -1e4, 1e4)
LOCAL = Range("m", -100.0, 100.0)
SPEED = Range("m/s", 0.0, 50.0)  # 180 km/h: faster than any mobile robot
TIME = Range("s", 0.0, 3600.0, lo_open=True)

ENVELOPE: dict[str, Range | Size | Choice | Text | Flag] = {
    "name": Text(200),
    "description": Text(10_000),
    # path
    "path.waypoints": Size(2, 1000, "waypoints"),
    "path.waypoints[]": POINT,
    "path.waypoints[][]": COORD,
    "path.start_heading": ANGLE,
    "path.end_heading": ANGLE,
    "path.end_curvature": Choice(("zero", "free")),
    "path.theta_offset": ANGLE,
    "path.terrain.type": Choice(("flat", "plane", "grid")),
    # A plane steeper than 45 degrees is a wall, not a terrain.
    "path.terrain.slope_x": Range("", -1.0, 1.0),
    "path.terrain.slope_y": Range("", -1.0, 1.0),
    "path.terrain.z0": COORD,
    "path.terrain.grid_x": Size(0, 1000, "abscissae"),
    "path.terrain.grid_x[]": COORD,
    "path.terrain.grid_y": Size(0, 1000, "ordinates"),
    "path.terrain.grid_y[]": COORD,
    "path.terrain.grid_z": Size(0, 1000, "rows"),
    "path.terrain.grid_z[]": Size(0, 1000, "heights"),
    "path.terrain.grid_z[][]": Range("m", -1e3, 1e3),
    # robot
    "robot.mass": Range("kg", 0.0, 1e5, lo_open=True),
    "robot.inertia_zz": Range("kg m^2", 0.0, 1e6, lo_open=True),
    "robot.inertia": Size(0, 3, "rows"),
    "robot.inertia[]": Size(3, 3, "entries"),
    "robot.inertia[][]": Range("kg m^2", -1e6, 1e6),
    "robot.footprint": VERTICES,
    "robot.footprint[]": POINT,
    "robot.footprint[][]": LOCAL,
    "robot.wheels": Size(0, 32, "wheels"),
    "robot.wheels[].position": POINT,
    "robot.wheels[].position[]": LOCAL,
    "robot.wheels[].radius": Range("m", 0.0, 10.0, lo_open=True),
    "robot.wheels[].driven": Flag(),
    "robot.wheels[].steerable": Flag(),
    "robot.wheels[].steer_angle": ANGLE,
    "robot.cog_height": Range("m", 0.0, 100.0),
    "robot.friction": Range("", 0.0, 10.0, lo_open=True),
    "robot.wheel_force_max": Range("N", 0.0, 1e6, lo_open=True),
    "robot.wheel_brake_max": Range("N", 0.0, 1e6, lo_open=True),
    "robot.U1": Range("N", 0.0, 1e7, lo_open=True),
    "robot.U2": Range("N", 0.0, 1e7, lo_open=True),
    "robot.c1": Range("", 0.0, 1.0, lo_open=True),
    "robot.top_speed": Range("m/s", 0.0, 50.0, lo_open=True),
    # plan
    "plan.grid_points": Range("", 10, 100_000),
    "plan.v_start": SPEED,
    "plan.v_goal": SPEED,
    "plan.nominal_final_time": TIME,
    "plan.skid_solver": Choice(SKID_SOLVERS),
    "plan.skid_sdd_free": Flag(),
    "plan.v_max_mode": Choice(("controllable", "paper")),
    "plan.band_limits": Choice(("actuator", "friction")),
    # obstacles
    "obstacles": Size(0, 64, "obstacles"),
    "obstacles[].name": Text(200),
    "obstacles[].footprint": VERTICES,
    "obstacles[].footprint[]": POINT,
    "obstacles[].footprint[][]": LOCAL,
    "obstacles[].position": POINT,
    "obstacles[].position[]": COORD,
    "obstacles[].velocity": POINT,
    "obstacles[].velocity[]": Range("m/s", -50.0, 50.0),
    "obstacles[].acceleration": POINT,
    "obstacles[].acceleration[]": Range("m/s^2", -100.0, 100.0),
    "obstacles[].yaw": ANGLE,
    "obstacles[].yaw_rate": Range("rad/s", -100.0, 100.0),
    "obstacles[].acceleration_change_time": Range("s", 0.0, 3600.0),
    "obstacles[].acceleration_after": Size(0, 2, "components (none or [ax, ay])"),
    "obstacles[].acceleration_after[]": Range("m/s^2", -100.0, 100.0),
    # sensor
    "sensor.rate_hz": Range("Hz", 0.0, 1000.0, lo_open=True),
    "sensor.sigma_xy": Range("m", 0.0, 1.0),
    "sensor.sigma_yaw": Range("rad", 0.0, 1.0),
    "sensor.seed": Range("", 0, 2**32 - 1),  # Drake's RandomGenerator seed
    "random_seed": Range("", 0, 2**32 - 1),  # the same, for the whole diagram
    "sensor.dropouts": Size(0, 1000, "intervals"),
    "sensor.dropouts[]": Size(2, 2, "times"),
    "sensor.dropouts[][]": Range("s", 0.0, 3600.0),
    "sensor.drop_probability": Range("", 0.0, 1.0),
    "sensor.outlier_rate_hz": Range("1/s", 0.0, 1000.0),
    # Outliers of 3 to 1000 standard deviations (below 3 they are noise).
    "sensor.outlier_sigmas": Range("", 3.0, 1000.0),
    "sensor.stalls": Size(0, 1000, "intervals"),
    "sensor.stalls[]": Size(2, 2, "times"),
    "sensor.stalls[][]": Range("s", 0.0, 3600.0),
    # controller
    "controller.K_p": Range("N/m", 0.0, 1e5, lo_open=True),
    "controller.K_v": Range("N s/m", 0.0, 1e5, lo_open=True),
    "controller.c": Range("1/s", 0.0, 100.0, lo_open=True),
    "controller.k_G": Range("N", 0.0, 1e5),
    "controller.D": Range("m", 0.0, 100.0, lo_open=True),
    "controller.d_0": Range("m", 0.0, 100.0, lo_open=True),
    "controller.safety_distance": Range("m", 0.0, 100.0),
    "controller.period": Range("s", 1e-4, 1.0),
    "controller.lambda_alarm": Range("s", 0.0, 100.0),
    "controller.mu_alarm": Range("s", 0.0, 100.0),
    "controller.alarm_mode": Choice(tuple(m.value for m in AlarmMode)),
    "controller.alarm_method": Choice(("closed_form", "program")),
    "controller.derivatives": Choice(("exact", "numerical")),
    "controller.saturation": Choice(SATURATION_MODES),
    "controller.saturation_margin": Range("m/s", 0.0, 10.0),
    "controller.resume": Choice(("nominal", "retime")),
    # The cbf_filter baseline's barrier rates (control.baselines).
    "controller.cbf_alpha_1": Range("1/s", 0.0, 1e3, lo_open=True),
    "controller.cbf_alpha_2": Range("1/s", 0.0, 1e3, lo_open=True),
    "controller.allocation_period": Range("s", 1e-4, 10.0),
    "controller.allocation_formulation": Choice(FORMULATIONS + ("none",)),
    "controller.allocation_timing": Choice(ALLOCATION_TIMINGS),
    "controller.allocation_solver": Text(32),  # checked per formulation
    # s-t planner (controller st_planner); the planner checks the
    # combinations (horizon a multiple of dt_plan, odd num_accelerations).
    "st_planner.horizon": Range("s", 0.0, 60.0, lo_open=True),
    "st_planner.dt_plan": Range("s", 0.01, 1.0),
    "st_planner.replan_period": Range("s", 1e-3, 10.0),
    "st_planner.ds": Range("m", 1e-3, 10.0),
    "st_planner.dv": Range("m/s", 1e-3, 10.0),
    "st_planner.dp_substeps": Range("", 1, 100),
    "st_planner.num_accelerations": Range("", 3, 101),
    "st_planner.clearance": Range("m", 0.0, 100.0),
    "st_planner.k_sigma": Range("", 0.0, 100.0),
    "st_planner.inflation_max": Range("m", 0.0, 100.0, lo_open=True),
    "st_planner.w_time": Range("", 0.0, 1e6, lo_open=True),
    "st_planner.w_nominal": Range("1/m", 0.0, 1e6),
    "st_planner.w_acc": Range("s^3/m^2", 0.0, 1e6),
    "st_planner.w_jerk": Range("s^5/m^2", 0.0, 1e6),
    "st_planner.w_keep": Range("1/s", 0.0, 1e6),
    "st_planner.resume_speed_tol": Range("m/s", 0.0, 10.0, lo_open=True),
    "st_planner.qp_jerk_max": Range("m/s^3", 0.0, 1e6, lo_open=True),
    "st_planner.qp_solver": Choice(("clarabel", "osqp")),
    # simulator
    "simulator.integrator": Text(64),  # checked against GetIntegrationSchemes
    "simulator.accuracy": Range("", 0.0, 1.0, lo_open=True, hi_open=True),
    "simulator.max_step": Range("s", 0.0, 1.0, lo_open=True),
    "simulator.time_limit": TIME,
    "simulator.arrival_tolerance_s": Range("m", 0.0, 1.0, lo_open=True),
    "simulator.arrival_tolerance_v": Range("m/s", 0.0, 1.0, lo_open=True),
}


# ---------------------------------------------------------------------------
# The schema walk.


def _optional_inner(schema):
    """(inner type, True) for `T | None`, else (schema, False)."""
    if typing.get_origin(schema) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(schema) if a is not type(None)]
        return inner[0], True
    return schema, False


def field_patterns(schema, prefix: str = "") -> list[str]:
    """Every dotted pattern of `schema` (fields, lists and list elements)."""
    schema, _ = _optional_inner(schema)
    out = []
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        for f in dataclasses.fields(schema):
            name = f"{prefix}.{f.name}" if prefix else f.name
            inner, _ = _optional_inner(hints[f.name])
            if not dataclasses.is_dataclass(inner):
                out.append(name)
            out += field_patterns(hints[f.name], name)
    elif typing.get_origin(schema) is list:
        (item,) = typing.get_args(schema)
        inner, _ = _optional_inner(item)
        if not dataclasses.is_dataclass(inner):
            out.append(f"{prefix}[]")
        out += field_patterns(item, f"{prefix}[]")
    return out


def _describe(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {_num(value)}"
    if isinstance(value, QuotedStr):
        return f"the quoted string {str(value)!r}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def _wrong_type(path: str, expected: str, value) -> FieldError:
    hint = ""
    if isinstance(value, QuotedStr):
        try:
            float(value)
            hint = " (remove the quotes: numbers are not quoted)"
        except ValueError:
            pass
    where = path or "<top level>"
    return FieldError(
        path,
        f"wrong type for '{where}': expected {expected}, got {_describe(value)}{hint}",
    )


def _unit_of(pattern: str) -> str:
    spec = ENVELOPE.get(pattern)
    return f" [{spec.unit}]" if isinstance(spec, Range) and spec.unit else ""


def check_document(schema, data, path: str = "", pattern: str = ""):
    """`data` (from `read_document`) checked against `schema`, normalised.

    Raises `FieldError` naming the full dotted path of the first problem;
    unknown keys of one mapping are reported together.
    """
    schema, optional = _optional_inner(schema)
    if data is None:
        if optional:
            return None
        kind = (
            "a mapping"
            if dataclasses.is_dataclass(schema)
            else "a list"
            if typing.get_origin(schema) is list
            else "a value"
        )
        raise _wrong_type(path, kind, data)
    if dataclasses.is_dataclass(schema):
        if not isinstance(data, dict):
            raise _wrong_type(path, f"a mapping of {path or 'scenario'} keys", data)
        hints = typing.get_type_hints(schema)
        for key in data:
            if not isinstance(key, str):
                raise FieldError(
                    path,
                    f"{path or 'top level'}: key {key!r} ({_describe(key)}) is not "
                    "a name",
                )
        hidden = [k for k in data if k.startswith("_")]
        if hidden:
            names = ", ".join(f"{path}.{k}" if path else k for k in hidden)
            raise FieldError(
                path,
                f"key(s) {names} start with '_': not allowed (they would be "
                "silently ignored)",
            )
        unknown = [k for k in data if k not in hints]
        if unknown:
            names = ", ".join(f"{path}.{k}" if path else k for k in unknown)
            raise FieldError(path, f"unknown key(s) {names}")
        return {
            key: check_document(
                hints[key],
                value,
                f"{path}.{key}" if path else key,
                f"{pattern}.{key}" if pattern else key,
            )
            for key, value in data.items()
        }
    if typing.get_origin(schema) is list:
        if not isinstance(data, list):
            raise _wrong_type(path, "a list", data)
        (item,) = typing.get_args(schema)
        return [
            check_document(item, value, f"{path}[{i}]", f"{pattern}[]")
            for i, value in enumerate(data)
        ]
    if schema is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise _wrong_type(path, f"a number{_unit_of(pattern)}", data)
        return float(data)
    if schema is int:
        if isinstance(data, float) and math.isfinite(data) and data.is_integer():
            data = int(data)
        if isinstance(data, bool) or not isinstance(data, int):
            raise _wrong_type(path, "an integer", data)
        return data
    if schema is bool:
        if not isinstance(data, bool):
            raise _wrong_type(path, "true or false", data)
        return data
    if schema is str:
        if not isinstance(data, str):
            raise _wrong_type(path, "a string", data)
        return str(data)
    return data  # a type this walk does not know: left to the typed loader


def check_values(obj, path: str = "", pattern: str = "") -> None:
    """Every value of the dataclass instance `obj` (a `Scenario` or one of its
    sections) inside its envelope; `FieldError` naming the first one outside."""
    for f in dataclasses.fields(obj):
        _check_value(
            getattr(obj, f.name),
            f"{path}.{f.name}" if path else f.name,
            f"{pattern}.{f.name}" if pattern else f.name,
        )


def _check_value(value, path: str, pattern: str) -> None:
    if value is None:
        return
    if dataclasses.is_dataclass(value):
        check_values(value, path, pattern)
        return
    spec = ENVELOPE.get(pattern)
    if isinstance(value, list):
        if spec is not None:
            spec.check(path, value)
        for i, item in enumerate(value):
            _check_value(item, f"{path}[{i}]", f"{pattern}[]")
        return
    if spec is not None:
        spec.check(path, value)
