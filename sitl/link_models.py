"""Deterministic link models: a UART wire and an XBee radio pair, one direction each, in simulation time.

* :class:`UartWire` -- a UART: each byte takes 10 bits / baud on the wire
  (start, 8 data, stop), a byte starts only when the previous one finished,
  plus a fixed latency.
* :class:`XBeeRadio` -- an XBee pair in transparent mode: sender UART ->
  bounded radio buffer -> packets over the air (loss, bit errors) -> far UART.

**Time** is the simulation clock's: integer nanoseconds (``int``; numpy
integers are accepted).  A rate's tick ``n`` is at ``round(n * 1e9 / rate)`` ns.
UART timing is kept exact in integer units of ns*baud, so a byte never drifts:
byte ``k`` (1-based) of a burst written at ``t0`` into an idle line arrives at
``t0 + ceil(k * 10e9 / baud) + latency`` ns, i.e. at the first nanosecond at or
after its stop bit.  ``write`` and ``deliver`` times must never go back before
the last ``deliver`` time (causality: a byte cannot change what was already
delivered).  A model's :attr:`LinkModel.next_due_ns` says when its next event is:
a ``deliver`` before it returns b"" at once.

No I/O here: the models move bytes between the pty endpoints of sitl/links.py
(and are tested and benchmarked alone); all their randomness comes from the
generator they are given.
"""
from __future__ import annotations

import operator
import sys
from collections import deque
from dataclasses import dataclass

import numpy as np

from params.loader import Tree

from .sensors.timing import NEVER

_BYTE = 10 * 10**9   # one 10-bit UART character, in ns*baud units
_NS = 10**9


def _ns(seconds: float) -> int:
    """A duration from the params (s) to integer ns."""
    return round(seconds * _NS)


def _time(t) -> int:
    """Check a simulation time: an integer number of ns."""
    try:
        return operator.index(t)
    except TypeError:
        raise TypeError(f"simulation time must be integer ns, got {t!r}") from None


# --------------------------------------------------------------------------- statistics
@dataclass
class LinkStats:
    """Counters of one direction of a link.

    Latency is per delivered byte: its arrival time minus the time it was
    written by the sender.
    """
    bytes_in: int = 0
    bytes_delivered: int = 0
    packets: int = 0
    packets_lost: int = 0
    bit_errors: int = 0
    overflow_bytes: int = 0
    max_buffer_fill: int = 0
    latency_sum_ns: int = 0
    latency_max_ns: int = 0

    @property
    def mean_latency_s(self) -> float:
        return self.latency_sum_ns / self.bytes_delivered / _NS if self.bytes_delivered else 0.0

    @property
    def max_latency_s(self) -> float:
        return self.latency_max_ns / _NS


# --------------------------------------------------------------------------- one UART line
class _UartLine:
    """Bytes serialized one after another at ``baud``, exact in ns*baud units.

    ``push(ready, data, sent)`` queues bytes that may start at ``ready`` ns
    (``sent``: the sender's write time, one int or one per byte, for latency).
    """

    def __init__(self, baud: int, latency_ns: int = 0):
        if baud <= 0:
            raise ValueError(f"baud must be positive, got {baud}")
        self.baud, self.latency_ns = int(baud), int(latency_ns)
        self._free = 0                      # ns*baud: when the line is idle again
        self._chunks: deque[list] = deque()  # [start (ns*baud), data, sent, taken]

    def push(self, ready_ns: int, data: bytes, sent) -> None:
        if not data:
            return
        start = max(ready_ns * self.baud, self._free)
        self._free = start + len(data) * _BYTE
        self._chunks.append([start, bytes(data), sent, 0])

    def _arrival(self, start: int, k: int) -> int:
        """Arrival (ns) of byte k (1-based) of a chunk starting at ``start``."""
        return -(-(start + k * _BYTE) // self.baud) + self.latency_ns

    def peek_ns(self) -> int | None:
        """Arrival time of the next byte, or None if the line is empty."""
        if not self._chunks:
            return None
        start, _, _, taken = self._chunks[0]
        return self._arrival(start, taken + 1)

    def pop_run(self, limit_ns: int, max_n: int) -> tuple[bytes, list[int], int]:
        """Up to ``max_n`` bytes of the oldest chunk arrived by ``limit_ns`` (the caller checked
        that one has): (bytes, their sender times, arrival time of the last)."""
        chunk = self._chunks[0]
        start, data, sent, taken = chunk
        k = min(len(data), taken + max_n, ((limit_ns - self.latency_ns) * self.baud - start) // _BYTE)
        chunk[3] = k
        if k == len(data):
            self._chunks.popleft()
        sent_times = [sent] * (k - taken) if isinstance(sent, int) else sent[taken:k]
        return data[taken:k], sent_times, self._arrival(start, k)

    def pop_due(self, t_ns: int, stats: LinkStats) -> bytes:
        """All bytes arrived by ``t_ns``, in order; updates delivery statistics."""
        out = bytearray()
        limit = (t_ns - self.latency_ns) * self.baud
        while self._chunks:
            chunk = self._chunks[0]
            start, data, sent, taken = chunk
            # byte k has arrived iff start + k*_BYTE <= limit (ceil(x) <= m <=> x <= m)
            k = min(len(data), (limit - start) // _BYTE)
            if k <= taken:
                break
            out += data[taken:k]
            self._account(start, taken, k, sent, stats)
            if k == len(data):
                self._chunks.popleft()
            else:
                chunk[3] = k
                break
        return bytes(out)

    def _account(self, start: int, taken: int, k: int, sent, stats: LinkStats) -> None:
        """Latency statistics of bytes taken+1..k of a chunk.

        The sum uses the exact (unrounded) stop-bit times, within 1 ns a byte of
        the delivery times; the maximum is exact."""
        n = k - taken
        arrival_sum = (n * start + _BYTE * (n * (taken + 1 + k) // 2)) // self.baud + n * self.latency_ns
        if isinstance(sent, int):
            stats.latency_sum_ns += arrival_sum - n * sent
            worst = self._arrival(start, k) - sent     # arrivals increase: the last byte waited longest
        else:
            stats.latency_sum_ns += arrival_sum - sum(sent[taken:k])
            worst = max(self._arrival(start, i + 1) - sent[i] for i in range(taken, k))
        stats.bytes_delivered += n
        stats.latency_max_ns = max(stats.latency_max_ns, worst)


# --------------------------------------------------------------------------- link models
class LinkModel:
    """One direction of a link: ``write(t, data)`` in, ``deliver(t)`` out (t: int ns).

    :attr:`next_due_ns` is the model's next event (a byte arriving, a packet leaving,
    the channel freeing): a ``deliver`` before it changes nothing and returns b"",
    which it does at once.
    """

    def __init__(self) -> None:
        self.stats = LinkStats()
        self._horizon = 0     # the last deliver time: nothing may happen before it any more
        self.next_due_ns = NEVER

    def write(self, t, data: bytes) -> None:
        """Bytes entering from the sender at time ``t`` (ns)."""
        t = _time(t)
        if t < self._horizon:
            raise ValueError(f"write at {t} ns is before the last deliver time {self._horizon} ns")
        if data:
            self.stats.bytes_in += len(data)
            self._accept(t, bytes(data))
            self.next_due_ns = self._next_event_ns()

    def deliver(self, t) -> bytes:
        """The bytes whose arrival time is <= ``t`` (ns), in order."""
        t = _time(t)
        if t < self._horizon:
            raise ValueError(f"deliver at {t} ns is before the last deliver time {self._horizon} ns")
        self._horizon = t
        if t < self.next_due_ns:
            return b""
        out = self._release(t)
        self.next_due_ns = self._next_event_ns()
        return out

    def _accept(self, t: int, data: bytes) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _release(self, t: int) -> bytes:  # pragma: no cover - abstract
        raise NotImplementedError

    def _next_event_ns(self) -> int:  # pragma: no cover - abstract
        raise NotImplementedError


class UartWire(LinkModel):
    """A UART wire: 10 bits a byte at ``baud``, bytes queue, plus ``latency_ns``."""

    def __init__(self, baud: int, latency_ns: int = 0):
        super().__init__()
        self._line = _UartLine(baud, latency_ns)

    @classmethod
    def from_params(cls, p: Tree) -> "UartWire":
        """From a ``{baud, latency}`` section of a links file."""
        return cls(int(p.baud), _ns(p.latency))

    def _accept(self, t: int, data: bytes) -> None:
        self._line.push(t, data, t)

    def _release(self, t: int) -> bytes:
        return self._line.pop_due(t, self.stats)

    def _next_event_ns(self) -> int:
        t = self._line.peek_ns()
        return NEVER if t is None else t


class XBeeRadio(LinkModel):
    """One direction of an XBee pair in transparent mode.

    The sender's UART (``uart_baud``) serializes bytes into the radio's buffer
    of ``buffer`` bytes; a byte arriving when the buffer is full is dropped
    (``stats.overflow_bytes``; hardware flow control, CTS, is not modelled:
    the programs under test write into a pty, which has none).  The buffer holds
    the bytes waiting and the packet on the air until its channel time ends.
    A packet of up to ``packet_size`` bytes is formed when the channel is free
    and either ``packet_size`` bytes are waiting or the UART has been silent for
    ``packetization_timeout`` character times (the XBee RO parameter).  It takes
    the channel for ``(n + air_overhead) * 8 / air_rate`` plus ``mac_time_ns``,
    is lost whole with probability ``p_loss`` or has each bit flipped with
    probability ``ber``, and reaches the far radio ``air_latency_ns`` after its
    air time, which serializes it out at ``uart_baud``.

    A real 802.15.4 receiver drops a frame that fails its FCS: ``ber`` stands for
    the residual corruption that reaches the UART, so that the programs' MAVLink
    CRC handling is exercised.  All randomness comes from ``rng`` (one draw for
    loss per packet, then a binomial count of flips and their positions).
    """

    def __init__(self, rng: np.random.Generator, *, uart_baud: int = 115200, buffer: int = 202,
                 packet_size: int = 100, packetization_timeout: int = 3, air_rate: int = 250_000,
                 air_overhead: int = 17, mac_time_ns: int = 0, air_latency_ns: int = 0,
                 p_loss: float = 0.0, ber: float = 0.0):
        super().__init__()
        if not 1 <= packet_size <= buffer:
            raise ValueError(f"packet_size {packet_size} must be in 1..buffer ({buffer})")
        if not (0.0 <= p_loss <= 1.0 and 0.0 <= ber <= 0.5):
            raise ValueError(f"p_loss {p_loss} must be in [0, 1] and ber {ber} in [0, 0.5]")
        if air_rate <= 0:
            raise ValueError(f"air_rate must be positive, got {air_rate}")
        self._rng = rng
        self._buffer_size, self._packet_size = int(buffer), int(packet_size)
        self._timeout_ns = -(-int(packetization_timeout) * _BYTE // int(uart_baud))
        self._air_rate, self._air_overhead = int(air_rate), int(air_overhead)
        self._mac_ns, self._air_latency_ns = int(mac_time_ns), int(air_latency_ns)
        self._p_loss, self._ber = float(p_loss), float(ber)
        self._uart_in = _UartLine(uart_baud)
        self._uart_out = _UartLine(uart_baud)
        self._waiting = bytearray()          # buffered bytes not yet in a packet
        self._waiting_sent: list[int] = []   # their sender times
        self._last_in = 0                    # ns: the last byte the radio's UART received
        self._now = 0                        # ns: the last event processed
        self._flight_n = 0                   # bytes of the packet holding the channel
        self._flight_end = 0                 # ns: when the channel is free again

    @classmethod
    def from_params(cls, p: Tree, rng: np.random.Generator) -> "XBeeRadio":
        """From the ``radio`` section of a links file."""
        return cls(rng, uart_baud=int(p.uart_baud), buffer=int(p.buffer), packet_size=int(p.packet_size),
                   packetization_timeout=int(p.packetization_timeout), air_rate=int(p.air_rate),
                   air_overhead=int(p.air_overhead), mac_time_ns=_ns(p.mac_time),
                   air_latency_ns=_ns(p.air_latency), p_loss=p.p_loss, ber=p.ber)

    @property
    def channel(self) -> tuple[float, float, int]:
        """(p_loss, ber, air_latency_ns) of the packets that leave from now on."""
        return self._p_loss, self._ber, self._air_latency_ns

    def set_channel(self, p_loss: float, ber: float, air_latency_ns: int | None = None) -> None:
        """Change the loss, bit-error rate and air latency of the packets that leave from now on (a
        fault's blackout, noise or latency burst, sitl/fault_injection.py); ValueError out of range as in
        the constructor.  A shorter latency never reorders bytes: the far UART serializes in order."""
        if not (0.0 <= p_loss <= 1.0 and 0.0 <= ber <= 0.5) or (air_latency_ns is not None and air_latency_ns < 0):
            raise ValueError(f"p_loss {p_loss} must be in [0, 1], ber {ber} in [0, 0.5], latency >= 0")
        self._p_loss, self._ber = float(p_loss), float(ber)
        if air_latency_ns is not None:
            self._air_latency_ns = int(air_latency_ns)

    def air_time_ns(self, n: int) -> int:
        """Air time of a packet of ``n`` payload bytes (ns, rounded up)."""
        return -(-(n + self._air_overhead) * 8 * _NS // self._air_rate)

    def _accept(self, t: int, data: bytes) -> None:
        self._uart_in.push(t, data, t)

    def _release(self, t: int) -> bytes:
        self._run(t)
        return self._uart_out.pop_due(t, self.stats)

    def _next_event_ns(self) -> int:
        """The earliest of the events :meth:`_run` and the far UART process."""
        times = (self._flight_end if self._flight_n else None, self._uart_in.peek_ns(),
                 self._next_start(), self._uart_out.peek_ns())
        return min((t for t in times if t is not None), default=NEVER)

    def _next_start(self) -> int | None:
        """When the next packet leaves, as far as is known now (None: not yet due)."""
        if self._flight_n or not self._waiting:
            return None
        if len(self._waiting) >= self._packet_size:
            return self._now
        return max(self._now, self._last_in + self._timeout_ns)

    def _run(self, t: int) -> None:
        """Process the radio's events up to and including ``t``.

        At one instant: the channel frees first, then a byte arrives (a byte at
        the timeout instant still counts as no silence), then a packet leaves.
        """
        while True:
            t_free = self._flight_end if self._flight_n else None
            t_in = self._uart_in.peek_ns()
            t_start = self._next_start()
            if t_free is not None and t_free <= t and (t_in is None or t_free <= t_in):
                self._now, self._flight_n = t_free, 0
            elif t_in is not None and t_in <= t and (t_start is None or t_in <= t_start):
                self._receive(t)
            elif t_start is not None and t_start <= t:
                self._now = t_start
                self._send_packet(t_start)
            else:
                return

    def _receive(self, t: int) -> None:
        """Take the run of arriving bytes in which no other event can fall, in one step.

        While a packet holds the channel, that is every byte before the channel frees;
        otherwise every byte up to the one that fills a packet.  Within one write the
        bytes are one character apart, so a timeout of at least one character cannot
        fire between them (with RO = 0 every byte is its own step)."""
        if self._flight_n:
            limit, max_n = min(t, self._flight_end - 1), sys.maxsize
        else:   # (a byte arriving as the channel frees on a full packet still goes first)
            limit, max_n = t, max(1, self._packet_size - len(self._waiting))
        if not self._timeout_ns:
            max_n = 1
        data, sent, last = self._uart_in.pop_run(limit, max_n)
        self._now = self._last_in = last
        fill = len(self._waiting) + self._flight_n
        keep = max(0, min(len(data), self._buffer_size - fill))
        self._waiting += data[:keep]
        self._waiting_sent += sent[:keep]
        self.stats.overflow_bytes += len(data) - keep
        self.stats.max_buffer_fill = max(self.stats.max_buffer_fill, fill + keep)

    def _send_packet(self, t_start: int) -> None:
        n = min(len(self._waiting), self._packet_size)
        payload = self._waiting[:n]
        sent = self._waiting_sent[:n]
        del self._waiting[:n], self._waiting_sent[:n]
        air = self.air_time_ns(n)
        self._flight_n, self._flight_end = n, t_start + air + self._mac_ns
        self.stats.packets += 1
        if self._rng.random() < self._p_loss:
            self.stats.packets_lost += 1
            return
        if self._ber > 0.0:
            self._flip_bits(payload)
        self._uart_out.push(t_start + air + self._air_latency_ns, payload, sent)

    def _flip_bits(self, payload: bytearray) -> None:
        nbits = 8 * len(payload)
        k = int(self._rng.binomial(nbits, self._ber))
        if k:
            for bit in self._rng.choice(nbits, size=k, replace=False):
                payload[bit >> 3] ^= 1 << (bit & 7)
            self.stats.bit_errors += k
