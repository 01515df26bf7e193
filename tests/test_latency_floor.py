"""tools/latency_floor.py: the mocap-to-actuator chain's floor, term by term from the params, re-derived
here from the same params (the tool run as its users run it: ``python -m tools.latency_floor``)."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

from params.link_schema import load_links
from params.sensor_schema import load_sensors


def _terms(*args: str) -> dict[str, float]:
    out = subprocess.run([sys.executable, "-m", "tools.latency_floor", *args], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    return {line.split()[0]: float(line.split()[1]) for line in out.splitlines() if line.strip()}


def test_the_default_chain_is_its_terms_from_the_params():
    t = _terms()
    r, mocap = load_links("default").radio, load_sensors("default").mocap
    frame = t["setpoint_frame_bytes"]
    assert frame == 33 + 25                               # the setpoint's payload, MAVLink 2 signed
    uart = frame * 10 / r.uart_baud * 1e3
    assert t["uplink_uart"] == t["downlink_uart"] == pytest.approx(uart, abs=1e-3)
    assert t["air"] == pytest.approx(((frame + r.air_overhead) * 8 / r.air_rate + r.air_latency) * 1e3, abs=1e-3)
    assert t["packetization"] == pytest.approx(r.packetization_timeout * 10 / r.uart_baud * 1e3, abs=1e-3)
    assert t["firmware_phase"] == pytest.approx(0.5e3 / 300, abs=1e-3)
    assert t["servo_frame"] == pytest.approx((3 + 2 * 6) * 10 / 115200 * 1e3, abs=1e-3)
    assert t["mocap"] == pytest.approx(mocap.latency * 1e3, abs=1e-3)
    # 120 Hz samples 6 ms late are published at the 1200 Hz step at 6 ms and read at the next 120 Hz tick
    assert t["ground_phase"] == pytest.approx((1 / 120 - 0.006) * 1e3, abs=1e-3)
    terms = [v for k, v in t.items() if k not in ("floor", "setpoint_frame_bytes")]
    assert t["floor"] == pytest.approx(math.fsum(terms), abs=5e-3)
    assert 20.0 < t["floor"] < 30.0


def test_more_channels_a_longer_servo_frame():
    assert _terms("--channels", "12")["servo_frame"] == pytest.approx((3 + 2 * 12) * 10 / 115200 * 1e3, abs=1e-3)
