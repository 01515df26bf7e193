"""SITL lockstep protocol, the participant's half: pure encode/decode, no I/O.

A participant (firmware, ground, ...) encodes HELLO and DONE and decodes WELCOME,
REFUSE, TICK and SHUTDOWN.  The byte layout is specified in docs/lockstep.md; sitl
speaks the other half with its own codec (sitl/lockstep_codec.py) and imports nothing from
here, so a disagreement between the two shows up as a failing test.

Every frame is ``u16 length | u8 type | payload`` (little-endian), where ``length``
counts the type byte and the payload.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence, Union

PROTOCOL_VERSION = 2
MAGIC = b"ARCL"
DEFAULT_PORT = 4560

HELLO = 0x01
WELCOME = 0x02
REFUSE = 0x03
TICK = 0x10
DONE = 0x11
SHUTDOWN = 0x20

_HEAD = struct.Struct("<HB")          # length (type + payload), type
_MAGIC_VERSION = struct.Struct("<4sH")
_U32 = struct.Struct("<I")
_SEQ_TIME_N = struct.Struct("<IQB")    # seq, t_ns, number of counts
_U16 = struct.Struct("<H")
_MAX_U8 = 0xFF
_MAX_U32 = 0xFFFF_FFFF
_MAX_U64 = 0xFFFF_FFFF_FFFF_FFFF


class WireError(ValueError):
    """A frame that cannot be encoded or a byte string that is not a valid frame."""


@dataclass(frozen=True)
class WelcomeFrame:
    """SITL accepted the HELLO; ``version`` is the protocol version SITL speaks."""
    version: int


@dataclass(frozen=True)
class RefuseFrame:
    """SITL refused the HELLO (the connection closes after it)."""
    version: int
    reason: str


@dataclass(frozen=True)
class TickFrame:
    """Run cycle ``seq`` at sim time ``t_ns``; ``counts[i]`` bytes were delivered
    into the i-th device of the HELLO's read list since the previous tick; ``data``: the
    bytes of the carried read devices, in read-list order (b"" when none is carried)."""
    seq: int
    t_ns: int
    counts: tuple[int, ...]
    data: bytes = b""


@dataclass(frozen=True)
class ShutdownFrame:
    """The simulation ended; the participant should exit cleanly."""
    reason: str


Frame = Union[WelcomeFrame, RefuseFrame, TickFrame, ShutdownFrame]


def _frame(kind: int, payload: bytes) -> bytes:
    if len(payload) + 1 > 0xFFFF:
        raise WireError(f"frame payload of {len(payload)} bytes exceeds the u16 length field")
    return _HEAD.pack(len(payload) + 1, kind) + payload


def _short_string(text: str, what: str) -> bytes:
    raw = text.encode("utf-8")
    if not 1 <= len(raw) <= _MAX_U8:
        raise WireError(f"{what} {text!r} must be 1..255 bytes of UTF-8, got {len(raw)}")
    return bytes((len(raw),)) + raw


def _name_list(names: Sequence[str], what: str) -> bytes:
    if len(names) > _MAX_U8:
        raise WireError(f"at most 255 {what} devices, got {len(names)}")
    if len(set(names)) != len(names):
        raise WireError(f"{what} device names must be unique, got {list(names)}")
    return bytes((len(names),)) + b"".join(_short_string(n, f"{what} device name") for n in names)


def encode_hello(name: str, rate_hz: int, reads: Sequence[str], writes: Sequence[str],
                 carried: Sequence[str] = (), version: int = PROTOCOL_VERSION) -> bytes:
    """HELLO: register participant ``name`` ticking at the integer ``rate_hz``, reading
    the devices ``reads`` and writing ``writes`` (their order fixes the count order);
    ``carried``: those of them whose bytes travel inside the TICKs and DONEs (v2).

    Magic, version and name come first and keep their place in every protocol
    version, so SITL can name a participant whose version it refuses."""
    stray = set(carried) - set(reads) - set(writes)
    if stray:
        raise WireError(f"carried devices {sorted(stray)} are neither read nor written")
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, int) or not 1 <= rate_hz <= _MAX_U32:
        raise WireError(f"rate_hz must be an integer in 1..{_MAX_U32}, got {rate_hz!r}")
    if not 0 <= version <= 0xFFFF:
        raise WireError(f"protocol version must fit u16, got {version}")
    payload = (_MAGIC_VERSION.pack(MAGIC, version) + _short_string(name, "participant name")
               + _U32.pack(rate_hz) + _name_list(reads, "read") + _name_list(writes, "write")
               + _name_list(carried, "carried"))
    return _frame(HELLO, payload)


def encode_done(seq: int, t_ns: int, counts: Sequence[int], data: bytes = b"") -> bytes:
    """DONE: cycle ``seq`` at ``t_ns`` finished; ``counts[i]`` bytes were written into
    the i-th device of the HELLO's write list during it; ``data``: the bytes of the carried
    write devices, in write-list order."""
    if not 0 <= seq <= _MAX_U32 or not 0 <= t_ns <= _MAX_U64:
        raise WireError(f"seq {seq} / t_ns {t_ns} out of range")
    if len(counts) > _MAX_U8 or any(not 0 <= c <= _MAX_U32 for c in counts):
        raise WireError(f"byte counts must be at most 255 values in 0..{_MAX_U32}, got {list(counts)}")
    return _frame(DONE, _SEQ_TIME_N.pack(seq, t_ns, len(counts)) + struct.pack(f"<{len(counts)}I", *counts)
                  + bytes(data))


def _decode_string(body: memoryview, at: int, size_len: int, what: str) -> tuple[str, int]:
    if at + size_len > len(body):
        raise WireError(f"{what}: truncated length")
    n = body[at] if size_len == 1 else _U16.unpack_from(body, at)[0]
    at += size_len
    if at + n > len(body):
        raise WireError(f"{what}: {n} bytes announced, {len(body) - at} present")
    try:
        return bytes(body[at:at + n]).decode("utf-8"), at + n
    except UnicodeDecodeError as exc:
        raise WireError(f"{what}: not UTF-8 ({exc})") from None


def _decode_body(kind: int, body: memoryview) -> Frame:
    if kind == TICK:
        if len(body) < _SEQ_TIME_N.size:
            raise WireError(f"TICK of {len(body)} bytes is shorter than its fixed part")
        seq, t_ns, n = _SEQ_TIME_N.unpack_from(body)
        end = _SEQ_TIME_N.size + 4 * n
        if len(body) < end:
            raise WireError(f"TICK announces {n} counts but carries {len(body) - _SEQ_TIME_N.size} bytes")
        return TickFrame(seq, t_ns, struct.unpack_from(f"<{n}I", body, _SEQ_TIME_N.size), bytes(body[end:]))
    if kind == WELCOME:
        if len(body) != 2:
            raise WireError(f"WELCOME must carry 2 bytes, got {len(body)}")
        return WelcomeFrame(_U16.unpack_from(body)[0])
    if kind == REFUSE:
        if len(body) < 2:
            raise WireError("REFUSE is missing its version")
        reason, end = _decode_string(body, 2, 2, "REFUSE reason")
        if end != len(body):
            raise WireError("REFUSE has trailing bytes")
        return RefuseFrame(_U16.unpack_from(body)[0], reason)
    if kind == SHUTDOWN:
        reason, end = _decode_string(body, 0, 2, "SHUTDOWN reason")
        if end != len(body):
            raise WireError("SHUTDOWN has trailing bytes")
        return ShutdownFrame(reason)
    raise WireError(f"unexpected frame type 0x{kind:02x} for a participant")


def decode_frame(buf: Union[bytes, bytearray, memoryview], offset: int = 0) -> tuple[Frame | None, int]:
    """Decode the frame starting at ``buf[offset]``.

    Returns ``(frame, end)`` with ``end`` the offset just past it, or ``(None, offset)``
    when ``buf`` does not yet hold the whole frame.  Raises WireError on a malformed one.
    """
    view = memoryview(buf)
    if len(view) - offset < _HEAD.size:
        return None, offset
    length, kind = _HEAD.unpack_from(view, offset)
    if length < 1:
        raise WireError("frame length 0 (it must count the type byte)")
    end = offset + 2 + length
    if len(view) < end:
        return None, offset
    return _decode_body(kind, view[offset + _HEAD.size:end]), end
