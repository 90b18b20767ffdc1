"""Numerical verification of the paper's Lyapunov claims (docs/equations.md 3.2,
3.3; issue 6).

This module gathers the public names of the verification package, one module
per check (`derivatives`, `decrease_maps`, `gains`, `equilibria`,
`switching`) plus the runs they use (`records`, `rates`), `report` (`verify`)
and `figures`.

`verify(scenario)` runs six checks and returns a `VerificationReport`
(`pfs-drake verify SCENARIO --out DIR` writes it as `lyapunov.json` plus figures):

1. `trajectory_derivatives`: along the simulated PFS run (and along a run of the
   unsaturated alarming law with the true obstacle motion, because on a scenario
   like the case study every alarming tick of the PFS run is saturated), at every
   control tick, per mode:
     (a) the analytic derivative (58) or (66) at the logged state,
     (b) dV/dt by automatic differentiation (`AutoDiffXd`) of V(s, v, t) and the
         plant's `EvalTimeDerivatives` at the APPLIED input, by the chain rule
         dV/dt = V_s sdot + V_v vdot + V_t,
     (c) the forward difference of the logged V over the hold interval.
   (58)/(66) assume the law is the applied input; where it was saturated the
   claim does not apply, and those ticks are reported apart: there (a) is
   corrected for the applied input, dV/dt = (58)/(66) + (V_v / M) (u - u_cmd),
   and compared with (b).
2. `decrease_maps`: dV/dt of the closed loop (unsaturated law) on an (s, v) grid
   inside the band at one frozen time, by one `BatchEvalTimeDerivatives` call
   of the plant, one map per mode.
3. `gain_conditions`: (61), (67), a_0 (69), S_0 (69), Vbar (74), region (70) and
   the sufficient conditions for the decrease (76) derived from (66).
4. `stationary_equilibria`: the roots of (73) for the scenario's obstacle made
   stationary, and a run of the alarming law converging to one of them.
5. `switching`: V at each mode switch, the number of switches, chattering.
6. `dwell_time`: dwell times between switches and the average dwell-time
   condition tau_a > ln(mu) / lambda of multiple Lyapunov functions.

The derivations (the applied-input correction, the zero-order-hold tolerance of
the finite difference, the decrease conditions replacing the illegible
(77)-(79)) are in docs/lyapunov.md. Units: SI throughout (m, s, kg, N, J, W).
"""

from pfs_drake.verification.common import (
    CHECK_NAMES,
    FAIL,
    MODE_NAMES,
    NOT_APPLICABLE,
    PASS,
    SKIPPED,
    CheckResult,
    VerifyOptions,
)
from pfs_drake.verification.decrease_maps import (
    DecreaseMap,
    check_decrease_maps,
    decrease_map,
)
from pfs_drake.verification.derivatives import (
    FD_EXCLUDED,
    TICK_COLUMNS,
    DerivativeSeries,
    check_trajectories,
    derivative_series,
    summarize_derivatives,
    tick_table,
)
from pfs_drake.verification.dwell import (
    average_dwell_time,
    check_dwell,
    dwell_report,
)
from pfs_drake.verification.equilibria import (
    check_stationary,
    equilibrium_basin,
    equilibrium_residual,
    find_equilibria,
    rest_input_mismatch,
    stationary_obstacle_position,
)
from pfs_drake.verification.figures import (
    write_figures,
)
from pfs_drake.verification.gains import (
    AnalysisBounds,
    analysis_bounds,
    check_gains,
    decrease_radii,
    robot_diameter,
    sample_decrease,
    speed_bound,
)
from pfs_drake.verification.rates import (
    LyapunovRates,
    active_rows,
)
from pfs_drake.verification.records import (
    TrajectoryRecord,
    run_forced_law,
    simulate_pfs,
    trajectory_record,
)
from pfs_drake.verification.report import (
    VerificationReport,
    format_summary,
    verify,
)
from pfs_drake.verification.switching import (
    check_switching,
    switching_report,
)

__all__ = [
    "AnalysisBounds",
    "CHECK_NAMES",
    "CheckResult",
    "DecreaseMap",
    "DerivativeSeries",
    "FAIL",
    "FD_EXCLUDED",
    "LyapunovRates",
    "MODE_NAMES",
    "NOT_APPLICABLE",
    "PASS",
    "SKIPPED",
    "TICK_COLUMNS",
    "TrajectoryRecord",
    "VerificationReport",
    "VerifyOptions",
    "active_rows",
    "analysis_bounds",
    "average_dwell_time",
    "check_dwell",
    "check_decrease_maps",
    "check_gains",
    "check_stationary",
    "check_switching",
    "check_trajectories",
    "decrease_map",
    "decrease_radii",
    "derivative_series",
    "dwell_report",
    "equilibrium_basin",
    "equilibrium_residual",
    "find_equilibria",
    "format_summary",
    "rest_input_mismatch",
    "robot_diameter",
    "run_forced_law",
    "sample_decrease",
    "simulate_pfs",
    "speed_bound",
    "stationary_obstacle_position",
    "summarize_derivatives",
    "switching_report",
    "tick_table",
    "trajectory_record",
    "verify",
    "write_figures",
]
