"""Typed YAML documents (scenarios, campaign specs): read, old key
spellings renamed with a notice, checked against their declarations, loaded
with Drake's typed loader, each failure one line naming the file and field.

The configuration layer (with `pfs_drake.config`, whose sections it loads).
"""

import dataclasses
import sys
import types
import typing

import yaml
from pydrake.common.yaml import yaml_load_typed

from pfs_drake.config import RENAMED_KEYS, ScenarioError, ScenarioErrors
from pfs_drake.envelope import FieldError, FieldErrors, check_document
from pfs_drake.scenario_yaml import ScenarioFileError, read_document


def rename_old_keys(schema, data, path: str = "") -> list[str]:
    """Rename, in place, the keys of `data` (a document of `schema`) that
    `RENAMED_KEYS` lists under their old spelling; returns one notice per
    renamed key. Both spellings in one mapping are a ScenarioError."""
    notices = []
    schema = _inner_type(schema)
    if dataclasses.is_dataclass(schema) and isinstance(data, dict):
        for old, new in RENAMED_KEYS.get(schema, {}).items():
            if old not in data:
                continue
            where = f"{path}." if path else ""
            if new in data:
                raise ScenarioError(
                    f"{where}{old} and {where}{new} are one setting (the old and "
                    f"the new name): give {where}{new} only"
                )
            data[new] = data.pop(old)
            notices.append(
                f"{where}{old} is now {where}{new} (Drake's SimulatorConfig "
                "name); read as such"
            )
        hints = typing.get_type_hints(schema)
        for key, value in data.items():
            if key in hints:
                where = f"{path}.{key}" if path else key
                notices += rename_old_keys(hints[key], value, where)
    elif typing.get_origin(schema) is list and isinstance(data, list):
        (item,) = typing.get_args(schema) or (None,)
        for i, value in enumerate(data):
            notices += rename_old_keys(item, value, f"{path}[{i}]")
    return notices


def _inner_type(schema):
    """`T` of `T | None`, else `schema`."""
    args = [a for a in typing.get_args(schema) if a is not type(None)]
    if typing.get_origin(schema) in (typing.Union, types.UnionType) and len(args) == 1:
        return args[0]
    return schema


def load_typed_document(filename: str, schema, check, require: bool = False):
    """Read `filename` as a `schema` dataclass and run `check` on it, each
    failure a ScenarioError of one line naming the file and the field.

    The steps of `load_scenario`, shared with the other typed documents
    (campaign specs): `scenario_yaml.read_document`, `envelope.check_document`,
    Drake's typed loader (defaults from `schema()`), then `check(value)`, whose
    ValueError becomes a ScenarioError; `require`: missing required fields
    and sections are named as such (`envelope.check_document`)."""
    try:
        raw = read_document(filename)
    except ScenarioFileError as e:
        raise ScenarioError(str(e)) from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{filename}: the top level must be a mapping of keys")
    try:
        notices = rename_old_keys(schema, raw)
    except ScenarioError as e:
        raise ScenarioError(f"{filename}: {e}") from None
    for notice in notices:
        print(f"notice: {filename}: {notice}", file=sys.stderr)
    try:
        data = check_document(schema, raw, require=require)
    except FieldErrors as e:
        raise ScenarioErrors(f"{filename}: {e}") from None
    except FieldError as e:
        raise ScenarioError(f"{filename}: {e}") from None
    try:
        # The checked, normalised data (plain types only) goes through
        # Drake's typed loader, which fills in the defaults.
        value = yaml_load_typed(
            schema=schema, data=yaml.safe_dump(data), defaults=schema()
        )
    except (RuntimeError, ValueError, TypeError) as e:
        message = " ".join(str(e).split())
        raise ScenarioError(f"{filename}: {message}") from None
    try:
        check(value)
    except ValueError as e:
        raise ScenarioError(f"{filename}: {e}") from None
    return value
