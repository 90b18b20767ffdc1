"""analysis/st_sign_classes.py's classification on hand-made traces: each
sign change of the applied u gets the class its construction gives, and the
count is the metric's (`sim.metrics.sign_changes`)."""

import numpy as np
import pytest
from test_analysis_cli import load

from pfs_drake.control.st_planner.params import PLAN_BRAKE, PLAN_NOMINAL, PLAN_QP
from pfs_drake.sim.metrics import sign_changes


def trace_of(u, u_ff, v=1.0, status=PLAN_QP, replanned=(), arc=()):
    """Per-tick records (10 ms) of a controller that applied u [N] with the
    feed-forward u_ff [N]; `replanned`, `arc`: the ticks that replanned /
    tracked the final arc."""
    n = len(u)
    v = np.broadcast_to(np.asarray(v, float), (n,))
    status = np.broadcast_to(np.asarray(status, int), (n,))
    return [
        {
            "t": 0.01 * k,
            "u": float(u[k]),
            "u_ff": float(u_ff[k]),
            "guard": -1e3,
            "status": int(status[k]),
            "replanned": k in replanned,
            "v": float(v[k]),
            "arc": k in arc,
        }
        for k in range(n)
    ]


def classes(trace, applied=None):
    dut = load("st_sign_classes")
    t = np.array([r["t"] for r in trace])
    u = np.array([r["u"] for r in trace]) if applied is None else np.asarray(applied)
    v = np.array([r["v"] for r in trace])
    found = dut.classify(t, u, v, trace)
    assert len(found) == sign_changes(u)
    return [c for c, _, _ in found]


DRIVE_BRAKE = np.r_[np.full(10, 2.0), np.full(10, -2.0)]


def test_the_plans_own_turn_and_a_replans():
    assert classes(trace_of(DRIVE_BRAKE, DRIVE_BRAKE)) == ["plan_ff"]
    # The feed-forward took its new sign on a replan's tick.
    assert classes(trace_of(DRIVE_BRAKE, DRIVE_BRAKE, replanned={10})) == ["replan_ff"]
    # A replan elsewhere in the gap does not make it the replan's.
    assert classes(trace_of(DRIVE_BRAKE, DRIVE_BRAKE, replanned={5})) == ["plan_ff"]


def test_the_feedback_turns_u_while_the_feed_forward_keeps_its_sign():
    assert classes(trace_of(DRIVE_BRAKE, np.full(20, 0.5))) == ["feedback"]


@pytest.mark.parametrize(
    "kwargs, expected",
    [
        ({"status": np.r_[np.zeros(10, int), np.full(10, PLAN_BRAKE)]}, "brake"),
        ({"arc": {10}}, "arc"),
        ({"v": np.r_[np.ones(10), np.zeros(10)]}, "rest"),
    ],
)
def test_the_first_applying_class_is_taken(kwargs, expected):
    assert classes(trace_of(DRIVE_BRAKE, DRIVE_BRAKE, **kwargs)) == [expected]


def test_a_saturation_that_turned_the_sign():
    # The controller drove on (+2 N) but the band's edge applied -2 N.
    trace = trace_of(np.full(20, 2.0), np.full(20, 2.0), status=PLAN_NOMINAL)
    assert classes(trace, applied=DRIVE_BRAKE) == ["saturation"]
    # A clip of the same sign (at U1) is not the saturation's turn.
    trace = trace_of(np.r_[np.full(10, 200.0), np.full(10, -2.0)], DRIVE_BRAKE)
    applied = np.r_[np.full(10, 140.0), np.full(10, -2.0)]
    assert classes(trace, applied=applied) == ["plan_ff"]


def test_a_drive_after_the_hysteresis_coasted():
    # A small brake, then coasting (u = 0 while the feed-forward drives),
    # then the 20 N drive: the drive hysteresis' own switch.
    u = np.r_[np.full(5, -2.0), np.zeros(10), np.full(5, 20.0)]
    u_ff = np.r_[np.full(5, -2.0), np.full(10, 1.0), np.full(5, 20.0)]
    assert classes(trace_of(u, u_ff)) == ["coast_end"]
