"""Aligning the diagram's logs by the stamp of the tick that computed them.

Drake publishes a periodic logger at t_k before it runs the discrete updates
due at t_k, so an output held by a discrete system (the controller's tick, the
allocation's) and logged at t_k was computed at an EARLIER tick. Each such
system stamps its held outputs with its sample time (the controller's `tick`
output carries t, the allocation's `sample_time`); `align_by_stamp` maps each
row time to the logged entry with that stamp. Inputs the controller read at t_k
(state, nominal, alarm rows, estimates) are logged at t_k itself: no shift.

All logged outputs go through one logger (`LogOutputs`), read back by name
(`OutputLog`).

Also the columns of `log.csv` (`log_columns`) and which of them are written
as empty cells where a value does not exist (`empty_columns`).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

# Stamps and row times are compared on a 1 ns grid: ticks are k * period, and
# the same instant computed two ways may differ in its last bits.
STAMP_RESOLUTION = 1e-9


def _keys(t) -> np.ndarray:
    return np.round(np.asarray(t, float) / STAMP_RESOLUTION).astype(np.int64)


def align_by_stamp(times, stamps, hold: float = 0.0) -> np.ndarray:
    """For each row time in `times` [s], the index of the logged entry whose
    stamp [s] is that time (`hold` = 0), or the latest stamp at or before it and
    less than `hold` [s] before it (a zero-order hold of a slower system); -1
    where there is none. Of several entries with one stamp the last is used (the
    first logged one is the initialization's default state, stamped 0). Stamps
    that are NaN (nothing computed yet) are ignored."""
    stamps = np.asarray(stamps, float)
    out = np.full(len(times), -1, dtype=int)
    finite = np.flatnonzero(np.isfinite(stamps))
    if not finite.size or not len(times):
        return out
    last = dict(zip(_keys(stamps[finite]).tolist(), finite.tolist()))
    keys = np.array(sorted(last), dtype=np.int64)
    entry = np.array([last[k] for k in keys.tolist()])
    t_keys = _keys(times)
    j = np.searchsorted(keys, t_keys, side="right") - 1
    ok = j >= 0
    if hold > 0.0:
        ok &= t_keys < keys[np.maximum(j, 0)] + _keys(hold)
    else:
        ok &= keys[np.maximum(j, 0)] == t_keys
    out[ok] = entry[j[ok]]
    return out


def LogOutputs(builder, ports, publish_period: float):
    """One `VectorLogSink` ("log") of a C++ Multiplexer ("log_mux") of the
    output ports `ports` (a list), published every `publish_period` [s];
    returns (logger, {port name: rows of the logger's data}).

    The same samples as one logger per port: every logger publishes at the
    same instants, before the discrete updates due then, and reads the same
    cached outputs; but one publish event, one leaf system asked for its
    next update time after every step and one log to grow per tick instead
    of one per port (measured on the case study, `pfs`: ~6 % of the run)."""
    sizes = [port.size() for port in ports]
    mux = builder.AddNamedSystem("log_mux", Multiplexer(sizes))
    rows, start = {}, 0
    for i, (port, size) in enumerate(zip(ports, sizes)):
        builder.Connect(port, mux.get_input_port(i))
        rows[port.get_name()] = slice(start, start + size)
        start += size
    logger = LogVectorOutput(
        src=mux.get_output_port(0), builder=builder, publish_period=publish_period
    )
    logger.set_name("log")
    return logger, rows


class OutputLog:
    """The log of `LogOutputs`, read by port name: `read(name)` gives
    (sample times [s], that port's rows (size, n)). Read once per number of
    samples and handed out read-only: the times are a copy, the rows views
    of the logger's own storage (`VectorLog.data()`), so a caller that wants
    to modify them copies first."""

    def __init__(self, logger, rows: dict, context):
        self._logger, self._rows, self._context = logger, dict(rows), context
        self._cache = (-1, None, None)

    def __contains__(self, name: str) -> bool:
        return name in self._rows

    def read(self, name: str):
        log = self._logger.FindLog(self._context)
        n = log.num_samples()
        if self._cache[0] != n:
            times, data = log.sample_times(), log.data()
            times.setflags(write=False)
            data.setflags(write=False)
            self._cache = (n, times, data)
        _, times, data = self._cache
        return times, data[self._rows[name]]


BASE_COLUMNS = [
    "t",
    "s",
    "v",
    "s_n",
    "v_n",
    "vdot_n",
    "u_cmd",
    "u",
    "u_lo",
    "u_hi",
    "saturated",
    "mode",
    "F_a",
    "lambda_max",
    "mu_max",
    "d",
    "dd_ds",
    "dd_dt",
    "d_est",
    "V",
    "Vdot",
    "x",
    "y",
    "heading",
    "tau",
]


PLAN_COLUMNS = ["plan_status", "plan_cost", "plan_solve_ms"]


def plan_columns(num_obstacles: int) -> list[str]:
    """The s-t planner's extra log columns (controller `st_planner` only):
    `plan_status` (0 nominal, 1 qp, 2 dp fallback, 3 braking fallback, 4
    fail-safe stop),
    `plan_cost` [s], `plan_solve_ms` [ms] of the latest replan, and
    `obs{j}_plan_decision` (1 pass, -1 yield, 0 none)."""
    return PLAN_COLUMNS + [f"obs{j}_plan_decision" for j in range(num_obstacles)]


def log_columns(
    num_obstacles: int,
    num_wheels: int = 4,
    planner: bool = False,
    presence: bool = False,
    multibody: bool = False,
) -> list[str]:
    """Column names of `log.csv` for `num_obstacles` obstacles and
    `num_wheels` wheels (default 4, the case-study robot's); with `presence`
    (a scenario with a recorded obstacle, which has a lifetime) each
    obstacle's block ends with `obs{j}_present` (1 present, 0 absent); with
    `multibody` (`plant.model: multibody`) the log ends with
    `multibody_columns`."""
    cols = list(BASE_COLUMNS)
    for j in range(num_obstacles):
        cols += [
            f"obs{j}_x",
            f"obs{j}_y",
            f"obs{j}_yaw",
            f"obs{j}_x_est",
            f"obs{j}_y_est",
            f"obs{j}_vx_est",
            f"obs{j}_vy_est",
            f"obs{j}_d",
            f"obs{j}_F_a",
        ] + ([f"obs{j}_present"] if presence else [])
    cols.append("margin_min")
    for i in range(num_wheels):
        cols += [f"w{i}_u", f"w{i}_F", f"w{i}_margin", f"w{i}_spin", f"w{i}_steer"]
    cols += ["alloc_status", "alloc_t"]
    cols += plan_columns(num_obstacles) if planner else []
    return cols + (multibody_columns(num_wheels) if multibody else [])


def multibody_columns(num_wheels: int) -> list[str]:
    """The multibody robot's columns: `lateral_error` [m] (the body origin's
    distance from r(s), positive left), `heading_error` [rad] (body yaw minus
    theta(s)), and per wheel `w{i}_slip` (its contact's slip speed [m/s])
    and `w{i}_normal` (its normal force [N])."""
    cols = ["lateral_error", "heading_error"]
    for i in range(num_wheels):
        cols += [f"w{i}_slip", f"w{i}_normal"]
    return cols


# The columns of obstacle j that are empty while it is absent (its true pose
# and distance: there is no obstacle to measure them on); NaN in the log
# array, an empty cell in log.csv (`empty_columns`).
ABSENT_EMPTY = ("x", "y", "yaw", "d")


def empty_columns(columns: list[str]) -> list[str]:
    """The columns of `columns` whose NaN cells log.csv writes empty: each
    obstacle's `ABSENT_EMPTY` columns, in a log with `obs{j}_present`."""
    out = []
    for name in columns:
        if name.endswith("_present") and name.startswith("obs"):
            j = name[3 : -len("_present")]
            out += [f"obs{j}_{q}" for q in ABSENT_EMPTY]
    return out
