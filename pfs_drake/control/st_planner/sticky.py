"""Sticky, committed decisions of the s-t planner (issue 23): the side
timers, the pass commitment, the fail-safe stop profile, the stitching of a
replan to the tracked profile and the jerk limit of the tracked reference.

Each is a small pure function or class here; `StPlanner.plan` and
`StPlannerController` apply them (`StPlannerParams` holds their options).

- **Side timers** (`SideTimers`, Autoware's on/off timers): per obstacle the
  side the planner committed to (PASS / YIELD, the last replan's decision)
  and the other side's challenge, the time [s] since it first won a replan.
  A switch happens only once the challenge is older than the delay of its
  direction (`yield_on_delay` for pass -> yield, `pass_on_delay` for yield
  -> pass); a replan the committed side wins ends the challenge.
- **Pass commitment** (`must_pass`): once the robot cannot stop before an
  obstacle's occupancy at the braking limit, s0 + v0^2 / (2 a_brake) beyond
  the nearest occupied cell ahead, yielding to it would mean stopping inside
  it, so passing is kept.
- **Fail-safe** (`failsafe_profile`): the plan followed up to a branch knot,
  then braking to rest at the braking limit, the latest branch whose
  profile stays out of the occupancy and comes to rest within the horizon.
- **Stitching** (`stitched_start`, Apollo's trajectory stitcher): replan
  from the tracked profile's state at the current time when the robot is
  within the tolerances of it, so that consecutive plans join without a
  step in the reference.
- **Side of an obstacle** (`first_side_decisions`, `decision_rule:
  first`): the side at the obstacle's first occupied knot that lies wholly
  ahead of or behind the profile, instead of the majority of the knots
  (which changes with the noise halfway through a head-on obstacle's going
  by a waiting robot). With `side_clearance`, a knot takes a side only
  where the profile clears the occupied cells by that many cells (an edge
  in the robot's own cell is a tie of the grid, which the noise broke
  either way on recorded traffic), and a profile with no such knot keeps
  the committed side. With `crossed_sides: committed`, a profile whose sided knots
  have the set behind it at one and ahead at another (it runs through the
  set in between) keeps the committed side as well.
- **Plan stitching** (`shifted_profile`, `stitch_agrees`; `stitch_da`,
  Apollo's keeping of the previous trajectory): a replan's new plan whose
  first segment accelerates within `stitch_da` of the tracked plan's is
  replaced by the tracked plan's remainder, where that is still clear of
  the new occupancy, so that the noisy replans' start jitter is not tracked.
- **Fallback sides** (`fallback_sides`, `brake_sides: committed`): the
  brake and fail-safe fallbacks keep the committed sides (a fallback is
  not a choice of side); an obstacle with none takes the braking
  profile's.
- **Jerk limit** (`jerk_limited`): the tracked reference's acceleration
  moves at most `jerk_max * dt` per control period.
- **Standstill** (`standstill`, Autoware's stopped state): a robot at
  rest does not follow a plan that would move it less than
  `depart_distance` over the horizon (the noisy replans of a waiting robot
  inch it forward and back, a drive and a brake each); it stays at rest
  where resting is clear of the occupancy.
- **Drive hysteresis** (`drive_hysteresis`): after a braking input the
  applied input turns to driving only once the law asks for at least
  `drive_on_force`; a smaller driving input is replaced by 0 (coasting).
  Braking is applied at once.

Units: m, s.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.control.st_planner.params import NONE, PASS, YIELD

# A replan starting slower than this [m/s] starts at rest for `standstill`:
# braking at the robot's 1 m/s^2 stops it within 1.3 mm and 0.05 s.
REST_SPEED = 0.05


class SideTimers:
    """The on/off timers of the obstacles' sides (see the module docstring).

    State per obstacle: `challenger` (the side challenging the committed
    one, NONE if none) and `since` [s] (when it first won; NaN if none).

    Args:
        yield_on_delay: a pass -> yield switch waits this long [s].
        pass_on_delay: a yield -> pass switch waits this long [s].
        challenger, since: the state (sequences of one per obstacle).
    """

    def __init__(self, yield_on_delay: float, pass_on_delay: float, challenger, since):
        self.yield_on_delay = float(yield_on_delay)
        self.pass_on_delay = float(pass_on_delay)
        self.challenger = np.asarray(challenger, dtype=int).copy()
        self.since = np.asarray(since, dtype=float).copy()
        if self.challenger.shape != self.since.shape:
            raise ValueError("SideTimers: challenger and since differ in length")

    @staticmethod
    def fresh(n: int, yield_on_delay: float, pass_on_delay: float) -> SideTimers:
        """Timers of n obstacles with no challenge."""
        return SideTimers(
            yield_on_delay, pass_on_delay, np.zeros(n, int), np.full(n, np.nan)
        )

    def delay(self, side: int) -> float:
        """The delay [s] of a switch to `side`."""
        return self.yield_on_delay if side == YIELD else self.pass_on_delay

    def hold(self, t: float, committed, winner) -> np.ndarray:
        """Update the challenges at replan time t [s] with the sides the
        replan's free choice `winner` takes (per obstacle), against the
        `committed` sides; returns per obstacle whether the committed side
        is to be held (a challenge younger than its delay)."""
        committed = np.asarray(committed, int)
        winner = np.asarray(winner, int)
        held = np.zeros(len(committed), dtype=bool)
        for j, (c, w) in enumerate(zip(committed, winner)):
            if c == NONE or w == NONE or w == c:
                self.challenger[j], self.since[j] = NONE, math.nan
                continue
            if self.challenger[j] != w or not math.isfinite(self.since[j]):
                self.challenger[j], self.since[j] = w, float(t)
            # 1e-9 s: replan times are sums of periods (rounding).
            held[j] = t - self.since[j] < self.delay(w) - 1e-9
        return held

    def settle(self, committed, final) -> None:
        """End the challenges of the obstacles whose side the replan's final
        plan switched (the new side is now the committed one)."""
        for j, (c, f) in enumerate(zip(committed, final)):
            if c != NONE and f != NONE and f != c:
                self.challenger[j], self.since[j] = NONE, math.nan


def first_side_decisions(
    occupancies,
    s_prof,
    s_grid,
    row_extents,
    majority,
    clearance=0.0,
    committed=None,
    keep_crossed=False,
):
    """Per obstacle PASS / YIELD / NONE for a profile at the knots `s_prof`
    [m]: NONE without occupied cells; else the side at the first knot whose
    occupied cells (of the (n_t, n_s) bool occupancy) all lie at least
    `clearance` [m] below s_k (PASS: the obstacle is behind) or above it
    (YIELD). A profile with no such knot (within `clearance` of the
    obstacle, or between its cells, at every knot) keeps its `committed`
    side (per obstacle, NONE: none) when clearance > 0 and it has one, else
    takes the `majority(occupancy, s_prof)` side. `keep_crossed`: a profile
    with sided knots of both sides (the set behind it at one knot, ahead at
    another: the profile runs through it in between) keeps the committed
    side too, where it has one (a crossed set is no side). `row_extents`:
    `StPlanner.row_extents`."""
    out = np.zeros(len(occupancies), dtype=int)
    s_prof = np.asarray(s_prof, float)
    # 1e-9 m: a profile on a grid point exactly `clearance` from a cell.
    margin = float(clearance) - 1e-9 if clearance > 0 else 0.0
    for j, occ in enumerate(occupancies):
        rows, first, last = row_extents(occ)
        if len(rows) == 0:
            continue
        behind = s_grid[last] <= s_prof[rows] - margin
        ahead = s_grid[first] >= s_prof[rows] + margin
        sided = np.flatnonzero(behind | ahead)
        crossed = keep_crossed and behind[sided].any() and ahead[sided].any()
        if crossed and committed is not None and committed[j] != NONE:
            out[j] = committed[j]
        elif len(sided):
            out[j] = PASS if behind[sided[0]] else YIELD
        elif clearance > 0 and committed is not None and committed[j] != NONE:
            out[j] = committed[j]
        else:
            out[j] = majority(occ, s_prof)
    return out


def fallback_sides(profile_sides, committed):
    """The sides (PASS / YIELD / NONE per obstacle) a brake or fail-safe
    fallback plan reports: an obstacle's `committed` side where it has one
    (committed None: none has), else the braking profile's own
    `profile_sides`. A fallback is taken because no profile is clear, not
    as a choice of side: read from the braking profile, a neighbouring
    car's set that a creeping plan of the next replan has behind it lies
    ahead of the braking one, and the sides alternate with the plans
    (docs/real_scenes.md, the 54-car scene)."""
    out = np.asarray(profile_sides, dtype=int).copy()
    if committed is None:
        return out
    committed = np.asarray(committed, dtype=int)
    return np.where(committed != NONE, committed, out)


def stopping_distance(v: float, a_brake: float) -> float:
    """The distance [m] to stop from v [m/s] at the deceleration a_brake
    [m/s^2] > 0: v^2 / (2 a_brake) (0 at rest; inf without braking)."""
    v = max(float(v), 0.0)
    if v == 0.0:
        return 0.0
    if not a_brake > 0:
        return math.inf
    return v * v / (2.0 * a_brake)


def nearest_occupied_ahead(occ: np.ndarray, s_grid: np.ndarray, s0: float) -> float:
    """The least s [m] at or after s0 of an occupied cell of `occ` ((n_t,
    n_s) bool) at any time; inf if none."""
    cols = np.flatnonzero(occ.any(axis=0))
    ahead = s_grid[cols][s_grid[cols] >= s0] if len(cols) else cols
    return float(ahead.min()) if len(ahead) else math.inf


def must_pass(s0: float, v0: float, a_brake: float, s_occupied: float) -> bool:
    """Whether the robot at (s0 [m], v0 [m/s]) braking at a_brake [m/s^2]
    stops beyond s_occupied [m] (the nearest occupied cell ahead): then
    yielding is no longer possible and passing is kept."""
    return s0 + stopping_distance(v0, a_brake) > s_occupied


def hold_penalty(occs, sides, held, w_hold: float, row_extents, n_s: int):
    """(n_t, n_s) cost rate [1/s]: w_hold on the cells on the other side of
    each held obstacle than `sides` (below its least occupied cell for PASS,
    above its largest for YIELD, per knot); None when nothing is held."""
    if not np.any(held) or w_hold == 0:
        return None
    pen = None
    index = np.arange(n_s)
    for occ, side, h in zip(occs, sides, held):
        if not h or side == NONE:
            continue
        rows, first, last = row_extents(occ)
        if pen is None:
            pen = np.zeros(occ.shape)
        if side == PASS:
            other = index[None, :] < first[:, None]
        else:
            other = index[None, :] > last[:, None]
        pen[rows] += np.where(other, w_hold, 0.0)
    return pen


def failsafe_profile(s, v, a, brake, occupied, blocked, first_branch: int):
    """The fail-safe of a plan at its N+1 knots (s, v, a): follow it to a
    branch knot k, then `brake(s_k, v_k, N - k)` (a braking profile at the
    N - k + 1 remaining knots from the branch state). The latest k, tried
    at every first_branch-th knot down to first_branch (the next replan's
    knot: an earlier branch is not needed, a replan comes first), whose
    profile comes to rest by the last knot and is not `blocked(occupied,
    s)`. Returns (s, v, a) at the knots (piecewise-constant acceleration)
    or None if no branch does."""
    n = len(s) - 1
    step = max(int(first_branch), 1)
    for k in range(n - 1, step - 1, -step):
        s_b, v_b, a_b = brake(float(s[k]), float(v[k]), n - k)
        if v_b[-1] > 0.0:
            continue  # does not stop within the horizon from here
        s_fs = np.concatenate([np.asarray(s[:k], float), s_b])
        if blocked(occupied, s_fs):
            continue
        v_fs = np.concatenate([np.asarray(v[:k], float), v_b])
        a_fs = np.concatenate([np.asarray(a[:k], float), a_b])
        return s_fs, v_fs, a_fs
    return None


def shifted_stop(s, v, a, m: int):
    """A stop profile at N+1 knots shifted by m knots, its tail at rest."""
    n = len(s) - 1
    m = min(max(int(m), 0), n)
    pad = n + 1 - (len(s) - m)
    return (
        np.concatenate([s[m:], np.full(pad, s[-1])]),
        np.concatenate([v[m:], np.zeros(pad)]),
        np.concatenate([a[m:], np.zeros(pad)]),
    )


def shifted_profile(s, v, a, m: int, dt: float, s_end: float):
    """A knot profile (s [m], v [m/s], a [m/s^2] at N+1 knots dt [s] apart)
    shifted by m >= 1 knots: its knots m..N, then m knots continued at the
    last speed (a = 0, s capped at s_end [m])."""
    s, v, a = (np.asarray(x, float) for x in (s, v, a))
    tail = np.arange(1, m + 1) * dt
    return (
        np.concatenate([s[m:], np.minimum(s[-1] + v[-1] * tail, s_end)]),
        np.concatenate([v[m:], np.full(m, v[-1])]),
        np.concatenate([a[m:], np.zeros(m)]),
    )


def stitch_agrees(a_new, a_old, n_first: int, tol: float) -> bool:
    """Whether a new plan's accelerations a_new [m/s^2] at its knots 0 ..
    n_first (its first segment) are all within tol [m/s^2] of the tracked
    plan's a_old at the same times (tol 0: never)."""
    if not tol > 0:
        return False
    k = int(n_first) + 1
    d = np.abs(np.asarray(a_new, float)[:k] - np.asarray(a_old, float)[:k])
    return bool(np.all(d <= tol))


def stitched_start(s, v, s_ref, v_ref, tol_s: float, tol_v: float):
    """(s0, v0, stitched): the replan's start, the tracked reference's
    (s_ref [m], v_ref [m/s]) when the measured (s, v) is within (tol_s,
    tol_v) of it (both > 0), else the measured state."""
    if tol_s > 0 and tol_v > 0 and abs(s_ref - s) <= tol_s and abs(v_ref - v) <= tol_v:
        return float(s_ref), float(v_ref), True
    return float(s), float(v), False


def jerk_limited(a_prev: float, a_target: float, jerk_max: float, dt: float) -> float:
    """a_target [m/s^2] moved at most jerk_max [m/s^3] x dt [s] from a_prev
    (jerk_max 0: unlimited; a non-finite a_prev, no history: a_target)."""
    if jerk_max <= 0 or not math.isfinite(a_prev):
        return float(a_target)
    step = jerk_max * dt
    return float(min(max(a_target, a_prev - step), a_prev + step))


def drive_hysteresis(
    u: float, braking: bool, threshold: float, floor: float = -np.inf
) -> tuple[float, bool]:
    """(u_applied [N], braking'): the law's input u [N] after the drive
    hysteresis (module docstring). `braking`: whether the last applied
    input that was not coasting braked (u < 0); a driving u below
    `threshold` [N] after it is replaced by 0 and the state kept; u >=
    threshold, or any u without a braking history, is applied as is. Braking
    (u < 0) is always applied. threshold 0: off (u applied, the state
    tracked). `floor` [N]: the never-reverse input (`braking_input`), which
    u_applied never goes below: on an uphill, coasting (u = 0) would roll
    a slow robot backwards, so it holds there at the floor instead."""
    u = float(u)
    if u < 0.0:
        return u, True
    if braking and u < threshold:
        return max(0.0, float(floor)), True
    return u, False


def standstill(s_plan, s0, v0, depart_distance, brake, blocked):
    """The stopped state: for a plan from (s0 [m], v0 [m/s]) whose knots
    `s_plan` [m] travel less than `depart_distance` [m] over the horizon,
    from a start slower than `REST_SPEED`, the profile `brake(s0, v0)`
    (braking to rest, then at rest) if it is not `blocked(s)`; else None
    (the plan is followed; always None with depart_distance 0)."""
    if depart_distance <= 0 or v0 >= REST_SPEED:
        return None
    if float(s_plan[-1]) - s0 >= depart_distance:
        return None
    rest = brake(float(s0), float(v0))
    return None if blocked(rest[0]) else rest
