"""What `pfs-drake import` writes for tracking recorded road users: the
velocity prior, the process noise of the recording and the s-t planner's
rules for tracks (docs/real_scenes.md, "Tracking road users")."""

from __future__ import annotations

from pfs_drake.declarations import declared_envelope, default_of
from pfs_drake.estimation import process_noise
from pfs_drake.estimator_config import EstimatorConfig
from pfs_drake.scenes.scene_files import SceneError

# A new track's velocity prior for road users [m/s]. A track is born at
# rest; with the paper's 1 m/s prior (estimator.initial_velocity_sigma) the
# second sample of a car faster than ~4.8 m/s at 10 Hz lies outside the
# innovation gate, every later one too, and the car is never tracked (its
# estimate stays at its first position: measured on the 54-car US-101 scene,
# every car). 40 m/s (144 km/h) covers freeway traffic.
TRAFFIC_VELOCITY_SIGMA = 40.0
# A track still at that prior gets its position term only (docs/real_scenes.md).
COVER = {"unmeasured_velocity": "confirm"}
# A track is young while its velocity sigma is above this multiple of the
# settled one (`st_planner.settle_factor`): the shipped threshold,
# settle_sigma_v = 0.1 m/s, in units of the shipped sensor's settled sigma
# (0.0384 m/s: 20 Hz, 2 cm, the paper's process noise), so the rule is the
# generated campaigns' one, moved to the scene's sensor and noise.
SETTLE = {"settle_factor": 2.6}
# The s-t planner's rules for tracks that the import writes.
TRACKS = {**COVER, **SETTLE}


def estimator_section(tables, dt: float) -> dict:
    """The import's `estimator:` section: the velocity prior
    `TRAFFIC_VELOCITY_SIGMA` and `recorded_process_noise(tables, dt)`."""
    return {
        "initial_velocity_sigma": TRAFFIC_VELOCITY_SIGMA,
        **recorded_process_noise(tables, dt),
    }


def recorded_process_noise(tables, dt: float) -> dict:
    """The `estimator:` process noise of a recording (module docstring):
    {"jerk_psd": q [m^2/s^5], "acceleration_psd": q [m^2/s^3]} from the
    sample tables (rows [t, x, y, yaw]) at the scene's step dt [s] by
    `estimation.process_noise`, each at least the setting's default (a
    recording smoother than the paper's model keeps it); {} without a
    recording of 4 samples or more."""
    # Why: with the paper's jerk_psd (0.01 m^2/s^5) the constant-acceleration
    # filter gated 1772 of the 54-car US-101 scene's 5420 measurements and
    # re-initialized its tracks 152 times (mean innovation d^2 ~ 51 against
    # the 3 of a consistent filter); with the recording's 46 m^2/s^5 it is
    # ~2.7 and the tracks are re-initialized once (docs/real_scenes.md).
    tables = [t for t in tables if len(t) >= 4]
    if not tables:
        return {}
    out = {}
    for name, rule in (
        ("jerk_psd", process_noise.jerk_psd_from_samples),
        ("acceleration_psd", process_noise.acceleration_psd_from_samples),
    ):
        value = max(rule(tables, dt), default_of(EstimatorConfig, name))
        high = declared_envelope(EstimatorConfig)[name].hi
        if not value <= high:
            raise SceneError(
                f"estimator.{name}: the recording's process noise {value:.4g} is "
                f"above the setting's bound {high:g} (a glitch of the recording?)"
            )
        out[name] = float(f"{value:.6g}")
    return out


__all__ = [
    "COVER",
    "SETTLE",
    "TRACKS",
    "TRAFFIC_VELOCITY_SIGMA",
    "estimator_section",
    "recorded_process_noise",
]
