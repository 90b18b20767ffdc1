"""Smoothing of recorded positions (`pfs-drake import --smooth`): a local
least-squares polynomial (Savitzky-Golay) fit, plain numpy.

Recorded trajectories carry jitter (NGSIM's video tracking: a few
decimetres from frame to frame), and a second difference of positions 0.1 s
apart turns 0.1 m of jitter into ~20 m/s^2: above the loader's physical
bound on a recorded acceleration (`pfs_drake.model.obstacle.
MAX_SAMPLE_ACCELERATION`) for a car that only drives on. The rule, applied
before the loader's speed and acceleration checks, on x and y separately
(the yaw is left as recorded; time stamps unchanged):

- each sample's position is replaced by the value at its time of the
  polynomial of degree `DEGREE` fitted by least squares to the `window`
  samples centred on it (`window` odd); near the ends the window is the
  first or last `window` samples (not centred: the same fit, evaluated off
  centre), so every output uses `window` samples;
- a trajectory with fewer than `window` samples is fitted as a whole
  (one polynomial), one with at most `DEGREE` + 1 samples is kept as is
  (the fit would pass through every sample);
- the fit is exact on any polynomial of degree <= `DEGREE` (no bias on a
  constant-acceleration motion, the paper's own obstacle model), and
  independent noise of standard deviation sigma leaves sigma times the
  root sum of squares of the sample's weights (`weights`): 0.51 sigma at
  the centre of a 9-sample quadratic window, 0.81 sigma at its ends;
- what the smoothing moves is measured per obstacle (`displacement`: the
  largest distance between a smoothed and a recorded position) and the
  import refuses an obstacle moved by more than `MAX_DISPLACEMENT`: beyond
  that the recording is not jittered but wrong (or the window too long for
  the manoeuvre), and smoothing would invent a trajectory.
"""

from __future__ import annotations

import numpy as np

# A quadratic: locally a constant acceleration, as the paper's obstacles.
DEGREE = 2
# The default window [samples]: 9 samples are 0.8 s at NGSIM's 10 Hz,
# shorter than a braking or a lane change (~2-5 s), long enough to divide
# the acceleration of white jitter by ~6 (the standard deviation of the
# second difference, measured on white noise).
DEFAULT_WINDOW = 9
# The largest displacement of a position the smoothing may make [m]: twice
# the ~0.5 m of NGSIM's position noise; a car's half width.
MAX_DISPLACEMENT = 1.0


def check_window(window: int) -> int:
    """`window` as an int, or ValueError: an odd number of samples above
    `DEGREE` + 1 (a window of `DEGREE` + 1 samples would not smooth)."""
    if isinstance(window, bool) or int(window) != window:
        raise ValueError(f"--smooth: the window must be a whole number, got {window}")
    window = int(window)
    if window % 2 == 0 or window <= DEGREE + 1:
        raise ValueError(
            f"--smooth: the window must be an odd number of samples above "
            f"{DEGREE + 1}, got {window}"
        )
    return window


def weights(t: np.ndarray, window: int, degree: int = DEGREE):
    """(start (n,), W (n, w)): sample i's smoothed value is
    W[i] @ values[start[i] : start[i] + w], w = min(window, n); the rows of
    W are the least-squares polynomial fit's evaluation at t[i] (the first
    row of the pseudo-inverse of the Vandermonde matrix in t - t[i])."""
    t = np.asarray(t, float)
    n = len(t)
    w = min(window, n)
    half = w // 2
    start = np.clip(np.arange(n) - half, 0, n - w)
    rows = np.empty((n, w))
    for i in range(n):
        local = t[start[i] : start[i] + w] - t[i]
        # Scaled time keeps the Vandermonde matrix well conditioned.
        scale = max(float(np.abs(local).max()), 1e-12)
        vander = np.vander(local / scale, degree + 1, increasing=True)
        rows[i] = np.linalg.pinv(vander)[0]
    return start, rows


def smooth(t, values, window: int = DEFAULT_WINDOW, degree: int = DEGREE):
    """`values` (n, m) at times `t` (n,) [s] smoothed by the rule of the
    module docstring (unchanged when n <= degree + 1)."""
    values = np.asarray(values, float)
    n = len(values)
    if n <= degree + 1:
        return values.copy()
    start, rows = weights(t, window, degree)
    w = rows.shape[1]
    windows = values[start[:, None] + np.arange(w)[None, :]]  # (n, w, m)
    return np.einsum("nw,nwm->nm", rows, windows)


def displacement(raw, smoothed) -> float:
    """The largest distance between corresponding rows [m]."""
    d = np.linalg.norm(np.asarray(smoothed, float) - np.asarray(raw, float), axis=1)
    return float(d.max()) if len(d) else 0.0
