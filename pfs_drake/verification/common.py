"""What the Lyapunov checks share: names, statuses, `VerifyOptions`, `CheckResult`
and the relative-error helpers (docs/lyapunov.md gives the tolerances' reasons)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pfs_drake.control.laws import ALARMING, TRACKING

MODE_NAMES = {TRACKING: "tracking", ALARMING: "alarming"}


CHECK_NAMES = (
    "trajectory_derivatives",
    "decrease_maps",
    "gain_conditions",
    "stationary_equilibria",
    "switching",
    "dwell_time",
)


PASS, FAIL, NOT_APPLICABLE, SKIPPED = "pass", "fail", "not_applicable", "skipped"


@dataclass(frozen=True)
class VerifyOptions:
    """Tolerances and choices of the checks (see docs/lyapunov.md for why).

    Attributes:
        exact_rtol: largest relative disagreement [-] between (58)/(66) and the
            AutoDiff chain rule at the same state and input. Both are a dozen
            double-precision operations on the same numbers, so they agree to
            ~1e-15 of the summed terms; 1e-9 leaves six orders for cancellation
            and still catches an input error of one part in 1e9.
        zoh_ratio_tol: largest |FD - (b)| / (variation of dV/dt over the hold
            interval) [-]. The forward difference over a zero-order-hold interval
            is the interval mean of dV/dt, which lies within the range of dV/dt
            over the interval (ratio <= 1); 2 allows for the curvature estimate.
        map_time: time of the frozen obstacle pose for the decrease maps [s];
            None: the alarming tick with the smallest estimated distance (or of
            the smallest true distance when nothing alarmed).
        map_points: (n_s, n_v) grid of the decrease maps.
        decrease_samples: random states to test the derived decrease conditions.
        stationary_position: world (x, y) [m] of the stationary obstacle of
            check 4; None: where the scenario's first obstacle is when the robot
            on the nominal plan comes closest to it (the obstacle "stops there").
        stationary_duration: length of the stationary-obstacle run [s].
        stationary_start: (s0 [m], v0 [m/s]) of that run; None: the path start
            at the scenario's start speed.
        convergence_s, convergence_v: the run has converged to an equilibrium
            s_e when |s - s_e| <= convergence_s [m] and |v| <= convergence_v
            [m/s] at its end; None: the scenario's arrival tolerances.
        chatter_rate: more than this many mode switches within any 1 s window
            is chattering [1/s].
        strict: also fail check 3 when the derived decrease conditions do not
            cover every alarming state of the run (by default they are reported).
        seed: seed of the random samples [-].
    """

    exact_rtol: float = 1e-9
    zoh_ratio_tol: float = 2.0
    map_time: float | None = None
    map_points: tuple = (161, 121)
    decrease_samples: int = 20000
    stationary_position: tuple | None = None
    stationary_duration: float = 40.0
    stationary_start: tuple | None = None
    convergence_s: float | None = None
    convergence_v: float | None = None
    chatter_rate: float = 5.0
    strict: bool = False
    seed: int = 0

    def __post_init__(self):
        for name in (
            "exact_rtol",
            "zoh_ratio_tol",
            "stationary_duration",
            "chatter_rate",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(
                    f"verify.{name} must be positive and finite, got {value}"
                )
        for name in ("convergence_s", "convergence_v"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"verify.{name} must be positive, got {value}")
        if self.map_time is not None and not (
            np.isfinite(self.map_time) and self.map_time >= 0
        ):
            raise ValueError(f"verify.map_time must be >= 0 s, got {self.map_time}")
        if len(self.map_points) != 2 or min(self.map_points) < 5:
            raise ValueError(
                f"verify.map_points must be two sizes >= 5, got {self.map_points}"
            )
        if self.decrease_samples < 100:
            raise ValueError(
                f"verify.decrease_samples must be >= 100, got {self.decrease_samples}"
            )
        for name, size in (("stationary_position", 2), ("stationary_start", 2)):
            value = getattr(self, name)
            if value is not None and (
                len(value) != size or not np.all(np.isfinite(value))
            ):
                raise ValueError(
                    f"verify.{name} must be {size} finite numbers, got {value}"
                )


def relative_difference(x, y, floor):
    """|x - y| / max(|x|, |y|, floor), 0 where both are 0."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    den = np.maximum(np.maximum(np.abs(x), np.abs(y)), floor)
    diff = np.abs(x - y)
    return np.divide(diff, den, out=np.zeros_like(diff), where=den > 0)


def max_at(values, t, mask):
    """(max over mask, t at the max) or (None, None) for an empty mask."""
    if not np.any(mask):
        return None, None
    i = np.flatnonzero(mask)[int(np.argmax(values[mask]))]
    return float(values[i]), float(t[i])


@dataclass
class CheckResult:
    """One check: status (pass, fail, not_applicable, skipped), a one-line
    summary, the failing items and the numbers."""

    name: str
    status: str
    summary: str
    failures: list = field(default_factory=list)
    data: dict = field(default_factory=dict)
