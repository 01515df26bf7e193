"""tools/latency_floor.py: the mocap-to-actuator chain's floor, term by term from the params."""
from __future__ import annotations

import math

import pytest

from tools.latency_floor import _ground_phase_s, floor_terms


def test_the_ground_waits_for_its_tick_after_the_sample_is_published():
    assert _ground_phase_s(120, 0.006) == pytest.approx(1 / 120 - 0.006, abs=1e-12)
    assert _ground_phase_s(120, 1 / 120) == pytest.approx(0.0, abs=1e-12)      # published at a tick
    # 7 ms is published at the physics step of 7.5 ms, read at the tick of 8.33 ms
    assert _ground_phase_s(120, 0.007) == pytest.approx(1 / 120 - 0.007, abs=1e-12)
    assert _ground_phase_s(120, 0.0004) == pytest.approx(1 / 120 - 0.0004, abs=1e-12)


def test_the_default_chain_is_its_terms_from_the_params():
    t = floor_terms()
    frame = t["setpoint_frame_bytes"]
    assert frame == 33 + 25                               # the setpoint's payload, MAVLink 2 signed
    uart = frame * 10 / 115200 * 1e3
    assert t["uplink_uart"] == t["downlink_uart"] == pytest.approx(uart)
    assert t["air"] == pytest.approx(((frame + 17) * 8 / 250_000 + 0.001) * 1e3)
    assert t["packetization"] == pytest.approx(3 * 10 / 115200 * 1e3)
    assert t["firmware_phase"] == pytest.approx(0.5e3 / 300)
    assert t["servo_frame"] == pytest.approx((3 + 2 * 6) * 10 / 115200 * 1e3)
    assert t["mocap"] == pytest.approx(6.0)
    terms = [v for k, v in t.items() if k not in ("floor", "setpoint_frame_bytes")]
    assert t["floor"] == pytest.approx(math.fsum(terms))
    assert 20.0 < t["floor"] < 30.0
