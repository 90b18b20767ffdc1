"""Fault specifications: the campaign spec's `faults` entries, the built-in
fault table and their range checks (the configuration layer).

`campaign.spec` (the `faults` field of a spec and its checks) and
`verification.faults` (which puts a fault into a scenario) both need these;
kept here, below both, so that neither imports the other. Imports nothing of
pfs_drake.

(No `from __future__ import annotations`: pydrake's typed YAML loader reads
`FaultConfig`'s field types at run time.)
"""

import re
from dataclasses import dataclass

import numpy as np


@dataclass
class FaultConfig:
    """One fault put into every generated scenario (`verification.faults`).

    Every generated scenario is run once per listed fault (a fault with no
    field set is the fault-free run); times start at `start_fraction` x T,
    T the scenario's nominal final time. Fields combine.
    """

    name: str = ""  # the results.csv `fault` column: unique, [A-Za-z0-9_.+-]
    start_fraction: float = 0.25  # fault start, fraction of T, in (0, 1)
    dropout: float = 0.0  # one sensor dropout of this length from the start [s]
    drop_probability: float = 0.0  # independent sample drops, [0, 1)
    outlier_rate_hz: float = 0.0  # outlier jumps per second (whole run) [1/s]
    outlier_sigmas: float = 10.0  # their size in noise sigmas, [3, 1000]
    stall: float = 0.0  # one stalled-sensor interval from the start [s]
    sigma_xy: float | None = None  # sensor noise override, (0, 0.10] [m]
    # Model mismatch: added along each obstacle's direction of motion at the
    # start time (its acceleration steps; position and velocity continuous).
    acceleration_change: float = 0.0  # [m/s^2], |.| <= 5


# name -> (kind, level): the fault table of the README, analysis/fault_study.py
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
FAULT_START_FRACTION = 0.25  # of the nominal final time T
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
    """Every `faults[j]` field inside its range (ValueError naming it);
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
            # The fault study and the README's tables read a built-in name as
            # its built-in fault: another fault under that name would be
            # reported as something it is not.
            (builtin,) = fault_configs([f.name])
            if f != builtin:
                raise ValueError(
                    f"{w}.name: {f.name!r} is a built-in fault's name, reserved "
                    f"for its settings ({builtin}); give this fault another name"
                )

        def bounded(key, lo, hi, lo_open=False, hi_open=False, unit=""):
            x = getattr(f, key)
            ok = np.isfinite(x) and (lo < x if lo_open else lo <= x)
            ok = ok and (x < hi if hi_open else x <= hi)
            if not ok:
                interval = (
                    f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
                )
                raise ValueError(f"{w}.{key}: {x:g} {unit}is outside {interval}")

        bounded("start_fraction", 0.0, 1.0, lo_open=True, hi_open=True)
        bounded("dropout", 0.0, 3600.0, unit="s ")
        bounded("drop_probability", 0.0, 1.0, hi_open=True)
        bounded("outlier_rate_hz", 0.0, 1000.0, unit="1/s ")
        bounded("outlier_sigmas", 3.0, 1000.0)
        bounded("stall", 0.0, 3600.0, unit="s ")
        if f.sigma_xy is not None:
            bounded("sigma_xy", 0.0, 0.10, lo_open=True, unit="m ")
        bounded("acceleration_change", -5.0, 5.0, unit="m/s^2 ")
        if f.outlier_rate_hz > rate_hz:
            raise ValueError(
                f"{w}.outlier_rate_hz: {f.outlier_rate_hz:g} 1/s is above "
                f"base.sensor.rate_hz = {rate_hz:g} 1/s (at most one outlier per "
                "sample)"
            )
