"""The `plant:` section of a scenario: which robot body the simulation runs
(configuration layer; `pfs_drake.config.Scenario.plant`).

(No `from __future__ import annotations`: the typed YAML loader reads the
field types at run time.)
"""

from dataclasses import dataclass

from pfs_drake.declarations import Choice, Range, setting

PLANT_MODELS = ("path_dynamics", "multibody")


@dataclass
class PlantConfig:
    """The robot's body in the simulation: the paper's path dynamics (21), or
    a Drake MultibodyPlant with wheels, contact and friction
    (docs/multibody.md)."""

    model: str = setting(
        "path_dynamics",
        Choice(PLANT_MODELS),
        "the plant: the 1-D path dynamics, or the multibody robot on the ground",
    )
    time_step: float = setting(
        1e-3, Range("s", 1e-4, 0.01), "multibody: the discrete plant's time step"
    )
    contact: str = setting(
        "point", Choice(("point",)), "multibody: the wheel-ground contact model"
    )
    wheel_mass: float = setting(
        0.1,
        Range("kg", 0.0, 1e3, lo_open=True),
        "multibody: one wheel's mass (part of robot.mass)",
    )
    wheel_forces: str = setting(
        "allocation",
        Choice(("allocation", "normal_load")),
        "multibody: how u is split over the driven wheels: the wheel-force "
        "allocation (81) every control tick, or in proportion to the measured "
        "normal forces",
    )
    lateral_gain: float = setting(
        2.0,
        Range("1/s", 0.0, 100.0, lo_open=True),
        "multibody: k_e, the rate the lateral error decays at",
    )
    heading_gain: float = setting(
        4.0,
        Range("1/s", 0.0, 100.0, lo_open=True),
        "multibody: k_psi, the rate the heading error decays at",
    )
    slip_speed: float = setting(
        0.01,
        Range("m/s", 0.0, 10.0, lo_open=True),
        "multibody: a wheel slips when its contact's slip speed exceeds this",
    )
