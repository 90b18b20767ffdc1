"""`pfs-drake import --smooth`: the least-squares smoothing of recorded
positions (pfs_drake/scenes/smoothing.py).

Oracles: the closed form of a polynomial trajectory (the fit is exact on
degree <= 2, and seeded noise leaves sigma times the root sum of squares of
the sample's weights), numpy.polyfit for a whole-trajectory fit, and
scipy.signal.savgol_filter (a second implementation of the same filter on
uniform time steps). The import with it: NGSIM Peachtree, refused as
recorded (car_520's 48 m/s^2), imports with --smooth.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from pfs_drake.app.cli import build_parser
from pfs_drake.scenes import smoothing
from pfs_drake.scenes.commonroad_import import SceneError, smooth_samples
from pfs_drake.scenes.scene_files import SceneReport

# z such that P(|N(0, 1)| > z) = 5.7e-7: over the few hundred values of a
# test, a bound of z standard deviations fails with probability < 1e-3.
Z = 5.0


def quadratic(t):
    """A car that brakes at 1.5 m/s^2 while drifting sideways (x, y) [m]."""
    return np.column_stack([3.0 + 12.0 * t - 0.75 * t**2, -1.0 + 0.4 * t + 0.1 * t**2])


@pytest.mark.parametrize("window", [5, 9, 15])
def test_recovers_a_quadratic_within_the_noise_bound(window):
    rng = np.random.default_rng(7)
    t = np.arange(120) * 0.1
    truth = quadratic(t)
    sigma = 0.1  # [m], NGSIM-like jitter
    noisy = truth + rng.normal(0.0, sigma, truth.shape)
    dut = smoothing.smooth(t, noisy, window)
    # Each smoothed value is sum_k W[i, k] (truth + noise) = truth + N(0,
    # sigma^2 |W[i]|^2): the fit is exact on a quadratic.
    _, w = smoothing.weights(t, window)
    spread = sigma * np.sqrt((w**2).sum(axis=1))
    err = np.abs(dut - truth)
    assert (err <= Z * spread[:, None]).all(), (err / spread[:, None]).max()
    # And it does smooth: the RMS error is near its expectation (the mean of
    # spread^2), far below sigma; 1.3x leaves room for the estimate's own
    # scatter over 240 correlated values.
    rms = np.sqrt((err**2).mean())
    expected = np.sqrt((spread**2).mean())
    assert rms < 1.3 * expected < sigma, (rms, expected)


def test_exact_on_a_quadratic_with_unequal_steps():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.05, 0.15, 60))
    truth = quadratic(t)
    # Round-off only: the scaled Vandermonde solve keeps ~1e-13 relative of
    # positions up to ~100 m.
    np.testing.assert_allclose(smoothing.smooth(t, truth, 9), truth, atol=1e-9)


def test_agrees_with_scipy_savgol_on_uniform_steps():
    rng = np.random.default_rng(11)
    t = np.arange(50) * 0.04
    values = rng.normal(size=(50, 2))
    for window in (5, 9, 21):
        reference = savgol_filter(values, window, 2, axis=0, mode="interp")
        np.testing.assert_allclose(
            smoothing.smooth(t, values, window), reference, atol=1e-12
        )


def test_short_trajectories():
    t = np.array([0.0, 0.1, 0.2])
    three = np.array([[0.0, 0.0], [1.0, 0.5], [1.5, 2.0]])
    # At most degree + 1 samples: the fit would pass through them all.
    np.testing.assert_array_equal(smoothing.smooth(t, three, 9), three)
    # Fewer than the window: one quadratic through all of them.
    t = np.arange(6) * 0.1
    values = np.random.default_rng(5).normal(size=(6, 2))
    fitted = np.column_stack(
        [np.polyval(np.polyfit(t, values[:, j], 2), t) for j in range(2)]
    )
    np.testing.assert_allclose(smoothing.smooth(t, values, 9), fitted, atol=1e-12)


@pytest.mark.parametrize("window", [4, 3, 1, 0, -5, 2.5, True])
def test_bad_window_names_the_option(window):
    with pytest.raises(ValueError, match="--smooth: the window must be"):
        smoothing.check_window(window)


def test_cli_default_window_is_the_declared_one():
    args = build_parser().parse_args(["import", "a.xml", "--out", "o", "--smooth"])
    assert args.smooth == smoothing.DEFAULT_WINDOW
    args = build_parser().parse_args(["import", "a.xml", "--out", "o"])
    assert args.smooth is None


def test_displacement_is_reported_and_bounded():
    t = np.arange(40) * 0.1
    samples = np.column_stack([t, quadratic(t), np.zeros_like(t)])
    report = SceneReport(source="x", planning_problem=1, vehicle="", smooth_window=9)
    out = smooth_samples(samples, 9, "car_1", report)
    assert report.smoothed["car_1"] < 1e-9  # a quadratic is not moved
    np.testing.assert_array_equal(out[:, [0, 3]], samples[:, [0, 3]])
    jump = samples.copy()
    jump[20:, 1] += 5.0  # a 5 m step: a wrong recording, not jitter
    with pytest.raises(SceneError, match="car_2: --smooth 9 moves .* more than 1 m"):
        smooth_samples(jump, 9, "car_2", report)
    # A single-sample glitch of 0.3 m is moved back by ~0.3 m (9-sample
    # centre weight 0.26: the smoothed point keeps 0.26 x 0.3 m of it).
    glitch = samples.copy()
    glitch[20, 2] += 0.3
    smoothed = smooth_samples(glitch, 9, "car_3", report)
    _, w = smoothing.weights(t, 9)
    centre = w[20, 4]
    assert report.smoothed["car_3"] == pytest.approx(0.3 * (1.0 - centre), rel=1e-9)
    np.testing.assert_allclose(smoothed[20, 2], samples[20, 2] + 0.3 * centre)
