"""The finish metrics (pfs_drake/sim/approach.py) on hand-made logs, and
st_planner's final braking arc on a scenario where it used to creep and
reverse (issue 24)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pfs_drake.sim.approach import (
    REVERSING_TOL,
    final_approach_time,
    motion_summary,
)


def braking_arc_log(s_f: float, a: float, T: float, dt: float = 0.01):
    """Ticks of a robot that cruises at sqrt(2 a 1 m) and then brakes at a
    [m/s^2] over the last metre to rest at s_f exactly at T [s]."""
    t_b = math.sqrt(2.0 / a)  # braking time over the last metre
    v_c = a * t_b
    t = np.arange(0.0, T + dt / 2, dt)
    tb = T - t_b
    s = np.where(
        t < tb, s_f - 1.0 - v_c * (tb - t), s_f - 0.5 * a * np.maximum(T - t, 0) ** 2
    )
    v = np.where(t < tb, v_c, a * np.maximum(T - t, 0.0))
    return t, s, v


@pytest.mark.parametrize("a", [0.5, 1.0, 2.0])
def test_final_approach_time_of_a_braking_arc_is_the_closed_form(a):
    t, s, v = braking_arc_log(10.0, a, 12.0)
    got = final_approach_time(t, s, 10.0, 12.0)
    # Closed form: the last d metres of a braking arc take sqrt(2 d / a). The
    # crossing is interpolated linearly between ticks: s's curvature a over a
    # 10 ms tick errs by at most a dt^2 / 8 <= 2.5e-5 m, i.e. 2.5e-5 / v
    # seconds at the crossing speed v = sqrt(2 a 0.3) >= 0.55 m/s: < 1e-4 s.
    assert got == pytest.approx(math.sqrt(2 * 0.3 / a), abs=1e-4)
    m = motion_summary(t, s, v, 10.0, True, 12.0)
    assert m["reversing_ticks"] == 0 and m["v_min"] == pytest.approx(0.0, abs=1e-12)
    assert m["final_approach_time"] == pytest.approx(got, rel=0, abs=0)


def test_final_approach_time_takes_the_last_crossing():
    # Up to 0.25 m before the goal, back to 0.5 m before it (reversing), then
    # on at 0.1 m/s: the last crossing of s_f - 0.3 m is at t = 2 + 2 = 4 s.
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    s = np.array([9.0, 9.75, 9.5, 9.6, 9.7, 9.8, 9.9, 10.0])
    v = np.array([0.5, 0.0, -0.25, 0.1, 0.1, 0.1, 0.1, 0.0])
    assert final_approach_time(t, s, 10.0, 7.0) == pytest.approx(3.0)
    m = motion_summary(t, s, v, 10.0, True, 7.0)
    assert m["reversing_ticks"] == 1 and m["v_min"] == -0.25
    # Not arrived, or never 0.3 m from the goal: no final approach.
    assert motion_summary(t, s, v, 10.0, False, 7.0)["final_approach_time"] is None
    assert math.isnan(final_approach_time(t, s + 1.0, 11.0 - 1.0, 7.0))


def test_reversing_ticks_count_beyond_the_tolerance_only():
    v = np.array([0.3, 0.0, -0.5 * REVERSING_TOL, -2 * REVERSING_TOL, -0.92, 0.1])
    s = np.linspace(0.0, 1.0, len(v))
    m = motion_summary(np.arange(len(v)) * 0.01, s, v, 1.0, False, 0.05)
    assert m["reversing_ticks"] == 2 and m["v_min"] == -0.92


S_TWO_BOXES = (
    Path(__file__).resolve().parents[1] / "diagrams/scenarios/s_two_boxes.yaml"
)


@pytest.fixture(scope="module")
def s_two_boxes():
    from pfs_drake.scenario import load_scenario, plan_offline

    scenario = load_scenario(str(S_TWO_BOXES))
    return scenario, plan_offline(scenario)


def test_final_arc_is_the_bands_braking_arc_scaled(s_two_boxes):
    from pfs_drake.control.st_controller import FinalArc

    _, offline = s_two_boxes
    arc = FinalArc(offline.band, 0.8, 0.05)
    # The band ends on the actuators' braking arc, U2 / M = 60 N / 60 kg on
    # flat ground at the straight end of the path; read off its last grid
    # interval (sigma linear in s: exact up to the band's own rounding).
    assert arc.a_band == pytest.approx(offline.robot.U2 / 60.0, rel=1e-6)
    assert arc.a_b == pytest.approx(0.8 * arc.a_band)
    s_f = offline.path.length
    for d in (0.01, 0.3, 2.0):
        assert arc.speed(s_f - d) == pytest.approx(math.sqrt(2 * arc.a_b * d))
        # Inside the band near the goal: v_max there is the arc at a_band.
        if d <= 0.3:
            assert arc.speed(s_f - d) < float(offline.band.v_max_at([s_f - d])[0])
    # Finishing: a reference on or above the arc, or at the goal.
    assert arc.finishing(s_f - 0.5, arc.speed(s_f - 0.5))
    assert not arc.finishing(s_f - 0.5, 0.9 * arc.speed(s_f - 0.5))
    assert arc.finishing(s_f - 0.04, 0.0) and not arc.finishing(s_f - 0.06, 0.0)
    # It takes over from a finishing reference slower than the arc at the
    # robot (a lagging robot, a reference at rest at the goal), not from one
    # braking harder than a_b with the robot on it.
    assert arc.takes_over(s_f - 2.0, s_f - 1.0, arc.speed(s_f - 1.0))
    assert arc.takes_over(s_f - 0.3, s_f, 0.0)
    v_hard = math.sqrt(2 * arc.a_band * 1.0)  # braking at a_band > a_b
    assert not arc.takes_over(s_f - 1.0, s_f - 1.0, v_hard)
    assert not arc.takes_over(s_f - 2.0, s_f - 1.0, 0.9 * arc.speed(s_f - 1.0))
    # The arc's rate along the motion: -a_b on it, 0 at rest, -a_b above it.
    v_arc = arc.speed(s_f - 1.0)
    assert arc.reference(s_f - 1.0, v_arc) == pytest.approx(
        (s_f - 1.0, v_arc, -arc.a_b)
    )
    assert arc.reference(s_f - 1.0, 0.0)[2] == 0.0
    assert arc.reference(s_f - 1.0, 2 * v_arc)[2] == pytest.approx(-arc.a_b)
    assert arc.reference(s_f + 0.01, 0.1) == (s_f, 0.0, 0.0)


def test_st_planner_finishes_on_the_braking_arc_without_reversing(s_two_boxes):
    """The scenario where st_planner stopped 1.66 m short, rolled back at
    -0.24 m/s (137 ticks) and was pulled in over 6.4 s (b67a4ae)."""
    from pfs_drake.sim.simulate import simulate

    scenario, offline = s_two_boxes
    result = simulate(scenario, controller="st_planner", offline=offline)
    summary = result.summary
    assert summary["arrived"] and not summary["collided"]
    assert summary["reversing_ticks"] == 0
    assert np.all(result.column("v") >= -REVERSING_TOL)
    assert summary["v_min"] >= -REVERSING_TOL
    # Closed form over the last 0.3 m at a_b = 0.8 * 1 m/s^2: sqrt(0.6 / 0.8)
    # = 0.866 s. Measured 0.908 s: the arrival test (|v| < 0.02 m/s) ends the
    # arc 0.02 / a_b = 0.025 s early; in the last 0.11 m the arc is within
    # the 0.05 m/s saturation margin of v_max, whose edge input brakes at
    # the band's 1 m/s^2 and puts the robot below the arc; one 10 ms tick
    # quantises the arrival. 0.1 s bounds these (the creep took 1.08 s here
    # and up to 2.0 s on the campaign's scenarios).
    a_b = 0.8 * offline.robot.U2 / 60.0
    closed = math.sqrt(2 * 0.3 / a_b)
    assert summary["final_approach_time"] == pytest.approx(closed, abs=0.1)
    # The whole run: it no longer waits 5 s at the end (21.04 s before).
    assert summary["final_time"] < 17.0
