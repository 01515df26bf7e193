"""The mocap-to-actuator latency probe: a setpoint answering a capture, delivered to the firmware,
used at its next tick; the probe's number is the actuator frame's arrival minus the capture."""
from __future__ import annotations

import pytest

from params.mavlink_dialect import dialect
from sitl.latency import LatencyProbe


def setpoint_bytes(time_us: int) -> bytes:
    d = dialect()
    mav = d.MAVLink(None, srcSystem=255, srcComponent=190)
    return d.MAVLink_arcflight_tilt_setpoint_message(time_us, 0, 1570, [0] * 3, [0] * 3, [0] * 3, 0, 1, 0).pack(mav)


def test_latency_from_capture_to_actuator_frame():
    probe = LatencyProbe(120.0)
    capture_ns = round(7 * 1e9 / 120)                      # the 7th mocap capture
    stamped_us = capture_ns // 1000 + 2300                 # stamped on a clock 2.3 ms ahead (TIMESYNC error)
    data = setpoint_bytes(stamped_us)
    probe.uplink(data[:10])                                # bytes may arrive in pieces
    probe.uplink(data[10:])
    probe.firmware_tick(capture_ns + 20_000_000, 1_475_000)   # used 20 ms after capture, frame 1.475 ms
    probe.firmware_tick(capture_ns + 23_333_333, 1_475_000)   # nothing new: no sample
    s = probe.summary()
    assert s["samples"] == 1
    assert s["p50"] == pytest.approx(21.475, abs=1e-6)


def test_no_setpoints_no_summary():
    assert LatencyProbe().summary() is None


def test_the_stamps_clock_error_is_reported_and_an_ambiguous_one_counted():
    """The stamp's offset from its capture is the ground's TIMESYNC error: 2.3 ms here (beyond a quarter
    of the 8.33 ms period, where snapping could pick the neighbouring capture), then -0.5 ms."""
    probe = LatencyProbe(120.0)
    for k, error_us in ((7, 2300), (8, -500), (9, -500)):
        capture_ns = round(k * 1e9 / 120)
        probe.uplink(setpoint_bytes(capture_ns // 1000 + error_us))
        probe.firmware_tick(capture_ns + 20_000_000, 1_475_000)
    s = probe.summary()
    assert s["samples"] == 3
    assert s["clock_error_ms"] == pytest.approx(-0.5, abs=2e-3)
    assert s["clock_error_ambiguous"] == 1


def test_the_vector_thrust_familys_state_is_a_capture_too():
    d = dialect()
    mav = d.MAVLink(None, srcSystem=255, srcComponent=190)
    capture_ns = round(11 * 1e9 / 120)
    probe = LatencyProbe(120.0)
    probe.uplink(d.MAVLink_arcflight_vt_state_message(capture_ns // 1000, [0] * 3, [0] * 3, 0, 0, 1).pack(mav))
    probe.firmware_tick(capture_ns + 30_000_000, 1_300_000)
    assert probe.summary()["p50"] == pytest.approx(31.3, abs=1e-3)
