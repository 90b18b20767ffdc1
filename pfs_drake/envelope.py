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
    "FieldErrors",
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


# At most this many field errors of one document are reported together (a
# file with many more has one mistake repeated, e.g. a list in the wrong unit;
# the first ones show it).
MAX_REPORTED_ERRORS = 20


class FieldErrors(FieldError):
    """Several field errors of one document: `errors` (at most
    `MAX_REPORTED_ERRORS`, in document order), `truncated` when there were
    more. Its text: a first line naming the count, then one line each."""

    def __init__(self, errors: list[FieldError], truncated: bool):
        self.errors = list(errors)
        self.truncated = truncated
        count = (
            f"more than {len(errors)} errors (the first {len(errors)} shown)"
            if truncated
            else f"{len(errors)} errors"
        )
        super().__init__(
            errors[0].path, "\n".join([count + ":", *(str(e) for e in errors)])
        )


class _Collected(Exception):
    """Raised inside the walk when `MAX_REPORTED_ERRORS` errors are collected."""


class _Errors:
    """The field errors found so far by one `check_document` walk."""

    def __init__(self, cap: int):
        self.cap = cap
        self.found: list[FieldError] = []

    def add(self, error: FieldError) -> None:
        self.found.append(error)
        if len(self.found) > self.cap:
            raise _Collected

    def raise_any(self) -> None:
        if not self.found:
            return
        if len(self.found) == 1:
            raise self.found[0]
        truncated = len(self.found) > self.cap
        raise FieldErrors(self.found[: self.cap], truncated)


def check_document(
    schema,
    data,
    path: str = "",
    declared: Declared | None = None,
    require: bool = False,
    max_errors: int = MAX_REPORTED_ERRORS,
):
    """`data` (from `read_document`) checked against `schema`, normalised.

    With `require`, a missing section that holds required fields, and a
    missing required field, are errors that say so (rather than the empty
    default's envelope message later).

    Raises `FieldError` naming the full dotted path of the problem when there
    is one, `FieldErrors` (one line each, the first line naming the count)
    when there are several, at most `max_errors` of them; unknown keys of one
    mapping are one error, with the closest valid key where one is close.
    """
    errors = _Errors(max_errors)
    try:
        data = _check(schema, data, path, declared, require, errors)
    except _Collected:
        pass
    errors.raise_any()
    return data


def _check(schema, data, path, declared, require, errors: _Errors):
    """`check_document`'s walk: errors go to `errors`; returns the normalised
    data (with None where a value was wrong)."""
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
        return errors.add(_wrong_type(path, kind, data))
    if dataclasses.is_dataclass(schema):
        if not isinstance(data, dict):
            return errors.add(
                _wrong_type(path, f"a mapping of {path or 'scenario'} keys", data)
            )
        return _check_mapping(schema, data, path, require, errors)
    if typing.get_origin(schema) is list:
        if not isinstance(data, list):
            return errors.add(_wrong_type(path, "a list", data))
        (item,) = typing.get_args(schema)
        element = declared.element() if declared is not None else None
        return [
            _check(item, value, f"{path}[{i}]", element, require, errors)
            for i, value in enumerate(data)
        ]
    try:
        return _scalar(schema, data, path, declared)
    except FieldError as e:
        return errors.add(e)


def _check_mapping(schema, data: dict, path: str, require: bool, errors: _Errors):
    """The keys of one section: names, unknown keys, missing required ones,
    then each known key's value."""
    hints = typing.get_type_hints(schema)
    names = [key for key in data if isinstance(key, str)]
    for key in data:
        if not isinstance(key, str):
            errors.add(
                FieldError(
                    path,
                    f"{path or 'top level'}: key {key!r} ({_describe(key)}) is not "
                    "a name",
                )
            )
    hidden = [k for k in names if k.startswith("_")]
    if hidden:
        listed = ", ".join(f"{path}.{k}" if path else k for k in hidden)
        errors.add(
            FieldError(
                path,
                f"key(s) {listed} start with '_': not allowed (they would be "
                "silently ignored)",
            )
        )
    unknown = [k for k in names if k not in hints and not k.startswith("_")]
    if unknown:
        listed = ", ".join(f"{path}.{k}" if path else k for k in unknown)
        hints_text = _suggestions(unknown, list(hints))
        errors.add(FieldError(path, f"unknown key(s) {listed}{hints_text}"))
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
                    errors.add(
                        FieldError(
                            where,
                            f"section '{where}' is missing: it needs "
                            f"{', '.join(needed)} (see docs/scenario.md)",
                        )
                    )
            elif getattr(declaration(f), "required", False):
                errors.add(FieldError(where, f"{where}: required, not given"))
    return {
        key: _check(
            hints[key],
            value,
            f"{path}.{key}" if path else key,
            declaration(fields[key]),
            require,
            errors,
        )
        for key, value in data.items()
        if key in fields
    }


def _scalar(schema, data, path: str, declared: Declared | None):
    """A number, integer, flag or string checked and normalised (FieldError)."""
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
