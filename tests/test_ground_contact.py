"""The failsafe descent's touch-down (firmware/ground_contact.py), cycle by cycle at 300 Hz, with numbers."""
from __future__ import annotations

import pytest

from firmware.ground_contact import GroundContact

DT = 1.0 / 300.0
RATE = 0.5


def run(c: GroundContact, t0: float, t1: float, climb, descending: bool = True) -> list[tuple[float, float]]:
    out = []
    for k in range(round((t1 - t0) / DT)):
        t = t0 + k * DT
        out.append((t, c.scale(t, climb, descending, RATE)))
    return out


def test_the_contact_is_found_after_settle_and_the_wrench_ramps_to_zero():
    c = GroundContact(speed=0.15, settle=0.1, ramp=0.5)
    assert all(s == 1.0 for _, s in run(c, 0.0, 1.0, -0.5))          # descending at the rate: the air
    trace = run(c, 1.0, 2.0, 0.02)                                   # stopped: the ground
    t_contact = c.since
    assert t_contact == pytest.approx(1.1, abs=DT)
    assert all(s == 1.0 for t, s in trace if t <= t_contact)
    half = next(s for t, s in trace if t >= t_contact + 0.25)
    assert half == pytest.approx(0.5, abs=0.01)
    assert all(s == 0.0 for t, s in trace if t >= t_contact + 0.5)
    assert all(a >= b for (_, a), (_, b) in zip(trace, trace[1:]))    # never back up on the ground
    assert all(s == 0.0 for _, s in run(c, 2.0, 2.5, 0.1))             # a small hop does not undo it


def test_no_contact_while_the_descent_is_not_at_its_rate_or_without_a_climb_rate():
    c = GroundContact()
    assert all(s == 1.0 for _, s in run(c, 0.0, 1.0, 0.0, descending=False))   # the descent's start
    assert all(s == 1.0 for _, s in run(c, 1.0, 2.0, None))
    assert c.since is None
    run(c, 2.0, 2.05, 0.0)
    run(c, 2.05, 2.1, -0.3)                                          # moving again before settle: no contact
    assert c.since is None


def test_a_false_contact_is_dropped_when_the_vehicle_falls():
    c = GroundContact(speed=0.15, settle=0.1, ramp=0.5, fall=0.3)
    run(c, 0.0, 0.3, 0.0)
    assert c.since is not None
    assert run(c, 0.3, 0.4, -0.7)[-1][1] < 1.0                        # within the descent rate + fall: kept
    assert c.since is not None
    assert run(c, 0.4, 0.41, -0.85)[-1][1] == 1.0                    # falling: flown again
    assert c.since is None
