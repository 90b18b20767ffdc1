"""One declaration per setting: a dataclass field with its envelope and doc.

A setting of a scenario (or a campaign spec) is declared once, as a dataclass
field made by `setting(default, spec, doc)`: its type is the annotation, its
default the field's default, and the field's metadata carry what it may hold
(`spec`: a `Range` with its unit and interval, a `Size` of a list, a
`Choice`, a `Text` or a `Flag`), what each list element may hold (`items`,
outermost first), and a one-line `doc`. Everything else derives from that:

* `pfs_drake.envelope` checks a document and a loaded value against the
  declarations (`check_document`, `check_values`), naming the field by its
  dotted path in every message;
* `declared_envelope(schema)` lists them by dotted pattern (list elements as
  `[]`), the table the tests walk to prove that no field is undeclared;
* `reference_markdown(schema)` writes the reference of every field (type,
  default, unit, range or choices, doc): `docs/scenario.md` is generated from
  it (`python -m pfs_drake.app.reference_docs --write docs`) and a test
  fails when the committed file is stale;
* `default_of(schema, name)` gives a declared default to the systems'
  parameter types, so that they do not restate it.

This module is the bottom of the package (configuration): it imports
nothing from pfs_drake.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field


class FieldError(ValueError):
    """A field of the scenario is wrong; `path` is its dotted name."""

    def __init__(self, path: str, message: str):
        super().__init__(message)
        self.path = path


def _num(x: float) -> str:
    """A bound or value for messages: integers in full, others with %g."""
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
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
        # Integers compare exactly (a seed near 2^63 is not rounded).
        x = (
            value
            if isinstance(value, int) and not isinstance(value, bool)
            else float(value)
        )
        inside = math.isfinite(x) and (
            (x > self.lo if self.lo_open else x >= self.lo)
            and (x < self.hi if self.hi_open else x <= self.hi)
        )
        if not inside:
            raise FieldError(
                path, f"{path}: {_num(x)}{self._unit()} is outside {self.interval}"
            )

    def describe(self) -> str:
        return self.interval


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

    def describe(self) -> str:
        if self.lo == self.hi:
            return f"{self.lo} {self.what}"
        return f"{self.lo} to {self.hi} {self.what}"


@dataclass(frozen=True)
class Choice:
    """One of the listed strings."""

    values: tuple[str, ...]

    def check(self, path: str, value) -> None:
        if value not in self.values:
            allowed = ", ".join(repr(v) for v in self.values)
            raise FieldError(path, f"{path}: {value!r} is not one of {allowed}")

    def describe(self) -> str:
        return " \\| ".join(f"`{v}`" for v in self.values)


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

    def describe(self) -> str:
        return f"text, at most {self.max_length} characters"


@dataclass(frozen=True)
class Flag:
    """true or false."""

    def check(self, path: str, value) -> None:
        pass

    def describe(self) -> str:
        return "`true` \\| `false`"


@dataclass(frozen=True)
class Interval:
    """A range [lo, hi] of a drawn quantity: two finite numbers, lo <= hi,
    both inside `bounds` (a `Range`, whose unit is the interval's)."""

    bounds: Range

    @property
    def unit(self) -> str:
        return self.bounds.unit

    def check(self, path: str, value) -> None:
        if len(value) != 2:
            raise FieldError(path, f"{path}: needs a range [lo, hi], got {value}")
        lo, hi = (float(x) for x in value)
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise FieldError(
                path, f"{path}: {value} is no range [lo, hi] with lo <= hi"
            )
        for x in (lo, hi):
            try:
                self.bounds.check(path, x)
            except FieldError:
                raise FieldError(
                    path,
                    f"{path}: [{_num(lo)}, {_num(hi)}]{self.bounds._unit()} is "
                    f"outside {self.bounds.interval}",
                ) from None

    def describe(self) -> str:
        return f"[lo, hi] within {self.bounds.interval}"


Spec = Range | Size | Choice | Text | Flag | Interval

# Shared envelopes. Angles are bounded at 10 rad (more than a turn either
# way): any larger value is a unit mistake (degrees), not an orientation.
ANGLE = Range("rad", -10.0, 10.0)
POINT = Size(2, 2, "coordinates")
VERTICES = Size(3, 64, "vertices")
# Positions in a 10 km square; footprints within 100 m of their reference.
COORD = Range("m", -1e4, 1e4)
LOCAL = Range("m", -100.0, 100.0)
SPEED = Range("m/s", 0.0, 50.0)  # 180 km/h: faster than any mobile robot
TIME = Range("s", 0.0, 3600.0, lo_open=True)
SEED = Range("", 0, 2**32 - 1)  # Drake's RandomGenerator seed
INTERVALS = Size(0, 1000, "intervals")
INTERVAL = Size(2, 2, "times")
INSTANT = Range("s", 0.0, 3600.0)


def setting(
    default, spec: Spec | None, doc: str, items: tuple = (), required: bool = False
):
    """A declared dataclass field.

    Args:
        default: the default value, or a zero-argument callable (a list
            constructor, a dataclass) that makes a fresh one.
        spec: what the field may hold (None: a section, a dataclass, whose
            fields carry their own declarations; or a list of sections).
        doc: one line saying what the field is (units are the spec's).
        items: for a list field, what its elements may hold, outermost
            first: `(POINT, COORD)` for a list of [x, y] points.
        required: the default (an empty list) is no usable value: a file
            must give the field (the envelope then refuses the empty default).
    """
    metadata = {"spec": spec, "items": tuple(items), "doc": doc, "required": required}
    if callable(default):
        return field(default_factory=default, metadata=metadata)
    return field(default=default, metadata=metadata)


def _optional_inner(schema):
    """(inner type, True) for `T | None`, else (schema, False)."""
    if typing.get_origin(schema) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(schema) if a is not type(None)]
        return inner[0], True
    return schema, False


@dataclass(frozen=True)
class Declared:
    """What one field (or list element) may hold: its spec and its elements'."""

    spec: Spec | None = None
    items: tuple = ()
    doc: str = ""
    required: bool = False

    def element(self) -> Declared:
        """The declaration of this list's elements."""
        return Declared(self.items[0] if self.items else None, self.items[1:])


def declaration(f: dataclasses.Field) -> Declared | None:
    """The declaration of a dataclass field, or None for an undeclared one."""
    if "spec" not in f.metadata:
        return None
    m = f.metadata
    return Declared(m["spec"], m["items"], m["doc"], m.get("required", False))


def walk(schema, prefix: str = "", declared: Declared | None = None):
    """(dotted pattern, Declared or None, type) of every leaf and list of
    `schema` in field order (list elements as `[]`); sections (dataclasses)
    are walked into, not listed."""
    schema, _ = _optional_inner(schema)
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        for f in dataclasses.fields(schema):
            name = f"{prefix}.{f.name}" if prefix else f.name
            inner, _ = _optional_inner(hints[f.name])
            decl = declaration(f)
            if not dataclasses.is_dataclass(inner):
                yield name, decl, hints[f.name]
            yield from walk(hints[f.name], name, decl)
    elif typing.get_origin(schema) is list:
        (item,) = typing.get_args(schema)
        inner, _ = _optional_inner(item)
        element = declared.element() if declared is not None else None
        if not dataclasses.is_dataclass(inner):
            yield f"{prefix}[]", element, item
        yield from walk(item, f"{prefix}[]", element)


def declared_envelope(schema) -> dict[str, Spec | None]:
    """{dotted pattern: spec} of every field and list element of `schema`;
    a missing key is an undeclared field (`setting` not used)."""
    return {
        pattern: decl.spec
        for pattern, decl, _ in walk(schema)
        if decl is not None and decl.spec is not None
    }


def default_of(schema, name: str):
    """The declared default of `schema`'s field `name` (a fresh one for a
    mutable default)."""
    for f in dataclasses.fields(schema):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            raise ValueError(f"{schema.__name__}.{name} has no default")
    raise KeyError(f"{schema.__name__} has no field {name!r}")


def _type_name(t) -> str:
    inner, optional = _optional_inner(t)
    if typing.get_origin(inner) is list:
        (item,) = typing.get_args(inner)
        text = f"list of {_type_name(item)}"
    elif dataclasses.is_dataclass(inner):
        text = "sections (fields below)"
    else:
        text = {float: "number", int: "integer", bool: "boolean", str: "string"}.get(
            inner, getattr(inner, "__name__", str(inner))
        )
    return text + (" or null" if optional else "")


def _default_text(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float | int):
        return _num(value)
    if isinstance(value, str):
        return f"`{value}`" if value else '""'
    if isinstance(value, list):
        return "[]" if not value else f"`{value}`"
    return "(section)"


def reference_markdown(schema, title: str, intro: str = "", skip=()) -> str:
    """The reference of every field of `schema` as Markdown: one table per
    section (type, default, unit, allowed values, doc); fields under the
    dotted prefixes `skip` are left out (a section documented elsewhere)."""
    lines = [f"# {title}", ""]
    if intro:
        lines += [intro.strip(), ""]
    sections: dict[str, list[str]] = {}
    defaults = schema()

    def default_at(pattern: str):
        value, kind = defaults, schema
        for part in pattern.split("."):
            if "[]" in part:
                return None
            inner, _ = _optional_inner(kind)
            if value is None and dataclasses.is_dataclass(inner):
                value = inner()  # an optional section left out: its own defaults
            kind = typing.get_type_hints(inner)[part]
            value = getattr(value, part, None)
        return value

    for pattern, decl, t in walk(schema):
        if any(pattern == p or pattern.startswith(p + ".") for p in skip):
            continue
        head = pattern.split(".")[0] if "." in pattern else "(top level)"
        spec = decl.spec if decl is not None else None
        unit = spec.unit if isinstance(spec, Range | Interval) and spec.unit else ""
        allowed = spec.describe() if spec is not None else ""
        if decl is not None and decl.items and not pattern.endswith("[]"):
            parts = [d.describe() for d in decl.items if d is not None]
            if parts:
                allowed += "; each: " + "; each: ".join(parts)
                last = decl.items[-1]
                if isinstance(last, Range) and last.unit and not unit:
                    unit = last.unit
        if pattern.endswith("[]"):
            continue  # described with its list
        default = "" if "[]" in pattern else _default_text(default_at(pattern))
        if decl is not None and decl.required:
            default = "**required**"
        doc = decl.doc if decl is not None else ""
        sections.setdefault(head, []).append(
            f"| `{pattern}` | {_type_name(t)} | {default} | {unit} | {allowed} |"
            f" {doc} |"
        )
    for head, rows in sections.items():
        lines += [
            f"## `{head}`" if head != "(top level)" else "## Top level",
            "",
            "| field | type | default | unit | allowed | what it is |",
            "| --- | --- | --- | --- | --- | --- |",
            *rows,
            "",
        ]
    return "\n".join(lines)


# -- Choices ---------------------------------------------------------------------
# The named options of the scenario's choice fields (the docs/equations.md
# **[choice]** items among them), declared here once: the modules that
# implement them import these tuples.
SKID_SOLVERS = ("clarabel", "scs", "active_set")
V_MAX_MODES = ("controllable", "paper")
BAND_LIMITS = ("actuator", "friction")
ALARM_MODES = ("paper", "time_consistent")
ALARM_METHODS = ("closed_form", "program")
DERIVATIVES = ("exact", "numerical")
SATURATION_MODES = ("near_edge", "paper", "friction")
RESUME_MODES = ("nominal", "retime")
FORMULATIONS = ("nlp", "socp")
ALLOCATION_TIMINGS = ("with_tick", "after_tick")
# The controllers a run can use (`sim.diagram.CONTROLLERS` builds them; a test
# checks the two agree): the scenario's `controller_name` and `--controller`.
CONTROLLER_NAMES = (
    "pfs",
    "nominal",
    "pfs_retime",
    "stop_and_go",
    "cbf_filter",
    "st_planner",
)
