"""The flight controller's attitude stream, as the firmware reads it from its UART.

The Pixhawk sends MAVLink 2 ATTITUDE at 300 Hz (and HEARTBEAT at 1 Hz) in
MAVLink's frames (FRD w.r.t. NED); this module parses the bytes, converts to
the seed's frames at the edge (firmware.frames.euler_flip_yz / flip_yz), and
keeps the latest good sample with its arrival time.  VFR_HUD gives the
flight controller's vertical speed (``climb``, m/s up), which the failsafe
descent controls.  Samples with a non-finite
field or angles outside their ranges are rejected and counted; the last good
sample stays.

Framing and CRC are :class:`firmware.mavlink_codec.FrameScanner`'s (a corrupt or truncated
frame costs only itself, and is counted in ``parse_errors``; frames of ids outside the
common dialect are skipped uncounted, as pymavlink's parser skips them); the three
messages used are unpacked with their classes' own struct layouts, nothing else is decoded.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from firmware.frames import euler_flip_yz, flip_yz
from firmware.mavlink_codec import FrameScanner

_MAX_RATE = 35.0  # rad/s, beyond any gyro range the Pixhawk reports (2000 deg/s)


@dataclass(frozen=True)
class AhrsSample:
    """Attitude eta = [phi, theta, psi] and body rates omega^b in the seed's frames; t: arrival (s)."""
    t: float
    time_boot_ms: int
    eta: np.ndarray
    omega: np.ndarray


class AhrsInput:
    """Incremental parser of the flight controller's stream."""

    _ATTITUDE = mavlink2.MAVLink_attitude_message
    _VFR_HUD = mavlink2.MAVLink_vfr_hud_message
    _CLIMB = _VFR_HUD.ordered_fieldnames.index("climb")      # wire order: the fields sorted by size

    def __init__(self) -> None:
        self._scanner = FrameScanner(mavlink2.mavlink_map)
        self._rx = bytearray()
        self.latest: AhrsSample | None = None
        self.samples = 0
        self.rejected = 0
        self.fc_heartbeat_t: float | None = None
        self.climb: float | None = None
        self.climb_t: float | None = None

    @property
    def parse_errors(self) -> int:
        """Junk runs, impossible headers and bad CRCs so far."""
        return self._scanner.errors

    def feed(self, data: bytes, now: float) -> int:
        """Parse ``data`` received at ``now``; returns the number of new good samples."""
        if not data:
            return 0
        self._rx += data
        good = 0
        for msg_id, payload, _, _ in self._scanner.scan(self._rx):
            if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
                good += self._take(self._ATTITUDE.unpacker.unpack(payload), now)
            elif msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
                self.fc_heartbeat_t = now
            elif msg_id == mavlink2.MAVLINK_MSG_ID_VFR_HUD:
                climb = self._VFR_HUD.unpacker.unpack(payload)[self._CLIMB]
                if math.isfinite(climb) and abs(climb) < 50.0:
                    self.climb, self.climb_t = climb, now
                else:
                    self.rejected += 1
        return good

    def _take(self, fields: tuple, now: float) -> int:
        """ATTITUDE's wire fields: time_boot_ms, roll, pitch, yaw, rollspeed, pitchspeed, yawspeed."""
        time_boot_ms, roll, pitch, yaw, p, q, r = fields
        if self.latest is not None and time_boot_ms == self.latest.time_boot_ms:
            self.rejected += 1          # the same sample again: a frozen stream is no fresh attitude
            return 0
        if not (math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw) and math.isfinite(p)
                and math.isfinite(q) and math.isfinite(r)) or abs(roll) > math.pi + 1e-6 \
                or abs(pitch) > math.pi / 2 + 1e-6 or abs(yaw) > math.pi + 1e-6 \
                or max(abs(p), abs(q), abs(r)) > _MAX_RATE:
            self.rejected += 1
            return 0
        self.latest = AhrsSample(now, time_boot_ms, euler_flip_yz((roll, pitch, yaw)), flip_yz((p, q, r)))
        self.samples += 1
        return 1

    def climb_fresh(self, now: float, timeout: float = 0.2) -> float | None:
        """The vertical speed if it is at most ``timeout`` s old, else None."""
        if self.climb_t is None or now - self.climb_t > timeout:
            return None
        return self.climb

    def age(self, now: float) -> float:
        """Seconds since the latest good sample arrived (inf if none)."""
        return math.inf if self.latest is None else now - self.latest.t
