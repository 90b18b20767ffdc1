"""Aligning the diagram's logs by the stamp of the tick that computed them.

Drake publishes a periodic logger at t_k before it runs the discrete updates
due at t_k, so an output held by a discrete system (the controller's tick, the
allocation's) and logged at t_k was computed at an EARLIER tick. Each such
system stamps its held outputs with its sample time (the controller's `tick`
output carries t, the allocation's `sample_time`); `align_by_stamp` maps each
row time to the logged entry with that stamp. Inputs the controller read at t_k
(state, nominal, alarm rows, estimates) are logged at t_k itself: no shift.
"""

from __future__ import annotations

import numpy as np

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
