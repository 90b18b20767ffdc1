"""Saturation of the PFS command to the actuator range and the band (80)
(docs/equations.md 3.5).

The inputs that ride exactly on the band edges are, with sigma = v^2,

    u_edge_max(s) = M(s) sigma_max'(s) / 2 + a(s) sigma_max(s) + m g z'(s)
    u_edge_min(s) = M(s) sigma_min'(s) / 2 + a(s) sigma_min(s) + m g z'(s)

(v v' = sigma'/2; equations.md's (80) written for terrain). Two readings of (80)
are offered as `SaturationMode`:

* "near_edge" (default, a [choice] of docs/equations.md): the edge inputs bound
  u only when the state is within `margin` of the edge (v >= v_max - margin, resp.
  v <= v_min + margin); elsewhere only the actuator range -U2 <= u <= U1 applies.
  This does not brake while far below v_max, and with v_min = 0 (v_f = 0) it
  still lets the robot brake.
* "paper": (80) as printed, by the sign of the command: u >= 0 becomes
  min(U1, u, u_edge_max), u <= 0 becomes max(-U2, u, u_edge_min), at any state.
  Where v_max(s) falls (a braking arc), u_edge_max < 0, so a positive command
  turns into braking even far below v_max; with v_f = 0, v_min = 0 and
  u_edge_min = m g z' = 0 on flat ground, so a negative command is cut to 0.
  On the case study this drives the robot backwards from rest (see
  docs/case_study.md).

A third mode, "friction" (beyond the paper), makes the scheme
friction-consistent. (80) bounds u by the actuator range U1, U2 (25)-(26) and
the band, whose upper edge keeps steady cornering within friction (the skid
bound (16) has sdd = 0), but nothing bounds the *tangential* force by
friction: the case study's U1 = 140 N is twice eta m g = 70.6 N. "friction"
is "near_edge" with the limits further clipped to the generalized forces a
friction-feasible wheel-force set can produce at the sampled (s, v),
[u_fric_min, u_fric_max] (`FrictionLimits`): every applied u then has an
allocation (81) with a non-negative margin.

One LeafSystem does the limits and the clamp: pydrake binds Drake's
`Saturation` only with fixed limits (the variable-limit constructor is not in
the Python bindings), so a variable-limit clamp has to be written here.
"""

from __future__ import annotations

import bisect

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from pfs_drake.declarations import SATURATION_MODES
from pfs_drake.model.contact import FrictionLimits
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.offline.band import VelocityBand


class BandLimits:
    """Input limits [u_lo, u_hi] [N] at a state (s [m], v [m/s]) ((80)).

    Args:
        path, robot: the path and robot (M, a, m g z' of the edge inputs).
        band: the `VelocityBand` whose edges bound the motion.
        mode: "near_edge", "paper" or "friction" (see the module docstring).
        margin: how close to an edge (m/s) the edge input starts to apply
            in "near_edge".
        friction_utilisation: mode "friction": the share of each wheel's
            friction eta F_i its limits may use, in (0, 1].

    sigma_max' and sigma_min' are the slopes of the band's sigma on each grid
    interval (the band is linear in sigma between grid points). With
    mode="friction" the "near_edge" limits are clipped into the friction
    limits `friction.limits(s, v)` (a `FrictionLimits`, also an attribute).
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        band: VelocityBand,
        mode: str = "near_edge",
        margin: float = 0.05,
        friction_utilisation: float = 1.0,
    ):
        if mode not in SATURATION_MODES:
            raise ValueError(
                f"saturation.mode must be one of {SATURATION_MODES}, got {mode!r}"
            )
        if not np.isfinite(margin) or margin < 0:
            raise ValueError(f"saturation.margin must be >= 0 [m/s], got {margin}")
        self.mode, self.margin = mode, margin
        self.U1, self.U2 = robot.U1, robot.U2
        self.friction = (
            FrictionLimits(path, robot, friction_utilisation)
            if mode == "friction"
            else None
        )
        s = band.s
        self._s, self._band = s, band
        mid = 0.5 * (s[1:] + s[:-1])
        M, a, gz = path_coefficients(path, robot, mid)
        h = np.diff(s)
        edges = {}
        for name, v in (("max", band.v_max), ("min", band.v_min)):
            sigma = v**2
            slope = np.diff(sigma) / h
            sigma_mid = 0.5 * (sigma[1:] + sigma[:-1])
            edges[name] = 0.5 * M * slope + a * sigma_mid + gz
        self._u_edge_max, self._u_edge_min = edges["max"], edges["min"]
        # Python lists for the per-tick lookups (bisect and float arithmetic
        # instead of numpy calls on scalars, ~1 us each; the band's own are
        # in `VelocityBand.at`).
        self._s_list = s.tolist()
        self._edge_list = list(zip(edges["min"].tolist(), edges["max"].tolist()))
        self._s_end = self._s_list[-1]

    def _interval(self, s: float) -> int:
        return min(max(bisect.bisect_right(self._s_list, s) - 1, 0), len(self._s) - 2)

    def edge_inputs(self, s: float) -> tuple[float, float]:
        """(u_edge_min, u_edge_max) [N] at arc length s [m]."""
        return self._edge_list[self._interval(s)]

    def band_at(self, s: float) -> tuple[float, float]:
        """(v_min, v_max) [m/s] at s clamped into [0, s_f], sigma interpolated
        linearly (`VelocityBand.at`)."""
        return self._band.at(min(max(float(s), self._s_list[0]), self._s_end))

    def apply(self, u_cmd: float, s: float, v: float) -> tuple[float, float, float]:
        """(u, u_lo, u_hi) [N]: the saturated input and the limits at (s, v)."""
        lo, hi = self.limits(s, v)
        if self.mode == "paper" and s < self._s_end:
            e_min, e_max = self.edge_inputs(s)
            if u_cmd >= 0:
                return min(self.U1, u_cmd, e_max), lo, hi
            return max(-self.U2, u_cmd, e_min), lo, hi
        return min(max(u_cmd, lo), hi), lo, hi

    def limits(self, s: float, v: float) -> tuple[float, float]:
        """[u_lo, u_hi] [N] at (s, v). In "paper" mode these are
        max(-U2, u_edge_min) and min(U1, u_edge_max), which may cross (lo > hi):
        (80) then acts by the sign of the command, see `apply`. In "friction"
        mode both lie in [u_fric_min, u_fric_max] wherever that is defined."""
        lo, hi = -self.U2, self.U1
        e_min, e_max = self.edge_inputs(s)
        if s >= self._s_end:
            # Past the goal the band is undefined: keep the actuator range.
            return lo, hi
        if self.mode == "paper":
            return max(lo, e_min), min(hi, e_max)
        v_min, v_max = self.band_at(s)
        if v >= v_max - self.margin:
            hi = min(hi, e_max)
        if v <= v_min + self.margin and v_min > 0.0:
            lo = max(lo, e_min)
        hi = max(lo, hi)
        if self.friction is not None:
            f_lo, f_hi = self.friction.limits(s, v)
            if np.isfinite(f_lo):
                # Clip into the friction range rather than intersect: where
                # the band's edge input lies beyond what friction allows (e.g.
                # braking harder than eta F permits) the nearest producible
                # force is applied, and u never exceeds friction. Where
                # friction cannot hold the path at v at all (nan), the band
                # limits stay (the allocation then reports the skid).
                lo, hi = min(max(lo, f_lo), f_hi), min(max(hi, f_lo), f_hi)
        return lo, hi


# The layout of `BandSaturation`'s `record` output.
RECORD_FIELDS = ("u", "u_lo", "u_hi", "saturated")


class BandSaturation(LeafSystem):
    """Clamp `u_cmd` to the actuator range and the band edges (docs/equations.md (80)),
    and with mode "friction" to the friction limits.

    Input ports:
        u_cmd: the unsaturated command [N].
        state: [s (m), v (m/s), ...] the controller's sampled state, so the
            limits (and hence the applied input) are constant between ticks.
    Output ports:
        u: the saturated generalized force [N].
        limits: [u_lo, u_hi] [N].
        saturated: 1 if u != u_cmd else 0.
        record: the three in one vector [u, u_lo, u_hi, saturated]
            (`RECORD_FIELDS`), one Python call per tick for all of them
            (`MakePfsDiagram` splits it with a C++ Demultiplexer and uses
            only this port).
    """

    def __init__(self, limits: BandLimits, state_size: int = 3):
        super().__init__()
        self.band_limits = limits
        self._u_cmd = self.DeclareVectorInputPort("u_cmd", 1)
        self._state = self.DeclareVectorInputPort("state", state_size)
        # The outputs are functions of the inputs only (held controller
        # outputs in the diagram): narrowing the prerequisites keeps Drake
        # from recomputing them at every integrator stage. The clamp runs
        # once per input change, in a cache entry that all three outputs read
        # (with mode "friction" it solves two SOCPs).
        inputs = {self.all_input_ports_ticket()}
        self._clamp_cache = self.DeclareCacheEntry(
            "clamp: (u_cmd, u, u_lo, u_hi)",
            ValueProducer(
                allocate=AbstractValue.Make((0.0, 0.0, 0.0, 0.0)).Clone,
                calc=self._calc_clamp,
            ),
            prerequisites_of_calc=inputs,
        )
        clamp = {self._clamp_cache.ticket()}
        self.DeclareVectorOutputPort("u", 1, self.CalcU, prerequisites_of_calc=clamp)
        self.DeclareVectorOutputPort(
            "limits", 2, self.CalcLimits, prerequisites_of_calc=clamp
        )
        self.DeclareVectorOutputPort(
            "saturated", 1, self.CalcSaturated, prerequisites_of_calc=clamp
        )
        # Computed by its own callback, not from the cache entry: one Python
        # call per input change where the three ports above cost four.
        self.DeclareVectorOutputPort(
            "record", len(RECORD_FIELDS), self.CalcRecord, prerequisites_of_calc=inputs
        )

    def _calc_clamp(self, context, value):
        x = self._state.Eval(context)
        u_cmd = float(self._u_cmd.Eval(context)[0])
        u, lo, hi = self.band_limits.apply(u_cmd, float(x[0]), float(x[1]))
        value.set_value((u_cmd, u, lo, hi))

    def CalcRecord(self, context, output: BasicVector):
        x = self._state.Eval(context)
        u_cmd = float(self._u_cmd.Eval(context)[0])
        u, lo, hi = self.band_limits.apply(u_cmd, float(x[0]), float(x[1]))
        output.SetFromVector([u, lo, hi, float(u != u_cmd)])

    def _clamp(self, context):
        return self._clamp_cache.Eval(context)

    def CalcU(self, context, output: BasicVector):
        output.SetAtIndex(0, self._clamp(context)[1])

    def CalcLimits(self, context, output: BasicVector):
        _, _, lo, hi = self._clamp(context)
        output.SetFromVector([lo, hi])

    def CalcSaturated(self, context, output: BasicVector):
        u_cmd, u, _, _ = self._clamp(context)
        output.SetAtIndex(0, float(u != u_cmd))
