"""ground/clock_sync.py: the TIMESYNC offset with the radio's asymmetry modelled.

An exchange is played through VehicleLink as the ground's cycle makes it (setpoint, then the
request last in the same burst), with one-way delays from params/radio_timing.py's model of the
default radio and the firmware reading the request at a phase of its 300 Hz cycle."""
from __future__ import annotations

import numpy as np
import pytest

from ground.clock_sync import ClockSync
from ground.position_loop import VehicleSetpoint
from ground.vehicle_link import VehicleLink
from params.link_schema import load_links
from params.mavlink_dialect import dialect
from params.radio_timing import RadioTiming
from sitl.link_models import XBeeRadio
from tests.fakes.ports import FakePort

DEFAULT_RADIO = RadioTiming.from_params(load_links("default").radio)
FIRMWARE_PERIOD = 1 / 300


def setpoint(t: float) -> VehicleSetpoint:
    z = np.zeros(3)
    return VehicleSetpoint(t=t, f_py=0.0, f_pz=14.0, eta_d=z, eta_d_dot=z, eta_d_ddot=z, yaw_mocap=0.0, mu=z,
                           theta_r=0.0, downward=False)


def exchange(link: VehicleLink, port: FakePort, t: float, offset: float, phase: float, down: float) -> None:
    """One ground cycle at ``t`` with a request in it; the firmware (clock = ours + ``offset``) reads it
    ``phase`` s after the burst's last byte reaches it and answers, ``down`` s back."""
    port.tx.clear()
    link.send_setpoint(setpoint(t))
    link.heartbeat(t)
    burst = len(port.tx)
    up = DEFAULT_RADIO.transit_s(burst) + phase
    ts1 = round(t * 1e9)
    vehicle = dialect().MAVLink(None, 1, 1)
    link.feed(vehicle.timesync_encode(round((t + up + offset) * 1e9), ts1).pack(vehicle), t + up + down)


@pytest.mark.parametrize("phase", [0.0, 0.4e-3, 1.667e-3, 3.3e-3])
def test_the_modelled_uplink_leaves_at_most_half_a_firmware_cycle(phase):
    """The request queued behind the setpoint in one packet: Cristian's estimate is off by half the
    asymmetry (more than 3 ms here, unsigned frames); the modelled one by the firmware's read phase
    less its mean."""
    offset, down = 12.345, DEFAULT_RADIO.transit_s(37) + 4e-3
    modelled, symmetric = FakePort(), FakePort()
    links = VehicleLink(modelled, radio_timing=DEFAULT_RADIO), VehicleLink(symmetric)
    for link, port in zip(links, (modelled, symmetric)):
        exchange(link, port, 10.0, offset, phase, down)
    assert links[0].clock_offset_s - offset == pytest.approx(phase - FIRMWARE_PERIOD / 2, abs=1e-6)
    assert abs(links[0].clock_offset_s - offset) <= FIRMWARE_PERIOD / 2 + 1e-6
    assert links[1].clock_offset_s - offset > 3e-3


def test_the_burst_is_the_cycles_bytes_only():
    """The bytes of the cycle before are no part of the request's burst: the same exchange after a
    cycle without a request gives the same offset."""
    a, b = FakePort(), FakePort()
    link_a, link_b = VehicleLink(a, radio_timing=DEFAULT_RADIO), VehicleLink(b, radio_timing=DEFAULT_RADIO)
    link_b.send_setpoint(setpoint(9.99))
    link_b._next_timesync = 11.0           # no request in this earlier cycle
    link_b.heartbeat(9.99)
    link_b._next_timesync = 0.0
    for link, port in ((link_a, a), (link_b, b)):
        exchange(link, port, 10.0, 3.0, 1e-3, 0.012)
    assert link_a.clock_offset_s == pytest.approx(link_b.clock_offset_s, abs=1e-9)


def test_a_model_slower_than_the_exchange_is_held_to_its_bounds():
    """Configured for a 9600 baud radio, the model's uplink exceeds the whole round trip: the offset is
    held where the downlink would take no time, the bound the exchange itself proves."""
    sync = ClockSync(RadioTiming(uart_baud=9600))
    sync.sent(1_000_000_000, 1.0, 95)
    rtt = 0.030
    assert sync.answer(1_000_000_000, round((1.0 + 0.020 + 5.0) * 1e9), 1.0 + rtt)
    assert sync.offset_s == pytest.approx(5.0 + 0.020 - rtt, abs=1e-9)


def test_answers_to_no_request_are_ignored():
    sync = ClockSync(DEFAULT_RADIO)
    assert not sync.answer(5, 10, 1.0)                   # nothing in flight
    sync.sent(7, 1.0, 60)
    assert not sync.answer(8, 10, 1.0)                   # another request's answer
    assert not sync.answer(7, 0, 1.0)                    # a request, not an answer
    assert sync.offset_s is None


def test_bytes_an_earlier_cycle_left_in_the_uart_delay_the_request():
    """A cycle writing more than the UART carries in a 120 Hz period (three setpoints, ~135 B), then a
    request in the next cycle: the request's true uplink, from sitl's XBee emulator fed both cycles'
    bytes, is met within half a firmware cycle only with the backlog counted (it adds ~3 ms here)."""
    port = FakePort()
    link = VehicleLink(port, radio_timing=DEFAULT_RADIO)
    t0, t1 = 10.0, 10.0 + 1 / 120
    link._next_timesync = t1
    for _ in range(3):
        link.send_setpoint(setpoint(t0))
    link.heartbeat(t0)
    first = bytes(port.tx)
    port.tx.clear()
    link.send_setpoint(setpoint(t1))
    link.heartbeat(t1)
    second = bytes(port.tx)
    radio = XBeeRadio(np.random.default_rng(0), uart_baud=DEFAULT_RADIO.uart_baud,
                      packet_size=DEFAULT_RADIO.packet_size, packetization_timeout=DEFAULT_RADIO.packetization_timeout,
                      air_rate=DEFAULT_RADIO.air_rate, air_overhead=DEFAULT_RADIO.air_overhead,
                      air_latency_ns=round(DEFAULT_RADIO.air_latency * 1e9))
    radio.write(0, first)
    radio.write(round(1e9 / 120), second)
    out, t = 0, 0
    while out < len(first) + len(second):
        t = max(t + 1000, radio.next_due_ns)
        out += len(radio.deliver(t))
    up = t * 1e-9 - 1 / 120 + 1e-3                       # the request's last byte, then a 1 ms read phase
    assert up - DEFAULT_RADIO.transit_s(len(second)) > 2.5e-3          # what the backlog adds
    vehicle = dialect().MAVLink(None, 1, 1)
    offset = 7.0
    link.feed(vehicle.timesync_encode(round((t1 + up + offset) * 1e9), round(t1 * 1e9)).pack(vehicle), t1 + up + 0.012)
    assert abs(link.clock_offset_s - offset) <= FIRMWARE_PERIOD / 2 + 1e-5
