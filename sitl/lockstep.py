"""SITL lockstep: SITL owns time and hands it to the participant programs (docs/lockstep.md).

SITL keeps an integer nanosecond clock.  A participant at rate R (firmware 300 Hz,
ground 120 Hz, ...) has its n-th tick at ``tick_time_ns(n, R) = round(n*1e9/R)``;
rates need not divide each other, ticks are scheduled by time.  For each tick SITL
sends TICK(seq, t_ns, bytes delivered into each device the participant reads) and
waits for DONE(seq, t_ns, bytes written into each device it writes); sim time moves
on only when every participant due at the current time has answered.  A participant
that stops answering or disconnects raises ParticipantLost naming it.  Devices SITL
:meth:`~LockstepServer.carry` s ride inside the frames themselves (sitl/carrier.py).

``tick_all`` does both halves at once; a caller that knows when a participant's output
is first needed splits them (``begin_ticks``, later ``collect``) and works on meanwhile,
changing nothing the participant reads before collecting it (sitl/handoff.py).  The
frames are sitl/lockstep_codec.py's (SITL's own codec); real time paces with sitl/pacer.py.
"""
from __future__ import annotations

import errno
import logging
import os
import select
import socket
import struct
import time
from dataclasses import dataclass, field
from typing import Iterable, Mapping, Optional, Sequence, Union

from . import lockstep_codec as codec
from .carrier import Carriage

DEFAULT_PORT = 4560

log = logging.getLogger(__name__)

Bind = Union[int, str, Sequence]


def tick_time_ns(n: int, rate_hz: int) -> int:
    """Sim time of tick ``n`` at ``rate_hz``: round(n*1e9/rate_hz) in exact integer
    arithmetic (halves round up), so equal instants of different rates compare equal."""
    return (2 * n * 1_000_000_000 + rate_hz) // (2 * rate_hz)


def _seconds(t_ns: int) -> str:
    return f"{t_ns * 1e-9:.4f} s"


class LockstepError(RuntimeError):
    """Lockstep failure: protocol violation, bad use of the server, setup timeout."""


class ParticipantLost(LockstepError):
    """A participant stopped answering or disconnected; ``name``, ``seq`` and ``t_ns``
    say who and at which tick."""

    def __init__(self, name: str, seq: int, t_ns: int, what: str, detail: str) -> None:
        super().__init__(f"participant {name!r} {what} at sim t={_seconds(t_ns)} ({detail})")
        self.name, self.seq, self.t_ns = name, seq, t_ns


class ParticipantRefused(LockstepError):
    """A participant's HELLO was refused (version mismatch, unexpected name, ...)."""


# --- server ------------------------------------------------------------------------

@dataclass
class Participant:
    """A registered participant and its schedule: its next tick is ``next_seq`` at
    ``next_t_ns = tick_time_ns(next_seq, rate_hz)``."""
    name: str
    rate_hz: int
    reads: tuple[str, ...]
    writes: tuple[str, ...]
    next_seq: int = 0
    next_t_ns: int = 0


@dataclass(eq=False)
class _Link:
    participant: Participant
    sock: socket.socket
    tick: struct.Struct
    carriage: Carriage                           # its devices carried in the frames (sitl/carrier.py)
    buf: bytearray = field(default_factory=bytearray)
    deadline: float = 0.0
    lost: bool = False
    awaiting: Optional[tuple[int, int]] = None   # (seq, t_ns) of the TICK whose DONE is not in yet


class LockstepServer:
    """SITL's end of the lockstep protocol.

    bind: a TCP port on 127.0.0.1 (int, or ``("127.0.0.1", port)``; 0 picks a free
    one) or a Unix socket path (str).  timeout_s: wall-clock limit on each DONE.
    Participants register once, in ``wait_for_participants``; tick times start at 0.
    A participant named in :attr:`expendable` (one a fault injection kills or hangs) is dropped
    when lost -- recorded in :attr:`dropped` -- and time goes on with the others.
    """

    def __init__(self, bind: Bind = DEFAULT_PORT, timeout_s: float = 5.0) -> None:
        if isinstance(bind, str):
            self._family, self._target = socket.AF_UNIX, bind
        else:
            host, port = ("127.0.0.1", bind) if isinstance(bind, int) else tuple(bind)
            if host != "127.0.0.1":
                raise ValueError(f"the lockstep server binds 127.0.0.1 only, not {host!r}")
            self._family, self._target = socket.AF_INET, (host, port)
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        self.timeout_s = timeout_s
        self._listener: Optional[socket.socket] = None
        self._links: dict[str, _Link] = {}
        self._shutdown_sent = False
        self.expendable: set[str] = set()
        self.dropped: dict[str, str] = {}   # name -> why, of the expendable participants lost
        self._carries: dict[str, Mapping] = {}

    def carry(self, name: str, endpoints: Mapping) -> None:
        """Carry ``name``'s {device: sitl.carrier.CarriedEndpoint} in its frames (its HELLO must agree)."""
        self._carries[name] = dict(endpoints)

    # setup
    def start(self) -> None:
        """Bind and listen."""
        sock = socket.socket(self._family, socket.SOCK_STREAM)
        try:
            if self._family == socket.AF_INET:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            else:
                self._remove_stale_unix_socket()
            sock.bind(self._target)
            sock.listen(16)
        except OSError as exc:
            sock.close()
            raise LockstepError(f"cannot listen for lockstep participants on {self._target!r}: {exc}") from None
        self._listener = sock

    def _remove_stale_unix_socket(self) -> None:
        if not os.path.exists(self._target):
            return
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(self._target)
        except ConnectionRefusedError:
            os.unlink(self._target)  # left behind by a dead server
        except OSError:
            pass  # not a socket: bind reports it
        else:
            raise LockstepError(f"another lockstep server is listening on {self._target!r}")
        finally:
            probe.close()

    @property
    def address(self) -> Union[tuple, str]:
        """Where participants connect: ``("127.0.0.1", port)`` or the socket path."""
        if self._listener is None:
            raise LockstepError("server not started")
        return self._listener.getsockname()

    @property
    def participants(self) -> Mapping[str, Participant]:
        return {name: link.participant for name, link in self._links.items()}

    def wait_for_participants(self, names: Iterable[str], timeout_s: float = 10.0) -> None:
        """Accept connections until each of ``names`` has registered with a valid
        HELLO.  A refused HELLO (unknown name, duplicate, protocol version mismatch,
        malformed) is answered with REFUSE and raises ParticipantRefused; a connection
        that is not a lockstep participant at all (bad magic) is dropped."""
        if self._listener is None:
            raise LockstepError("call start() before wait_for_participants()")
        expected = set(names)
        deadline = time.monotonic() + timeout_s
        pending: dict[socket.socket, bytearray] = {}
        try:
            while not expected <= self._links.keys():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    missing = sorted(expected - self._links.keys())
                    raise LockstepError(f"timed out after {timeout_s} s waiting for lockstep participants "
                                        f"{missing} (registered: {sorted(self._links)})")
                readable, _, _ = select.select([self._listener, *pending], [], [], remaining)
                for sock in readable:
                    if sock is self._listener:
                        conn, _ = self._listener.accept()
                        if self._family == socket.AF_INET:
                            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                        pending[conn] = bytearray()
                    elif self._handshake(sock, pending[sock], expected):
                        del pending[sock]
        finally:
            for sock in pending:
                sock.close()

    def _handshake(self, sock: socket.socket, buf: bytearray, expected: set[str]) -> bool:
        """Read from a connection that has not said HELLO yet; True once it is settled."""
        try:
            chunk = sock.recv(65536)
        except OSError:
            chunk = b""
        if not chunk:
            sock.close()
            return True
        buf += chunk
        try:
            kind, body, end = codec.split_frame(buf)
            if kind is None:
                return False
            if kind != codec.HELLO:
                raise codec.Malformed(f"first frame has type 0x{kind:02x}, not HELLO")
            hello = codec.decode_hello(body)
        except codec.Malformed as exc:
            log.warning("dropped a lockstep connection that is not a participant: %s", exc)
            sock.close()
            return True
        carries = self._carries.get(hello.name, {})
        reason = (codec.refusal(hello, expected, self._links.keys(), carries.keys())
                  or ("sent data after HELLO" if end != len(buf) else None))
        if reason:
            try:
                sock.sendall(codec.encode_refuse(reason))
            except OSError:
                pass
            sock.close()
            raise ParticipantRefused(f"refused lockstep participant {hello.name!r}: {reason}")
        participant = Participant(hello.name, hello.rate_hz, hello.reads, hello.writes)
        sock.sendall(codec.encode_welcome())
        self._links[hello.name] = _Link(participant, sock, codec.tick_struct(len(hello.reads)),
                                        Carriage(carries, hello.reads, hello.writes))
        log.info("lockstep participant %r registered at %d Hz (reads %s, writes %s)",
                 hello.name, hello.rate_hz, list(hello.reads), list(hello.writes))
        return True

    # scheduling
    def next_due_ns(self) -> int:
        """Earliest next tick time over all participants."""
        if not self._links:
            raise LockstepError("no participants registered")
        return min(link.participant.next_t_ns for link in self._links.values())

    def due(self, t_ns: int) -> list[str]:
        """Names of the participants with a tick at exactly ``t_ns``, sorted."""
        return sorted(n for n, link in self._links.items() if link.participant.next_t_ns == t_ns)

    def tick(self, name: str, t_ns: int, in_counts: Mapping[str, int] = {}) -> dict[str, int]:
        """Tick one participant due at ``t_ns``; return the bytes it wrote per device."""
        if name not in self.due(t_ns):
            raise LockstepError(f"participant {name!r} is not due at sim t={_seconds(t_ns)}")
        self._send_tick(self._links[name], t_ns, in_counts)
        return self.collect([name])[name]

    def tick_all(self, t_ns: int, in_counts: Mapping[str, Mapping[str, int]] = {}) -> dict[str, dict[str, int]]:
        """Tick every participant due at ``t_ns`` (TICKs go out first, so they work in
        parallel), wait for all their DONEs, and return {name: {device: bytes written}}.

        ``in_counts[name][device]`` is the number of bytes delivered into that device
        since the participant's previous tick (absent: 0).  Raises LockstepError if a
        participant's tick lies before ``t_ns`` (the caller stepped past it) or counts
        are given for a participant not due now; ParticipantLost if one stops answering.
        """
        return self.collect(self.begin_ticks(t_ns, in_counts))

    def begin_ticks(self, t_ns: int, in_counts: Mapping[str, Mapping[str, int]] = {}) -> list[str]:
        """The first half of :meth:`tick_all`: send the TICKs of every participant due at
        ``t_ns`` and return their names (sorted); their schedules move on to their next
        ticks at once, their DONEs are :meth:`collect`'s.  A participant whose previous
        DONE has not been collected is an error of the caller's."""
        for link in self._links.values():
            if link.participant.next_t_ns < t_ns:
                p = link.participant
                raise LockstepError(f"sim stepped to t={_seconds(t_ns)} past participant {p.name!r}'s "
                                    f"tick seq {p.next_seq} at t={_seconds(p.next_t_ns)}; "
                                    f"step to next_due_ns()")
        names = self.due(t_ns)
        stray = set(in_counts) - set(names)
        if stray:
            raise LockstepError(f"byte counts given for {sorted(stray)}, not due at sim t={_seconds(t_ns)}")
        for name in names:
            link = self._links[name]
            try:
                self._send_tick(link, t_ns, in_counts.get(name, {}))
            except ParticipantLost as exc:
                self._drop(link, exc)
        return [n for n in names if n in self._links]

    def awaiting(self) -> list[str]:
        """Names of the participants ticked whose DONE has not been collected, sorted."""
        return sorted(n for n, link in self._links.items() if link.awaiting is not None)

    def collect(self, names: Optional[Iterable[str]] = None) -> dict[str, dict[str, int]]:
        """Wait for the DONEs of ``names`` (default: every participant ticked and not yet
        collected) and return {name: {device: bytes written}}; ParticipantLost if one
        stops answering within the timeout, counted from its TICK (an expendable one is
        dropped instead: absent from the result, as one dropped earlier)."""
        names = self.awaiting() if names is None else sorted(names)
        links = [self._links[n] for n in names if n in self._links]
        for link in links:
            if link.awaiting is None:
                raise LockstepError(f"participant {link.participant.name!r} has no TICK to answer")
        waiting = {link.sock: link for link in links}
        written: dict[str, dict[str, int]] = {}
        while waiting:
            timeout = min(link.deadline for link in waiting.values()) - time.monotonic()
            readable = select.select(list(waiting), [], [], max(timeout, 0.0))[0] if timeout > 0 else []
            if not readable:
                for sock, link in list(waiting.items()):
                    if time.monotonic() >= link.deadline:
                        del waiting[sock]
                        try:
                            self._lose(link, "stopped answering",
                                       f"no DONE for seq {link.awaiting[0]} within {self.timeout_s} s")
                        except ParticipantLost as exc:
                            self._drop(link, exc)
                continue
            for sock in readable:
                link = waiting[sock]
                try:
                    counts = self._receive_done(link)
                except ParticipantLost as exc:
                    del waiting[sock]
                    self._drop(link, exc)
                    continue
                if counts is not None:
                    written[link.participant.name] = counts
                    del waiting[sock]
        return {name: written[name] for name in sorted(written)}

    def _drop(self, link: _Link, exc: ParticipantLost) -> None:
        """An expendable participant lost: forget it (time goes on without it); else re-raise."""
        name = link.participant.name
        if name not in self.expendable:
            raise exc
        self._links.pop(name, None)
        self.dropped[name] = str(exc)
        log.warning("%s (expected by a fault: time goes on without it)", exc)

    def _send_tick(self, link: _Link, t_ns: int, counts: Mapping[str, int]) -> None:
        p = link.participant
        if link.lost:
            raise LockstepError(f"participant {p.name!r} was lost earlier")
        if link.awaiting is not None:
            raise LockstepError(f"participant {p.name!r}'s DONE for seq {link.awaiting[0]} was not collected "
                                f"before its TICK seq {p.next_seq}")
        unknown = set(counts) - set(p.reads)
        if unknown:
            raise LockstepError(f"participant {p.name!r} does not read {sorted(unknown)} (reads {list(p.reads)})")
        data = link.carriage.tick_data(counts)   # ValueError: the caller's counts are not the bytes carried
        link.awaiting = (p.next_seq, t_ns)
        if link.buf:
            self._lose(link, "broke the protocol", f"sent {len(link.buf)} bytes before TICK seq {p.next_seq}")
        frame = link.tick.pack(link.tick.size - 2 + len(data), codec.TICK, p.next_seq, t_ns, len(p.reads),
                               *(counts.get(dev, 0) for dev in p.reads)) + data
        try:
            link.sock.sendall(frame)
        except OSError as exc:
            self._lose(link, "disconnected", f"TICK seq {p.next_seq} not delivered: {exc.strerror or exc}")
        link.deadline = time.monotonic() + self.timeout_s
        p.next_seq += 1
        p.next_t_ns = tick_time_ns(p.next_seq, p.rate_hz)

    def _receive_done(self, link: _Link) -> Optional[dict[str, int]]:
        p = link.participant
        seq, t_ns = link.awaiting
        try:
            chunk = link.sock.recv(65536)
        except OSError:
            chunk = b""
        if not chunk:
            self._lose(link, "disconnected", f"while SITL waited for DONE for seq {seq}")
        link.buf += chunk
        try:
            kind, body, end = codec.split_frame(link.buf)
            if kind is None:
                return None
            if kind != codec.DONE:
                raise codec.Malformed(f"frame type 0x{kind:02x} instead of DONE")
            done_seq, done_t, counts, data = codec.decode_done(body)
        except codec.Malformed as exc:
            self._lose(link, "broke the protocol", str(exc))
        del link.buf[:end]
        if (done_seq, done_t) != (seq, t_ns):
            self._lose(link, "broke the protocol",
                       f"DONE(seq {done_seq}, t_ns {done_t}) answers TICK(seq {seq}, t_ns {t_ns})")
        if len(counts) != len(p.writes):
            self._lose(link, "broke the protocol",
                       f"{len(counts)} write counts for {len(p.writes)} written devices")
        try:
            link.carriage.done_data(counts, data)
        except ValueError as exc:
            self._lose(link, "broke the protocol", str(exc))
        link.awaiting = None
        return dict(zip(p.writes, counts))

    def _lose(self, link: _Link, what: str, detail: str) -> None:
        """Close ``link`` and raise ParticipantLost at the tick it was given (or is due next)."""
        link.lost = True
        link.sock.close()
        p = link.participant
        seq, t_ns = link.awaiting or (p.next_seq, p.next_t_ns)
        raise ParticipantLost(p.name, seq, t_ns, what, detail)

    # teardown
    def shutdown(self, reason: str = "simulation ended") -> None:
        """Send SHUTDOWN to every live participant (once)."""
        if self._shutdown_sent:
            return
        self._shutdown_sent = True
        frame = codec.encode_shutdown(reason)
        for link in self._links.values():
            if not link.lost:
                try:
                    link.sock.sendall(frame)
                    link.sock.shutdown(socket.SHUT_WR)
                except OSError:
                    pass

    def close(self, reason: str = "simulation ended") -> None:
        """SHUTDOWN the participants, close every socket, remove a Unix socket path."""
        self.shutdown(reason)
        for link in self._links.values():
            if not link.lost:
                _drain(link.sock)  # unread bytes would turn close() into a reset
                link.sock.close()
                link.lost = True
        if self._listener is not None:
            self._listener.close()
            self._listener = None
            if self._family == socket.AF_UNIX:
                try:
                    os.unlink(self._target)
                except FileNotFoundError:
                    pass

    def __enter__(self) -> "LockstepServer":
        self.start()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close("simulation ended" if exc is None else f"SITL stopped: {exc}")


def _drain(sock: socket.socket) -> None:
    sock.setblocking(False)
    try:
        while sock.recv(65536):
            pass
    except OSError as exc:
        if exc.errno not in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNRESET):
            raise
