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
        self._present = []
        for motion, polygon in obstacles:
            pose = motion.pose_at(t)
            posed = pose_footprints(polygon, pose[:, 0], pose[:, 1], pose[:, 2])
            self._obstacles.append(posed)
            present, speed, yaw_rate = _motion_bounds(motion, t, h)
            self._present.append(present)
            bound = speed + yaw_rate * posed.radius
            # present None: always there (np.where(None, ...) would be 0).
            if present is not None:
                bound = np.where(present, bound, 0.0)
            self.L_t = np.maximum(self.L_t, bound)
        self.L_s = 1.0 + float(np.abs(path.f(s)).max()) * self._robot.radius

    def fill(self, end: int) -> None:
        """Compute rows [filled, end)."""
        end = min(end, len(self.t))
        if end <= self.filled:
            return
        rows = slice(self.filled, end)
        robot = self._robot
        for posed, present in zip(self._obstacles, self._present):
            diff = posed.centres[rows, None, :] - robot.centres[None, :, :]
            gap = np.hypot(diff[..., 0], diff[..., 1]) - (posed.radius + robot.radius)
            if present is not None:
                gap[~present[rows]] = np.inf  # absent: no distance to it
            t_idx, s_idx = np.nonzero(gap < EXACT_BELOW)
            block = gap.astype(np.float32)
            if len(t_idx):
                block[t_idx, s_idx] = signed_distance_pairs(
                    robot, posed, s_idx, t_idx + self.filled
                )
            np.minimum(self.d[rows], block, out=self.d[rows])
        self.filled = end


def _motion_bounds(motion, t: np.ndarray, h: float):
    """(present, speed, yaw_rate) on the fine times t [s] of step h [s]:
    where the obstacle counts (None: always), and bounds of its speed [m/s]
    and |yaw rate| [rad/s] over [t - h, t + h].

    Constant acceleration: |v(t)| is convex in t, its max over the interval
    is at an end; the yaw rate is constant.

    A recorded obstacle (`TrajectoryMotion`, lifetime [t_0, t_N)) counts at
    t_m when it is present anywhere in [t_m - h/2, t_m + h/2], the span the
    clearance test at t_m covers (module docstring): at a t_m just before
    t_0 its placeholder pose is the first sample's, which is within
    L_t h / 2 of every pose in that span, so the Lipschitz margin still
    holds. Its rates are bounded from the interpolant: cubic Hermite
    segments have accelerations linear in t, so |a| and |yaw acceleration|
    are at most their largest value at a segment's ends, A, and the rate over
    the interval at most the rate at the clipped t plus A h; first-order
    hold segments have constant rates that jump at the samples: the largest
    segment rate bounds them."""
    if getattr(motion, "lifetime", None) is None:
        speed = np.maximum(
            np.linalg.norm(motion.velocity_at(np.maximum(t - h, 0.0)), axis=-1),
            np.linalg.norm(motion.velocity_at(t + h), axis=-1),
        )
        return None, speed, np.full(len(t), abs(motion.yaw_rate))
    t_0, t_n = motion.lifetime
    present = (t + 0.5 * h >= t_0) & (t - 0.5 * h < t_n)
    samples = motion.samples
    dt = np.diff(samples[:, 0])
    rates = np.diff(samples[:, 1:], axis=0) / dt[:, None]
    if motion.interpolation == "first_order_hold":
        speed = np.full(len(t), float(np.linalg.norm(rates[:, :2], axis=1).max()))
        return present, speed, np.full(len(t), float(np.abs(rates[:, 2]).max()))
    pose = motion.trajectory(0.0)
    rate, acc = pose.derivative(1), pose.derivative(2)
    # Each segment's ends, just inside it (Drake evaluates a break point on
    # the segment to its right).
    inset = 1e-9 * dt
    ends = np.concatenate([samples[:-1, 0] + inset, samples[1:, 0] - inset])
    a = acc.vector_values(ends)
    a_lin = float(np.linalg.norm(a[:2], axis=0).max())
    a_yaw = float(np.abs(a[2]).max())
    clipped = np.clip(t, t_0, t_n - inset[-1])
    r = rate.vector_values(clipped)
    speed = np.linalg.norm(r[:2], axis=0) + a_lin * h
    return present, speed, np.abs(r[2]) + a_yaw * h


def distance_table(offline: OfflinePlan, obstacles, t: np.ndarray, s: np.ndarray):
    """The full `DistanceTable` of `obstacles` ([(ObstacleMotion, ConvexPolygon)])
    on the times `t` [s] and arc lengths `s` [m] (both uniform)."""
    table = DistanceTable(offline, obstacles, t, s)
    table.fill(len(t))
    return table


def reference_table(
    offline: OfflinePlan, obstacles, horizon: float, config: ReferenceConfig
) -> DistanceTable:
    """The search's `DistanceTable` (unfilled) of `obstacles` for a horizon
    [s]: times every layer_dt / substeps, arc lengths every <= occupancy_ds
    (for a figure that draws the occupancy without searching again)."""
    h = config.layer_dt / config.substeps
    n_layers = int(np.ceil(horizon / config.layer_dt))
    t_fine = np.arange(n_layers * config.substeps + 1) * h
    L = offline.path.length
    n_s = max(int(np.ceil(L / config.occupancy_ds)), 2) + 1
    return DistanceTable(offline, obstacles, t_fine, np.linspace(0.0, L, n_s))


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
        progress: the arc length reached [m]: the path's length when it
            arrives, else the furthest surviving state of the last layer
            searched (NaN when a time-invariant blockade ended the search
            before it started).
        layers: time layers searched; max_states: most states in a layer.
        wall_time_s: search time including the distance table [s].
        table: the `DistanceTable` (for figures), with `keep_table`: filled
            as far as the search needed (`table.fill(n)` computes rows to n).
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
    progress: float = np.nan
    table: DistanceTable | None = field(default=None, repr=False)


class _Dynamics:
    """Path coefficients and band on a uniform s grid (index lookups).

    The hot loop of the search: every array operation here runs on all the
    candidate states of a layer (~20,000), five times per layer. The
    arithmetic is written once and evaluated on subsets where only a subset
    can change (the band clamp's fixed point), so the results do not depend
    on how much of it is skipped.
    """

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
        # v_min = 0 everywhere (the usual band): the lower edge is 0 exactly,
        # so its interpolation, the feasibility test and the clamp to it are
        # skipped (they would give 0, True and the speed itself).
        self.zero_floor = not np.any(self.sigma_min)

    def index(self, s):
        # s is in [0, L]: rounding half up by truncation of s / ds + 0.5.
        return np.minimum((s * self.inv_ds + 0.5).astype(np.int64), self.n - 1)

    def _weights(self, s):
        x = s * self.inv_ds
        i = np.minimum(x.astype(np.int64), self.n - 2)
        return i, np.minimum(x - i, 1.0)

    def v_hi(self, s):
        """v_max at s [m/s], linear in sigma = v^2 between grid points (exact
        on the band's constant-force arcs)."""
        i, w = self._weights(s)
        return np.sqrt((1 - w) * self.sigma_max[i] + w * self.sigma_max[i + 1])

    def v_lo(self, s):
        """v_min at s [m/s], interpolated like `v_hi`."""
        if self.zero_floor:
            return np.zeros_like(s)
        i, w = self._weights(s)
        return np.sqrt((1 - w) * self.sigma_min[i] + w * self.sigma_min[i + 1])

    def band(self, s):
        """(v_min, v_max) at s [m/s] (see `v_hi`)."""
        return self.v_lo(s), self.v_hi(s)

    def step(self, s, v, u, h, i=None):
        """One sub-step at constant acceleration from (s, v) under u; the speed
        is clamped into [max(v_min, 0), v_max] at the new position. `i`:
        `index(s)` if the caller has it. Returns (s_new, v_new, ok): ok is
        False where the clamped speed is below v_min (no feasible speed)."""
        if i is None:
            i = self.index(s)
        acc = (u - self.a[i] * v * v - self.gz[i]) / self.M[i]
        v_new = np.maximum(v + acc * h, 0.0)
        s_new = np.minimum(s + 0.5 * (v + v_new) * h, self.L)
        clamped = np.minimum(v_new, self.v_hi(s_new))
        # The band's edge input brakes onto v_max: the position advances with
        # the clamped speed, and the clamp is re-evaluated there (a fixed
        # point, two iterations: near s_f, where v_max = sqrt(2 b (s_f - s)),
        # one would brake harder than the edge does). Only the entries still
        # clamped can change, so only they are re-evaluated.
        sub = np.flatnonzero(clamped < v_new)
        for _ in range(2):
            if not len(sub):
                break
            s_sub = np.minimum(s[sub] + 0.5 * (v[sub] + clamped[sub]) * h, self.L)
            c_sub = np.minimum(v_new[sub], self.v_hi(s_sub))
            s_new[sub] = s_sub
            clamped[sub] = c_sub
            sub = sub[c_sub < v_new[sub]]
        if self.zero_floor:
            # clamped >= 0 = v_min: always feasible, and max(clamped, 0) is it.
            return s_new, clamped, None
        v_lo = self.v_lo(s_new)
        ok = clamped >= v_lo - 1e-9
        return s_new, np.maximum(clamped, v_lo), ok


def _cell_leaders(cell, s, v, small: bool):
    """Indices (sorted) of the states kept by the cell merge: per cell, the
    furthest along the path (ties: the fastest, then the lowest index) and
    the slowest (ties: the furthest, then the lowest index).

    Equal to the union of the first entries per cell of
    `np.lexsort((-v, -s, cell))` and `np.lexsort((-s, v, cell))`, computed
    with one stable sort of the integer cells (a radix sort when they fit in
    16 bits, `small`) and segment reductions (tests/test_campaign.py checks
    it against the lexsorts)."""
    order = np.argsort(cell.astype(np.int16) if small else cell, kind="stable")
    c = cell[order]
    new = np.empty(len(c), dtype=bool)
    new[0] = True
    np.not_equal(c[1:], c[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    seg = np.cumsum(new) - 1
    so, vo = s[order], v[order]
    keep = np.zeros(len(c), dtype=bool)

    def first(pick):
        # The first picked entry of each segment (stable order: lowest index).
        pos = np.flatnonzero(pick)
        head = np.empty(len(pos), dtype=bool)
        head[0] = True
        np.not_equal(seg[pos[1:]], seg[pos[:-1]], out=head[1:])
        keep[order[pos[head]]] = True

    s_max = np.maximum.reduceat(so, starts)[seg]
    far = so == s_max
    v_far = np.maximum.reduceat(np.where(far, vo, -np.inf), starts)[seg]
    first(far & (vo == v_far))
    v_min = np.minimum.reduceat(vo, starts)[seg]
    slow = vo == v_min
    s_slow = np.maximum.reduceat(np.where(slow, so, -np.inf), starts)[seg]
    first(slow & (so == s_slow))
    return np.flatnonzero(keep)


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
        keep_table: return the distance table (for the s-t figure; not
            filled beyond the rows the search read).
    """
    cfg = config or ReferenceConfig()
    start = time.perf_counter()
    h = cfg.layer_dt / cfg.substeps
    n_layers = int(np.ceil(horizon / cfg.layer_dt))
    L = offline.path.length
    table = reference_table(offline, obstacles, horizon, cfg)
    t_fine, s_grid = table.t, table.s
    dyn = _Dynamics(offline, s_grid)
    robot = offline.robot
    controls = np.linspace(-robot.U2, robot.U1, cfg.controls)
    a_max = robot.U1 / float(dyn.M.min())
    n_v = int(np.ceil(float(dyn.v_max.max()) / cfg.dv)) + 2
    static = all(
        getattr(m, "lifetime", None) is None
        and not np.any(m.velocity)
        and not np.any(m.acceleration)
        and m.yaw_rate == 0
        for m, _ in obstacles
    )

    def clear(m, s, v):
        """(clear, index(s)): the Lipschitz-margin clearance test at fine time
        m (module docstring), and the grid index of s (the next step's)."""
        i = dyn.index(s)
        margin = (table.L_t[m] + table.L_s * (v + 0.5 * a_max * h)) * 0.5 * h
        return table.d[m, i] - table.L_s * np.abs(s - s_grid[i]) - margin > 0.0, i

    if static and obstacles and not keep_table:
        # Time-invariant occupancy: if some s is blocked for ever, no arrival
        # exists, and resting at the start avoids contact iff it is clear.
        table.fill(1)
        d0 = table.d[0] - 0.5 * table.L_s * cfg.occupancy_ds
        if np.any(d0 <= 0.0):
            return ReferenceResult(
                T_star=np.nan,
                unavoidable=bool(not clear(0, np.zeros(1), np.zeros(1))[0][0]),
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
    if not clear(0, S, V)[0][0]:
        unavoidable = True
    layers = 0
    block = 20 * cfg.substeps  # distance rows per fill: one second of layers
    table.fill(1)
    n_c = len(controls)
    # The merge's cells fit in 16 bits (a radix sort) for the usual specs.
    small = (int(np.floor(L / cfg.ds)) + 1) * (n_v + 2) <= np.iinfo(np.int16).max
    # Candidates with s below this cannot pass the arrival test (a superset
    # test, cheap; the exact one runs on the few above it).
    near_goal = L - 2.0 * arrival_tolerance_s - 1e-9
    while not unavoidable and layers < n_layers:
        if (layers + 1) * cfg.substeps >= table.filled:
            table.fill(table.filled + block)
        # Candidate c is state c // n_c under control c % n_c.
        s, v = np.repeat(S, n_c), np.repeat(V, n_c)
        u = np.tile(controls, len(S))
        i = dyn.index(s)
        alive = np.ones(len(s), dtype=bool)
        arrival = None
        for q in range(1, cfg.substeps + 1):
            s, v, ok = dyn.step(s, v, u, h, i)
            m = layers * cfg.substeps + q
            free, i = clear(m, s, v)
            alive &= free if ok is None else ok & free
            near = np.flatnonzero(s >= near_goal)
            if len(near):
                sn, vn = s[near], v[near]
                at_goal = (
                    alive[near]
                    & (np.abs(sn - L) <= arrival_tolerance_s)
                    & (vn <= arrival_tolerance_v)
                )
                if np.any(at_goal):
                    # The first sub-step with an arrival decides the layer:
                    # T* is its time, the lowest-numbered arriving candidate
                    # its profile.
                    arrival = (int(near[np.flatnonzero(at_goal)[0]]), q)
                    break
        layers += 1
        if arrival is not None:
            k, q_best = arrival
            T_star = float(t_fine[(layers - 1) * cfg.substeps + q_best])
            history.append((np.array([k // n_c]), np.array([k % n_c])))
            states.append((s[k : k + 1], v[k : k + 1]))
            arrived_at = (0, q_best)
            break
        if not np.any(alive):
            unavoidable = True
            break
        cand = np.flatnonzero(alive)
        s, v = s[cand], v[cand]
        # At most two states per (ds, dv) cell: the furthest along the path
        # (then fastest), and the slowest (then furthest). With only the first,
        # a braking state always loses to its coasting sibling in the same
        # cell, and braking to rest is lost; rest (v <= V_REST) is a cell of
        # its own so that a waiting state is kept too.
        v_cell = np.where(
            v > V_REST, 1 + np.minimum(np.floor(v / cfg.dv).astype(np.int64), n_v), 0
        )
        cell = (np.floor(s / cfg.ds).astype(np.int64)) * (n_v + 2) + v_cell
        keep = _cell_leaders(cell, s, v, small)
        new_S, new_V = s[keep], v[keep]
        kept = cand[keep]
        parents, ctrls = kept // n_c, kept % n_c
        if (
            static
            and len(new_S) == len(S)
            and np.array_equal(new_S, S)
            and np.array_equal(new_V, V)
        ):
            # Nothing moves any more and the obstacles are static: the next
            # layers would repeat this one, so no arrival will ever be found.
            history.append((parents, ctrls))
            states.append((new_S, new_V))
            break
        S, V = new_S, new_V
        history.append((parents, ctrls))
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
        progress=float(L) if arrived_at is not None else float(states[-1][0].max()),
        t=np.array(ts),
        s=np.array(ss),
        v=np.array(vs),
        u=np.array(us),
        layers=layers,
        max_states=max_states,
        wall_time_s=time.perf_counter() - start,
        table=table if keep_table else None,
    )


def scenario_reference(
    scenario,
    offline: OfflinePlan,
    config: ReferenceConfig | None = None,
    obstacles=None,
    keep_table: bool = False,
) -> ReferenceResult:
    """`optimal_reference` of a scenario as its run is judged: horizon its
    time limit [s], its arrival tolerances [m, m/s] and start speed [m/s];
    obstacles its true motions (`build_obstacles`) unless given."""
    from pfs_drake.scenario import build_obstacles

    sim = scenario.simulator
    return optimal_reference(
        offline,
        build_obstacles(scenario) if obstacles is None else obstacles,
        sim.time_limit,
        config,
        arrival_tolerance_s=sim.arrival_tolerance_s,
        arrival_tolerance_v=sim.arrival_tolerance_v,
        v_start=scenario.plan.v_start,
        keep_table=keep_table,
    )
