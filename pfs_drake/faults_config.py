"""Fault specifications: the campaign spec's `faults` entries, the built-in
fault table and their range checks (the configuration layer).

`campaign.spec` (the `faults` field of a spec and its checks) and
`verification.faults` (which puts a fault into a scenario) both need these;
kept here, below both, so that neither imports the other. Imports only the
configuration layer (declarations, envelope).

(No `from __future__ import annotations`: pydrake's typed YAML loader reads
`FaultConfig`'s field types at run time.)
"""

import re
from dataclasses import dataclass

from pfs_drake.declarations import Range, Text, default_of, setting
from pfs_drake.envelope import check_values


@dataclass
class FaultConfig:
    """One fault put into every generated scenario (`verification.faults`).

    Every generated scenario is run once per listed fault (a fault with no
    field set is the fault-free run); times start at `start_fraction` x T,
    T the scenario's nominal final time. Fields combine.
    """

    name: str = setting(
        "", Text(64), "the results.csv `fault` column: unique, [A-Za-z0-9_.+-]"
    )
    start_fraction: float = setting(
        0.25,
        Range("", 0.0, 1.0, lo_open=True, hi_open=True),
        "the fault's start, a fraction of the nominal final time T",
    )
    dropout: float = setting(
        0.0, Range("s", 0.0, 3600.0), "one sensor dropout of this length from the start"
    )
    drop_probability: float = setting(
        0.0, Range("", 0.0, 1.0, hi_open=True), "independent sample drops"
    )
    outlier_rate_hz: float = setting(
        0.0, Range("1/s", 0.0, 1000.0), "outlier jumps per second (whole run)"
    )
    outlier_sigmas: float = setting(
        10.0, Range("", 3.0, 1000.0), "the outliers' size in noise sigmas"
    )
    stall: float = setting(
        0.0, Range("s", 0.0, 3600.0), "one stalled-sensor interval from the start"
    )
    sigma_xy: float | None = setting(
        None,
        Range("m", 0.0, 0.10, lo_open=True),
        "a sensor noise override (null: the base scenario's)",
    )
    # Model mismatch: added along each obstacle's direction of motion at the
    # start time (its acceleration steps; position and velocity continuous).
    acceleration_change: float = setting(
        0.0,
        Range("m/s^2", -5.0, 5.0),
        "model mismatch: added along each obstacle's motion at the start time",
    )


# name -> (kind, level): the fault table of docs/reliability.md, analysis/fault_study.py
# and diagrams/campaigns/faults.yaml (`fault_configs()` gives them as the
# campaign spec's `faults` entries).
FAULTS = {
    "none": ("none", 0.0),
    "dropout_1s": ("dropout", 1.0),  # one 1 s dropout starting at 0.25 T [s]
    "dropout_2s": ("dropout", 2.0),
    "drop_p0.5": ("drop_probability", 0.5),  # half the samples lost [-]
    "outliers_1hz": ("outliers", 1.0),  # 10-sigma outliers, 1 per second [1/s]
    "outliers_5hz": ("outliers", 5.0),
    "stall_1s": ("stall", 1.0),  # one 1 s stall starting at 0.25 T [s]
    "stall_2s": ("stall", 2.0),
    "accel_+0.3": ("acceleration_change", 0.3),  # along the motion, at 0.25 T
    "accel_-0.3": ("acceleration_change", -0.3),  # [m/s^2]
    "noise_5cm": ("noise", 0.05),  # sensor.sigma_xy [m]
    "noise_10cm": ("noise", 0.10),
}
# The built-in faults' start: FaultConfig's declared default (a fraction of T).
FAULT_START_FRACTION = default_of(FaultConfig, "start_fraction")
_KIND_FIELD = {
    "dropout": "dropout",
    "drop_probability": "drop_probability",
    "outliers": "outlier_rate_hz",
    "stall": "stall",
    "noise": "sigma_xy",
    "acceleration_change": "acceleration_change",
}


def fault_configs(names=None) -> list:
    """`FAULTS` (or the listed names) as campaign `FaultConfig` entries."""
    out = []
    for name in FAULTS if names is None else names:
        if name not in FAULTS:
            raise ValueError(f"fault: unknown {name!r}; one of {sorted(FAULTS)}")
        kind, level = FAULTS[name]
        config = FaultConfig(name=name, start_fraction=FAULT_START_FRACTION)
        if kind != "none":
            setattr(config, _KIND_FIELD[kind], level)
        out.append(config)
    return out


FAULT_NAME = re.compile(r"^[A-Za-z0-9_.+-]{1,64}$")


def check_faults(faults: list[FaultConfig], rate_hz: float) -> None:
    """Every `faults[j]` field inside its declared envelope and the
    relations between them (ValueError naming the field);
    `rate_hz` is the sensor's sample rate [1/s] (outliers are at most one per
    sample)."""
    names = set()
    for j, f in enumerate(faults):
        w = f"faults[{j}]"
        if not FAULT_NAME.match(f.name):
            raise ValueError(
                f"{w}.name must be 1-64 characters of [A-Za-z0-9_.+-], got {f.name!r}"
            )
        if f.name in names:
            raise ValueError(f"{w}.name: duplicate fault name {f.name!r}")
        names.add(f.name)
        if f.name in FAULTS:
            # The fault study and the docs' tables read a built-in name as
            # its built-in fault: another fault under that name would be
            # reported as something it is not.
            (builtin,) = fault_configs([f.name])
            if f != builtin:
                raise ValueError(
                    f"{w}.name: {f.name!r} is a built-in fault's name, reserved "
                    f"for its settings ({builtin}); give this fault another name"
                )

        check_values(f, w)
        if f.outlier_rate_hz > rate_hz:
            raise ValueError(
                f"{w}.outlier_rate_hz: {f.outlier_rate_hz:g} 1/s is above "
                f"base.sensor.rate_hz = {rate_hz:g} 1/s (at most one outlier per "
                "sample)"
            )
