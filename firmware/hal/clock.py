"""The clock a participant program reads time from: real time or SITL lockstep.

No control code reads the wall clock (docs/lockstep.md, DESIGN "Frames, units, time").
A fixed-rate loop is written once against ``Clock``::

    while True:
        cycle = clock.next_cycle(1 / 300)     # waits for the cycle to start
        ...read cycle.reads[dev] bytes from each device (or what is there if None)...
        ...compute at time cycle.t, write outputs...
        clock.end_cycle({"esc": n_written})   # lockstep: DONE; real time: no-op

``MonotonicClock`` sleeps to absolute deadlines on the monotonic clock; ``LockstepClock``
waits for SITL's TICK and answers DONE, so the same loop runs on hardware and in SITL.
"""
from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

from params.lockstep_client import (Address, LockstepClient, LockstepError, LockstepRefused,  # noqa: F401
                                     SimulationEnded, Tick)


@dataclass(frozen=True)
class Cycle:
    """One cycle of a fixed-rate loop.

    index: cycle number since the loop started (lockstep: the TICK's seq).
    t: nominal start time of the cycle, s (lockstep: sim time; real time: the deadline).
    late: how far past ``t`` the cycle actually started, s (0.0 in lockstep).
    skipped: deadlines dropped because the loop overran by more than a period.
    reads: bytes to read from each device this cycle (lockstep), or None in real time
        (read whatever has arrived).
    """
    index: int
    t: float
    late: float
    skipped: int
    reads: Optional[Mapping[str, int]]


class Clock(ABC):
    """Time source of a participant program."""

    @abstractmethod
    def now(self) -> float:
        """Current time in seconds (lockstep: sim time of the current tick)."""

    @abstractmethod
    def next_cycle(self, period: float) -> Cycle:
        """Block until the next cycle of a loop with ``period`` seconds starts."""

    def end_cycle(self, written: Mapping[str, int] = {}) -> None:
        """The cycle's outputs are written (``written[dev]`` bytes into each device)."""

    def close(self) -> None:
        """Release the clock's resources."""

    def __enter__(self) -> "Clock":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class MonotonicClock(Clock):
    """Real time: seconds on the monotonic clock since this object was made.

    ``next_cycle(period)`` sleeps to absolute deadlines ``t0 + k*period`` so the loop
    does not drift; a loop that falls more than one period behind skips the missed
    deadlines (counted in ``Cycle.skipped``) instead of running them back to back.
    """

    def __init__(self) -> None:
        self._epoch_ns = time.monotonic_ns()
        self._period: Optional[float] = None
        self._anchor = 0.0
        self._index = 0

    def now(self) -> float:
        return (time.monotonic_ns() - self._epoch_ns) * 1e-9

    def sleep_until(self, deadline: float) -> None:
        """Sleep until ``now() >= deadline`` (an absolute time on this clock)."""
        while True:
            remaining = deadline - self.now()
            if remaining <= 0.0:
                return
            time.sleep(remaining)

    def next_cycle(self, period: float) -> Cycle:
        if not period > 0.0:
            raise ValueError(f"cycle period must be > 0 s, got {period}")
        if period != self._period:  # first cycle (or a new rate) starts now
            self._period, self._anchor, self._index = period, self.now(), 0
            return Cycle(0, self._anchor, 0.0, 0, None)
        index = self._index + 1
        behind = math.floor((self.now() - self._anchor) / period)
        skipped = max(0, behind - index)
        index += skipped
        deadline = self._anchor + index * period
        self.sleep_until(deadline)
        self._index = index
        return Cycle(index, deadline, self.now() - deadline, skipped, None)


class LockstepClock(Clock):
    """Sim time from SITL: each cycle is one TICK of a :class:`params.lockstep_client.LockstepClient`.

    Same arguments as the client (``carried``: the ports of params/lockstep_port.py whose bytes
    ride in the frames); ``next_cycle`` waits for the TICK (its ``reads`` say how many bytes to
    read from each device) and ``end_cycle`` answers DONE.
    """

    def __init__(self, address: Address, name: str, rate_hz: int, reads: Sequence[str] = (),
                 writes: Sequence[str] = (), timeout_s: Optional[float] = 60.0,
                 connect_timeout_s: float = 10.0, carried: Mapping = {}) -> None:
        self.client = LockstepClient(address, name, rate_hz, reads, writes, timeout_s, connect_timeout_s,
                                     carried)
        self.name, self.rate_hz = name, rate_hz

    def now(self) -> float:
        return self.client.now()

    def wait_tick(self) -> Tick:
        return self.client.wait_tick()

    def done(self, written: Mapping[str, int] = {}) -> None:
        self.client.done(written)

    def next_cycle(self, period: float) -> Cycle:
        if abs(period * self.rate_hz - 1.0) > 1e-9:
            raise ValueError(f"lockstep participant {self.name!r} ticks at {self.rate_hz} Hz, "
                             f"not with a {period} s period")
        tick = self.client.wait_tick()
        return Cycle(tick.seq, tick.t, 0.0, 0, tick.reads)

    def end_cycle(self, written: Mapping[str, int] = {}) -> None:
        self.client.done(written)

    def close(self) -> None:
        self.client.close()
