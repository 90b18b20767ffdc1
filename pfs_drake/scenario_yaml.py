"""Reading a scenario file into plain Python data, refusing hostile input early.

Everything here happens before the typed loader and before any planning, and
every refusal is one line that names the file (and the line, where YAML has
one):

* the file must exist, be a regular file, be at most `MAX_FILE_BYTES` and be
  UTF-8 text (the byte offset of the first bad byte is reported);
* the YAML is scanned as an event stream first (PyYAML's parser keeps its own
  stack, so 2,000 nested brackets cannot overflow Python's): nesting deeper
  than `MAX_DEPTH`, or more than `MAX_NODES` nodes once aliases are expanded
  (an "alias bomb" is a few kB of text that expands to billions of nodes) is
  refused from the event counts alone, before anything is expanded;
* the document is then built with `ScenarioLoader`: duplicate keys are an
  error (YAML would silently keep the last one), quoted scalars come back as
  `QuotedStr` so that the schema check can refuse `mass: "60"` as a number,
  and numbers follow YAML 1.2 (`1e308`, `1e-9` are floats, as in Drake's
  loader, not the strings PyYAML 1.1 makes of them).
"""

from __future__ import annotations

import os
import re

import yaml

# A scenario is a few kB; 1 MB leaves room for long waypoint lists and grids.
MAX_FILE_BYTES = 1_000_000
# The schema nests at most 5 levels (robot.wheels[0].position[1]); YAML flow
# style may add a few, anything deeper is not a scenario.
MAX_DEPTH = 20
# Nodes after alias expansion. The case study has ~150; a 1,000-waypoint path
# ~3,000; 100,000 is far above any scenario and expands in milliseconds.
MAX_NODES = 100_000


class ScenarioFileError(ValueError):
    """The file cannot be read as a scenario document (message names the file)."""


class QuotedStr(str):
    """A scalar that was quoted in the file ('60', "60"): always a string."""


class DuplicateKeyError(yaml.MarkedYAMLError):
    """A mapping repeats a key."""


class ScenarioLoader(yaml.SafeLoader):
    """`yaml.SafeLoader` with YAML 1.2 floats, quoted-string marking and
    duplicate-key refusal (see the module docstring)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue  # unhashable: SafeLoader reports it below
                if first is not None:
                    raise DuplicateKeyError(
                        problem=f"duplicate key {key!r} (first at line "
                        f"{first.line + 1})",
                        problem_mark=key_node.start_mark,
                    )
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


def _construct_str(loader: ScenarioLoader, node) -> str:
    value = loader.construct_scalar(node)
    return QuotedStr(value) if node.style in ("'", '"') else value


ScenarioLoader.add_constructor("tag:yaml.org,2002:str", _construct_str)
# YAML 1.2 core-schema floats that YAML 1.1 (PyYAML) reads as strings: an
# exponent without a dot ("1e308", "2E-9") or without a sign ("1.5e3").
ScenarioLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^(?:[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+"
        r"|[-+]?\.[0-9_]+[eE][-+]?[0-9]+)$"
    ),
    list("-+0123456789."),
)


def _where(mark) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark else "?"


def _one_line_yaml_error(e: yaml.YAMLError) -> str:
    """PyYAML's multi-line message (with a source excerpt) as one line."""
    if isinstance(e, yaml.MarkedYAMLError):
        parts = [p for p in (e.context, e.problem) if p]
        text = "; ".join(" ".join(p.split()) for p in parts) or "syntax error"
        return f"{text} at {_where(e.problem_mark or e.context_mark)}"
    return " ".join(str(e).split())


def read_text(
    filename: str, max_bytes: int = MAX_FILE_BYTES, what: str = "scenario file"
) -> str:
    """The file's text, or `ScenarioFileError` (missing, a folder, more than
    `max_bytes`, unreadable, not UTF-8) naming `filename` (a `what`)."""
    if not os.path.lexists(filename):
        raise ScenarioFileError(f"{what} not found: {filename}")
    if os.path.isdir(filename):
        raise ScenarioFileError(f"{filename}: is a folder, not a {what}")
    if not os.path.isfile(filename):
        raise ScenarioFileError(f"{filename}: is not a regular file")
    try:
        size = os.path.getsize(filename)
        if size > max_bytes:
            raise ScenarioFileError(
                f"{filename}: {size} bytes, more than the {max_bytes} bytes "
                f"a {what} may have"
            )
        with open(filename, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise ScenarioFileError(f"{filename}: cannot read: {e.strerror}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        column = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise ScenarioFileError(
            f"{filename}: not UTF-8 text: byte 0x{data[e.start]:02x} at line "
            f"{line}, column {column} (byte offset {e.start})"
        ) from None


def check_shape(text: str, filename: str) -> None:
    """Refuse deep nesting and alias expansion from the event stream alone.

    Each alias counts the node count of its anchored node, computed when the
    anchored node ended; nothing is expanded, so the check is linear in the
    file size whatever the aliases would expand to.
    """
    count, depth = 0, 0
    open_nodes: list[tuple[str | None, int]] = []
    sizes: dict[str, int] = {}
    try:
        for event in yaml.parse(text, Loader=ScenarioLoader):
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                count += 1
                depth += 1
                if depth > MAX_DEPTH:
                    raise ScenarioFileError(
                        f"{filename}: nesting deeper than {MAX_DEPTH} levels at "
                        f"{_where(event.start_mark)}"
                    )
                open_nodes.append((event.anchor, count))
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                anchor, start = open_nodes.pop()
                depth -= 1
                if anchor is not None:
                    sizes[anchor] = count - start + 1
            elif isinstance(event, yaml.ScalarEvent):
                count += 1
                if event.anchor is not None:
                    sizes[event.anchor] = 1
            elif isinstance(event, yaml.AliasEvent):
                count += sizes.get(event.anchor, 1)
            if count > MAX_NODES:
                raise ScenarioFileError(
                    f"{filename}: more than {MAX_NODES} YAML nodes"
                    + (" once its aliases are expanded" if sizes else "")
                    + f" (at {_where(event.start_mark)}); refused before expanding"
                )
    except yaml.YAMLError as e:
        raise ScenarioFileError(
            f"{filename}: malformed YAML: {_one_line_yaml_error(e)}"
        ) from None


def read_document(filename: str):
    """The file's single YAML document as plain Python data (dicts, lists,
    str/`QuotedStr`, int, float, bool, None), after `read_text` and
    `check_shape`; `ScenarioFileError` otherwise."""
    text = read_text(filename)
    check_shape(text, filename)
    try:
        return yaml.load(text, Loader=ScenarioLoader)
    except DuplicateKeyError as e:
        raise ScenarioFileError(
            f"{filename}: {e.problem} at {_where(e.problem_mark)}"
        ) from None
    except yaml.YAMLError as e:
        raise ScenarioFileError(
            f"{filename}: malformed YAML: {_one_line_yaml_error(e)}"
        ) from None
