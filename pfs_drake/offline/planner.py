"""The time-optimal nominal motion s_n(t) along the path (docs/equations.md 1, 2.5).

`time_optimal_plan` is the classic time-optimal path parametrization in
sigma = v^2 for the 1-D model `M vdot + a v^2 + m g z' = u`, -U2 <= u <= U1
(docs/equations.md 21/31), inside the feasible band of `pfs_drake.offline.band`:

* backward pass: the controllable upper boundary v_max(s) (brake at -U2 from
  (s_f, v_f), capped by v_skid and re-started where the cap binds);
* forward pass: accelerate at +U1 from v_0, capped by v_max (re-started);
* the profile is the forward pass, which by construction is also <= the backward one.

Both passes use the exact per-interval solution of the linear sigma ODE
(`pfs_drake.offline.band.SigmaSteps`), so every interval is driven by one constant force
in [-U2, U1] of the frozen-coefficient model (`NominalPlan.interval_force`).
Between grid points the motion is taken at constant acceleration (sigma linear in
s), so dt = 2 h / (v_i + v_{i+1}) and s_n(t) is piecewise quadratic; it is
returned as a Drake `PiecewisePolynomial`. Units: m, s, kg, N.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from pfs_drake.offline.band import PathProfile, SigmaSteps, VelocityBand, velocity_band

# Boundary speeds within this of the band edge are treated as on it [m/s]: a
# v_0 computed elsewhere (e.g. in closed form) may differ from the band's by
# round-off; 1e-9 m/s is far below any physical resolution.
_BOUNDARY_SPEED_TOL = 1e-9

# Interval forces come from inverting an affine map whose slope is ~2 h / M
# (~5e-4 m^2/s^2/N on a 1,000-point grid of a 15 m path); sigma round-off
# (~1e-14 m^2/s^2) then gives ~1e-10 N. 1e-6 N is far above that and far below
# any actuator resolution.
_FORCE_TOL = 1e-6


def _format_times(requested: float, optimal: float) -> tuple[str, str]:
    # Three decimals as a rule; more when three would print the two as equal.
    for digits in (3, 6, 9, 12):
        a, b = f"{requested:.{digits}f}", f"{optimal:.{digits}f}"
        if a != b:
            return a, b
    return repr(requested), repr(optimal)


@dataclass(frozen=True, eq=False)
class NominalPlan:
    """A nominal motion s_n(t) along the path, sampled on the profile's grid.

    Build it with `time_optimal_plan`, not directly.

    Attributes:
        profile: the `PathProfile` it was planned on.
        band: the (controllable) `VelocityBand` it stays inside.
        t_grid: (N,) time at each grid point s_i [s]; t_grid[0] = 0.
        v_grid: (N,) speed at each grid point [m/s].
        interval_force: (N-1,) the constant generalized force on each interval of
            the frozen-coefficient model [N]; within [-U2, U1].
        time_optimal_time: the minimum final time T_opt of this profile [s].
        trajectory: `PiecewisePolynomial` of s_n(t) [m] on [0, final_time],
            piecewise quadratic (cubic Hermite with exactly zero cubic term).
    """

    profile: PathProfile
    band: VelocityBand
    t_grid: np.ndarray
    v_grid: np.ndarray
    interval_force: np.ndarray
    time_optimal_time: float
    trajectory: PiecewisePolynomial

    @property
    def final_time(self) -> float:
        """Final time T of this plan [s]."""
        return float(self.t_grid[-1])

    @property
    def s_grid(self) -> np.ndarray:
        """(N,) arc-length grid [m]."""
        return self.profile.s

    @cached_property
    def _velocity_trajectory(self) -> PiecewisePolynomial:
        return self.trajectory.derivative(1)

    @cached_property
    def _acceleration_trajectory(self) -> PiecewisePolynomial:
        return self.trajectory.derivative(2)

    @cached_property
    def _interval_acceleration(self) -> np.ndarray:
        return np.diff(self.v_grid**2) / (2.0 * np.diff(self.profile.s))

    def _evaluate(self, trajectory: PiecewisePolynomial, t, after_end: float):
        t_array = np.asarray(t, dtype=float)
        if np.any(~np.isfinite(t_array)) or np.any(t_array < 0.0):
            raise ValueError(f"t: must be finite and >= 0 s, got min {np.min(t_array)}")
        flat = t_array.ravel()
        values = trajectory.vector_values(np.minimum(flat, self.final_time))[0]
        # Spec (59): after T the nominal rests at s_f.
        values = np.where(flat > self.final_time, after_end, values)
        return values.reshape(t_array.shape) if t_array.ndim else float(values[0])

    def s_n(self, t):
        """Nominal position s_n(t) [m] for t >= 0 [s] (scalar or array); s_f after T."""
        return self._evaluate(self.trajectory, t, self.profile.s_f)

    def v_n(self, t):
        """Nominal speed v_n(t) = ds_n/dt [m/s] for t >= 0 [s]; 0 after T (59)."""
        return self._evaluate(self._velocity_trajectory, t, 0.0)

    def vdot_n(self, t):
        """Nominal acceleration d^2 s_n/dt^2 [m/s^2] for t >= 0 [s]; 0 after T.

        Piecewise constant; at a grid time either neighbouring value may be returned.
        """
        return self._evaluate(self._acceleration_trajectory, t, 0.0)

    def _interval_of(self, s) -> tuple[np.ndarray, np.ndarray]:
        s_array = np.asarray(s, dtype=float)
        if (
            np.any(~np.isfinite(s_array))
            or np.any(s_array < 0.0)
            or np.any(s_array > self.profile.s_f)
        ):
            raise ValueError(
                f"s: must lie in [0, {self.profile.s_f}] m, got range "
                f"[{np.min(s_array)}, {np.max(s_array)}]"
            )
        index = np.clip(
            np.searchsorted(self.profile.s, s_array, side="right") - 1,
            0,
            self.profile.num_points - 2,
        )
        return s_array, index

    def t_of_s(self, s):
        """Time [s] at which the plan passes arc length s [m] in [0, s_f]."""
        s_array, i = self._interval_of(s)
        d = s_array - self.profile.s[i]
        v_i = self.v_grid[i]
        acc = self._interval_acceleration[i]
        v_here = np.sqrt(np.maximum(v_i**2 + 2.0 * acc * d, 0.0))
        # d = tau (v_i + v_here) / 2 at constant acceleration; this form has no
        # cancellation when acc -> 0, unlike (v_here - v_i) / acc.
        denominator = v_i + v_here
        moving = denominator > 0.0
        tau = np.where(moving, 2.0 * d / np.where(moving, denominator, 1.0), 0.0)
        result = self.t_grid[i] + tau
        return result if s_array.ndim else float(result)

    def v_of_s(self, s):
        """Planned speed [m/s] as a function of arc length s [m] in [0, s_f]."""
        s_array, _ = self._interval_of(s)
        result = np.sqrt(np.interp(s_array, self.profile.s, self.v_grid**2))
        return result if s_array.ndim else float(result)

    def held_trajectory(self, t_hold: float) -> PiecewisePolynomial:
        """s_n(t) [m] on [0, t_hold] [s], resting at s_f from T on (59).

        For a `TrajectorySource(held, output_derivative_order=2)`, whose output is
        then [s_n, v_n, vdot_n] = [s_f, 0, 0] for T <= t <= t_hold. Requires
        v_f = 0 (otherwise the speed would jump at T) and t_hold > T.
        """
        if self.profile.v_f != 0.0:
            raise ValueError(
                f"v_f: holding at s_f after T needs v_f = 0, got {self.profile.v_f} m/s"
            )
        if not t_hold > self.final_time:
            raise ValueError(
                f"t_hold: must exceed the final time {self.final_time} s, got {t_hold}"
            )
        breaks = np.append(self.t_grid, t_hold)
        samples = np.append(self.profile.s, self.profile.s_f)[np.newaxis, :]
        samples_dot = np.append(self.v_grid, 0.0)[np.newaxis, :]
        return PiecewisePolynomial.CubicHermite(breaks, samples, samples_dot)

    def stretched(self, final_time: float) -> NominalPlan:
        """This plan slowed uniformly in time to end at `final_time` [s].

        s_T(t) = s(t k), k = T / final_time <= 1, so v scales by k, vdot by k^2 and
        the force becomes u_T = k^2 (u - m g z') + m g z': a convex combination of
        u and the gravity force, so it stays in [-U2, U1] wherever m g z' does.
        Raises ValueError if final_time is below the time-optimal time, if a
        boundary speed is nonzero (it would be scaled too), or if u_T leaves
        [-U2, U1].
        """
        final_time = float(final_time)
        if not np.isfinite(final_time):
            raise ValueError(f"final_time: must be finite, got {final_time}")
        if final_time < self.time_optimal_time:
            requested, optimal = _format_times(final_time, self.time_optimal_time)
            raise ValueError(
                f"requested final time {requested} s is below the time-optimal "
                f"{optimal} s"
            )
        k = self.final_time / final_time
        if k == 1.0:
            return self
        if self.profile.v_0 != 0.0 or self.profile.v_f != 0.0:
            raise ValueError(
                "stretching in time scales the boundary speeds (v_0 = "
                f"{self.profile.v_0}, v_f = {self.profile.v_f} m/s); it needs "
                "v_0 = v_f = 0"
            )
        steps = SigmaSteps(self.profile)
        force = k**2 * (self.interval_force - steps.gz_bar) + steps.gz_bar
        _check_forces(self.profile, force, steps.gz_bar, f"stretched to {final_time} s")
        v_grid = k * self.v_grid
        t_grid = self.t_grid / k
        return NominalPlan(
            profile=self.profile,
            band=self.band,
            t_grid=t_grid,
            v_grid=v_grid,
            interval_force=force,
            time_optimal_time=self.time_optimal_time,
            trajectory=_trajectory(t_grid, self.profile.s, v_grid),
        )


def _trajectory(t_grid, s, v) -> PiecewisePolynomial:
    # Cubic Hermite through (t_i, s_i, v_i): on a constant-acceleration interval the
    # quadratic s_i + v_i tau + acc tau^2 / 2 matches these four conditions, so the
    # Hermite cubic is that quadratic exactly.
    return PiecewisePolynomial.CubicHermite(t_grid, s[np.newaxis, :], v[np.newaxis, :])


def _check_forces(profile: PathProfile, force, gz_bar, what: str) -> None:
    over = force > profile.U1 + _FORCE_TOL
    under = force < -profile.U2 - _FORCE_TOL
    if np.any(over | under):
        i = int(np.argmax(over | under))
        s_mid = 0.5 * (profile.s[i] + profile.s[i + 1])
        raise ValueError(
            f"plan {what} is infeasible: at s = {s_mid:.3f} m it needs u = "
            f"{force[i]:.3f} N outside [-U2, U1] = [{-profile.U2}, {profile.U1}] N "
            f"(gravity force m g z' = {gz_bar[i]:.3f} N)"
        )


def time_optimal_plan(
    profile: PathProfile, *, final_time: float | None = None
) -> NominalPlan:
    """The time-optimal motion from (0, v_0) to (s_f, v_f) inside the band.

    Args:
        profile: the sampled path dynamics and limits.
        final_time: optional requested final time [s] >= the time-optimal one; the
            time-optimal plan is then stretched uniformly in time
            (`NominalPlan.stretched`).

    Returns a `NominalPlan`. Raises ValueError if v_0 lies outside the band at
    s = 0, if the band is empty somewhere, if the plan stalls (zero speed on a
    whole interval: v_skid = 0 or a grade steeper than U1 can climb), or if the
    requested final time is infeasible.
    """
    band = velocity_band(profile, v_max_mode="controllable")
    if band.is_empty_somewhere:
        i = int(np.argmax(band.v_min > band.v_max))
        raise ValueError(
            f"the velocity band is empty at s = {profile.s[i]:.3f} m: v_min = "
            f"{band.v_min[i]:.4f} m/s > v_max = {band.v_max[i]:.4f} m/s, so v_f = "
            f"{profile.v_f} m/s cannot be reached within the skid bound"
        )
    if profile.v_0 > band.v_max[0] + _BOUNDARY_SPEED_TOL:
        raise ValueError(
            f"v_0: {profile.v_0} m/s exceeds v_max(0) = {band.v_max[0]:.6f} m/s"
        )
    if profile.v_0 < band.v_min[0] - _BOUNDARY_SPEED_TOL:
        raise ValueError(
            f"v_0: {profile.v_0} m/s is below v_min(0) = {band.v_min[0]:.6f} m/s, "
            f"so v_f = {profile.v_f} m/s cannot be reached"
        )
    steps = SigmaSteps(profile)
    sigma_max = (band.v_max**2).tolist()
    gain = steps.forward_gain.tolist()
    offset = steps.forward_offset(profile.U1).tolist()
    sigma = [0.0] * profile.num_points
    sigma[0] = min(profile.v_0**2, sigma_max[0])
    for i in range(profile.num_points - 1):
        candidate = gain[i] * sigma[i] + offset[i]
        cap = sigma_max[i + 1]
        # Negative: even full thrust loses speed to a grade before s_{i+1}.
        if candidate >= cap:
            sigma[i + 1] = cap
        else:
            sigma[i + 1] = candidate if candidate > 0.0 else 0.0
    sigma = np.array(sigma)
    v = np.sqrt(sigma)
    speed_sum = v[:-1] + v[1:]
    if np.any(speed_sum <= 0.0):
        i = int(np.argmax(speed_sum <= 0.0))
        raise ValueError(
            f"the plan stalls between s = {profile.s[i]:.3f} m and "
            f"{profile.s[i + 1]:.3f} m: v = 0 at both ends (v_max = "
            f"{band.v_max[i]:.4f}, {band.v_max[i + 1]:.4f} m/s)"
        )
    t_grid = np.concatenate(([0.0], np.cumsum(2.0 * steps.h / speed_sum)))
    force = steps.interval_force(sigma[:-1], sigma[1:])
    _check_forces(profile, force, steps.gz_bar, "time-optimal")
    plan = NominalPlan(
        profile=profile,
        band=band,
        t_grid=t_grid,
        v_grid=v,
        interval_force=force,
        time_optimal_time=float(t_grid[-1]),
        trajectory=_trajectory(t_grid, profile.s, v),
    )
    return plan if final_time is None else plan.stretched(final_time)
