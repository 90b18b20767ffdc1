"""The feasible velocity band along the path ((34)-(38), Fig. 4; docs/equations.md 2.5).

Everything here works on arrays sampled on an arc-length grid, so the module does
not depend on how the path, the robot or the skid bound were computed. A
`PathProfile` bundles the samples; `velocity_band` returns the band
`0 <= v_min(s) <= v <= v_max(s)`.

With `sigma = v^2` the path dynamics (21)/(31) `M vdot + a v^2 + m g z' = u`
become, for a constant force `u`,

    sigma' = 2 (u - m g z') / M - (2 a / M) sigma           (docs/equations.md 2.5)

which is LINEAR in sigma. On each grid interval the coefficients are frozen at
the interval mean (the midpoint value to second order) and the linear ODE is
solved exactly, forwards or backwards; see `SigmaSteps`. Units: metres, seconds,
kilograms, newtons; sigma in m^2/s^2.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np

# Below this |x| the series 1 + x/2 + x^2/6 of expm1(x)/x is exact to double
# precision (the next term, x^3/24, is < 5e-17), and it avoids 0/0 at x = 0.
_PSI_SERIES_BELOW = 1e-5

VMaxMode = Literal["controllable", "paper"]


def _psi(x: np.ndarray) -> np.ndarray:
    """expm1(x) / x, its removable singularity at x = 0 filled in (dimensionless)."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < _PSI_SERIES_BELOW
    safe = np.where(small, 1.0, x)
    return np.where(small, 1.0 + x / 2.0 + x * x / 6.0, np.expm1(safe) / safe)


def _as_readonly_vector(name: str, value) -> np.ndarray:
    array = np.array(value, dtype=float, copy=True)
    if array.ndim != 1:
        raise ValueError(f"{name}: must be a 1-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: must be finite")
    array.setflags(write=False)
    return array


def _as_scalar(name: str, value) -> float:
    scalar = float(value)
    if not np.isfinite(scalar):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return scalar


@dataclass(frozen=True, eq=False)
class PathProfile:
    """The path dynamics and limits sampled on an arc-length grid.

    Attributes:
        s: (N,) strictly increasing grid, s[0] = 0, s[-1] = s_f [m].
        M: (N,) generalized mass M(s) = m + I_c f^2 > 0 [kg].
        a: (N,) a(s) = M'(s) / 2 [kg/m].
        gravity_force: (N,) m g z'(s) [N].
        v_skid: (N,) skid bound, already capped by V_max, >= 0 [m/s].
        U1: largest accelerating generalized force, > 0 [N].
        U2: largest decelerating generalized force, > 0 [N]; the input set is
            -U2 <= u <= U1.
        v_0: speed at s = 0, >= 0 [m/s].
        v_f: speed at s = s_f, >= 0 [m/s].

    The arrays are copied and made read-only. Raises ValueError naming the field
    for a malformed input.
    """

    s: np.ndarray
    M: np.ndarray
    a: np.ndarray
    gravity_force: np.ndarray
    v_skid: np.ndarray
    U1: float
    U2: float
    v_0: float = 0.0
    v_f: float = 0.0

    def __post_init__(self):
        for name in ("s", "M", "a", "gravity_force", "v_skid"):
            array = _as_readonly_vector(name, getattr(self, name))
            object.__setattr__(self, name, array)
        for name in ("U1", "U2", "v_0", "v_f"):
            object.__setattr__(self, name, _as_scalar(name, getattr(self, name)))
        n = self.s.size
        if n < 2:
            raise ValueError(f"s: needs at least 2 grid points, got {n}")
        for name in ("M", "a", "gravity_force", "v_skid"):
            if getattr(self, name).size != n:
                raise ValueError(
                    f"{name}: length {getattr(self, name).size} does not match "
                    f"len(s) = {n}"
                )
        if self.s[0] != 0.0:
            raise ValueError(f"s: must start at 0, got s[0] = {self.s[0]}")
        steps = np.diff(self.s)
        if np.any(steps <= 0.0):
            i = int(np.argmax(steps <= 0.0))
            raise ValueError(
                f"s: must be strictly increasing, but s[{i + 1}] = {self.s[i + 1]} "
                f"<= s[{i}] = {self.s[i]}"
            )
        if np.any(self.M <= 0.0):
            i = int(np.argmax(self.M <= 0.0))
            raise ValueError(f"M: must be positive, got M[{i}] = {self.M[i]}")
        if np.any(self.v_skid < 0.0):
            i = int(np.argmax(self.v_skid < 0.0))
            raise ValueError(
                f"v_skid: must be >= 0, got v_skid[{i}] = {self.v_skid[i]}"
            )
        for name in ("U1", "U2"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name}: must be positive, got {getattr(self, name)}")
        for name in ("v_0", "v_f"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")
        if self.v_f > self.v_skid[-1]:
            raise ValueError(
                f"v_f: {self.v_f} m/s exceeds the skid bound v_skid[-1] = "
                f"{self.v_skid[-1]} m/s at s_f"
            )

    @property
    def s_f(self) -> float:
        """Path length [m]."""
        return float(self.s[-1])

    @property
    def num_points(self) -> int:
        """Number of grid points N."""
        return int(self.s.size)


class SigmaSteps:
    """Exact one-interval maps of sigma = v^2 under a constant force.

    On interval i, [s_i, s_{i+1}] of length h_i, the coefficients of
    sigma' = A - B sigma are frozen at the interval means
    (A = 2 (u - gz_bar) / M_bar, B = 2 a_bar / M_bar), and the linear ODE is solved
    in closed form: sigma(h) = sigma_inf + (sigma0 - sigma_inf) exp(-B h). Written
    with psi(x) = expm1(x)/x so that B -> 0 (straight path, constant M) is exact
    rather than 0/0:

        forward:  sigma_{i+1} = exp(-B h) sigma_i     + A h psi(-B h)
        backward: sigma_i     = exp(+B h) sigma_{i+1} - A h psi(+B h)

    Both maps are affine in sigma with a positive gain, hence monotone: that is
    what makes the sweeps in `velocity_band` and the planner exact for the
    frozen-coefficient model.
    """

    def __init__(self, profile: PathProfile):
        self.h = np.diff(profile.s)  # m
        self.M_bar = 0.5 * (profile.M[:-1] + profile.M[1:])  # kg
        self.a_bar = 0.5 * (profile.a[:-1] + profile.a[1:])  # kg/m
        gz = profile.gravity_force
        self.gz_bar = 0.5 * (gz[:-1] + gz[1:])  # N
        bh = 2.0 * self.a_bar / self.M_bar * self.h  # dimensionless
        self.forward_gain = np.exp(-bh)
        self.backward_gain = np.exp(bh)
        # d(sigma_end)/d(u) for each direction: sigma changes by this much per newton.
        self.forward_per_newton = 2.0 * self.h * _psi(-bh) / self.M_bar  # m^2/s^2/N
        self.backward_per_newton = -2.0 * self.h * _psi(bh) / self.M_bar  # m^2/s^2/N

    def forward_offset(self, u: float) -> np.ndarray:
        """(N-1,) offset of the forward map under force u [N] -> [m^2/s^2]."""
        return (u - self.gz_bar) * self.forward_per_newton

    def backward_offset(self, u: float) -> np.ndarray:
        """(N-1,) offset of the backward map under force u [N] -> [m^2/s^2]."""
        return (u - self.gz_bar) * self.backward_per_newton

    def interval_force(self, sigma_start, sigma_end) -> np.ndarray:
        """(N-1,) the constant force [N] that carries sigma_start to sigma_end.

        Inverts the forward map, which is affine in u; sigma in m^2/s^2.
        """
        sigma_start = np.asarray(sigma_start, dtype=float)
        sigma_end = np.asarray(sigma_end, dtype=float)
        return (
            self.gz_bar
            + (sigma_end - self.forward_gain * sigma_start) / self.forward_per_newton
        )


def integrate_sigma(
    profile: PathProfile,
    u: float,
    sigma_start: float,
    *,
    direction: Literal["forward", "backward"],
) -> np.ndarray:
    """The uncapped arc sigma(s) = v(s)^2 [m^2/s^2] under a constant force u [N].

    `direction="forward"` starts at s[0] with sigma_start, `"backward"` at s[-1].
    The arc is neither capped nor clipped: a negative value means the arc does not
    reach that grid point (the robot would stop before it). Returns an (N,) array.
    """
    steps = SigmaSteps(profile)
    sigma = np.empty(profile.num_points)
    if direction == "forward":
        gain, offset = steps.forward_gain, steps.forward_offset(u)
        sigma[0] = sigma_start
        for i in range(profile.num_points - 1):
            sigma[i + 1] = gain[i] * sigma[i] + offset[i]
    elif direction == "backward":
        gain, offset = steps.backward_gain, steps.backward_offset(u)
        sigma[-1] = sigma_start
        for i in range(profile.num_points - 2, -1, -1):
            sigma[i] = gain[i] * sigma[i + 1] + offset[i]
    else:
        raise ValueError(
            f"direction: must be 'forward' or 'backward', got {direction!r}"
        )
    return sigma


def _capped_backward_sweep(
    gain: np.ndarray, offset: np.ndarray, sigma_end: float, cap: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """sigma_i = min(gain_i sigma_{i+1} + offset_i, cap_i), clipped at 0.

    Returns (sigma, cap_active). Plain Python floats in the loop: the recursion is
    sequential, and list indexing is several times faster than numpy scalars.
    """
    n = cap.size
    gain_l, offset_l, cap_l = gain.tolist(), offset.tolist(), cap.tolist()
    sigma = [0.0] * n
    active = [False] * n
    sigma[-1] = min(sigma_end, cap_l[-1])
    active[-1] = sigma_end >= cap_l[-1]
    for i in range(n - 2, -1, -1):
        candidate = gain_l[i] * sigma[i + 1] + offset_l[i]
        if candidate >= cap_l[i]:
            sigma[i], active[i] = cap_l[i], True
        else:
            # Negative means even full braking from the next point's bound cannot
            # be reached from here moving forward: only rest is admissible.
            sigma[i] = candidate if candidate > 0.0 else 0.0
    return np.array(sigma), np.array(active)


@dataclass(frozen=True, eq=False)
class VelocityBand:
    """The feasible velocity band 0 <= v_min(s) <= v <= v_max(s) (38).

    Attributes:
        s: (N,) grid [m].
        v_min: (N,) lower boundary [m/s].
        v_max: (N,) upper boundary [m/s].
        v_skid: (N,) the skid bound the band was capped by [m/s].
        cap_active: (N,) True where v_max equals v_skid (the cap binds).
        v_max_mode: "controllable" or "paper", see `velocity_band`.
    """

    s: np.ndarray
    v_min: np.ndarray
    v_max: np.ndarray
    v_skid: np.ndarray
    cap_active: np.ndarray
    v_max_mode: str

    @property
    def is_empty_somewhere(self) -> bool:
        """True if v_min > v_max at some grid point (no motion meets both ends)."""
        return bool(np.any(self.v_min > self.v_max))

    def _interp_sigma(self, s, v_grid: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        if np.any(s < self.s[0]) or np.any(s > self.s[-1]):
            raise ValueError(
                f"s: must lie in [0, {self.s[-1]}] m, got range "
                f"[{np.min(s)}, {np.max(s)}]"
            )
        # Linear in sigma, not in v: that is the constant-acceleration model the
        # planner uses between grid points.
        return np.sqrt(np.interp(s, self.s, v_grid**2))

    def v_max_at(self, s) -> np.ndarray:
        """v_max at arbitrary s [m] in [0, s_f], sigma interpolated linearly [m/s]."""
        return self._interp_sigma(s, self.v_max)

    def v_min_at(self, s) -> np.ndarray:
        """v_min at arbitrary s [m] in [0, s_f], sigma interpolated linearly [m/s]."""
        return self._interp_sigma(s, self.v_min)

    @cached_property
    def _scalar_tables(self):
        # Python lists for `at` (bisect and float arithmetic instead of numpy
        # calls on scalars, ~1 us each; the controllers look the band up every
        # control tick).
        return (
            self.s.tolist(),
            list(zip((self.v_min**2).tolist(), (self.v_max**2).tolist())),
        )

    def at(self, s: float) -> tuple[float, float]:
        """(v_min, v_max) [m/s] at one arc length s [m] in [0, s_f]: the
        values of `v_min_at` and `v_max_at` to the bit (np.interp's arithmetic
        slope * (s - s_j) + sigma_j repeated on floats; tested), ~10x faster
        for a scalar."""
        xs, sigma = self._scalar_tables
        s = float(s)
        if not xs[0] <= s <= xs[-1]:
            raise ValueError(f"s: must lie in [0, {xs[-1]}] m, got {s}")
        if s == xs[-1]:
            lo, hi = sigma[-1]
            return math.sqrt(lo), math.sqrt(hi)
        j = bisect.bisect_right(xs, s) - 1
        x0, x1 = xs[j], xs[j + 1]
        (lo0, hi0), (lo1, hi1) = sigma[j], sigma[j + 1]
        dx = s - x0
        return (
            math.sqrt((lo1 - lo0) / (x1 - x0) * dx + lo0),
            math.sqrt((hi1 - hi0) / (x1 - x0) * dx + hi0),
        )


def velocity_band(
    profile: PathProfile, *, v_max_mode: VMaxMode = "controllable"
) -> VelocityBand:
    """The feasible velocity band of `profile` [m/s] (docs/equations.md 2.5, Fig. 4).

    v_max, `v_max_mode="controllable"` (default, a [choice] of docs/equations.md):
    a backward sweep from (s_f, v_f) braking at u = -U2, capped by v_skid, with
    the braking curve re-started from the cap wherever it binds. This is the
    upper boundary of the controllable set: from any v <= v_max(s), braking at
    -U2 keeps v <= v_skid all the way and reaches s_f with v <= v_f.

    v_max, `v_max_mode="paper"`: the paper's Fig. 4 reading, the single braking arc
    from (s_f, v_f) capped pointwise by v_skid. It is NOT controllable: braking
    from just under the cap can run over v_skid further on.

    v_min (both modes): a backward sweep from (s_f, v_f) accelerating at u = +U1,
    clipped at zero. Where m g z' <= U1 (the robot can start uphill) this is the
    "until v = 0, zero before that" of docs/equations.md 2.5; on a grade too
    steep to climb from rest
    the sweep correctly rises again, since the robot then needs speed to get over.
    It is not capped by v_skid: where v_min > v_max the band is empty
    (`VelocityBand.is_empty_somewhere`).
    """
    steps = SigmaSteps(profile)
    cap = profile.v_skid**2
    sigma_end = profile.v_f**2
    if v_max_mode == "controllable":
        sigma_max, cap_active = _capped_backward_sweep(
            steps.backward_gain, steps.backward_offset(-profile.U2), sigma_end, cap
        )
    elif v_max_mode == "paper":
        arc = integrate_sigma(profile, -profile.U2, sigma_end, direction="backward")
        cap_active = arc >= cap
        sigma_max = np.clip(np.minimum(arc, cap), 0.0, None)
    else:
        raise ValueError(
            f"v_max_mode: must be 'controllable' or 'paper', got {v_max_mode!r}"
        )
    # An infinite cap: v_min is never limited by the skid bound, only by U1.
    sigma_min, _ = _capped_backward_sweep(
        steps.backward_gain,
        steps.backward_offset(profile.U1),
        sigma_end,
        np.full(profile.num_points, np.inf),
    )
    return VelocityBand(
        s=profile.s,
        v_min=np.sqrt(sigma_min),
        v_max=np.sqrt(sigma_max),
        v_skid=profile.v_skid,
        cap_active=cap_active,
        v_max_mode=v_max_mode,
    )
