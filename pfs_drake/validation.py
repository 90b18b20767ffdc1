"""Argument checks shared by the modules, so that one kind of fault raises one
exception type with one message shape everywhere.

A value of the wrong type (a list where a `ConvexPolygon` is needed) is a
`TypeError`; a value of the right type but outside its domain (a NaN velocity,
a negative horizon) is a `ValueError`. Messages start with the argument's name
and give its unit. Scenario files have their own, stricter envelope
(`pfs_drake.scenario`), checked before any of these run.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon


def check_polygon(polygon, name: str) -> ConvexPolygon:
    """`polygon` itself if it is a `ConvexPolygon`, else a TypeError naming `name`."""
    if not isinstance(polygon, ConvexPolygon):
        raise TypeError(
            f"{name}: expected a ConvexPolygon, got {type(polygon).__name__}"
        )
    return polygon


def check_vector(value, name: str, dim: int, what: str, unit: str) -> np.ndarray:
    """`value` as a finite float array of shape (dim,); ValueError naming `name`.

    `what` and `unit` only word the message ("velocity", "m/s").
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: {what} must be a {dim}-vector [{unit}], got {value!r}"
        ) from None
    if arr.shape != (dim,):
        raise ValueError(
            f"{name}: {what} must have shape ({dim},) [{unit}], got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: {what} must be finite [{unit}], got {arr.tolist()}")
    return arr


def check_nonnegative(value, name: str, what: str, unit: str) -> float:
    """`value` as a float >= 0 (inf allowed, NaN not); ValueError naming `name`."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {what} must be a number [{unit}], got {value!r}")
    if math.isnan(value) or value < 0.0:
        raise ValueError(f"{name}: {what} must be non-negative [{unit}], got {value}")
    return value
