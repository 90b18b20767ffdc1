"""alarm_off_delay (control/controller.py) and the average dwell-time check
(verification/dwell.py) against hand-made alarms and logs."""

import dataclasses

import numpy as np
import pytest

from pfs_drake.control.controller import PfsController
from pfs_drake.control.laws import PfsGains
from pfs_drake.verification import dwell as D

PERIOD = 0.01


def _holds(case_study, delay, alarm):
    """The law's F_a per tick for one obstacle whose classifier F_a is `alarm`."""
    _, offline = case_study
    gains = dataclasses.replace(PfsGains(), alarm_off_delay=delay)
    ctl = PfsController(offline.path, offline.robot, gains, 1, period=PERIOD)
    last, out = np.array([-np.inf]), []
    for k, a in enumerate(alarm):
        rows, last = ctl.held_rows(k * PERIOD, [a, 1, 1, 0.5, 0, 0], last)
        out.append(rows[0, 0])
    return np.array(out)


def test_alarm_off_delay_holds_the_alarm_that_long(case_study):
    # On for ticks 0-9 (t = 0 ... 0.09 s), off after: held while less than
    # 0.5 s has passed since 0.09 s, i.e. through t = 0.58 s (tick 58).
    alarm = [1.0] * 10 + [0.0] * 90
    held = _holds(case_study, 0.5, alarm)
    assert np.all(held[:59] == 1.0) and np.all(held[59:] == 0.0)
    # An alarm returning inside the hold restarts it from its last on tick.
    alarm = [1.0] * 10 + [0.0] * 20 + [1.0] + [0.0] * 69
    held = _holds(case_study, 0.5, alarm)
    assert np.all(held[:80] == 1.0) and np.all(held[80:] == 0.0)
    # 0: the paper's rule, the classifier's F_a unchanged.
    assert np.array_equal(_holds(case_study, 0.0, alarm), np.array(alarm))


def test_alarm_off_delay_is_checked():
    with pytest.raises(ValueError, match="alarm_off_delay"):
        PfsGains(alarm_off_delay=-0.1)
    with pytest.raises(ValueError, match="alarm_off_distance"):
        PfsGains(alarm_off_distance=-0.1)
    with pytest.raises(ValueError, match="alarm_off_distance"):
        PfsGains(alarm_off_distance=np.nan)


def _near(case_study, delay, distance, alarm, d):
    """As `_holds`, with alarm_off_distance and the distance d [m] per tick,
    the previous tick's law F_a as the set membership (as `Update` does)."""
    _, offline = case_study
    gains = PfsGains(alarm_off_delay=delay, alarm_off_distance=distance)
    ctl = PfsController(offline.path, offline.robot, gains, 1, period=PERIOD)
    last, in_set, out = np.array([-np.inf]), np.array([False]), []
    for k, (a, dist) in enumerate(zip(alarm, d)):
        rows, last = ctl.held_rows(k * PERIOD, [a, 1, 1, dist, 0, 0], last, in_set)
        in_set = rows[:, 0] > 0.5
        out.append(rows[0, 0])
    return np.array(out)


def test_alarm_off_distance_keeps_a_near_obstacle_in_the_set(case_study):
    # On for ticks 0-9, then off; the obstacle recedes from 0.5 m at 1 cm
    # per tick, so it is nearer than 1.0 m through tick 49 (d = 0.99 m):
    # held through tick 49 by the distance, though the 0.2 s delay ends at
    # tick 29; then released for good.
    n = 100
    alarm = [1.0] * 10 + [0.0] * (n - 10)
    d = 0.5 + 0.01 * np.arange(n)
    held = _near(case_study, 0.2, 1.0, alarm, d)
    assert np.all(held[:50] == 1.0) and np.all(held[50:] == 0.0)
    # The distance never adds an obstacle that is not in the set: near but
    # never alarmed, or near again after its release.
    assert not _near(case_study, 0.2, 1.0, [0.0] * n, np.full(n, 0.1)).any()
    back = np.concatenate([d[:60], np.full(n - 60, 0.3)])
    assert np.all(_near(case_study, 0.2, 1.0, alarm, back)[50:] == 0.0)
    # With the distance beyond it at once, only the delay holds it.
    assert np.array_equal(
        _near(case_study, 0.2, 1.0, alarm, np.full(n, 2.0)),
        _holds(case_study, 0.2, alarm),
    )
    # 0 (the default): the delay alone, whatever the distance.
    assert np.array_equal(
        _near(case_study, 0.2, 0.0, alarm, d), _holds(case_study, 0.2, alarm)
    )


def _switches(V_old, V_new):
    return [{"V_old_mode": a, "V_new_mode": b} for a, b in zip(V_old, V_new)]


def test_average_dwell_time_of_switch_times():
    # Pairs of switches 0.01 s apart every 1 s; tau_a is the smallest
    # span / (switches - N0) over windows of more than N0 = 2 switches.
    times = np.array([0.0, 0.01, 1.0, 1.01, 2.0, 2.01])
    # Windows of 3: min span 1.0 -> 1.0; of 4: 1.01/2; of 5: 2.0/3; of 6: 2.01/4.
    assert D.average_dwell_time(times) == pytest.approx(2.01 / 4)
    assert D.average_dwell_time(times[:2]) == np.inf
    # N0 = 1: the minimum dwell.
    assert D.average_dwell_time(times, n0=1) == pytest.approx(0.01)


def test_dwell_condition_closed_form_and_failure():
    # Modes switch every 1 s; V decays as e^{-2 t} within a mode and jumps
    # by x3 at each switch (t = 1 ... 5 s): mu = 3, lambda = 2 1/s, tau_a =
    # 4/3 s (all 5 switches span 4 s: 4 / (5 - 2)), ln(3)/2 = 0.55 s: holds.
    t = np.arange(0, 6.0, PERIOD)
    k = np.floor(t + 1e-9).astype(int)
    mode = k % 2
    V = 3.0**k * np.exp(-2.0 * (t - k))
    # The new mode's V at switch j (t = j) is 3 times the old one's there.
    old = [float(np.exp(-2.0) * 3.0 ** (j - 1)) for j in range(1, 6)]
    d = D.dwell_report(t, mode, V, _switches(old, [3 * x for x in old]))
    assert d["jump_ratio_mu"] == pytest.approx(3.0)
    # Each interval's last tick is 0.99 s after its first: the same rate.
    assert d["decay_rate_lambda"] == pytest.approx(2.0, rel=1e-9)
    assert d["average_dwell_time"] == pytest.approx(4 / 3)
    assert d["required_dwell_time"] == pytest.approx(np.log(3) / 2)
    assert d["holds"] and d["dwell_min"] == pytest.approx(1.0)
    # A jump of e^5 per switch: ln(mu)/lambda = 2.5 s > 4/3 s: fails.
    big = [float(np.exp(5.0)) * x for x in old]
    d = D.dwell_report(t, mode, V, _switches(old, big))
    assert not d["holds"] and d["required_dwell_time"] == pytest.approx(2.5)
    # Growing V between switches: no certificate.
    d = D.dwell_report(t, mode, 1.0 / V, _switches(old, [3 * x for x in old]))
    assert d["decay_rate_lambda"] < 0 and not d["holds"]
