"""How a run moved along its path: reversing and the final approach (issue 24).

`motion_summary` reduces the per-tick log columns t, s, v to the summary
fields that make a controller's finish measurable:

* `reversing_ticks`: control ticks with v < -`REVERSING_TOL` (the robot
  rolling backwards along its path; no controller's plan asks for it);
* `v_min` [m/s]: the least logged speed;
* `final_approach_time` [s]: from the last time s rose through
  s_f - `FINAL_APPROACH_DISTANCE` to the arrival (None, JSON's null, when
  the run did not arrive or never was that far from the goal). A braking arc
  at deceleration a covers the last d metres in sqrt(2 d / a) (0.77 s for
  d = 0.3 m at 1 m/s^2); a controller that creeps takes several times that.

Units: m, s.
"""

from __future__ import annotations

import numpy as np

# A tick reverses when v < -REVERSING_TOL [m/s]. Not 0: a controller that
# stops at v = 0 exactly within one period (`baselines.braking_input`) does so
# with M(s), a(s) frozen over the tick, while the plant integrates them as s
# moves; a stop landing within a tick leaves |v| of the order of the
# integrator's accuracy (1e-6, relative) times the speed: the least v of
# st_planner's 200 runs of the shipped campaign is -1.1e-8 m/s,
# cbf_filter's -8.6e-9 m/s (measured). 1e-6 m/s is far above that and far
# below any real roll-back (issue 24's reach -0.24 and -0.92 m/s): 1e-6 m/s
# over a whole 30 s run is 30 um.
REVERSING_TOL = 1e-6
# The final approach starts this far before the goal [m] (issue 24's measure).
FINAL_APPROACH_DISTANCE = 0.3


def final_approach_time(
    t,
    s,
    s_f: float,
    arrival_time: float | None,
    distance: float = FINAL_APPROACH_DISTANCE,
) -> float:
    """Time [s] from the last upward crossing of s_f - distance to
    `arrival_time` (NaN if None, or if s never was below s_f - distance).

    t [s], s [m]: the logged ticks; the crossing time is interpolated
    linearly between the last tick below and the next one (exact for a
    constant speed over the tick)."""
    t, s = np.asarray(t, float), np.asarray(s, float)
    if arrival_time is None or not len(s):
        return float("nan")
    mark = s_f - distance
    below = np.flatnonzero(s < mark)
    if not len(below):
        return float("nan")
    k = below[-1]
    if k + 1 < len(s):
        w = (mark - s[k]) / (s[k + 1] - s[k])
        crossing = t[k] + w * (t[k + 1] - t[k])
    else:
        crossing = t[k]  # arrived within the tick after the last row
    return float(arrival_time - crossing)


# The summary's keys that are campaign results.csv columns.
APPROACH_COLUMNS = ("reversing_ticks", "v_min", "final_approach_time")


def motion_summary(t, s, v, s_f: float, arrived: bool, final_time: float) -> dict:
    """`reversing_ticks`, `v_min` [m/s] and `final_approach_time` [s] (None if
    not arrived; see the module docstring) of the logged ticks t [s], s [m],
    v [m/s] of a run on a path of length s_f [m] that ended at final_time [s]."""
    v = np.asarray(v, float)
    approach = final_approach_time(t, s, s_f, final_time if arrived else None)
    return {
        "reversing_ticks": int(np.count_nonzero(v < -REVERSING_TOL)),
        "reversing_tolerance": REVERSING_TOL,
        "v_min": float(np.min(v)) if len(v) else None,
        "final_approach_time": approach if np.isfinite(approach) else None,
    }
