"""The skid bound's programs by their optimality conditions on active sets
(`plan.skid_solver: active_set`): the same v_skid as `SkidBoundProgram`, with
a Clarabel solve at a subset of the grid only.

At every grid point s the program ((11)-(16), docs/equations.md 2.2, steady
cornering sdd = 0) is

    min -sigma  s.t.  A(s) [X; sigma] = b(s)                (11)-(12)
                      g_i = |f_i| - eta F_i <= 0            (13) (so F_i >= 0)
                      lb_i <= e_i(s) . f_i <= ub_i           (15)
                      0 <= sigma <= V_max^2                  (16)

a convex program. Its solution is a smooth function of s between the points
where the set of active constraints changes, so:

1. every `stride`-th point (and the last) is solved by the program
   (`SkidBoundProgram`, Clarabel); its active constraints are read off the
   solution (slack below `ACTIVE_SLACK` relative);
2. every other point takes the active set and the solution of a nearest solved
   point as the start of Newton's method on the Karush-Kuhn-Tucker system of
   the program restricted to that active set (stationarity, the balance, the
   active constraints as equalities), vectorised over the points sharing the
   active set;
3. a Newton solution is accepted only if it *is* a KKT point of the full
   program: residuals at rounding level, every inactive constraint satisfied,
   every active inequality's multiplier >= 0, sigma > 0 and the active cones
   away from their apex (where g_i is not differentiable). For a convex
   program these conditions are sufficient: the point is optimal, and its
   sigma is the program's answer to rounding (more accurate than the
   interior-point solver's ~4e-8 relative);
4. a point that fails is tried from its other solved neighbour, then solved by
   the program, which also raises `SkidBoundError` where the program fails.

tests/test_skid_active_set.py compares the result with the programs on flat
ground, slopes and terrain grids. Free path acceleration (`sdd_free`) is left
to the programs.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.model.contact import ContactModel

# A constraint whose slack at a program's solution is below this (relative to
# its scale: eta F_i for a cone, the bound for an actuator, V_max^2 for the
# cap) is taken as active. Clarabel leaves active constraints ~1e-8 slack;
# a wrong guess is caught by the check in step 3.
ACTIVE_SLACK = 1e-5
# Acceptance of a Newton solution: the balance and the active constraints
# met to _RESIDUAL relative to the weight m g [N]; the stationarity of -sigma
# to _STATIONARITY (a dual residual r bounds sigma's error by about r times
# the range of the forces, ~1e2 N: 1e-7 m^2/s^2); multipliers >= _MULTIPLIER.
_RESIDUAL = 1e-10
_STATIONARITY = 1e-9
_MULTIPLIER = -1e-12
# The proximal regularisation of the KKT matrix (see `_newton`).
_DELTA = 1e-9
_NEWTON_STEPS = 12  # quadratic convergence from a neighbour takes 3-4
_HALVINGS = 8


class _Grid:
    """The programs' data on the grid: balance A (N, 6, nx), b (N, 6), rolling
    directions (N, n, 2), actuator bounds, and the variable layout."""

    def __init__(self, model: ContactModel, s: np.ndarray):
        robot, n = model.robot, model.n_w
        A_f, A_sigma, _A_sdd, b, rolling = model.balances(s)
        self.A = np.concatenate([A_f, A_sigma[..., None]], axis=2)
        self.b = b
        self.e = rolling
        self.lb, self.ub = model.actuator_bounds()
        self.fixed = self.lb == self.ub  # e_i . f_i = lb_i always
        self.n, self.nx = n, 3 * n + 1
        self.eta = float(robot.friction)
        self.cap = float(robot.top_speed) ** 2
        self.scale = max(float(np.abs(b).max()), 1.0)  # m g [N]

    # Constraint kinds, in this order: cones (n), upper bounds (n), lower
    # bounds (n), the cap (1); `fixed` wheels add equality rows.
    def slacks(self, k: np.ndarray, x: np.ndarray) -> np.ndarray:
        """(len(k), 3n + 1) -g of every inequality at points k, x (len(k), nx)."""
        n = self.n
        f = x[:, : 2 * n].reshape(-1, n, 2)
        F = x[:, 2 * n : 3 * n]
        u = np.einsum("kwa,kwa->kw", f, self.e[k])
        cone = self.eta * F - np.hypot(f[..., 0], f[..., 1])
        return np.concatenate(
            [cone, self.ub - u, u - self.lb, (self.cap - x[:, 3 * n])[:, None]], axis=1
        )

    def slack_scales(self) -> np.ndarray:
        n = self.n
        share = self.scale / n
        return np.concatenate(
            [
                np.full(n, self.eta * share),
                np.maximum(np.abs(self.ub), 1.0),
                np.maximum(np.abs(self.lb), 1.0),
                [self.cap],
            ]
        )


def _linear_rows(grid: _Grid, k, active):
    """The active constraints that are linear in x, at points k: (L (K, m_l,
    nx), l0 (m_l,)) with values L x - l0: per wheel the fixed-wheel equality
    or the active actuator bounds, then the cap, then each lifted wheel's
    F_i = f_it = f_ij = 0 (whose multipliers w must have -w in the dual
    cone, `_lifted_ok`). Formed once per Newton solve."""
    n, nx = grid.n, grid.nx
    K = len(k)
    e = grid.e[k]
    rows, offsets = [], []

    def row(cols, values, offset):
        L = np.zeros((K, nx))
        L[:, cols] = values
        rows.append(L)
        offsets.append(offset)

    for i in range(n):
        cols = slice(2 * i, 2 * i + 2)
        if grid.fixed[i]:
            row(cols, e[:, i], grid.lb[i])
            continue
        if active[n + i]:
            row(cols, e[:, i], grid.ub[i])
        if active[2 * n + i]:
            row(cols, -e[:, i], -grid.lb[i])
    if active[3 * n]:
        row(3 * n, 1.0, grid.cap)
    for i in range(n):
        if active[3 * n + 1 + i]:
            for col in (2 * n + i, 2 * i, 2 * i + 1):
                row(col, 1.0, 0.0)
    if not rows:
        return np.zeros((K, 0, nx)), np.zeros(0)
    return np.stack(rows, axis=1), np.array(offsets)


def _rows(grid: _Grid, k, x, active, lam, lin, hessian: bool):
    """Values g (K, m), gradients G (K, m, nx) of the active constraints at
    points k (the smooth cones first, then `lin`'s rows) and, with `hessian`,
    W (K, nx, nx), the Hessian of sum lam_j g_j (the cones' only)."""
    n, nx = grid.n, grid.nx
    K = len(k)
    cones = np.flatnonzero(active[:n])
    f = x[:, : 2 * n].reshape(K, n, 2)[:, cones]
    norm = np.hypot(f[..., 0], f[..., 1])
    u = f / norm[..., None]
    Gc = np.zeros((K, len(cones), nx))
    for j, i in enumerate(cones):
        Gc[:, j, 2 * i : 2 * i + 2] = u[:, j]
        Gc[:, j, 2 * n + i] = -grid.eta
    gc = norm - grid.eta * x[:, 2 * n + cones]
    L, l0 = lin
    g = np.concatenate([gc, np.einsum("kri,ki->kr", L, x) - l0], axis=1)
    G = np.concatenate([Gc, L], axis=1)
    W = None
    if hessian:
        W = np.zeros((K, nx, nx))
        eye = np.eye(2)
        for j, i in enumerate(cones):
            block = (eye - u[:, j, :, None] * u[:, j, None, :]) / norm[:, j, None, None]
            W[:, 2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = lam[:, j, None, None] * block
    return g, G, W


def _equality_multiplier_mask(grid: _Grid, active) -> np.ndarray:
    """(m,) True for rows whose multiplier has a sign (inequalities)."""
    n = grid.n
    mask = [True] * int(np.sum(active[:n]))
    for i in range(n):
        if grid.fixed[i]:
            mask.append(False)
            continue
        if active[n + i]:
            mask.append(True)
        if active[2 * n + i]:
            mask.append(True)
    if active[3 * n]:
        mask.append(True)
    mask += [False] * (3 * int(np.sum(active[3 * n + 1 :])))
    return np.array(mask, dtype=bool)


def _lifted_ok(grid: _Grid, lam, active) -> np.ndarray:
    """(K,) the lifted wheels' multipliers w = (w_F, w_t, w_j) (the last rows)
    have -w in the dual cone {(a, b): a >= eta |b|} of {eta F >= |f|}."""
    n = grid.n
    lifted = int(np.sum(active[3 * n + 1 :]))
    if lifted == 0:
        return np.ones(len(lam), dtype=bool)
    w = lam[:, lam.shape[1] - 3 * lifted :].reshape(len(lam), lifted, 3)
    margin = -w[..., 0] - grid.eta * np.hypot(w[..., 1], w[..., 2])
    return np.all(margin >= _MULTIPLIER, axis=1)


def _multipliers(grid: _Grid, k, x, active):
    """Least-squares (nu, lam) of the stationarity c + A^T nu + G^T lam = 0 at
    points k (the start of Newton's method)."""
    _, G, _ = _rows(grid, k, x, active, None, _linear_rows(grid, k, active), False)
    M = np.concatenate([grid.A[k], G], axis=1)  # (K, 6 + m, nx)
    c = np.zeros((len(k), grid.nx))
    c[:, -1] = -1.0
    sol = np.stack(
        [np.linalg.lstsq(M[j].T, -c[j], rcond=None)[0] for j in range(len(k))]
    )
    return sol[:, :6], sol[:, 6:]


def _kkt_residuals(grid: _Grid, k, x, nu, lam, active, lin, hessian=True):
    """Stationarity (K, nx), balance (K, 6) and active-constraint (K, m)
    residuals, with the active rows' values, gradients and Hessian."""
    g, G, W = _rows(grid, k, x, active, lam, lin, hessian)
    A = grid.A[k]
    r1 = np.einsum("kri,kr->ki", A, nu) + np.einsum("kri,kr->ki", G, lam)
    r1[:, -1] -= 1.0  # the gradient of the objective -sigma
    r2 = np.einsum("kri,ki->kr", A, x) - grid.b[k]
    return r1, r2, g, G, W


def _merit(grid: _Grid, r1, r2, g):
    """(K,) the largest residual, each scaled by its tolerance."""
    out = np.abs(r1).max(axis=1) / _STATIONARITY
    out = np.maximum(out, np.abs(r2).max(axis=1) / (_RESIDUAL * grid.scale))
    if g.shape[1]:
        out = np.maximum(out, np.abs(g).max(axis=1) / (_RESIDUAL * grid.scale))
    return out


def _newton(grid: _Grid, k, x, nu, lam, active):
    """Newton's method on the KKT system restricted to `active` at points k,
    from a neighbour's solution; returns (x, accepted (K,)).

    The forces of a friction-limited optimum are often not unique (four
    active cones, six balance rows and thirteen unknowns leave directions of
    zero curvature), so the KKT matrix is singular: each step solves it with
    a small proximal regularisation (+delta on the primal block, -delta on
    the dual one), which leaves the residuals it reduces exact, and the best
    iterate (smallest scaled residual) is kept.
    """
    nx = grid.nx
    signed = _equality_multiplier_mask(grid, active)
    m = len(signed)
    K = len(k)
    size = nx + 6 + m
    x, nu, lam = x.copy(), nu.copy(), lam.copy()
    L_all, l0 = _linear_rows(grid, k, active)
    r1, r2, g, _, _ = _kkt_residuals(
        grid, k, x, nu, lam, active, (L_all, l0), hessian=False
    )
    merit = _merit(grid, r1, r2, g)
    # Iterate only on the points not yet converged (merit: residual over its
    # tolerance) and still making progress.
    live = np.flatnonzero(merit > 1e-3)
    for _ in range(_NEWTON_STEPS):
        if len(live) == 0:
            break
        kl = k[live]
        lin = (L_all[live], l0)
        r1, r2, g, G, W = _kkt_residuals(
            grid, kl, x[live], nu[live], lam[live], active, lin
        )
        A = grid.A[kl]
        L = len(live)
        J = np.zeros((L, size, size))
        J[:, :nx, :nx] = W + _DELTA * np.eye(nx)
        J[:, :nx, nx : nx + 6] = np.swapaxes(A, 1, 2)
        J[:, :nx, nx + 6 :] = np.swapaxes(G, 1, 2)
        J[:, nx : nx + 6, :nx] = A
        J[:, nx + 6 :, :nx] = G
        J[:, nx:, nx:] -= _DELTA * np.eye(6 + m)
        rhs = -np.concatenate([r1, r2, g], axis=1)
        try:
            step = np.linalg.solve(J, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:  # a singular system: the programs decide
            merit[live] = np.inf
            break
        # Damped where the full step does not reduce the scaled residual (a
        # neighbour's solution may be far when v_skid changes fast).
        t = np.ones(L)
        pending = np.ones(L, dtype=bool)
        new_merit = np.full(L, np.inf)
        xs, nus, lams = x[live], nu[live], lam[live]
        xt, nut, lamt = xs.copy(), nus.copy(), lams.copy()
        for _ in range(_HALVINGS):
            xt[pending] = xs[pending] + t[pending, None] * step[pending, :nx]
            nut[pending] = nus[pending] + t[pending, None] * step[pending, nx : nx + 6]
            lamt[pending] = lams[pending] + t[pending, None] * step[pending, nx + 6 :]
            res = _kkt_residuals(grid, kl, xt, nut, lamt, active, lin, hessian=False)
            new_merit = _merit(grid, *res[:3])
            pending = ~(new_merit < merit[live])
            if not pending.any():
                break
            t = np.where(pending, 0.5 * t, t)
        moved = ~pending
        idx = live[moved]
        x[idx], nu[idx], lam[idx] = xt[moved], nut[moved], lamt[moved]
        merit[idx] = new_merit[moved]
        live = live[moved & (new_merit > 1e-3)]
    best = (x, nu, lam, merit)
    x, nu, lam, merit = best
    n = grid.n
    ok = np.isfinite(merit) & (merit <= 1.0)
    if m:
        ok &= np.all(lam[:, signed] >= _MULTIPLIER, axis=1)
        ok &= _lifted_ok(grid, lam, active)
    # The inactive constraints hold; sigma > 0 (its lower bound inactive);
    # active cones away from the apex, where |f_i| is differentiable.
    slack = grid.slacks(k, x)
    ok &= np.all(
        (slack >= -_RESIDUAL * grid.slack_scales()) | active[: 3 * n + 1], axis=1
    )
    ok &= x[:, -1] > 0.0
    n = grid.n
    f = x[:, : 2 * n].reshape(K, n, 2)
    norm = np.hypot(f[..., 0], f[..., 1])
    ok &= np.all((norm > 1e-9 * grid.scale) | ~active[:n], axis=1)
    return x, ok


def _cap_feasible(grid: _Grid, k, x0):
    """Whether sigma = V_max^2 is feasible at points k: the wheel forces of a
    neighbour's solution x0 (K, nx), moved by the least-norm change that meets
    this point's balance, satisfy every cone and actuator bound. Such a point
    attains the bound sigma <= V_max^2, so it is optimal (no KKT system: the
    forces are not unique while only the cap is active)."""
    n = grid.n
    x = x0.copy()
    x[:, -1] = grid.cap
    A = grid.A[k]
    r = np.einsum("kri,ki->kr", A, x) - grid.b[k]
    A_X = A[:, :, :-1]
    try:
        y = np.linalg.solve(A_X @ np.swapaxes(A_X, 1, 2), r[..., None])
    except np.linalg.LinAlgError:  # dependent balance rows: the programs decide
        return np.zeros(len(k), dtype=bool)
    x[:, :-1] -= (np.swapaxes(A_X, 1, 2) @ y)[..., 0]
    ok = np.abs(np.einsum("kri,ki->kr", A, x) - grid.b[k]).max(axis=1) <= (
        _RESIDUAL * grid.scale
    )
    ok &= np.all(grid.slacks(k, x)[:, : 3 * n] >= 0.0, axis=1)
    return ok


def skid_profile_active_set(
    program, s_grid, stride: int = 16, stats: dict | None = None
) -> np.ndarray:
    """v_skid [m/s] on `s_grid` [m] for `program` (a `SkidBoundProgram` with
    sdd fixed), solving it at every `stride`-th point (and the last) and by
    its KKT conditions elsewhere (see the module notes).

    `stats`, if given, receives the number of points answered by the program
    at the anchors ("anchors"), by a certified KKT point or the cap
    ("certified") and by the program after all ("fallback", with their
    indices in "fallback_points"). Raises `SkidBoundError` where a program
    fails.
    """
    s = np.asarray(s_grid, dtype=float).reshape(-1)
    N = len(s)
    grid = _Grid(program.model, s)
    anchors = np.unique(np.append(np.arange(0, N, max(int(stride), 1)), N - 1))
    # The programs are solved from the same coefficients as the rest (the
    # grid's vectorised balance): near a degenerate optimum v_skid moves by
    # ~1e-6 for a 1e-9 change of the coefficients (measured on the case
    # study), so rounding-level differences of the data matter.
    X_anchor = np.empty((len(anchors), grid.nx))
    v, X_anchor[:, :-1] = program.profile_with_forces(s[anchors])
    X_anchor[:, -1] = v * v
    scales = grid.slack_scales()
    active = grid.slacks(anchors, X_anchor) <= ACTIVE_SLACK * scales  # (A, 3n + 1)
    # A wheel carrying (almost) no load sits at its cone's apex: lifted.
    n = grid.n
    lifted = X_anchor[:, 2 * n : 3 * n] <= ACTIVE_SLACK * grid.scale / n
    active[:, :n] &= ~lifted
    active = np.concatenate([active, lifted], axis=1)  # (A, 4n + 1)
    # The lower bounds sigma >= 0, F_i >= 0 are not in the active sets: a
    # solution there is left to the program.
    sigma = np.full(N, np.nan)
    sigma[anchors] = X_anchor[:, -1]
    done = np.zeros(N, dtype=bool)
    done[anchors] = True
    nu_a, lam_a = {}, {}
    for j, k in enumerate(anchors):
        nu_a[j], lam_a[j] = _multipliers(grid, np.array([k]), X_anchor[[j]], active[j])
    # Each point's nearest anchor, then the other neighbour.
    pos = np.searchsorted(anchors, np.arange(N))
    right = np.minimum(pos, len(anchors) - 1)
    left = np.maximum(pos - 1, 0)
    nearer_left = np.abs(anchors[left] - np.arange(N)) <= np.abs(
        anchors[right] - np.arange(N)
    )
    first = np.where(nearer_left, left, right)
    second = np.where(nearer_left, right, left)
    newton_points = 0
    # Where a neighbour rides the cap, try the cap itself first.
    capped = np.flatnonzero(~done & active[first, 3 * n])
    if len(capped):
        ok = _cap_feasible(grid, capped, X_anchor[first[capped]])
        sigma[capped[ok]] = grid.cap
        done[capped[ok]] = True
        newton_points += int(ok.sum())
    for choice in (first, second):
        todo = np.flatnonzero(~done)
        if len(todo) == 0:
            break
        keys = {}
        for k in todo:
            j = int(choice[k])
            keys.setdefault(active[j].tobytes(), []).append((k, j))
        for members in keys.values():
            k = np.array([m[0] for m in members])
            j = np.array([m[1] for m in members])
            act = active[j[0]]
            nu0 = np.concatenate([nu_a[i] for i in j])
            lam0 = np.concatenate([lam_a[i] for i in j])
            x, ok = _newton(grid, k, X_anchor[j].copy(), nu0, lam0, act)
            sigma[k[ok]] = x[ok, -1]
            done[k[ok]] = True
            newton_points += int(ok.sum())
    fallback = np.flatnonzero(~done)
    if len(fallback):
        sigma[fallback] = program.profile(s[fallback]) ** 2
    if stats is not None:
        stats.update(
            anchors=len(anchors),
            certified=newton_points,
            fallback=len(fallback),
            fallback_points=fallback,
        )
    return np.sqrt(np.clip(sigma, 0.0, grid.cap))
