"""The participant's side of the SITL lockstep protocol (docs/lockstep.md): a socket client.

Any participant program (the firmware, the ground) uses :class:`LockstepClient` to
receive SITL's TICKs and answer DONE; it is the lockstep wire contract's client,
beside its codec (:mod:`params.lockstep_wire`), as ``params.bus`` is the ground bus's.
sitl speaks the server half with its own code and imports neither.
"""
from __future__ import annotations

import socket
import time
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence, Union

from params import lockstep_wire as wire
from params.lockstep_port import CarriedPort


@dataclass(frozen=True)
class Tick:
    """SITL's TICK: run cycle ``seq`` at sim time ``t_ns``; ``reads[dev]`` bytes were
    delivered into device ``dev`` since the previous tick."""
    seq: int
    t_ns: int
    reads: Mapping[str, int]

    @property
    def t(self) -> float:
        return self.t_ns * 1e-9


class LockstepError(RuntimeError):
    """The lockstep link to SITL failed (protocol violation, SITL gone, bad use)."""


class LockstepRefused(LockstepError):
    """SITL refused this participant's HELLO (version mismatch, unexpected name, ...)."""


class SimulationEnded(Exception):
    """SITL sent SHUTDOWN: the simulation is over and the participant should exit."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"SITL ended the simulation: {reason}")
        self.reason = reason


Address = Union[int, str, tuple]


def _connect(address: Address, deadline: float) -> socket.socket:
    """Connect to a TCP ``(host, port)``, a port on 127.0.0.1, ``"host:port"``, or a
    Unix socket path (``"/path"`` or ``"unix:/path"``), retrying until ``deadline``
    while SITL is not listening yet."""
    if isinstance(address, str) and (address.startswith("unix:") or "/" in address):
        family, target = socket.AF_UNIX, address.removeprefix("unix:")
    else:
        if isinstance(address, int):
            target = ("127.0.0.1", address)
        elif isinstance(address, str):
            host, _, port = address.rpartition(":")
            if not port.isdigit():
                raise ValueError(f"lockstep address {address!r} is neither 'host:port' nor a "
                                 f"Unix socket path ('/path' or 'unix:path')")
            target = (host or "127.0.0.1", int(port))
        else:
            target = tuple(address)
        family = socket.AF_INET
    while True:
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            sock.connect(target)
        except (ConnectionRefusedError, FileNotFoundError) as exc:
            sock.close()
            if time.monotonic() >= deadline:
                raise LockstepError(f"cannot connect to SITL lockstep at {address!r}: {exc}") from None
            time.sleep(0.05)
            continue
        if family == socket.AF_INET:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return sock


class LockstepClient:
    """Sim time from SITL over the lockstep protocol (docs/lockstep.md).

    Connects, sends HELLO(name, rate_hz, reads, writes) and waits for WELCOME; a
    REFUSE raises LockstepRefused.  Then per cycle: ``wait_tick()`` returns SITL's
    TICK, the program reads exactly ``tick.reads[dev]`` bytes from each device, works
    at time ``tick.t``, writes its outputs and calls ``done(written)``.  SHUTDOWN makes
    ``wait_tick`` raise SimulationEnded.

    timeout_s bounds each wait for SITL (None: wait forever); connect_timeout_s bounds
    the connection attempts made while SITL is not listening yet.  ``carried``: {device: port}
    of the devices whose bytes travel inside the frames (params/lockstep_port.py, protocol v2):
    each TICK's bytes are delivered into their ports before ``wait_tick`` returns, and what the
    program wrote into them goes out with ``done`` (whose counts for them must match).
    """

    def __init__(self, address: Address, name: str, rate_hz: int, reads: Sequence[str] = (),
                 writes: Sequence[str] = (), timeout_s: Optional[float] = 60.0,
                 connect_timeout_s: float = 10.0, carried: Mapping[str, CarriedPort] = {}) -> None:
        self.name, self.rate_hz = name, rate_hz
        self.reads, self.writes = tuple(reads), tuple(writes)
        # the devices whose bytes ride in the frames (params/lockstep_port.py), by their place in the lists
        self._carry_reads = [(i, carried[d]) for i, d in enumerate(self.reads) if d in carried]
        self._carry_writes = [(j, carried[d]) for j, d in enumerate(self.writes) if d in carried]
        try:
            hello = wire.encode_hello(name, rate_hz, self.reads, self.writes, tuple(carried))
        except wire.WireError as exc:
            raise ValueError(str(exc)) from None
        self._sock = _connect(address, time.monotonic() + connect_timeout_s)
        self._sock.settimeout(timeout_s)
        self._timeout_s = timeout_s
        self._buf = bytearray()
        self._tick: Optional[Tick] = None
        self._answered = True
        try:
            self._sock.sendall(hello)
            frame = self._receive()
            if isinstance(frame, wire.RefuseFrame):
                raise LockstepRefused(f"SITL (protocol v{frame.version}) refused participant "
                                      f"{name!r}: {frame.reason}")
            if isinstance(frame, wire.ShutdownFrame):
                raise SimulationEnded(frame.reason)
            if not isinstance(frame, wire.WelcomeFrame):
                raise LockstepError(f"expected WELCOME from SITL, got {type(frame).__name__}")
            if frame.version != wire.PROTOCOL_VERSION:
                raise LockstepRefused(f"SITL speaks lockstep protocol v{frame.version}, "
                                      f"{name!r} speaks v{wire.PROTOCOL_VERSION}")
        except BaseException:
            self._sock.close()
            raise

    def _receive(self) -> wire.Frame:
        while True:
            try:
                frame, end = wire.decode_frame(self._buf)
            except wire.WireError as exc:
                raise LockstepError(f"malformed frame from SITL: {exc}") from None
            if frame is not None:
                del self._buf[:end]
                return frame
            try:
                chunk = self._sock.recv(65536)
            except socket.timeout:
                raise LockstepError(f"no frame from SITL within {self._timeout_s} s") from None
            except OSError as exc:
                raise LockstepError(f"lockstep connection to SITL failed: {exc}") from None
            if not chunk:
                raise LockstepError("SITL closed the lockstep connection without SHUTDOWN")
            self._buf += chunk

    def now(self) -> float:
        return 0.0 if self._tick is None else self._tick.t

    def wait_tick(self) -> Tick:
        """Block until SITL's next TICK (raises SimulationEnded on SHUTDOWN)."""
        if not self._answered:
            raise LockstepError(f"done() was not called for tick seq {self._tick.seq}")
        frame = self._receive()
        if isinstance(frame, wire.ShutdownFrame):
            raise SimulationEnded(frame.reason)
        if not isinstance(frame, wire.TickFrame):
            raise LockstepError(f"expected TICK from SITL, got {type(frame).__name__}")
        if len(frame.counts) != len(self.reads):
            raise LockstepError(f"TICK carries {len(frame.counts)} read counts, "
                                f"{self.name!r} reads {len(self.reads)} devices")
        if len(frame.data) != sum(frame.counts[i] for i, _ in self._carry_reads):
            raise LockstepError(f"TICK seq {frame.seq} carries {len(frame.data)} device bytes, its counts say "
                                f"{sum(frame.counts[i] for i, _ in self._carry_reads)}")
        at = 0
        for i, port in self._carry_reads:
            port.deliver(frame.data[at:at + frame.counts[i]])
            at += frame.counts[i]
        self._tick = Tick(frame.seq, frame.t_ns, dict(zip(self.reads, frame.counts)))
        self._answered = False
        return self._tick

    def done(self, written: Mapping[str, int] = {}) -> None:
        """Answer the current TICK: ``written[dev]`` bytes went into each written
        device this cycle (a device left out wrote 0)."""
        if self._answered:
            raise LockstepError("done() called without a pending tick")
        unknown = set(written) - set(self.writes)
        if unknown:
            raise ValueError(f"{self.name!r} does not write {sorted(unknown)} (writes {list(self.writes)})")
        counts = [written.get(d, 0) for d in self.writes]
        data = []
        for j, port in self._carry_writes:
            data.append(port.take())
            if counts[j] != len(data[-1]):
                raise LockstepError(f"{self.name!r} reports {counts[j]} bytes written into {port.device!r}, "
                                    f"which carries {len(data[-1])}")
        try:
            frame = wire.encode_done(self._tick.seq, self._tick.t_ns, counts, b"".join(data))
        except wire.WireError as exc:
            raise LockstepError(f"DONE for seq {self._tick.seq}: {exc}") from None
        try:
            self._sock.sendall(frame)
        except OSError as exc:
            raise LockstepError(f"lockstep connection to SITL failed: {exc}") from None
        self._answered = True

    def close(self) -> None:
        self._sock.close()
