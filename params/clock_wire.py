"""The bus clock of a real-time SITL run on the ground bus: ``sim/clock`` v1 (32 bytes).

The bus clock is simulation time in SITL and the host's monotonic clock on hardware (docs/bus.md).
In lockstep the programs get it from the lockstep; in real time the world paces simulation time to
the wall clock, and publishes here the anchor of that pacing, so a program on the same host reads
the bus clock off its own monotonic clock (CLOCK_MONOTONIC is one clock for every process):

    bus_ns(mono) = t_ns + (mono - mono_ns) * factor

``<BBHIqqd``: version, reserved, reserved, seq, t_ns (simulation time of the anchor, bus clock),
mono_ns (the host's CLOCK_MONOTONIC at that instant), factor (simulation seconds per wall second,
> 0).  The world sends it when the anchor moves (it re-anchors when it falls behind) and at
``CLOCK_HZ``.  Pure codec, no I/O: shared by sitl/world.py and ground/bus_clock.py.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

VERSION = 1
CLOCK_HZ = 4.0
_CLOCK = struct.Struct("<BBHIqqd")          # 32 bytes
SIZE = _CLOCK.size


class ClockWireError(ValueError):
    """A payload that is not a valid sim/clock v1 message."""


@dataclass(frozen=True)
class ClockAnchor:
    seq: int
    t_ns: int
    mono_ns: int
    factor: float

    def bus_ns(self, mono_ns: int) -> int:
        """The bus clock at host monotonic time ``mono_ns``."""
        return self.t_ns + round((mono_ns - self.mono_ns) * self.factor)


def encode_clock(seq: int, t_ns: int, mono_ns: int, factor: float) -> bytes:
    return _CLOCK.pack(VERSION, 0, 0, seq & 0xFFFFFFFF, int(t_ns), int(mono_ns), float(factor))


def decode_clock(payload: bytes) -> ClockAnchor:
    """The anchor in ``payload``; ClockWireError for a wrong size or version, or a factor not > 0."""
    if len(payload) != SIZE:
        raise ClockWireError(f"sim/clock: {len(payload)} bytes, v1 has {SIZE}")
    version, _, _, seq, t_ns, mono_ns, factor = _CLOCK.unpack(payload)
    if version != VERSION:
        raise ClockWireError(f"sim/clock: version {version}, this program reads {VERSION}")
    if not (math.isfinite(factor) and 0.0 < factor <= 1e3) or t_ns < 0 or mono_ns < 0:
        raise ClockWireError(f"sim/clock: anchor t_ns {t_ns}, mono_ns {mono_ns}, factor {factor!r} not valid")
    return ClockAnchor(seq, t_ns, mono_ns, factor)
