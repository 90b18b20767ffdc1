"""analysis/st_time_loss.py's pieces on hand-made records: the first time a
record reaches an arc length (closed form of a constant speed and of a
constant acceleration), where a profile's final braking starts, and the
near-edge margin's time (closed form dt (v_max / v - 1))."""

from types import SimpleNamespace

import numpy as np
import pytest
from test_analysis_cli import load


def test_first_time_closed_forms():
    dut = load("st_time_loss")
    t = np.linspace(0.0, 4.0, 401)
    # Constant speed 2 m/s: s = 2 t, reached at s / 2 (linear: exact).
    assert dut.first_time(t, 2.0 * t, 3.0) == pytest.approx(1.5, abs=1e-12)
    # Constant acceleration 1 m/s^2 from rest: s = t^2 / 2, t = sqrt(2 s);
    # linear interpolation between samples 0.01 s apart errs by < h^2 a / 8.
    assert dut.first_time(t, 0.5 * t**2, 2.0) == pytest.approx(2.0, abs=1e-4)
    # Never reached; a record that stops (and rests) counts its first time.
    assert np.isnan(dut.first_time(t, 0.5 * t**2, 100.0))
    s_rest = np.minimum(2.0 * t, 4.0)
    assert dut.first_time(t, s_rest, 4.0) == pytest.approx(2.0, abs=1e-12)


def test_braking_start_is_the_last_peak():
    dut = load("st_time_loss")
    s = np.arange(9.0)
    v = np.array([0.0, 1.0, 2.0, 1.0, 1.5, 3.0, 2.0, 1.0, 0.0])
    # From s = 5 on the speed only falls; the earlier dip is not the stop.
    assert dut.braking_start(s, s, v) == 5.0


def test_edge_time_closed_form():
    dut = load("st_time_loss")
    band = SimpleNamespace(
        s=np.array([0.0, 10.0]), v_max_at=lambda s: np.full(len(s), 2.0)
    )
    t = np.arange(5) * 0.01
    log = {
        "t": t,
        "s": np.full(5, 1.0),
        # Inside the 0.05 m/s margin and flagged: rows 0, 1 (1.96, 1.98 m/s);
        # row 2 flagged but below the margin, row 3 inside but not flagged.
        "v": np.array([1.96, 1.98, 1.90, 1.97, 1.97]),
        "saturated": np.array([1.0, 1.0, 1.0, 0.0, 0.0]),
    }
    expected = 0.01 * (2.0 / 1.96 - 1.0) + 0.01 * (2.0 / 1.98 - 1.0)
    assert dut.edge_time(log, band, 0.05) == pytest.approx(expected, rel=1e-12)
