"""The sensors' random streams of all obstacles in one system (issue 22).

`AddObstacleSensorBank` gives every obstacle two or three Drake
`RandomSource`s (noise, [outlier draw], drop draw): at 50 obstacles ~100 leaf
systems whose periodic updates, next-event-time queries and clock
notifications cost about a quarter of a run's CPU time. `SensorStreams` draws
the same numbers for all of them in one system: Drake's `RandomSource` is a
`std::mt19937` seeded with one draw of the diagram's generator per source
(in the order the sources were added), sampled through libstdc++'s
`std::normal_distribution` (Marsaglia's polar method, keeping the second value
of each pair) or `std::uniform_real_distribution` (`generate_canonical` from
two 32-bit words), both reproduced here on numpy's MT19937 with the same
seeding (`_legacy_seeding`, bit-identical to `std::mt19937(seed)`), the same
IEEE operations in the same order, and the C library's `log` (`math.log`)
where libstdc++ calls it. `tests/test_streams.py` checks every value against
Drake's `RandomSource` bit for bit, and the closed loop against the diagram
with the RandomSources, on Linux: Drake's macOS wheels sample through
libc++, whose normal and canonical-uniform algorithms differ, so there a
`RandomSource` draws other values while these streams (and so the runs of
`run_diagram`) stay the ones drawn on Linux.

The streams are drawn for the whole horizon when the system is seeded
(`SetSeeds`, called by `simulate.run_diagram` after `SetRandomContext`: a
Python system cannot draw its seeds inside `SetRandomContext`), and held in
the context (a numeric parameter), so contexts of one diagram stay
independent. A `RandomSource` draws its next sample at each of its periodic
updates (k period, from the start time on), before the discrete updates of
the same instant read it; `SensorStreams` has no event at all: its output at
time t is the sample of the number of such instants in [t_start, t], which
is what the sources hold whenever something reads them (no update events,
no next-event-time queries).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import BasicVector, Context, LeafSystem

# 2^32 and 2^64: generate_canonical's two words and its divisor.
_WORD = 4294967296.0
_DIVISOR = 18446744073709551616.0
_BELOW_ONE = np.nextafter(1.0, 0.0)
# A bound on the number of samples per stream held in a context (a horizon of
# a day at 20 Hz): the streams are drawn up front.
MAX_SAMPLES = 2_000_000
# Event times are multiples of the period to within rounding: t / period is
# an integer k to ~1e-16 k, far inside this slack (k < MAX_SAMPLES).
_SLACK = 1e-6


def _canonical(bits: np.random.MT19937, count: int) -> np.ndarray:
    """`count` values of libstdc++'s `generate_canonical<double, 53>` on the
    generator: (w1 + w2 2^32) / 2^64 of two consecutive 32-bit words (one
    rounding, in the sum), 1 clamped to the largest double below it."""
    words = bits.random_raw(2 * count).astype(np.float64)
    u = (words[0::2] + words[1::2] * _WORD) / _DIVISOR
    return np.where(u >= 1.0, _BELOW_ONE, u)


def _generator(seed: int) -> np.random.MT19937:
    bits = np.random.MT19937()
    bits._legacy_seeding(int(seed))  # std::mt19937(seed)'s initialization
    return bits


def uniform_draws(seed: int, count: int) -> np.ndarray:
    """The first `count` samples of Drake's `RandomSource(kUniform, ...)`
    seeded with `seed` (values in [0, 1))."""
    return _canonical(_generator(seed), count) * 1.0 + 0.0


def gaussian_draws(seed: int, count: int) -> np.ndarray:
    """The first `count` samples of Drake's `RandomSource(kGaussian, ...)`
    seeded with `seed` (standard normal): libstdc++'s polar method, pairs
    (x, y) = 2 u - 1 rejected unless 0 < x^2 + y^2 <= 1, each accepted pair
    giving y m, then x m, m = sqrt(-2 log(r2) / r2)."""
    bits = _generator(seed)
    parts, have = [], 0
    while have < count:
        # Pairs accepted with probability pi/4: a batch with some margin.
        pairs = (count - have) // 2 + 16
        pairs += pairs // 3
        u = _canonical(bits, 2 * pairs)
        x = 2.0 * u[0::2] - 1.0
        y = 2.0 * u[1::2] - 1.0
        r2 = x * x + y * y
        keep = (r2 <= 1.0) & (r2 != 0.0)
        x, y, r2 = x[keep], y[keep], r2[keep]
        # The C library's log, as libstdc++ calls it (numpy's own log may
        # differ in the last bit); sqrt and the divisions are IEEE in both.
        log_r2 = np.array([math.log(v) for v in r2.tolist()])
        m = np.sqrt(-2.0 * log_r2 / r2)
        pair = np.empty(2 * len(m))
        pair[0::2] = y * m
        pair[1::2] = x * m
        parts.append(pair)
        have += len(pair)
    # normal_distribution's ret * stddev + mean (turns -0.0 into 0.0).
    return np.concatenate(parts)[:count] * 1.0 + 0.0


_DRAWS = {
    RandomDistribution.kGaussian: gaussian_draws,
    RandomDistribution.kUniform: uniform_draws,
}


class SensorStreams(LeafSystem):
    """The RandomSources of n obstacles' sensors as one system.

    `kinds`: [(name, size, distribution)] per obstacle, in the order the
    per-obstacle sources are added (`AddObstacleSensorBank`). Output per
    name: `name` (size n), obstacle by obstacle, what obstacle j's
    `RandomSource(distribution, size, period)` holds. Before a run the
    streams are drawn by `SetSeeds(context, seeds)`, seeds in the sources'
    order (obstacle by obstacle, then by kind); evaluating an output before
    raises. `horizon` [s]: the time the streams must cover (samples at 0,
    period, 2 period, ...); a run past it raises.
    """

    def __init__(self, kinds, num_obstacles: int, period: float, horizon: float):
        super().__init__()
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period: must be finite and > 0, got {period!r}")
        if not (np.isfinite(horizon) and horizon >= 0):
            raise ValueError(f"horizon: must be finite and >= 0, got {horizon!r}")
        self.num_obstacles = n = int(num_obstacles)
        self._kinds = [(str(a), int(b), c) for a, b, c in kinds]
        for name, _, distribution in self._kinds:
            if distribution not in _DRAWS:
                raise ValueError(f"{name}: unsupported distribution {distribution}")
        # Samples: the seeding's, one per update at 0, P, ... up to the
        # horizon, and one more for rounding of the last update time.
        self.num_samples = int(math.floor(horizon / period)) + 3
        if self.num_samples > MAX_SAMPLES:
            raise ValueError(
                f"horizon: {horizon} s at a period of {period} s needs "
                f"{self.num_samples} samples per stream (at most {MAX_SAMPLES})"
            )
        self.num_streams = n * len(self._kinds)
        widths = [n * size for _, size, _ in self._kinds]
        self._offsets = np.concatenate([[0], np.cumsum(widths)[:-1]]).astype(int)
        self._widths = widths
        self._row = int(sum(widths))
        self._period = float(period)
        # [index of the first update instant (start time / period, rounded
        # up), seeded (1) or not (0)].
        self._start = self.DeclareDiscreteState(2)
        self._table = self.DeclareNumericParameter(
            BasicVector(np.zeros(self.num_samples * self._row))
        )
        depends = {self.time_ticket(), self.xd_ticket(), self.pn_ticket()}
        for k, (name, _, _) in enumerate(self._kinds):
            self.DeclareVectorOutputPort(
                name,
                widths[k],
                lambda context, out, k=k: out.SetFromVector(self._values(context, k)),
                prerequisites_of_calc=depends,
            )

    def SetSeeds(self, context: Context, seeds) -> None:
        """Draws every stream from its seed (`num_streams` of them, in the
        sources' order) into `context`, whose time is the run's start time
        (the sources' updates count from there)."""
        seeds = [int(s) for s in seeds]
        if len(seeds) != self.num_streams:
            raise ValueError(
                f"seeds: expected {self.num_streams} (one per stream), got {len(seeds)}"
            )
        m, n = self.num_samples, self.num_obstacles
        table = np.empty((m, self._row))
        count = len(self._kinds)
        for k, (_, size, distribution) in enumerate(self._kinds):
            block = table[:, self._offsets[k] : self._offsets[k] + self._widths[k]]
            for j in range(n):
                draws = _DRAWS[distribution](seeds[j * count + k], m * size)
                block[:, j * size : (j + 1) * size] = draws.reshape(m, size)
        context.get_mutable_numeric_parameter(self._table).SetFromVector(
            table.reshape(-1)
        )
        first = math.ceil(context.get_time() / self._period - _SLACK)
        context.get_mutable_discrete_state(self._start).SetFromVector([first, 1.0])

    def _values(self, context: Context, k: int) -> np.ndarray:
        first, seeded = context.get_discrete_state(self._start).value()
        if seeded != 1.0:
            raise RuntimeError(
                f"{self.get_name()}: the streams are not seeded (SetSeeds; "
                "simulate.run_diagram does it)"
            )
        # Updates so far: the instants j period, first <= j <= t / period.
        i = math.floor(context.get_time() / self._period + _SLACK) - int(first) + 1
        i = max(i, 0)
        if i >= self.num_samples:
            raise RuntimeError(
                f"{self.get_name()}: the run passed the streams' horizon "
                f"({self.num_samples} samples)"
            )
        table = context.get_numeric_parameter(self._table).value()
        start = i * self._row + self._offsets[k]
        return table[start : start + self._widths[k]]
