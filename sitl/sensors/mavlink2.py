"""MAVLink 2 framing of the few messages the AHRS sends, without pymavlink's per-message objects.

A frame is (MAVLink 2, unsigned): magic 0xFD, payload length, incompat_flags 0,
compat_flags 0, seq, sysid, compid, msgid (u24 LE), the payload with its trailing
zero bytes stripped (at least one byte stays), then the CRC-16/MCRF4XX (X.25) of
everything after the magic followed by the message's CRC_EXTRA byte, little endian.
The message ids, CRC_EXTRA bytes and payload layouts are pymavlink's ``common``
dialect's own (its generated classes), so a dialect update reaches these frames too;
tests/test_sitl_speedups.py checks the bytes against pymavlink's packer.

This is the emulated Pixhawk's side of the wire, written apart from the programs' codec
(firmware/mavlink_codec.py) on purpose, as a device's own firmware would be: a framing bug on
one side cannot cancel one on the other, and a mismatch fails the integration tests.
"""
from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common
from pymavlink.generator import mavcrc

#: pymavlink's C CRC-16/MCRF4XX (fastcrc) where it has one, else None (then its pure-Python x25crc)
_MCRF4XX = getattr(mavcrc, "mcrf4xx", None)
_HEADER = struct.Struct("<BBBBBBBHB")
_MAGIC = 0xFD


class _Message:
    """One message kind: id, CRC_EXTRA and payload layout from the dialect's class."""

    __slots__ = ("msgid", "extra", "layout")

    def __init__(self, cls) -> None:
        self.msgid = cls.id
        self.extra = bytes([cls.crc_extra])
        self.layout = cls.unpacker


HEARTBEAT = _Message(common.MAVLink_heartbeat_message)
ATTITUDE = _Message(common.MAVLink_attitude_message)
VFR_HUD = _Message(common.MAVLink_vfr_hud_message)


class Mavlink2Packer:
    """Frames messages from one system/component, numbering them 0, 1, ... 255, 0, ...

    The same bytes as pymavlink's ``MAVLink(file, srcSystem, srcComponent).<msg>_send``
    (no signing), one shared sequence counter over all messages.
    """

    def __init__(self, sysid: int, compid: int) -> None:
        self.sysid, self.compid = sysid, compid
        self.seq = 0

    def pack(self, message: _Message, *fields) -> bytes:
        """A frame of ``message`` with ``fields`` in the dialect's wire order."""
        payload = message.layout.pack(*fields)
        n = len(payload)
        while n > 1 and payload[n - 1] == 0:
            n -= 1
        msgid = message.msgid
        frame = _HEADER.pack(_MAGIC, n, 0, 0, self.seq, self.sysid, self.compid,
                             msgid & 0xFFFF, msgid >> 16) + payload[:n]
        self.seq = (self.seq + 1) & 0xFF
        data = frame[1:] + message.extra
        crc = _MCRF4XX(data, 0xFFFF) if _MCRF4XX is not None else mavcrc.x25crc(data).crc
        return frame + struct.pack("<H", crc)

    def heartbeat(self, type_: int, autopilot: int, base_mode: int, custom_mode: int,
                  system_status: int, mavlink_version: int = 3) -> bytes:
        """HEARTBEAT (#0); ``mavlink_version`` 3 as pymavlink's default."""
        return self.pack(HEARTBEAT, custom_mode, type_, autopilot, base_mode, system_status, mavlink_version)

    def attitude(self, time_boot_ms: int, roll: float, pitch: float, yaw: float,
                 rollspeed: float, pitchspeed: float, yawspeed: float) -> bytes:
        """ATTITUDE (#30)."""
        return self.pack(ATTITUDE, time_boot_ms, roll, pitch, yaw, rollspeed, pitchspeed, yawspeed)

    def vfr_hud(self, airspeed: float, groundspeed: float, heading: int, throttle: int,
                alt: float, climb: float) -> bytes:
        """VFR_HUD (#74)."""
        return self.pack(VFR_HUD, airspeed, groundspeed, alt, climb, heading, throttle)
