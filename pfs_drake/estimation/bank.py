"""All obstacles' sensors and Kalman filters as two systems (issue 22).

`AddObstacleSensor` + `ObstacleEstimator` build one chain per obstacle:
~15 systems, two Python update callbacks and a Python output per obstacle
and tick, which made the obstacle count, not the physics, the cost of a
scene. `AddObstacleSensorBank` and `ObstacleEstimatorBank` compute the same
numbers for N obstacles in one sensor system and one filter system:

* the sensor's random streams are kept: per obstacle the same Drake
  `RandomSource`s (noise, outlier draw, drop draw) in the same order, so
  `Diagram.SetRandomContext` seeds them with the same seeds as the chains;
  Multiplexers (C++) stack them into one input each;
* `ObstacleSensorBank` is the chain's arithmetic at the sample times k / rate
  (its periodic update is the chain's ZeroOrderHold: it reads the random
  sources before their update at the same instant, as the hold did): the
  truth from the same `PiecewisePolynomial`s, noise scaled, the outliers
  added in the Adder's order, the yaw wrapped as `WrapToSystem` does, the
  stall hold, the validity flag and the stamp;
* `ObstacleEstimatorBank` runs the filter of `ObstacleEstimator` on all
  obstacles at once, with the same matrix expressions broadcast over the
  obstacles (numpy's matmul and linalg.solve evaluate each slice of a stack
  with the same BLAS/LAPACK call as a single matrix, tests/test_bank.py
  checks the outputs bit for bit against the chains); the rare branches
  (initialization, track loss, re-initialization after gating) per obstacle.

Outputs are stacked per obstacle: `measurements` (5 N), `estimates` (8 N),
`covariances` (64 N), `statuses` (11 N); `sim.diagram` splits them with
Demultiplexers (C++) into the per-obstacle ports its users read.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
)
from pydrake.systems.primitives import Multiplexer, RandomSource
from pydrake.trajectories import PiecewisePolynomial

from pfs_drake.estimation.estimator import EstimatorStatus
from pfs_drake.estimation.kalman import (
    _YAW,
    MEASUREMENT_MATRIX,
    NUM_STATES,
    EstimatorParams,
    measurement_covariance,
    wrap_angle,
)
from pfs_drake.estimation.models import (
    linear_matrices,
    model_initial_covariance,
    propagate,
)
from pfs_drake.estimation.sensor import (
    NUM_MEASURED,
    SensorParams,
    _piecewise_constant,
    outlier_jump,
    outlier_parameters,
    sensor_schedule,
)
from pfs_drake.estimation.streams import SensorStreams

MEASUREMENT_SIZE = 5
STATUS_SIZE = len(EstimatorStatus.get_fields())
_S = {name: i for i, name in enumerate(EstimatorStatus.get_fields())}


# Transition matrices kept (`ModelPropagator.matrices`): the sample
# grid and the control ticks between samples give ~rate ratio + 2 distinct
# values of dt in a run; 64 leaves room for irregular stamps.
_CACHE_SIZE = 64


def _select(mask: np.ndarray):
    """The rows of `mask`: a slice of all (a view, no gather) when every row
    is selected, else their indices."""
    return slice(None) if np.count_nonzero(mask) == len(mask) else np.flatnonzero(mask)


# Up to this many obstacles the predicted means' usual case is tested on
# Python floats (`_few_predicted_means`).
_FEW = 4
_PI, _TWO_PI = np.pi, 2.0 * np.pi

# The identity of the Joseph form (`_kalman_update`), built once.
_EYE = np.eye(NUM_STATES)
_EYE.setflags(write=False)


def stack_by_breaks(trajectories) -> list:
    """[(indices, PiecewisePolynomial)]: the trajectories with the same
    breaks stacked row-wise into one, in order of first appearance (the same
    polynomial objects, so each entry evaluates as in its own trajectory: one
    call per group and sample instead of one per obstacle)."""
    groups = {}
    for j, traj in enumerate(trajectories):
        groups.setdefault(tuple(traj.get_segment_times()), []).append(j)
    out = []
    for breaks, idx in groups.items():
        segments = [
            np.vstack([trajectories[j].getPolynomialMatrix(i) for j in idx])
            for i in range(len(breaks) - 1)
        ]
        out.append((np.array(idx), PiecewisePolynomial(segments, list(breaks))))
    return out


def _evaluate(groups, rows: int, n: int, t: float) -> np.ndarray:
    """(n, rows) values at t [s] of the stacked trajectories `groups`."""
    out = np.empty((n, rows))
    for idx, traj in groups:
        out[idx] = traj.value(t).reshape(len(idx), rows)
    return out


def _wrap_to(value, low: float, high: float):
    """Drake's `math::wrap_to` (what `WrapToSystem` computes), elementwise."""
    span = high - low
    return value - span * np.floor((value - low) / span)


class ObstacleSensorBank(LeafSystem):
    """The measurement chains of `AddObstacleSensor` for N obstacles.

    Inputs: `noise` (3 N: each obstacle's standard Gaussian draw), `drop_draw`
    (N uniform draws) and, with `outlier_rate_hz` > 0, `outlier_draw` (3 N).
    Output `measurements` (5 N): per obstacle the held `ObstacleMeasurement`
    [x, y, yaw, valid, time] of the last sample k / rate_hz (zeros, i.e.
    invalid, before the first). Built by `AddObstacleSensorBank`.
    """

    def __init__(self, motions, params: SensorParams, t_end: float):
        super().__init__()
        n = len(motions)
        self.num_obstacles = n
        self._p = params
        self._truths = stack_by_breaks([m.trajectory(t_end) for m in motions])
        self._schedules = stack_by_breaks(
            [sensor_schedule(m, params, t_end) for m in motions]
        )
        half = 0.5 * params.period
        self._outliers = _piecewise_constant(
            [(o[0] - half, o[0] + half) for o in params.outliers],
            [np.asarray(o[1:], dtype=float) for o in params.outliers],
            NUM_MEASURED,
            t_end,
        )
        self._scheduled_outliers = len(params.outliers) > 0
        self._gain = np.array([params.sigma_x, params.sigma_y, params.sigma_yaw])
        self._stalls = [tuple(map(float, s)) for s in params.stalls]
        self._random_outliers = (
            outlier_parameters(params) if params.outlier_rate_hz > 0 else None
        )
        self._noise = self.DeclareVectorInputPort("noise", NUM_MEASURED * n)
        self._drop = self.DeclareVectorInputPort("drop_draw", n)
        self._outlier_draw = (
            self.DeclareVectorInputPort("outlier_draw", NUM_MEASURED * n)
            if self._random_outliers is not None
            else None
        )
        self._held = self.DeclareDiscreteState(MEASUREMENT_SIZE * n)
        self._stall_held = self.DeclareDiscreteState(NUM_MEASURED * n)
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)
        self.DeclareStateOutputPort("measurements", self._held)

    def _stalled(self, t: float) -> bool:
        return any(start <= t < end for start, end in self._stalls)

    def _update(self, context: Context, discrete_state) -> EventStatus:
        t = context.get_time()
        n = self.num_obstacles
        truth = _evaluate(self._truths, NUM_MEASURED, n, t)
        noise = self._noise.Eval(context).reshape(n, NUM_MEASURED)
        # Adder: zero, then each input in turn (truth, scaled noise, outliers).
        total = np.zeros((n, NUM_MEASURED)) + truth
        total = total + self._gain * noise
        if self._scheduled_outliers:
            # Without scheduled outliers the Adder's input is +0.0, and x +
            # 0.0 is x for every sum above (they hold no -0.0: 0.0 + -0.0
            # and 0.0 + x + -0.0 are +0.0): skipped, the same floats.
            total = total + self._outliers.value(t)[:, 0]
        if self._random_outliers is not None:
            draws = self._outlier_draw.Eval(context).reshape(n, NUM_MEASURED)
            rate, scale = self._random_outliers
            jumps = np.zeros((n, NUM_MEASURED))
            for j in np.flatnonzero(draws[:, 0] < rate):
                jumps[j] = outlier_jump(draws[j], rate, scale)
            total = total + jumps
        total[:, 2] = _wrap_to(total[:, 2], -np.pi, np.pi)
        if self._stalls:
            if self._stalled(t):
                total = (
                    context.get_discrete_state(self._stall_held)
                    .CopyToVector()
                    .reshape(n, NUM_MEASURED)
                )
            else:
                discrete_state.set_value(self._stall_held, total.reshape(-1))
        schedule = _evaluate(self._schedules, 1, n, t)[:, 0]
        drop = self._drop.Eval(context)
        valid = schedule * np.where(drop >= self._p.drop_probability, 1.0, 0.0)
        out = np.empty((n, MEASUREMENT_SIZE))
        out[:, :NUM_MEASURED] = total
        out[:, 3] = valid
        out[:, 4] = t
        discrete_state.set_value(self._held, out.reshape(-1))
        return EventStatus.Succeeded()


def AddObstacleSensorBank(
    builder: DiagramBuilder,
    motions,
    params: SensorParams,
    *,
    t_end,
    streams: bool = False,
):
    """Adds the N obstacles' sensors to `builder` (`ObstacleSensorBank`
    "obstacle_sensors" and, per obstacle j, the RandomSources "sensor_{j}_noise",
    ["sensor_{j}_outlier_draw"], "sensor_{j}_drop_draw" in the order the
    chains of `AddObstacleSensor` hold them, so that `SetRandomContext` seeds
    them alike); returns the bank. With `streams`, one `SensorStreams`
    "obstacle_sensor_streams" draws the same numbers instead of the
    RandomSources (covering [0, t_end]); it must then be seeded with
    `SensorStreams.SetSeeds` (`simulate.run_diagram` does)."""
    if not isinstance(params, SensorParams):
        raise TypeError(f"params: expected SensorParams, got {type(params)}")
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end: must be finite and > 0, got {t_end!r}")
    n, period = len(motions), params.period
    bank = builder.AddNamedSystem(
        "obstacle_sensors", ObstacleSensorBank(motions, params, t_end)
    )
    names = ["noise", "drop_draw"]
    if params.outlier_rate_hz > 0:
        names.insert(1, "outlier_draw")
    sizes = {"noise": NUM_MEASURED, "outlier_draw": NUM_MEASURED, "drop_draw": 1}
    kinds = {
        "noise": RandomDistribution.kGaussian,
        "outlier_draw": RandomDistribution.kUniform,
        "drop_draw": RandomDistribution.kUniform,
    }
    if streams:
        source = builder.AddNamedSystem(
            STREAMS_NAME,
            SensorStreams(
                [(name, sizes[name], kinds[name]) for name in names], n, period, t_end
            ),
        )
        for name in names:
            builder.Connect(source.GetOutputPort(name), bank.GetInputPort(name))
        return bank
    sources = {name: [] for name in names}
    for j in range(n):
        for name in names:
            sources[name].append(
                builder.AddNamedSystem(
                    f"sensor_{j}_{name}",
                    RandomSource(kinds[name], sizes[name], period),
                )
            )
    for name in names:
        mux = builder.AddNamedSystem(
            f"obstacle_sensors_{name}", Multiplexer([sizes[name]] * n)
        )
        for j, source in enumerate(sources[name]):
            builder.Connect(source.get_output_port(0), mux.get_input_port(j))
        builder.Connect(mux.get_output_port(0), bank.GetInputPort(name))
    return bank


# The name of the `SensorStreams` system of `AddObstacleSensorBank(...,
# streams=True)`.
STREAMS_NAME = "obstacle_sensor_streams"


class ModelPropagator:
    """One motion model's prediction of stacked tracks (`models`), with its
    matrices cached by dt: the prediction step of `ObstacleEstimatorBank`
    and of each model filter of the IMM."""

    def __init__(self, model: str, params: EstimatorParams):
        self.model = model
        self._params = params
        self._cache = {}  # dt [s] -> (F, Q), see `matrices`

    def matrices(self, dt: float):
        """(F(dt), Q(dt)) of the model (`models.linear_matrices`: for the
        paper's model `transition_matrix` and `process_noise_covariance`),
        cached by dt [s]: the sample and tick grids make a few values recur
        (the cache is cleared past `_CACHE_SIZE` entries)."""
        found = self._cache.get(dt)
        if found is None:
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.clear()
            found = linear_matrices(self.model, dt, self._params)
            for matrix in found:
                matrix.setflags(write=False)
            self._cache[dt] = found
        return found

    def transitions(self, dt: np.ndarray, noise: bool = True):
        """F(dt_j) and (with `noise`) Q(dt_j), stacked (one broadcast matrix
        when all dt_j agree, the usual case)."""
        if (dt == dt[0]).all():
            F, Q = self.matrices(float(dt[0]))
            return F[None], (Q[None] if noise else None)
        F = np.empty((len(dt), NUM_STATES, NUM_STATES))
        Q = np.empty_like(F) if noise else None
        for value in np.unique(dt):
            rows = dt == value
            F[rows], Q_value = self.matrices(float(value))
            if noise:
                Q[rows] = Q_value
        return F, Q

    def propagate(self, mean, cov, dt):
        """The model's prediction of stacked means (k, 8) and covariances
        (k, 8, 8) (None: the means only, (mean, None)) over dt (k,) [s]:
        F mean and F P F^T + Q, with the CTRV mean and its Jacobian F
        (`models.ctrv_step`) for the turning model (`models.propagate` with
        this propagator's cached matrices)."""
        return propagate(
            self.model,
            mean,
            cov,
            dt,
            self._params,
            matrices=lambda d: self.transitions(d, noise=cov is not None),
        )


class ObstacleEstimatorBank(LeafSystem):
    """`ObstacleEstimator` for N obstacles (see its docstring for the filter).

    Input `measurements` (5 N). Outputs, stacked per obstacle: `estimates`
    (8 N, the means predicted to the context time, zeros before a track),
    `covariances` (64 N, predicted; +inf diagonal before a track) and
    `statuses` (11 N, `EstimatorStatus`).
    """

    def __init__(self, params: EstimatorParams, num_obstacles: int):
        super().__init__()
        if not isinstance(params, EstimatorParams):
            raise TypeError(f"params: expected EstimatorParams, got {type(params)}")
        n = self.num_obstacles = int(num_obstacles)
        self._params = params
        self._H = np.array(MEASUREMENT_MATRIX)
        self._R = measurement_covariance(params)
        self._P0 = model_initial_covariance(params.model, params)
        # The IMM (`bank_imm`) predicts with one propagator per model filter.
        self._propagator = (
            None if params.model == "imm" else ModelPropagator(params.model, params)
        )
        # Whether the predicted means are F(dt) mean (`_calc_predicted_means`'
        # fast path): a linear model, predicted by this class's `_propagate`.
        self._linear_means = (
            self._propagator is not None
            and params.model != "ctrv"
            and type(self)._propagate is ObstacleEstimatorBank._propagate
        )
        self._measurements = self.DeclareVectorInputPort(
            "measurements", MEASUREMENT_SIZE * n
        )
        self._mean = self.DeclareDiscreteState(NUM_STATES * n)
        self._cov = self.DeclareDiscreteState(NUM_STATES * NUM_STATES * n)
        self._status = self.DeclareDiscreteState(STATUS_SIZE * n)
        self._last = self.DeclareDiscreteState(np.full(NUM_MEASURED * n, np.nan))
        self._groups = (self._mean, self._cov, self._status, self._last)
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)
        depends = {self.xd_ticket(), self.time_ticket()}
        # The output port caches the predicted means itself (one Python call
        # per change of the state or the clock).
        self.DeclareVectorOutputPort(
            "estimates",
            NUM_STATES * n,
            lambda context, out: out.SetFromVector(self._predicted_means(context)),
            prerequisites_of_calc=depends,
        )
        self.DeclareVectorOutputPort(
            "covariances",
            NUM_STATES * NUM_STATES * n,
            self._calc_covariances,
            prerequisites_of_calc=depends,
        )
        self.DeclareStateOutputPort("statuses", self._status)

    def _state(self, context: Context):
        n = self.num_obstacles
        xd = context.get_discrete_state
        mean = xd(self._mean).CopyToVector().reshape(n, NUM_STATES)
        cov = xd(self._cov).CopyToVector().reshape(n, NUM_STATES, NUM_STATES)
        status = xd(self._status).CopyToVector().reshape(n, STATUS_SIZE)
        return mean, cov, status

    def _propagate(self, mean, cov, dt):
        """`ModelPropagator.propagate` of the bank's model."""
        return self._propagator.propagate(mean, cov, dt)

    def _predict_tracks(self, sel, mean, cov, dt) -> None:
        """Predicts the tracks `sel` of the stacked (mean, cov) over dt [s]
        in place; a hook for the IMM's model filters."""
        mean[sel], cov[sel] = self._propagate(mean[sel], cov[sel], dt)

    def _initialize_track(self, j: int, z):
        """(mean, covariance) of obstacle j's track born (or re-born) from
        the measurement z; a hook for the IMM's model filters."""
        return self._initialize(z)

    def _update(self, context: Context, discrete_state) -> EventStatus:
        p = self._params
        m = self._measurements.Eval(context).reshape(-1, MEASUREMENT_SIZE)
        if np.count_nonzero(np.isfinite(m[:, 4])) != len(m):
            bad = m[~np.isfinite(m[:, 4]), 4][0]
            raise RuntimeError(f"ObstacleEstimator: non-finite measurement time {bad}")
        mean, cov, status = self._state(context)
        last = (
            context.get_discrete_state(self._last)
            .CopyToVector()
            .reshape(-1, NUM_MEASURED)
        )
        z, stamp = m[:, :NUM_MEASURED].copy(), m[:, 4]
        if len(m) <= _FEW and self._usual(m, status, last):
            # Every track initialized and measured anew: the general code's
            # path with every mask true, without forming the masks.
            every = slice(None)
            self._predict_tracks(every, mean, cov, stamp - status[:, _S["time"]])
            status[:, _S["time"]] = stamp
            status[:, _S["last_seen"]] = stamp
            self._correct(every, z, mean, cov, status, last)
            mean[:, _YAW] = wrap_angle(mean[:, _YAW])
            cov[:] = 0.5 * (cov + cov.transpose(0, 2, 1))
            for group, value in zip(self._groups, (mean, cov, status, last)):
                discrete_state.set_value(group, value.reshape(-1))
            return EventStatus.Succeeded()
        # ndarray.all, not np.all: the same test without its dispatch.
        valid = (m[:, 3] > 0.5) & np.isfinite(z).all(axis=1)
        stale = valid & p.reject_repeats & (z == last).all(axis=1)
        initialized = status[:, _S["initialized"]] >= 0.5
        newer = stamp > status[:, _S["time"]]
        timeout = p.track_timeout
        timed_out = (
            np.zeros_like(valid)
            if timeout is None
            else stamp - status[:, _S["last_seen"]] > timeout
        )
        born = ~initialized & valid
        lost = initialized & newer & ~valid & timed_out
        step = initialized & newer & ~lost
        touched = born | step
        # np.count_nonzero, not ndarray.any (its Python wrapper costs more
        # than the test): this runs at the sensor rate for every obstacle.
        any_born, any_lost = np.count_nonzero(born), np.count_nonzero(lost)
        for j in np.flatnonzero(born) if any_born else ():
            mean[j], cov[j] = self._initialize_track(j, z[j])
            status[j, _S["initialized"]], status[j, _S["time"]] = 1.0, stamp[j]
            status[j, _S["last_seen"]], status[j, _S["consecutive_gated"]] = (
                stamp[j],
                0.0,
            )
            status[j, _S["updates"]] = 0.0
            last[j] = z[j]
        for j in np.flatnonzero(lost) if any_lost else ():
            status[j, _S["initialized"]], status[j, _S["time"]] = 0.0, stamp[j]
            status[j, _S["lost"]] += 1
            status[j, _S["consecutive_gated"]] = status[j, _S["updates"]] = 0
            mean[j] = 0.0
            cov[j] = self._P0
            last[j] = np.nan
        if np.count_nonzero(step):
            sel = _select(step)
            self._predict_tracks(sel, mean, cov, stamp[sel] - status[sel, _S["time"]])
            status[sel, _S["time"]] = stamp[sel]
            seen = step & valid
            status[seen, _S["last_seen"]] = stamp[seen]
            status[step & ~valid, _S["dropped"]] += 1
            status[seen & stale, _S["stale"]] += 1
            measured = seen & ~stale
            if np.count_nonzero(measured):
                self._correct(_select(measured), z, mean, cov, status, last)
        any_touched = np.count_nonzero(touched)
        if not (any_touched or any_lost):
            return EventStatus.DidNothing()
        if any_touched:
            t = _select(touched)
            mean[t, _YAW] = wrap_angle(mean[t, _YAW])
            cov[t] = 0.5 * (cov[t] + cov[t].transpose(0, 2, 1))
        discrete_state.set_value(self._mean, mean.reshape(-1))
        discrete_state.set_value(self._cov, cov.reshape(-1))
        discrete_state.set_value(self._status, status.reshape(-1))
        discrete_state.set_value(self._last, last.reshape(-1))
        return EventStatus.Succeeded()

    def _usual(self, m: np.ndarray, status: np.ndarray, last: np.ndarray) -> bool:
        """Whether every obstacle's measurement row of `m` is valid (flag
        set, x, y, yaw finite), not a repeat (with `reject_repeats`) and
        newer than its initialized track: `_update`'s masks all true but
        `born` and `lost`, tested on Python floats (a few obstacles)."""
        reject = self._params.reject_repeats
        i_init, i_time = _S["initialized"], _S["time"]
        for row, track, previous in zip(m.tolist(), status.tolist(), last.tolist()):
            x, y, yaw, flag, stamp = row
            if not (
                flag > 0.5
                and math.isfinite(x)
                and math.isfinite(y)
                and math.isfinite(yaw)
                and track[i_init] >= 0.5
                and stamp > track[i_time]
            ):
                return False
            if reject and [x, y, yaw] == previous:
                return False
        return True

    def _initialize(self, z):
        mean = np.zeros(NUM_STATES)
        mean[0], mean[1], mean[_YAW] = z[0], z[1], wrap_angle(z[2])
        return mean, self._P0.copy()

    def _correct(self, sel, z, mean, cov, status, last) -> None:
        """The measurement update of the obstacles `sel` (indices, or a slice
        of all; valid, not stale), with `ObstacleEstimator._Update`'s
        expressions broadcast over them."""
        p, H, R = self._params, self._H, self._R
        last[sel] = z[sel]
        P = cov[sel]
        innovation = z[sel] - (H @ mean[sel][:, :, None])[:, :, 0]
        innovation[:, 2] = wrap_angle(innovation[:, 2])
        S = H @ P @ H.T + R
        d2 = (innovation[:, None, :] @ np.linalg.solve(S, innovation[:, :, None]))[
            :, 0, 0
        ]
        gated = d2 > p.gate_chi2
        k = sel
        if np.count_nonzero(gated):
            idx = np.arange(len(mean))[sel]
            for j in idx[gated]:
                status[j, _S["gated"]] += 1
                status[j, _S["consecutive_gated"]] += 1
                if status[j, _S["consecutive_gated"]] >= p.max_consecutive_gated:
                    mean[j], cov[j] = self._initialize_track(j, z[j])
                    status[j, _S["reinitialized"]] += 1
                    status[j, _S["consecutive_gated"]] = status[j, _S["updates"]] = 0
            keep = ~gated
            if not np.count_nonzero(keep):
                return
            k = idx[keep]
            # P is a copy when sel is an index array; with a slice it views
            # cov, which the re-initializations above wrote: use the copy.
            P, S, innovation = P[keep], S[keep], innovation[keep]
        mean[k], cov[k] = self._kalman_update(k, mean[k], P, S, innovation, z[k])
        status[k, _S["accepted"]] += 1
        status[k, _S["updates"]] += 1
        status[k, _S["consecutive_gated"]] = 0

    def _kalman_update(self, k, mean, P, S, innovation, z):
        """The Joseph-form update of the tracks `k` (indices or a slice)
        whose innovations passed the gate: their (means, covariances) from
        the predicted ones (mean, P), S = H P H^T + R and the innovations;
        `z` their measurements (the IMM's model filters use them)."""
        H, R = self._H, self._R
        K = np.linalg.solve(S, H @ P).transpose(0, 2, 1)  # P H^T S^-1
        mean = mean + (K @ innovation[:, :, None])[:, :, 0]
        I_KH = _EYE - K @ H
        return mean, I_KH @ P @ I_KH.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)

    def _predicted_means(self, context: Context) -> np.ndarray:
        """The means predicted to the context time, stacked (8 N); zeros for
        an obstacle without a track."""
        n = self.num_obstacles
        xd = context.get_discrete_state
        status = xd(self._status).get_value()
        if n <= _FEW and self._linear_means:
            out = self._few_predicted_means(context, status, xd)
            if out is not None:
                return out
        on = status[_S["initialized"] :: STATUS_SIZE] >= 0.5
        mean = xd(self._mean).get_value().reshape(n, NUM_STATES)
        dt = context.get_time() - status[_S["time"] :: STATUS_SIZE]
        ahead = on & (dt > 0)
        every = np.count_nonzero(ahead) == n
        if every and self._linear_means and np.count_nonzero(dt != dt[0]) == 0:
            # The usual case, every track predicted forward by the same dt
            # with a linear model: `propagate`'s product F mean with the
            # cached F (the same matmul, so the same floats) without its
            # per-call broadcasting and dispatch (this runs at every tick).
            F = self._propagator.matrices(float(dt[0]))[0]
            out = (F[None] @ mean[:, :, None])[:, :, 0]
        elif every:  # every track predicted forward
            out = self._propagate(mean, None, dt)[0]
        else:
            out = mean.copy()
            if np.count_nonzero(ahead):
                out[ahead] = self._propagate(mean[ahead], None, dt[ahead])[0]
            out[~on] = 0.0  # no track: zeros (their wrapped yaw stays 0)
        out[:, _YAW] = wrap_angle(out[:, _YAW])
        return out.reshape(-1)

    def _few_predicted_means(self, context, status, xd):
        """`_predicted_means`' usual case for a few obstacles, its tests on
        Python floats (numpy's calls on 1-4 element arrays cost more than
        the tests): every track on and predicted forward by the same dt,
        then the same matmul and the same yaw wrap (x + pi, % 2 pi, - pi:
        single IEEE operations, and Python's float % and numpy's remainder
        both take fmod's result with the divisor's sign). None otherwise."""
        rows = status.tolist()
        t = context.get_time()
        dt = t - rows[_S["time"]]
        for j in range(0, len(rows), STATUS_SIZE):
            if not (
                rows[j + _S["initialized"]] >= 0.5 and t - rows[j + _S["time"]] == dt
            ):
                return None
        if not dt > 0:
            return None
        n = self.num_obstacles
        mean = xd(self._mean).get_value().reshape(n, NUM_STATES)
        F = self._propagator.matrices(dt)[0]
        out = (F[None] @ mean[:, :, None])[:, :, 0]
        out[:, _YAW] = [(y + _PI) % _TWO_PI - _PI for y in out[:, _YAW].tolist()]
        return out.reshape(-1)

    def _calc_covariances(self, context: Context, output: BasicVector) -> None:
        mean, cov, status = self._state(context)
        dt = context.get_time() - status[:, _S["time"]]
        ahead = dt > 0
        if ahead.any():
            cov[ahead] = self._propagate(mean[ahead], cov[ahead], dt[ahead])[1]
        cov[status[:, _S["initialized"]] < 0.5] = np.diag(np.full(NUM_STATES, np.inf))
        output.SetFromVector(cov.reshape(-1))


__all__ = [
    "AddObstacleSensorBank",
    "MEASUREMENT_SIZE",
    "ModelPropagator",
    "ObstacleEstimatorBank",
    "ObstacleSensorBank",
    "STATUS_SIZE",
]
