"""SITL lockstep protocol, SITL's half: decode HELLO and DONE, encode WELCOME, REFUSE, TICK, SHUTDOWN.

The byte layout is docs/lockstep.md's.  The participants speak the other half with their own
codec (params/lockstep_wire.py); the two import nothing from each other, deliberately, so that
a disagreement between them shows up as a failing test, as on a bench.  Pure code, no I/O:
the server (sitl/lockstep.py) owns the sockets.

Every frame is ``u16 length | u8 type | payload`` (little-endian), where ``length``
counts the type byte and the payload.  A byte string that is not a valid frame raises
:class:`Malformed`.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Optional

PROTOCOL_VERSION = 2
MAGIC = b"ARCL"

HELLO, WELCOME, REFUSE, TICK, DONE, SHUTDOWN = 0x01, 0x02, 0x03, 0x10, 0x11, 0x20
_HEAD = struct.Struct("<HB")         # length (type + payload), type
_MAGIC_VERSION = struct.Struct("<4sH")
_SEQ_TIME_N = struct.Struct("<IQB")  # seq, t_ns, number of counts
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")


class Malformed(ValueError):
    pass


def _frame(kind: int, payload: bytes) -> bytes:
    return _HEAD.pack(len(payload) + 1, kind) + payload


def _text16(text: str) -> bytes:
    raw = text[:1000].encode("utf-8")  # a human-readable reason, well inside a u16 frame
    return _U16.pack(len(raw)) + raw


def encode_welcome() -> bytes:
    return _frame(WELCOME, _U16.pack(PROTOCOL_VERSION))


def encode_refuse(reason: str) -> bytes:
    return _frame(REFUSE, _U16.pack(PROTOCOL_VERSION) + _text16(reason))


def encode_shutdown(reason: str) -> bytes:
    return _frame(SHUTDOWN, _text16(reason))


def tick_struct(n_counts: int) -> struct.Struct:
    """TICK frame with ``n_counts`` counts: u16 len, u8 type, u32 seq, u64 t_ns, u8 n, n*u32."""
    return struct.Struct(f"<HBIQB{n_counts}I")


def split_frame(buf: bytearray) -> tuple[Optional[int], bytes, int]:
    """(type, body, end) of the first whole frame in ``buf``, or (None, b"", 0) if incomplete."""
    if len(buf) < _HEAD.size:
        return None, b"", 0
    length, kind = _HEAD.unpack_from(buf)
    if length < 1:
        raise Malformed("frame length 0")
    end = 2 + length
    if len(buf) < end:
        return None, b"", 0
    return kind, bytes(buf[_HEAD.size:end]), end


def short_string(body: bytes, at: int, what: str) -> tuple[str, int]:
    if at >= len(body):
        raise Malformed(f"{what} missing")
    n = body[at]
    if n == 0 or at + 1 + n > len(body):
        raise Malformed(f"{what}: bad length {n}")
    try:
        return bytes(body[at + 1:at + 1 + n]).decode("utf-8"), at + 1 + n
    except UnicodeDecodeError:
        raise Malformed(f"{what} is not UTF-8") from None


@dataclass(frozen=True)
class Hello:
    version: int
    name: str
    rate_hz: int
    reads: tuple[str, ...]
    writes: tuple[str, ...]
    carried: tuple[str, ...] = ()   # devices whose bytes ride in the TICKs and DONEs


def decode_hello(body: bytes) -> Hello:
    """HELLO body; raises Malformed.  Magic, version and name lead in every version."""
    if len(body) < _MAGIC_VERSION.size:
        raise Malformed("HELLO too short")
    magic, version = _MAGIC_VERSION.unpack_from(body)
    if magic != MAGIC:
        raise Malformed(f"bad magic {magic!r}")
    name, at = short_string(body, _MAGIC_VERSION.size, "participant name")
    if version != PROTOCOL_VERSION:
        return Hello(version, name, 0, (), ())
    if at + 4 > len(body):
        raise Malformed("HELLO truncated before rate_hz")
    (rate_hz,) = _U32.unpack_from(body, at)
    lists = []
    at += 4
    for what in ("read", "write", "carried"):
        if at >= len(body):
            raise Malformed(f"HELLO truncated before the {what} list")
        count, at = body[at], at + 1
        names = []
        for _ in range(count):
            dev, at = short_string(body, at, f"{what} device name")
            names.append(dev)
        lists.append(tuple(names))
    if at != len(body):
        raise Malformed("HELLO has trailing bytes")
    return Hello(version, name, rate_hz, *lists)


def decode_done(body: bytes) -> tuple[int, int, tuple[int, ...], bytes]:
    """(seq, t_ns, counts, the carried devices' bytes after the counts)."""
    if len(body) < _SEQ_TIME_N.size:
        raise Malformed("DONE too short")
    seq, t_ns, n = _SEQ_TIME_N.unpack_from(body)
    end = _SEQ_TIME_N.size + 4 * n
    if len(body) < end:
        raise Malformed(f"DONE announces {n} counts, carries {len(body) - _SEQ_TIME_N.size} bytes")
    return seq, t_ns, struct.unpack_from(f"<{n}I", body, _SEQ_TIME_N.size), body[end:]

def refusal(hello: Hello, expected, registered, carries=frozenset()) -> str | None:
    """Why SITL refuses ``hello`` (None: it registers): its protocol version, a name not in
    ``expected`` or already in ``registered``, a zero rate, a device named twice, or carried
    devices other than ``carries`` (those SITL carries in this participant's frames)."""
    if hello.version != PROTOCOL_VERSION:
        return f"it speaks lockstep protocol v{hello.version}, this SITL speaks v{PROTOCOL_VERSION}"
    if hello.name not in expected:
        return f"not an expected participant (expecting {sorted(expected)})"
    if hello.name in registered:
        return "a participant with this name is already registered"
    if hello.rate_hz == 0:
        return "rate_hz must be >= 1"
    for what, names in (("read", hello.reads), ("write", hello.writes)):
        if len(set(names)) != len(names):
            return f"duplicate {what} device names {list(names)}"
    if set(hello.carried) != set(carries):
        return (f"it carries {sorted(hello.carried) or 'no devices'} in its lockstep frames, this SITL carries "
                f"{sorted(carries) or 'none'} for it (start the world with --carry and the program with "
                f"lockstep:<device> paths, or neither)")
    return None
