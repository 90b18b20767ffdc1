"""The optimal reference: earliest collision-free arrival with perfect knowledge.

Not a controller: given the true obstacle motions, search the s-t graph of the
same path dynamics M(s) vdot + a(s) v^2 + m g z'(s) = u (21), actuator range
-U2 <= u <= U1 and velocity band v_min(s) <= v <= v_max(s) as the controllers,
for the earliest time at which the robot can be at the goal (|s - s_f| <=
`arrival_tolerance_s`, v <= `arrival_tolerance_v`, the simulator's arrival
test) without ever touching an obstacle (signed distance > 0).

Search (breadth-first in time, vectorised with numpy):

* time layers of `layer_dt` <= 0.05 s; in each layer every kept state applies
  one of `controls` inputs evenly spaced in [-U2, U1], integrated over
  `substeps` sub-steps of h = layer_dt / substeps at constant acceleration
  (coefficients frozen over a sub-step), the speed clamped into the band after
  each sub-step (riding v_max(s) is what the band-edge input of the
  saturation (80) does; v >= 0: resting is allowed, reversing is not);
* a new state is kept only if the clearance holds at every sub-step: with
  the distance table D(t_m, s_i) (the exact signed distance, min over
  obstacles, on the fine times t_m = m h and an arc-length grid of
  `occupancy_ds`), it must satisfy

      D(t_m, s_i) - L_s |s - s_i| - (L_t(t_m) + L_s v_bar) h / 2 > 0,

  where L_s = 1 + max|theta'(s)| R_robot bounds |dd/ds| (a footprint point
  moves at most that far per metre of path), L_t(t) = max over obstacles of
  |v_obs| + |yaw rate| R_obs bounds |dd/dt|, and v_bar bounds the robot's
  speed within h / 2 of t_m. The signed distance is 1-Lipschitz in each
  footprint's motion, so the whole trajectory between sub-steps, not only the
  samples, has d > 0: nothing passes through an obstacle between two layers;
* states are merged per (ds, dv) cell (rest, v <= V_REST, is a cell of its
  own), keeping the one furthest along the path and the slowest one
  (hybrid-state pruning: the kept states are exact continuous states of the
  discrete-time dynamics, so the returned profile is realisable, but the
  search is complete only up to the cell size).

Outcome: `T_star`, the first sub-step time at which a state arrives;
`unavoidable` when at some layer no state survives (every speed profile
touches an obstacle within the horizon); `T_star` = NaN and `unavoidable`
False when states survive to the horizon without arriving (e.g. a stationary
obstacle on the path: stopping short of it is the right outcome).

Without obstacles the search reproduces the planner's T_opt within its
discretisation: it accelerates at U1 and rides the band like the planner, and
stops when v <= arrival_tolerance_v instead of at v = 0, which is earlier by
at most arrival_tolerance_v M_max / U2; the sub-step integration adds O(h)
(tests/test_campaign.py checks |T_star - T_opt| <= 2 h +
arrival_tolerance_v M_max / U2). In the last sub-steps before s_f the clamp
to v_max(s) = sqrt(2 b (s_f - s)) (infinite slope at s_f) implies braking
above U2 (up to ~40 % over one sub-step), which shortens T* by less than a
sub-step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pfs_drake.campaign.spec import ReferenceConfig
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.prediction.occupancy import pose_footprints, signed_distance_pairs

# Cells whose enclosing discs are this far apart [m] store the disc gap (a
# lower bound of the distance) instead of the exact distance: the search's
# margins are a few cm, far below it.
EXACT_BELOW = 0.3
# Speeds up to this are rest [m/s] (the band's v_min is 0 up to rounding).
V_REST = 1e-6


class DistanceTable:
    """Signed robot-obstacle distance (min over obstacles) on an s-t grid,
    computed lazily in blocks of rows (the search rarely needs the horizon).

    Attributes:
        t: (n_t,) times [s], uniform step h.
        s: (n_s,) arc lengths [m], uniform.
        d: (n_t, n_s) distance [m] (float32): exact where the enclosing discs
            are closer than EXACT_BELOW, else the disc gap (a lower bound);
            valid for rows below `filled`.
        L_s: bound of |dd/ds| [-].
        L_t: (n_t,) bound of |dd/dt| over [t_m - h, t_m + h] [m/s].
    """

    def __init__(self, offline: OfflinePlan, obstacles, t: np.ndarray, s: np.ndarray):
        path, robot = offline.path, offline.robot
        self.t, self.s = t, s
        x, y, theta = path.pose_2d(s)
        self._robot = pose_footprints(robot.footprint_polygon, x, y, theta)
        self.d = np.full((len(t), len(s)), np.inf, dtype=np.float32)
        self.filled = 0
        self._obstacles = []
        h = t[1] - t[0] if len(t) > 1 else 0.0
        self.L_t = np.zeros(len(t))
        for motion, polygon in obstacles:
            pose = motion.pose_at(t)
            posed = pose_footprints(polygon, pose[:, 0], pose[:, 1], pose[:, 2])
            self._obstacles.append(posed)
            # |v_obs(t)| is convex in t (constant acceleration): its max over
            # [t - h, t + h] is at an end.
            speed = np.maximum(
                np.linalg.norm(motion.velocity_at(np.maximum(t - h, 0.0)), axis=-1),
                np.linalg.norm(motion.velocity_at(t + h), axis=-1),
            )
            self.L_t = np.maximum(self.L_t, speed + abs(motion.yaw_rate) * posed.radius)
        self.L_s = 1.0 + float(np.abs(path.f(s)).max()) * self._robot.radius

    def fill(self, end: int) -> None:
        """Compute rows [filled, end)."""
        end = min(end, len(self.t))
        if end <= self.filled:
            return
        rows = slice(self.filled, end)
        robot = self._robot
        for posed in self._obstacles:
            diff = posed.centres[rows, None, :] - robot.centres[None, :, :]
            gap = np.hypot(diff[..., 0], diff[..., 1]) - (posed.radius + robot.radius)
            t_idx, s_idx = np.nonzero(gap < EXACT_BELOW)
            block = gap.astype(np.float32)
            if len(t_idx):
                block[t_idx, s_idx] = signed_distance_pairs(
                    robot, posed, s_idx, t_idx + self.filled
                )
            np.minimum(self.d[rows], block, out=self.d[rows])
        self.filled = end


def distance_table(offline: OfflinePlan, obstacles, t: np.ndarray, s: np.ndarray):
    """The full `DistanceTable` of `obstacles` ([(ObstacleMotion, ConvexPolygon)])
    on the times `t` [s] and arc lengths `s` [m] (both uniform)."""
    table = DistanceTable(offline, obstacles, t, s)
    table.fill(len(t))
    return table


@dataclass
class ReferenceResult:
    """What the reference search found.

    Attributes:
        T_star: earliest collision-free arrival [s]; NaN if none.
        unavoidable: no speed profile avoids contact within the horizon.
        arrived: a collision-free arrival exists (T_star finite).
        t, s, v: the best profile on the sub-step times [s, m, m/s]: to the
            arrival, else the history of the furthest surviving state at rest
            (or the furthest one) at the horizon, or at the last layer before
            none survived.
        u: (len(t) - 1,) the commanded input of each sub-step [N] (before the
            band clamp).
        layers: time layers searched; max_states: most states in a layer.
        wall_time_s: search time including the distance table [s].
        table: the `DistanceTable` (for figures).
    """

    T_star: float
    unavoidable: bool
    arrived: bool
    t: np.ndarray
    s: np.ndarray
    v: np.ndarray
    u: np.ndarray
    layers: int
    max_states: int
    wall_time_s: float
    table: DistanceTable | None = field(default=None, repr=False)


class _Dynamics:
    """Path coefficients and band on a uniform s grid (index lookups)."""

    def __init__(self, offline: OfflinePlan, s: np.ndarray):
        self.ds = s[1] - s[0]
        self.inv_ds = 1.0 / self.ds
        self.n = len(s)
        self.L = float(s[-1])
        M, a, gz = path_coefficients(offline.path, offline.robot, s)
        self.M, self.a, self.gz = M, a, gz
        self.sigma_max = offline.band.v_max_at(s) ** 2
        self.sigma_min = offline.band.v_min_at(s) ** 2
        self.v_max = np.sqrt(self.sigma_max)

    def index(self, s):
        # s is in [0, L]: rounding half up by truncation of s / ds + 0.5.
        return np.minimum((s * self.inv_ds + 0.5).astype(np.int64), self.n - 1)

    def band(self, s):
        """(v_min, v_max) at s [m/s], linear in sigma = v^2 between grid points
        (exact on the band's constant-force arcs)."""
        x = s * self.inv_ds
        i = np.minimum(x.astype(np.int64), self.n - 2)
        w = np.minimum(x - i, 1.0)
        hi = (1 - w) * self.sigma_max[i] + w * self.sigma_max[i + 1]
        lo = (1 - w) * self.sigma_min[i] + w * self.sigma_min[i + 1]
        return np.sqrt(lo), np.sqrt(hi)

    def step(self, s, v, u, h):
        """One sub-step at constant acceleration from (s, v) under u; the speed
        is clamped into [max(v_min, 0), v_max] at the new position."""
        i = self.index(s)
        acc = (u - self.a[i] * v * v - self.gz[i]) / self.M[i]
        v_new = np.maximum(v + acc * h, 0.0)
        s_new = np.minimum(s + 0.5 * (v + v_new) * h, self.L)
        v_lo, v_hi = self.band(s_new)
        clamped = np.minimum(v_new, v_hi)
        # The band's edge input brakes onto v_max: the position advances with
        # the clamped speed, and the clamp is re-evaluated there (a fixed
        # point, two iterations: near s_f, where v_max = sqrt(2 b (s_f - s)),
        # one would brake harder than the edge does).
        for _ in range(2):
            over = clamped < v_new
            s_new = np.where(
                over, np.minimum(s + 0.5 * (v + clamped) * h, self.L), s_new
            )
            v_lo, v_hi = self.band(s_new)
            clamped = np.minimum(v_new, v_hi)
        ok = clamped >= v_lo - 1e-9
        return s_new, np.maximum(clamped, v_lo), ok


def optimal_reference(
    offline: OfflinePlan,
    obstacles,
    horizon: float,
    config: ReferenceConfig | None = None,
    arrival_tolerance_s: float = 0.02,
    arrival_tolerance_v: float = 0.02,
    v_start: float = 0.0,
    keep_table: bool = False,
) -> ReferenceResult:
    """Search the earliest collision-free arrival; see the module docstring.

    Args:
        offline: the scenario's off-line plan (path, robot, profile, band).
        obstacles: [(ObstacleMotion, ConvexPolygon)], the true motions.
        horizon: search horizon [s] (the scenario's time limit).
        config: a `ReferenceConfig` (layers, sub-steps, cells, inputs).
        arrival_tolerance_s, arrival_tolerance_v: the arrival test [m, m/s].
        v_start: initial speed [m/s].
        keep_table: return the distance table (for the s-t figure).
    """
    cfg = config or ReferenceConfig()
    start = time.perf_counter()
    h = cfg.layer_dt / cfg.substeps
    n_layers = int(np.ceil(horizon / cfg.layer_dt))
    t_fine = np.arange(n_layers * cfg.substeps + 1) * h
    L = offline.path.length
    n_s = max(int(np.ceil(L / cfg.occupancy_ds)), 2) + 1
    s_grid = np.linspace(0.0, L, n_s)
    table = DistanceTable(offline, obstacles, t_fine, s_grid)
    dyn = _Dynamics(offline, s_grid)
    robot = offline.robot
    controls = np.linspace(-robot.U2, robot.U1, cfg.controls)
    a_max = robot.U1 / float(dyn.M.min())
    n_v = int(np.ceil(float(dyn.v_max.max()) / cfg.dv)) + 2
    static = all(
        not np.any(m.velocity) and not np.any(m.acceleration) and m.yaw_rate == 0
        for m, _ in obstacles
    )

    def clear(m, s, v):
        i = dyn.index(s)
        margin = (table.L_t[m] + table.L_s * (v + 0.5 * a_max * h)) * 0.5 * h
        return table.d[m, i] - table.L_s * np.abs(s - s_grid[i]) - margin > 0.0

    if static and obstacles and not keep_table:
        # Time-invariant occupancy: if some s is blocked for ever, no arrival
        # exists, and resting at the start avoids contact iff it is clear.
        table.fill(1)
        d0 = table.d[0] - 0.5 * table.L_s * cfg.occupancy_ds
        if np.any(d0 <= 0.0):
            return ReferenceResult(
                T_star=np.nan,
                unavoidable=bool(not clear(0, np.zeros(1), np.zeros(1))[0]),
                arrived=False,
                t=np.zeros(1),
                s=np.zeros(1),
                v=np.zeros(1),
                u=np.zeros(0),
                layers=0,
                max_states=1,
                wall_time_s=time.perf_counter() - start,
            )
    S, V = np.array([0.0]), np.array([float(v_start)])
    history = []  # per layer: (parent index, control index) of each state
    states = [(S, V)]
    T_star, arrived_at, unavoidable = np.nan, None, False
    max_states = 1
    if not clear(0, S, V)[0]:
        unavoidable = True
    layers = 0
    block = 20 * cfg.substeps  # distance rows per fill: one second of layers
    table.fill(1)
    while not unavoidable and layers < n_layers:
        if (layers + 1) * cfg.substeps >= table.filled:
            table.fill(table.filled + block)
        n = len(S)
        parent = np.repeat(np.arange(n), len(controls))
        control = np.tile(np.arange(len(controls)), n)
        s, v, u = S[parent], V[parent], controls[control]
        alive = np.ones(len(s), dtype=bool)
        arrival_sub = np.full(len(s), -1)
        for q in range(1, cfg.substeps + 1):
            s, v, ok = dyn.step(s, v, u, h)
            m = layers * cfg.substeps + q
            alive &= ok & clear(m, s, v)
            at_goal = (
                alive
                & (np.abs(s - L) <= arrival_tolerance_s)
                & (v <= arrival_tolerance_v)
                & (arrival_sub < 0)
            )
            arrival_sub[at_goal] = q
        layers += 1
        if np.any(arrival_sub > 0):
            q_best = int(arrival_sub[arrival_sub > 0].min())
            k = int(np.flatnonzero(arrival_sub == q_best)[0])
            T_star = float(t_fine[(layers - 1) * cfg.substeps + q_best])
            history.append((parent[k : k + 1], control[k : k + 1]))
            states.append((s[k : k + 1], v[k : k + 1]))
            arrived_at = (0, q_best)
            break
        if not np.any(alive):
            unavoidable = True
            break
        s, v, parent, control = s[alive], v[alive], parent[alive], control[alive]
        # At most two states per (ds, dv) cell: the furthest along the path
        # (then fastest), and the slowest (then furthest). With only the first,
        # a braking state always loses to its coasting sibling in the same
        # cell, and braking to rest is lost; rest (v <= V_REST) is a cell of
        # its own so that a waiting state is kept too.
        v_cell = np.where(
            v > V_REST, 1 + np.minimum(np.floor(v / cfg.dv).astype(np.int64), n_v), 0
        )
        cell = (np.floor(s / cfg.ds).astype(np.int64)) * (n_v + 2) + v_cell
        order = np.lexsort((-v, -s, cell))
        _, first = np.unique(cell[order], return_index=True)
        slow = np.lexsort((-s, v, cell))
        _, first_slow = np.unique(cell[slow], return_index=True)
        keep = np.union1d(order[first], slow[first_slow])
        new_S, new_V = s[keep], v[keep]
        if (
            static
            and len(new_S) == len(S)
            and np.array_equal(new_S, S)
            and np.array_equal(new_V, V)
        ):
            # Nothing moves any more and the obstacles are static: the next
            # layers would repeat this one, so no arrival will ever be found.
            history.append((parent[keep], control[keep]))
            states.append((new_S, new_V))
            break
        S, V = new_S, new_V
        history.append((parent[keep], control[keep]))
        states.append((S, V))
        max_states = max(max_states, len(S))

    # Reconstruct the profile: back through the parents, then re-integrate.
    if arrived_at is not None:
        k_state = 0
    else:
        # The furthest state at rest (where the robot waits), else the furthest.
        S_end, V_end = states[-1]
        resting = V_end <= V_REST
        key = np.where(resting, S_end, S_end - 2.0 * L) if np.any(resting) else S_end
        k_state = int(np.argmax(key)) if len(S_end) else 0
    seq = []
    for parents, ctrls in reversed(history):
        seq.append(int(ctrls[k_state]))
        k_state = int(parents[k_state])
    seq.reverse()
    ts, ss, vs, us = [0.0], [0.0], [float(v_start)], []
    s1, v1 = np.array([0.0]), np.array([float(v_start)])
    for layer, c in enumerate(seq):
        last = layer == len(seq) - 1 and arrived_at is not None
        n_sub = arrived_at[1] if last else cfg.substeps
        for q in range(1, n_sub + 1):
            s1, v1, _ = dyn.step(s1, v1, np.array([controls[c]]), h)
            ts.append(float(t_fine[layer * cfg.substeps + q]))
            ss.append(float(s1[0]))
            vs.append(float(v1[0]))
            us.append(float(controls[c]))
    return ReferenceResult(
        T_star=T_star,
        unavoidable=unavoidable,
        arrived=bool(np.isfinite(T_star)),
        t=np.array(ts),
        s=np.array(ss),
        v=np.array(vs),
        u=np.array(us),
        layers=layers,
        max_states=max_states,
        wall_time_s=time.perf_counter() - start,
        table=_filled(table) if keep_table else None,
    )


def _filled(table: DistanceTable) -> DistanceTable:
    table.fill(len(table.t))
    return table
