"""params/radio_timing.py's closed form of a burst's transit against sitl's event-driven XBee emulator:
the same device described twice, by two independent means, must give the same byte times."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from params.link_schema import load_links
from params.radio_timing import RadioTiming
from sitl.link_models import XBeeRadio


def emulated_exits_s(timing: RadioTiming, burst: int) -> list[float]:
    """When each byte of a burst written at t = 0 leaves the emulator's far UART (s), stepped at 1 us."""
    radio = XBeeRadio(np.random.default_rng(0), uart_baud=timing.uart_baud, buffer=max(202, burst),
                      packet_size=timing.packet_size, packetization_timeout=timing.packetization_timeout,
                      air_rate=timing.air_rate, air_overhead=timing.air_overhead,
                      mac_time_ns=round(timing.mac_time * 1e9), air_latency_ns=round(timing.air_latency * 1e9))
    radio.write(0, bytes(burst))
    exits: list[float] = []
    t = 0
    while len(exits) < burst:
        t = max(t + 1000, radio.next_due_ns)
        exits += [t * 1e-9] * len(radio.deliver(t))
    return exits


def test_the_default_radio_times_a_setpoint_and_a_timesync_request():
    """params/links/default.yaml: 115200 baud, RO 3, 250 kbit/s.  The 58 B setpoint alone, then the setpoint
    with the 37 B TIMESYNC request after it in one packet: the request leaves after both frames' bytes."""
    timing = RadioTiming.from_params(load_links("default").radio)
    c = 10 / 115200
    assert timing.transit_s(58) == pytest.approx(58 * c + 3 * c + (58 + 17) * 8 / 250e3 + 1e-3 + 58 * c)
    assert timing.transit_s(95) == pytest.approx(95 * c + 3 * c + (95 + 17) * 8 / 250e3 + 1e-3 + 95 * c)
    assert timing.transit_s(95, 58) == pytest.approx(timing.transit_s(95) - 37 * c)
    assert timing.transit_s(95) - timing.transit_s(37) > 0.01     # what the least round trip cannot see


@settings(max_examples=100, deadline=None)
@given(burst=st.integers(1, 420), packet=st.integers(8, 120), ro=st.integers(0, 6),
       baud=st.sampled_from([9600, 57600, 115200, 230400]), air=st.sampled_from([20_000, 250_000, 1_000_000]),
       mac_us=st.integers(0, 3000), latency_us=st.integers(0, 5000))
def test_closed_form_matches_the_emulator(burst, packet, ro, baud, air, mac_us, latency_us):
    timing = RadioTiming(uart_baud=baud, packet_size=packet, packetization_timeout=ro, air_rate=air,
                         air_overhead=17, mac_time=mac_us * 1e-6, air_latency=latency_us * 1e-6)
    exits = emulated_exits_s(timing, burst)
    for end in sorted({1, burst // 3 or 1, burst // 2 or 1, burst - 1 or 1, burst}):
        assert timing.transit_s(burst, end) == pytest.approx(exits[end - 1], abs=2e-6), end


def test_a_byte_outside_the_burst_is_refused():
    timing = RadioTiming(uart_baud=115200)
    for end in (0, 11):
        with pytest.raises(ValueError, match="not in a burst"):
            timing.transit_s(10, end)
