"""The scenario's `estimator:` section: the obstacles' motion model.

One model serves the Kalman filters of the obstacles
(`pfs_drake.estimation.models`), the planner's predicted occupancy
(`pfs_drake.prediction.occupancy.predict_poses`) and the coverage analysis
(docs/prediction.md). The paper's model, constant acceleration, is the
default: scenarios that do not name a model run as before, bit for bit.

(No `from __future__ import annotations`: pydrake's typed YAML loader reads
the field types at run time.)
"""

from dataclasses import dataclass

from pfs_drake.declarations import Choice, Range, setting

# The motion models, the paper's first.
MOTION_MODELS = ("constant_acceleration", "constant_velocity", "ctrv", "imm")


@dataclass
class EstimatorConfig:
    """The obstacles' motion model (docs/prediction.md)."""

    model: str = setting(
        "constant_acceleration",
        Choice(MOTION_MODELS),
        "the motion model of the obstacle filters and predictions "
        "(constant_acceleration: the paper's; ctrv: constant turn rate and "
        "velocity; imm: interacting multiple models over the other three)",
    )
    # White acceleration of the constant-velocity and CTRV models: 0.1
    # m^2/s^3 lets a speed change of ~0.45 m/s over 2 s through as noise
    # (sqrt(q t) at t = 2 s); 0.5 made the velocity of a straight line at
    # 2 cm noise twice as noisy (0.62 m median error at 4 s against 0.26 m
    # at 0.05, measured on a constant-velocity line).
    acceleration_psd: float = setting(
        0.1,
        Range("m^2/s^3", 0.0, 1e3, lo_open=True),
        "constant_velocity, ctrv: the PSD of the white acceleration",
    )
    # 1 m/s (the paper's slow obstacles). A track is born at rest, so the
    # first measurements of a faster obstacle are innovations of v dt: at
    # 10 Hz a car at 16 m/s scores d^2 ~ 250 against the gate's 21 and is
    # never accepted (measured on US101-4_1: every car's estimate stays at
    # its first position); 40 m/s covers road traffic.
    initial_velocity_sigma: float = setting(
        1.0,
        Range("m/s", 0.0, 100.0, lo_open=True),
        "the prior standard deviation of a new track's velocity",
    )
    imm_stay_probability: float = setting(
        0.95,
        Range("", 0.0, 1.0, lo_open=True),
        "imm: the probability per filter step of staying in the same model "
        "(the others share the rest evenly; 1: no switching)",
    )
    # The paper's obstacle has zero jerk; 0.01 m^2/s^5 lets the filter
    # follow mild changes of acceleration (a steady-state velocity sigma of
    # 3.5 cm/s at 20 Hz with 2 cm noise). Recorded road traffic changes its
    # acceleration far faster: on the 54-car US-101 scene the recordings'
    # third differences say ~46 m^2/s^5 (`process_noise.jerk_psd_from_samples`),
    # and with 0.01 the filter gates a third of the measurements and
    # re-initializes 152 times; `pfs-drake import` writes the recording's
    # value (docs/real_scenes.md).
    jerk_psd: float = setting(
        0.01,
        Range("m^2/s^5", 0.0, 1e5, lo_open=True),
        "constant_acceleration (and the imm's constant-acceleration filter): "
        "the PSD of the white jerk driving x and y",
    )
