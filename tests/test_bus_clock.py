"""The bus clock in real time: the world's pacing anchor on ``sim/clock`` (params/clock_wire.py,
sitl/clock_publisher.py), the ground's reading of it (ground/bus_clock.py) and the vehicle link's
TIMESYNC offset on this host's clock (ground/vehicle_link.py).

In a real-time SITL run the ground used to run on ``monotonic - its start`` while the mocap samples
carried simulation time: every stamp it sent was seconds off on the vehicle's clock, so the firmware
refused them all and flew without latency compensation (the vt family) or without its mocap yaw
(the H-quad).  Here: the anchor's codec refuses what is not v1; the world sends the anchor when it
moves and at CLOCK_HZ; the ground maps a capture to the monotonic instant the world reached it, with
the anchor of its time; its clock does not run backwards; TIMESYNC takes the least round trip.
"""
from __future__ import annotations

import math
import struct

import pytest

from ground.bus_clock import BusClock
from ground.vehicle_link import TIMESYNC_WINDOW, VehicleLink
from params.clock_wire import CLOCK_HZ, SIZE, ClockWireError, decode_clock, encode_clock
from params.mavlink_dialect import dialect
from sitl.clock_publisher import ClockPublisher
from sitl.pacer import RealTimePacer
from tests.fakes.ports import FakePort


def test_the_anchor_round_trips_and_what_is_not_v1_is_refused():
    a = decode_clock(encode_clock(7, 2_000_000_000, 50_000_000_000, 1.0))
    assert (a.seq, a.t_ns, a.mono_ns, a.factor) == (7, 2_000_000_000, 50_000_000_000, 1.0)
    assert a.bus_ns(50_500_000_000) == 2_500_000_000
    good = encode_clock(1, 0, 1, 2.0)
    assert len(good) == SIZE == 32
    for bad in (good[:-1], good + b"\0", bytes([2]) + good[1:],
                struct.pack("<BBHIqqd", 1, 0, 0, 1, 0, 1, math.nan),
                struct.pack("<BBHIqqd", 1, 0, 0, 1, 0, 1, 0.0),
                struct.pack("<BBHIqqd", 1, 0, 0, 1, -5, 1, 1.0)):
        with pytest.raises(ClockWireError):
            decode_clock(bad)


class Wall:
    def __init__(self):
        self.ns = 1_000_000_000_000

    def monotonic_ns(self) -> int:
        return self.ns

    def sleep(self, s: float) -> None:
        self.ns += round(s * 1e9)


class Pub:
    def __init__(self):
        self.sent = []

    def put(self, payload: bytes) -> None:
        self.sent.append(decode_clock(payload))


def test_the_world_sends_its_anchor_when_it_moves_and_at_clock_hz():
    wall, pub = Wall(), Pub()
    clock = ClockPublisher(RealTimePacer(1.0, max_lag_s=0.1, monotonic_ns=wall.monotonic_ns, sleep=wall.sleep), pub)
    step = 1_000_000                                    # 1 ms of sim time a step, kept in pace
    for k in range(1, 1001):
        clock.pace(k * step)
    assert len(pub.sent) == int(CLOCK_HZ)               # at the first step, then every 1 / CLOCK_HZ of 1 s
    assert {(a.t_ns, a.mono_ns) for a in pub.sent} == {(step, 1_000_000_000_000)}
    wall.ns += 300_000_000                              # the world stalls 0.3 s: a slip, a new anchor at once
    clock.pace(1001 * step)
    assert (pub.sent[-1].t_ns, pub.sent[-1].mono_ns) == (1001 * step, wall.ns)
    assert [a.seq for a in pub.sent] == list(range(len(pub.sent)))
    fast = ClockPublisher(RealTimePacer(0.0, monotonic_ns=wall.monotonic_ns, sleep=wall.sleep), pub)
    n = len(pub.sent)
    for k in range(1, 100):
        fast.pace(k * step)
    assert len(pub.sent) == n                           # as fast as possible: no mapping to the wall


class Session:
    def __init__(self):
        self.subscribers = {}

    def declare_subscriber(self, key, callback):
        self.subscribers[key] = callback
        return self

    def undeclare(self):
        pass

    def send(self, payload: bytes) -> None:
        for cb in self.subscribers.values():
            cb(type("Sample", (), {"payload": payload})())


def test_the_ground_reads_the_bus_clock_off_its_monotonic_clock_with_the_anchor_of_each_capture():
    wall, session = Wall(), Session()
    clock = BusClock(session, "vt3", monotonic_ns=wall.monotonic_ns)
    session.send(encode_clock(0, 0, wall.ns, 1.0))
    assert clock.start(0.5) and clock.simulated
    wall.ns += 2_500_000_000
    assert clock.now() == pytest.approx(2.5)
    assert clock.to_local(2.0) == pytest.approx((wall.ns - 500_000_000) * 1e-9)
    assert clock.local_now(clock.now()) == pytest.approx(wall.ns * 1e-9)
    # a slip: sim time 3.0 s reached 0.4 s late on the wall
    wall.ns += 900_000_000
    assert clock.now() == pytest.approx(3.4)
    session.send(encode_clock(1, 3_000_000_000, wall.ns, 1.0))
    assert clock.now() == pytest.approx(3.4)             # held: the new mapping says 3.0
    wall.ns += 200_000_000
    assert clock.now() == pytest.approx(3.4)
    wall.ns += 300_000_000
    assert clock.now() == pytest.approx(3.5)
    # a capture before the slip keeps the anchor of its time; one after it has the new
    t0 = 1_000_000_000_000
    assert clock.to_local(2.9) == pytest.approx((t0 + 2_900_000_000) * 1e-9)
    assert clock.to_local(3.1) == pytest.approx((wall.ns - 400_000_000) * 1e-9)
    session.send(b"\1" * 5)
    assert clock.rejected == 1 and clock.now() == pytest.approx(3.5)


def test_without_an_anchor_the_bus_clock_is_the_monotonic_clock_for_good():
    wall, session = Wall(), Session()
    clock = BusClock(session, "hquad", monotonic_ns=wall.monotonic_ns)
    assert not clock.start(0.01)
    session.send(encode_clock(0, 0, wall.ns, 1.0))      # too late: the clock may not jump
    assert not clock.simulated
    assert clock.now() == pytest.approx(wall.ns * 1e-9)
    assert clock.to_local(12.5) == 12.5 and clock.local_now(7.0) == 7.0


def _answer(link: VehicleLink, offset: float, up: float, down: float, t_local: float) -> None:
    """One TIMESYNC exchange sent at local time t_local, ``up`` s to the vehicle, ``down`` s back."""
    link.heartbeat(t_local)                               # a request (they are 1 s apart here)
    ts1 = round(t_local * 1e9)                            # stamped on this host's clock (SameClock here)
    tc1 = round((ts1 * 1e-9 + up + offset) * 1e9)
    vehicle = dialect().MAVLink(None, 1, 1)
    link.feed(vehicle.timesync_encode(tc1, ts1).pack(vehicle), t_local + up + down)


def test_timesync_takes_the_answer_of_least_round_trip():
    """Queued behind states on the uplink, a request waits longer than its answer: a mean of such
    exchanges is biased by half the asymmetry; the least round trip is the least queued."""
    link = VehicleLink(FakePort())
    offset = -1234.5678
    for k, (up, down) in enumerate([(0.06, 0.012), (0.045, 0.02), (0.012, 0.012), (0.09, 0.015),
                                    (0.05, 0.03), (0.07, 0.012)]):
        _answer(link, offset, up, down, 10.0 + k)
    assert link.clock_offset_s == pytest.approx(offset, abs=1e-6)
    for k in range(TIMESYNC_WINDOW):                      # the symmetric answer leaves the window
        _answer(link, offset, 0.03, 0.01, 20.0 + k)
    assert link.clock_offset_s == pytest.approx(offset + 0.01, abs=1e-6)
    _answer(link, offset + 30.0, 0.05, 0.01, 40.0)        # the firmware restarted: its new clock at once
    assert link.clock_offset_s == pytest.approx(offset + 30.02, abs=1e-6)
