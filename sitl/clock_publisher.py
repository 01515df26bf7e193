"""The real-time world's bus clock on the bus: the pacer's anchor as ``sim/clock`` v1 (params/clock_wire.py).

In real-time mode simulation time is the bus clock, paced to the host's monotonic clock by
:class:`sitl.pacer.RealTimePacer`; a program on the host reads the bus clock off its own monotonic
clock with the anchor (ground/bus_clock.py).  The anchor is sent when it moves (the pacer re-anchors
after a slip) and at ``CLOCK_HZ`` of simulation time, so a program that starts later has it within
1 / CLOCK_HZ.  At factor 0 (as fast as possible) simulation time has no mapping to the wall clock
and nothing is sent.
"""
from __future__ import annotations

from params.clock_wire import CLOCK_HZ, encode_clock

from .pacer import RealTimePacer


class ClockPublisher:
    """:meth:`pace` paces like the pacer, then publishes its anchor when due (module docstring)."""

    def __init__(self, pacer: RealTimePacer, publisher):
        self.pacer, self._pub = pacer, publisher
        self._period_ns = round(1e9 / CLOCK_HZ)
        self._sent: tuple[int, int] | None = None
        self._sent_at_ns: int | None = None
        self.seq = 0

    def pace(self, t_ns: int) -> None:
        self.pacer.pace(t_ns)
        anchor = self.pacer.anchor
        if self.pacer.factor <= 0.0 or anchor is None:
            return
        if anchor != self._sent or t_ns - self._sent_at_ns >= self._period_ns:
            wall_ns, anchor_t_ns = anchor
            self._pub.put(encode_clock(self.seq, anchor_t_ns, wall_ns, self.pacer.factor))
            self.seq += 1
            self._sent, self._sent_at_ns = anchor, t_ns
