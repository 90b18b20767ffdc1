"""The obstacle sensor (spec section 4 [choice]: the paper gives no sensor model).

`AddObstacleSensor` builds the measurement chain from Drake primitives: the true
pose from a `TrajectorySource`, seeded Gaussian noise (`RandomSource`) scaled per
channel by a `Gain`, one-sample outliers, all summed by an `Adder`, the yaw wrapped
to [-pi, pi) like a real sensor would report it, a validity flag (dropout schedule
and seeded Bernoulli drops), a time stamp, and a `ZeroOrderHold` at the sensor rate.
Faults (each added to the chain only when set, so a fault-free sensor is the
same diagram with the same random streams): outliers at a rate (seeded jumps of
`outlier_sigmas` standard deviations), and stalls (intervals in which the sensor
repeats its last sample's values, bit for bit, with fresh stamps and valid = 1,
as a hung driver re-publishing its buffer does).

Measurement layout (`ObstacleMeasurement`, 5-vector):
    [x [m], y [m], yaw [rad], valid [1 = measured, 0 = dropped], time [s]]
`time` is when the sample was taken.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.common.containers import namedview
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import (
    Adder,
    Gain,
    Multiplexer,
    RandomSource,
    TrajectorySource,
    WrapToSystem,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from pfs_drake.config import SensorConfig
from pfs_drake.declarations import default_of
from pfs_drake.model.obstacle import ObstacleMotion, TrajectoryMotion

ObstacleMeasurement = namedview(
    "ObstacleMeasurement", ["x", "y", "yaw", "valid", "time"]
)
NUM_MEASURED = 3  # x, y, yaw


def _require(condition: bool, field: str, message: str, value) -> None:
    if not condition:
        raise ValueError(f"{field}: {message}, got {value!r}")


def _positive(params, field: str) -> None:
    value = getattr(params, field)
    _require(np.isfinite(value) and value > 0, field, "must be finite and > 0", value)


def _non_negative(params, field: str) -> None:
    value = getattr(params, field)
    _require(np.isfinite(value) and value >= 0, field, "must be finite and >= 0", value)


def _check_intervals(intervals, field: str, first: float = 0.0) -> None:
    """[t_start, t_end) intervals: finite, sorted, disjoint, t_start >= first."""
    previous_end = first
    for interval in intervals:
        array = np.asarray(interval, dtype=float)
        _require(array.shape == (2,), field, "each must be [t_start, t_end]", interval)
        _require(np.all(np.isfinite(array)), field, "must be finite", interval)
        _require(
            previous_end <= array[0] < array[1],
            field,
            f"must be sorted, disjoint, t_start >= {first:g} and t_start < t_end",
            intervals,
        )
        previous_end = array[1]


@dataclass(frozen=True)
class SensorParams:
    """The obstacle sensor [choice: the paper gives no sensor model].

    Attributes:
        rate_hz: sampling rate [Hz].
        sigma_x, sigma_y: standard deviation of the position noise [m].
        sigma_yaw: standard deviation of the yaw noise [rad].
        dropouts: intervals [t_start, t_end) [s], sorted and disjoint, in which every
            sample is flagged invalid. A sample exactly on a boundary may fall on
            either side (floating point); keep boundaries off the sample grid.
        drop_probability: probability that a sample is flagged invalid, independently
            per sample (seeded with the noise) [-].
        outliers: (t [s], dx [m], dy [m], dyaw [rad]) offsets added to the one
            sample nearest t (within half a period), to model spurious detections.
        outlier_rate_hz: mean number of random outliers per second [1/s]; each
            sample is an outlier with probability outlier_rate_hz / rate_hz
            (seeded with the noise), its position jumped by outlier_sigmas x
            sigma_x/sigma_y in a uniformly random direction and its yaw by
            outlier_sigmas x sigma_yaw with a random sign.
        outlier_sigmas: size of a random outlier in noise standard deviations.
        stalls: intervals [t_start, t_end) [s], sorted and disjoint, each
            starting after the first sample (t_start >= one period), in which
            the sensor repeats the values of its last sample before t_start.
    """

    # The scenario's declared defaults (pfs_drake.config.SensorConfig).
    rate_hz: float = default_of(SensorConfig, "rate_hz")
    sigma_x: float = default_of(SensorConfig, "sigma_xy")
    sigma_y: float = default_of(SensorConfig, "sigma_xy")
    sigma_yaw: float = default_of(SensorConfig, "sigma_yaw")
    dropouts: tuple[tuple[float, float], ...] = ()
    drop_probability: float = default_of(SensorConfig, "drop_probability")
    outliers: tuple[tuple[float, float, float, float], ...] = ()
    outlier_rate_hz: float = default_of(SensorConfig, "outlier_rate_hz")
    outlier_sigmas: float = default_of(SensorConfig, "outlier_sigmas")
    stalls: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):
        _positive(self, "rate_hz")
        _non_negative(self, "outlier_rate_hz")
        _positive(self, "outlier_sigmas")
        rate = self.outlier_rate_hz
        _require(
            rate <= self.rate_hz,
            "outlier_rate_hz",
            f"must be <= rate_hz = {self.rate_hz:g} (at most every sample)",
            rate,
        )
        _check_intervals(self.stalls, "stalls", first=self.period)
        for field in ("sigma_x", "sigma_y", "sigma_yaw"):
            _non_negative(self, field)
        p = self.drop_probability
        _require(
            np.isfinite(p) and 0 <= p <= 1, "drop_probability", "must be in [0, 1]", p
        )
        _check_intervals(self.dropouts, "dropouts")
        for outlier in self.outliers:
            array = np.asarray(outlier, dtype=float)
            _require(
                array.shape == (4,),
                "outliers",
                "each must be (t, dx, dy, dyaw)",
                outlier,
            )
            _require(np.all(np.isfinite(array)), "outliers", "must be finite", outlier)
            _require(array[0] >= 0, "outliers", "times must be >= 0", outlier)

    @property
    def period(self) -> float:
        """Sampling period [s]."""
        return 1.0 / self.rate_hz


def _piecewise_constant(
    intervals, values, rows: int, t_end: float
) -> PiecewisePolynomial:
    """Zero-order-hold trajectory equal to `values[i]` on `intervals[i]` and to 0
    elsewhere in [0, t_end]; after t_end it stays at its last segment's value."""
    points = {0.0, float(t_end)}
    for start, end in intervals:
        points.update(np.clip([start, end], 0.0, t_end))
    breaks = np.array(sorted(points) + [t_end + 1.0])
    samples = np.zeros((rows, len(breaks)))
    for k in range(len(breaks) - 1):
        middle = 0.5 * (breaks[k] + breaks[k + 1])
        for (start, end), value in zip(intervals, values):
            if start <= middle < end:
                samples[:, k] = value
    return PiecewisePolynomial.ZeroOrderHold(breaks, samples)


class _ValidFlag(LeafSystem):
    """valid = schedule * [draw >= drop_probability], input [schedule, draw]."""

    def __init__(self, drop_probability: float):
        super().__init__()
        self._p = float(drop_probability)
        self._in = self.DeclareVectorInputPort("u0", 2)
        self.DeclareVectorOutputPort("y0", 1, self._calc)

    def _calc(self, context, output):
        flag, draw = self._in.Eval(context)
        output.SetAtIndex(0, float(flag) * (1.0 if draw >= self._p else 0.0))


class _RandomOutliers(LeafSystem):
    """Random outlier offsets [dx, dy, dyaw] from a uniform draw [u0, u1, u2]:
    an outlier when u0 < outlier_rate_hz / rate_hz, then a jump of
    outlier_sigmas x (sigma_x cos(2 pi u1), sigma_y sin(2 pi u1)) and
    outlier_sigmas x sigma_yaw x sign(u2 - 1/2); zero otherwise."""

    def __init__(self, params: SensorParams):
        super().__init__()
        self._p, self._scale = outlier_parameters(params)
        self._in = self.DeclareVectorInputPort("u0", NUM_MEASURED)
        self.DeclareVectorOutputPort("y0", NUM_MEASURED, self._calc)

    def _calc(self, context, output):
        output.SetFromVector(outlier_jump(self._in.Eval(context), self._p, self._scale))


def outlier_parameters(params: SensorParams):
    """(probability per sample [-], jump scale [m, m, rad]) of random outliers."""
    k = params.outlier_sigmas
    scale = k * np.array([params.sigma_x, params.sigma_y, params.sigma_yaw])
    return params.outlier_rate_hz / params.rate_hz, scale


def outlier_jump(u, p: float, scale: np.ndarray) -> np.ndarray:
    """The offset [dx, dy, dyaw] of `_RandomOutliers` for the draw u (3)."""
    if u[0] >= p:
        return np.zeros(NUM_MEASURED)
    angle = 2.0 * np.pi * u[1]
    direction = np.array([np.cos(angle), np.sin(angle), np.sign(u[2] - 0.5)])
    return scale * direction


class _Stall(LeafSystem):
    """Passes its input through, except in the stall intervals, where it
    outputs the input it saw at the last sample before the interval.

    Its periodic update runs at the sensor's sample times, in the same step as
    the sensor's hold, so the value it keeps is the one the hold sampled."""

    def __init__(self, stalls, period: float):
        super().__init__()
        self._stalls = [tuple(map(float, interval)) for interval in stalls]
        self._in = self.DeclareVectorInputPort("u0", NUM_MEASURED)
        self._held = self.DeclareDiscreteState(NUM_MEASURED)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "y0",
            NUM_MEASURED,
            self._calc,
            prerequisites_of_calc={
                self.xd_ticket(),
                self.time_ticket(),
                self._in.ticket(),
            },
        )

    def _stalled(self, t: float) -> bool:
        return any(start <= t < end for start, end in self._stalls)

    def _update(self, context, discrete_state):
        if not self._stalled(context.get_time()):
            discrete_state.set_value(self._held, self._in.Eval(context))

    def _calc(self, context, output):
        if self._stalled(context.get_time()):
            output.SetFromVector(context.get_discrete_state(self._held).CopyToVector())
        else:
            output.SetFromVector(self._in.Eval(context))


class _Clock(LeafSystem):
    """Outputs the time [s]."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort(
            "y0",
            1,
            lambda context, output: output.SetAtIndex(0, context.get_time()),
            prerequisites_of_calc={self.time_ticket()},
        )


def sensor_schedule(motion, params: SensorParams, t_end: float) -> PiecewisePolynomial:
    """The sensor's on/off schedule (1 on, 0 off) over [0, t_end] [s]: off in
    the dropouts, after t_end and outside `motion.lifetime` (if it has one)."""
    # Sensor on in the gaps between dropouts, and off after t_end (no truth there).
    on, gap_start = [], 0.0
    for start, end in params.dropouts:
        if start > gap_start:
            on.append((gap_start, min(start, t_end)))
        gap_start = max(gap_start, end)
    if gap_start < t_end:
        on.append((gap_start, t_end))
    if motion.lifetime is not None:
        # No measurement of an absent obstacle: on only within [t_0, t_N).
        t_0, t_n = motion.lifetime
        on = [(max(a, t_0), min(b, t_n)) for a, b in on]
        on = [(a, b) for a, b in on if a < b]
    return _piecewise_constant(on, [1.0] * len(on), 1, t_end)


def AddObstacleSensor(
    builder: DiagramBuilder,
    motion: ObstacleMotion | TrajectoryMotion,
    params: SensorParams,
    name: str = "obstacle_sensor",
    *,
    t_end: float,
) -> OutputPort:
    """Adds the measurement chain of one obstacle to `builder`; returns its
    `measurement` port (`ObstacleMeasurement`, held between samples).

    The chain is a sub-diagram named `name`: `truth` (TrajectorySource of the
    exact pose over [0, t_end]) + `noise_scale`(`noise`) (Gain of a Gaussian
    RandomSource) + `outliers` (TrajectorySource), summed by `sum`, yaw wrapped by
    `wrap`; `valid` = `schedule` (TrajectorySource, 0 in dropouts, after t_end
    and outside the obstacle's lifetime `motion.lifetime`, if it has one)
    times [`drop_draw` >= drop_probability] (uniform RandomSource); `clock` gives
    the stamp; `mux` stacks them and `sample` (ZeroOrderHold at params.rate_hz)
    holds them. Samples are taken at k / rate_hz [s].

    Seeding: RandomSource has no per-instance seed in pydrake 1.51, so the noise
    is seeded through the context: call `SeedObstacleSensor(port, context, seed)`
    (or `SetRandomContext` on the whole diagram) before simulating. Without it
    every RandomSource gets a seed from a process-wide counter, so results then
    depend on how many sources were built before.
    """
    if not isinstance(params, SensorParams):
        raise TypeError(f"params: expected SensorParams, got {type(params)}")
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end: must be finite and > 0, got {t_end!r}")
    period = params.period
    inner = DiagramBuilder()

    truth = inner.AddNamedSystem("truth", TrajectorySource(motion.trajectory(t_end)))
    noise = inner.AddNamedSystem(
        "noise", RandomSource(RandomDistribution.kGaussian, NUM_MEASURED, period)
    )
    scale = inner.AddNamedSystem(
        "noise_scale",
        Gain(k=np.array([params.sigma_x, params.sigma_y, params.sigma_yaw])),
    )
    half = 0.5 * period
    outliers = inner.AddNamedSystem(
        "outliers",
        TrajectorySource(
            _piecewise_constant(
                [(o[0] - half, o[0] + half) for o in params.outliers],
                [np.asarray(o[1:], dtype=float) for o in params.outliers],
                NUM_MEASURED,
                t_end,
            )
        ),
    )
    terms = [truth.get_output_port(), scale.get_output_port()]
    terms.append(outliers.get_output_port())
    if params.outlier_rate_hz > 0:
        # Added only when on: a fault-free sensor keeps its random streams.
        draw = inner.AddNamedSystem(
            "outlier_draw",
            RandomSource(RandomDistribution.kUniform, NUM_MEASURED, period),
        )
        jump = inner.AddNamedSystem("random_outliers", _RandomOutliers(params))
        inner.Connect(draw.get_output_port(0), jump.get_input_port())
        terms.append(jump.get_output_port())
    total = inner.AddNamedSystem("sum", Adder(len(terms), NUM_MEASURED))
    wrap = inner.AddNamedSystem("wrap", WrapToSystem(NUM_MEASURED))
    wrap.set_interval(2, -np.pi, np.pi)
    inner.Connect(noise.get_output_port(0), scale.get_input_port())
    for i, port in enumerate(terms):
        inner.Connect(port, total.get_input_port(i))
    inner.Connect(total.get_output_port(), wrap.get_input_port())
    values = wrap.get_output_port()
    if params.stalls:
        stall = inner.AddNamedSystem("stall", _Stall(params.stalls, period))
        inner.Connect(values, stall.get_input_port())
        values = stall.get_output_port()

    schedule = inner.AddNamedSystem(
        "schedule", TrajectorySource(sensor_schedule(motion, params, t_end))
    )
    drop_draw = inner.AddNamedSystem(
        "drop_draw", RandomSource(RandomDistribution.kUniform, 1, period)
    )
    # Small LeafSystems rather than SymbolicVectorSystem: Drake's
    # SymbolicVectorSystem without state aborts in CalcTimeDerivatives once the
    # enclosing diagram has continuous state (the path dynamics).
    valid = inner.AddNamedSystem("valid", _ValidFlag(params.drop_probability))
    valid_in = inner.AddNamedSystem("valid_inputs", Multiplexer([1, 1]))
    inner.Connect(schedule.get_output_port(), valid_in.get_input_port(0))
    inner.Connect(drop_draw.get_output_port(0), valid_in.get_input_port(1))
    inner.Connect(valid_in.get_output_port(0), valid.get_input_port())

    clock = inner.AddNamedSystem("clock", _Clock())

    mux = inner.AddNamedSystem("mux", Multiplexer([NUM_MEASURED, 1, 1]))
    inner.Connect(values, mux.get_input_port(0))
    inner.Connect(valid.get_output_port(), mux.get_input_port(1))
    inner.Connect(clock.get_output_port(), mux.get_input_port(2))
    # The hold starts at zero, which reads as "invalid": nothing before t = 0.
    sample = inner.AddNamedSystem("sample", ZeroOrderHold(period, 5))
    inner.Connect(mux.get_output_port(0), sample.get_input_port())
    inner.ExportOutput(sample.get_output_port(), "measurement")

    sensor = inner.Build()
    sensor.set_name(name)
    builder.AddSystem(sensor)
    return sensor.GetOutputPort("measurement")


def SeedObstacleSensor(
    measurement_port: OutputPort, root_context: Context, seed: int
) -> None:
    """Seeds the noise and drops of the sensor owning `measurement_port` (the port
    `AddObstacleSensor` returned) in `root_context`. Same seed, same samples."""
    sensor = measurement_port.get_system()
    if not isinstance(sensor, Diagram):
        raise TypeError(
            "measurement_port: expected the port AddObstacleSensor returned"
        )
    sensor.SetRandomContext(
        sensor.GetMyMutableContextFromRoot(root_context), RandomGenerator(int(seed))
    )
