"""The ports every controller of the PFS diagram has, declared once.

`ControllerPorts` is the base LeafSystem of the controllers (`PfsController`,
and through it the baselines; `StPlannerController`). `MakePfsDiagram`
connects a controller by these port names, so they, their order and their
sizes are the same for every controller:

Input ports (`DeclareControllerInputPorts`):
    state: [s (m), v (m/s)] of the path dynamics (`PathState`).
    nominal: [s_n (m), v_n (m/s), vdot_n (m/s^2)] of the nominal plan
        (`NominalInput`).
    obstacles: 6 per obstacle, `ObstacleAlarm` layout
        [F_a, lambda_max (s), mu_max (s), d (m), dd/ds (-), dd/dt (m/s)].
Output ports (`DeclareControllerOutputPorts`, `CONTROLLER_OUTPUTS`; held
between ticks, read from the held `ControllerState`):
    u_cmd: unsaturated generalized force [N].
    mode: 0 tracking, 1 alarming (or the controller's own meaning of 1, 2).
    lyapunov: [V (J), Vdot (W)].
    sampled_state: [s, v, t] the tick's sample [m, m/s, s].
    time_shift: [tau] (s), the plan's time shift.

A controller declares its own `tick` output (and any others) after these.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, LeafSystem

from pfs_drake.model.dynamics import PathState
from pfs_drake.prediction.classifier import ALARM_SIZE

# The held tick: its outputs, the sample (s, v, t) that stamps it, the plan's
# time shift and the nominal the law used (the input, or the retimed plan).
ControllerState = namedview(
    "ControllerState",
    ["u_cmd", "mode", "V", "Vdot", "s", "v", "t", "tau", "s_n", "v_n", "vdot_n"],
)
NominalInput = namedview("NominalInput", ["s_n", "v_n", "vdot_n"])

# (name, size, `ControllerState` fields) of the common outputs, in the order
# they are declared.
CONTROLLER_OUTPUTS = (
    ("u_cmd", 1, ["u_cmd"]),
    ("mode", 1, ["mode"]),
    ("lyapunov", 2, ["V", "Vdot"]),
    ("sampled_state", 3, ["s", "v", "t"]),
    ("time_shift", 1, ["tau"]),
)


class ControllerPorts(LeafSystem):
    """Base of the controllers: declares their common ports (module docstring).

    A subclass calls `DeclareControllerInputPorts` (which sets `_state`,
    `_nominal`, `_obstacles`), declares its discrete state group `_xd`
    starting with the `ControllerState` fields, then calls
    `DeclareControllerOutputPorts`.
    """

    def DeclareControllerInputPorts(self, num_obstacles: int) -> None:
        """The inputs `state`, `nominal` and `obstacles` (ALARM_SIZE per
        obstacle, num_obstacles >= 0), in this order."""
        self._state = self.DeclareVectorInputPort("state", len(PathState.get_fields()))
        self._nominal = self.DeclareVectorInputPort(
            "nominal", len(NominalInput.get_fields())
        )
        self._obstacles = self.DeclareVectorInputPort(
            "obstacles", ALARM_SIZE * num_obstacles
        )

    def DeclareControllerOutputPorts(self, state_groups: tuple = ()) -> None:
        """The outputs of `CONTROLLER_OUTPUTS`, in this order, each a slice of
        the held `ControllerState` at the start of `_xd`.

        The outputs named in `state_groups` are instead state output ports
        of discrete state groups of their own, copies of their slice (read
        in C++, no Python call per evaluation: the saturation reads `u_cmd`
        and `sampled_state` at every tick); the controller's update must
        then end with `WriteOutputGroups`."""
        # (group index, `ControllerState` indices) of the copied outputs.
        self._output_groups = []
        for name, size, fields in CONTROLLER_OUTPUTS:
            if name in state_groups:
                index = np.array(
                    [ControllerState.get_fields().index(f) for f in fields]
                )
                group = self.DeclareDiscreteState(size)
                self._output_groups.append((group, index))
                self.DeclareStateOutputPort(name, group)
                continue
            # Outputs read only the discrete state: no direct feedthrough.
            self.DeclareVectorOutputPort(
                name,
                size,
                self._make_output(fields),
                prerequisites_of_calc={self.xd_ticket()},
            )

    def WriteOutputGroups(self, discrete_state, held) -> None:
        """Copies the held tick `held` (`ControllerState` layout first) into
        the output groups of `DeclareControllerOutputPorts(state_groups)`."""
        held = np.asarray(held)
        # DiscreteValues.set_value: one binding call per group, not two.
        for group, index in self._output_groups:
            discrete_state.set_value(group, held[index])

    def _make_output(self, fields):
        index = [ControllerState.get_fields().index(f) for f in fields]

        def calc(context, output: BasicVector):
            output.SetFromVector(
                context.get_discrete_state(self._xd).get_value()[index]
            )

        return calc


__all__ = [
    "CONTROLLER_OUTPUTS",
    "ControllerPorts",
    "ControllerState",
    "NominalInput",
]
