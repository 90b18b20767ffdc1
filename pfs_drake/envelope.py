"""The checks of a scenario against its declarations.

Each field's envelope is declared once, with the field itself
(`pfs_drake.declarations.setting`: a `Range` with its unit and a physically
meaningful interval, a `Size` of a list, a `Choice`, a `Text` or a `Flag`).
`pfs_drake.config.ENVELOPE` lists them by dotted pattern (list elements as
`[]`: `obstacles[].position[]`); a test walks the schema and fails for any
field without a declaration, so a new field cannot skip it.

Two checks use them, both before any work:

* `check_document(schema, raw)` walks the plain data read from the file
  (`scenario_yaml.read_document`) against the dataclass schema: unknown keys,
  keys that are not strings or start with `_`, wrong types (a mapping where a
  number is due, a quoted number, null for a required section), each named by
  its full dotted path with list indices (`robot.wheels[2].position[0]`). It
  returns the data normalised for the typed loader (ints where ints are due).
* `check_values(scenario)` checks every value of a loaded `Scenario`
  (including defaults) against its declaration, e.g.
  "robot.mass: 1e+308 kg is outside (0, 100000]".

The bounds are generous physical limits (a mobile robot: up to 100 t, 50 m/s,
a 1 km path), not tuning: they exist so that a value is either meaningful or
refused with its range, instead of overflowing deep inside a solver.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing

from pfs_drake.declarations import (
    ANGLE,
    COORD,
    LOCAL,
    POINT,
    SPEED,
    TIME,
    VERTICES,
    Choice,
    Declared,
    FieldError,
    Flag,
    Range,
    Size,
    Text,
    _num,
    _optional_inner,
    declaration,
    walk,
)
from pfs_drake.scenario_yaml import QuotedStr

__all__ = [
    "ANGLE",
    "COORD",
    "LOCAL",
    "POINT",
    "SPEED",
    "TIME",
    "VERTICES",
    "Choice",
    "FieldError",
    "Flag",
    "Range",
    "Size",
    "Text",
    "check_document",
    "check_values",
    "field_patterns",
]


def field_patterns(schema, prefix: str = "") -> list[str]:
    """Every dotted pattern of `schema` (fields, lists and list elements)."""
    return [pattern for pattern, _, _ in walk(schema, prefix)]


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


def _suggestions(unknown: list[str], known: list[str]) -> str:
    """ " (did you mean 'x'?)" for the unknown keys that are close to a valid
    one (difflib's ratio >= 0.75: a typo or a changed ending, not another
    word), else ""."""
    pairs = []
    for key in unknown:
        close = difflib.get_close_matches(key, known, n=1, cutoff=0.75)
        if close:
            pairs.append((key, close[0]))
    if not pairs:
        return ""
    if len(unknown) == 1:
        return f" (did you mean {pairs[0][1]!r}?)"
    return f" (did you mean {', '.join(f'{a!r} -> {b!r}' for a, b in pairs)}?)"


def _unit_of(declared: Declared | None) -> str:
    spec = declared.spec if declared is not None else None
    return f" [{spec.unit}]" if isinstance(spec, Range) and spec.unit else ""


def _required_fields(schema, prefix: str) -> list[str]:
    """The dotted names of the required fields (declared `required=True`) of
    the dataclass `schema` and its sections (not inside lists)."""
    out = []
    hints = typing.get_type_hints(schema)
    for f in dataclasses.fields(schema):
        name = f"{prefix}.{f.name}" if prefix else f.name
        inner, _ = _optional_inner(hints[f.name])
        decl = declaration(f)
        if dataclasses.is_dataclass(inner):
            out += _required_fields(inner, name)
        elif decl is not None and decl.required:
            out.append(name)
    return out


def check_document(
    schema,
    data,
    path: str = "",
    declared: Declared | None = None,
    require: bool = False,
):
    """`data` (from `read_document`) checked against `schema`, normalised.

    With `require`, a missing section that holds required fields, and a
    missing required field, are errors that say so (rather than the empty
    default's envelope message later).

    Raises `FieldError` naming the full dotted path of the first problem;
    unknown keys of one mapping are reported together, with the closest
    valid key where one is close.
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
            hints_text = _suggestions(unknown, list(hints))
            raise FieldError(path, f"unknown key(s) {names}{hints_text}")
        fields = {f.name: f for f in dataclasses.fields(schema)}
        if require:
            for name, f in fields.items():
                if name in data:
                    continue
                where = f"{path}.{name}" if path else name
                inner, _ = _optional_inner(hints[name])
                if dataclasses.is_dataclass(inner):
                    needed = _required_fields(inner, where)
                    if needed:
                        raise FieldError(
                            where,
                            f"section '{where}' is missing: it needs "
                            f"{', '.join(needed)} (see docs/scenario.md)",
                        )
                elif getattr(declaration(f), "required", False):
                    raise FieldError(where, f"{where}: required, not given")
        return {
            key: check_document(
                hints[key],
                value,
                f"{path}.{key}" if path else key,
                declaration(fields[key]),
                require,
            )
            for key, value in data.items()
        }
    if typing.get_origin(schema) is list:
        if not isinstance(data, list):
            raise _wrong_type(path, "a list", data)
        (item,) = typing.get_args(schema)
        element = declared.element() if declared is not None else None
        return [
            check_document(item, value, f"{path}[{i}]", element, require)
            for i, value in enumerate(data)
        ]
    if schema is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise _wrong_type(path, f"a number{_unit_of(declared)}", data)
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


def check_values(obj, path: str = "") -> None:
    """Every value of the dataclass instance `obj` (a `Scenario` or one of its
    sections) inside its declared envelope; `FieldError` naming the first
    one outside."""
    for f in dataclasses.fields(obj):
        _check_value(
            getattr(obj, f.name),
            f"{path}.{f.name}" if path else f.name,
            declaration(f),
        )


def _check_value(value, path: str, declared: Declared | None) -> None:
    if value is None:
        return
    if dataclasses.is_dataclass(value):
        check_values(value, path)
        return
    spec = declared.spec if declared is not None else None
    if isinstance(value, list):
        if spec is not None:
            spec.check(path, value)
        element = declared.element() if declared is not None else None
        for i, item in enumerate(value):
            _check_value(item, f"{path}[{i}]", element)
        return
    if spec is not None:
        spec.check(path, value)
