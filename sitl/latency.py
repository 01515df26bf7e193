"""Mocap-to-actuator latency, measured on the emulated links as a bench sniffer would.

The ground answers each mocap sample with an ARCFLIGHT_TILT_SETPOINT (the H-quad) or an
ARCFLIGHT_VT_STATE (the vector-thrust family and the rig's quad) carrying the sample's capture
time (``time_us``, params/mavlink/arcflight.xml).  The probe reads the uplink bytes as
the radio delivers them to the firmware, and at each firmware tick takes the setpoints
delivered since the last one: the firmware reads them in that cycle and its actuator frame
reaches the servo controller the frame's serialization time later.  The latency of a sample
is that arrival time minus its capture time.  ``time_us`` is stamped on the firmware's clock
(TIMESYNC-corrected by the ground: in lockstep both clocks are the sim's, so the stamp is off the
capture by the ground's clock-offset error alone); the probe snaps it to the nearest instant of
the mocap schedule, which is the sample's true capture time while that error stays within half a
mocap period.  The error itself, stamp minus capture, is reported as ``clock_error_ms``: it is the
TIMESYNC estimate's error as the firmware sees it (ground/clock_sync.py).  An error beyond a
quarter of the period is counted in ``clock_error_ambiguous``, where the snapping may pick the
wrong capture.
"""
from __future__ import annotations

import numpy as np

from params.mavlink_dialect import dialect


_ANSWERS = ("ARCFLIGHT_TILT_SETPOINT", "ARCFLIGHT_VT_STATE")   # each family's message stamped with a capture


class LatencyProbe:
    def __init__(self, capture_rate_hz: float = 120.0) -> None:
        self._capture_ns = 1e9 / capture_rate_hz
        self._mav = dialect().MAVLink(None)
        self._mav.robust_parsing = True
        self._waiting: list[int] = []          # capture time_us of setpoints delivered, not yet used
        self.samples_ms: list[float] = []
        self.clock_error_ms: list[float] = []     # stamp minus the capture it snapped to

    def uplink(self, data: bytes) -> None:
        """Bytes the radio delivered to the firmware's side."""
        try:
            msgs = self._mav.parse_buffer(data) or []
        except Exception:
            return
        self._waiting += [m.time_us for m in msgs if m.get_type() in _ANSWERS]

    def firmware_tick(self, t_ns: int, actuator_delay_ns: int) -> None:
        """The firmware ran at ``t_ns``; its actuator frame arrives ``actuator_delay_ns`` later."""
        if not self._waiting:
            return
        arrival_ns = t_ns + actuator_delay_ns
        for time_us in self._waiting:
            age_ns = ((arrival_ns // 1000 - time_us) & 0xFFFFFFFF) * 1000
            stamped = arrival_ns - age_ns
            capture_ns = round(round(stamped / self._capture_ns) * self._capture_ns)
            self.samples_ms.append((arrival_ns - capture_ns) * 1e-6)
            self.clock_error_ms.append((stamped - capture_ns) * 1e-6)
        self._waiting.clear()

    def summary(self) -> dict | None:
        if not self.samples_ms:
            return None
        a, e = np.asarray(self.samples_ms), np.asarray(self.clock_error_ms)
        return {"p50": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max()),
                "samples": int(a.size), "clock_error_ms": float(np.median(e)),
                "clock_error_ambiguous": int(np.count_nonzero(np.abs(e) > 0.25e-6 * self._capture_ns))}
