"""The ground's clock in real time: the bus clock, and the host's clock the vehicle link measures against.

The bus clock is the host's monotonic clock on hardware (ground/mocap_natnet.py maps Motive's
mid-exposure stamps onto it) and simulation time in SITL (docs/bus.md).  The ground runs its loop
on the bus clock (what it publishes is stamped on it, its guidance times itself by it), and it
stamps what it sends the vehicle with a sample's capture time on the vehicle's clock, through the
TIMESYNC offset its link measures (ground/vehicle_link.py).  That offset is measured on this host's
monotonic clock, the clock the firmware's is steady against; a stamp seconds off makes every sample
unbelievable to the firmware, which then loses its latency compensation (firmware/vt_predict.py) and
the H-quad its mocap-yaw relay (firmware/attitude_estimate.py).

In a real-time SITL run the world publishes the anchor of its pacing on ``sim/clock``
(params/clock_wire.py): simulation time t was reached at monotonic time mono + (t - t_anchor) / factor.
With it :meth:`BusClock.now` reads the bus clock off the monotonic clock and :meth:`BusClock.to_local`
takes a bus time (a capture) to the monotonic clock.  Without it (hardware) both are the monotonic
clock itself.  Which one is decided once, before the loop starts (:meth:`BusClock.start` waits
for an anchor up to 1 s: the world sends one at CLOCK_HZ).  ``now`` never runs backwards: when the world
re-anchors after a slip (it fell behind the wall clock), the reading holds until the new mapping
catches up.
"""
from __future__ import annotations

import logging
import sys
import threading
import time
from collections import deque

from params import bus
from params.clock_wire import ClockAnchor, ClockWireError, decode_clock

log = logging.getLogger("ground.clock")


class BusClock:
    """The bus clock and the local clock of one vehicle's bus (module docstring); ``monotonic_ns``:
    the host's clock (a test may give its own)."""

    def __init__(self, session, vehicle: str, monotonic_ns=time.monotonic_ns):
        self._monotonic_ns = monotonic_ns
        self._lock = threading.Lock()
        self._anchors: deque[ClockAnchor] = deque(maxlen=8)     # the latest last, for the captures in flight
        self._got = threading.Event()
        self.rejected = 0
        self.simulated = False
        self._last_ns = 0
        self._sub = session.declare_subscriber(bus.key_expr(vehicle, bus.SIM_CLOCK), self._on_sample)

    def start(self, wait_s: float = 1.0) -> bool:
        """Decide the clock: the world's if its anchor comes within ``wait_s`` (it sends one at
        CLOCK_HZ), else this host's for good (an anchor after that is refused: the clock may not jump).
        True for the world's."""
        self.simulated = self._got.wait(wait_s)
        if not self.simulated:
            self.close()
        print(f"ground: bus clock: " + ("the real-time world's (sim/clock)" if self.simulated
                                        else "this host's monotonic clock (no sim/clock)"), file=sys.stderr, flush=True)
        return self.simulated

    def _on_sample(self, sample) -> None:
        try:
            anchor = decode_clock(bytes(sample.payload))
        except ClockWireError as exc:
            with self._lock:
                self.rejected += 1
            log.warning("%s (refused: %d)", exc, self.rejected)
            return
        with self._lock:
            last = self._anchors[-1] if self._anchors else None
            if last is None or (anchor.t_ns, anchor.mono_ns, anchor.factor) != (last.t_ns, last.mono_ns, last.factor):
                self._anchors.append(anchor)               # a new anchor (the world re-anchored), not a repeat
        self._got.set()

    def now(self) -> float:
        """The bus clock now, s."""
        mono = self._monotonic_ns()
        with self._lock:
            ns = self._anchors[-1].bus_ns(mono) if self.simulated else mono
            self._last_ns = max(self._last_ns, ns)
            return self._last_ns * 1e-9

    def to_local(self, t_bus: float) -> float:
        """Bus time ``t_bus`` (s, a capture) on this host's monotonic clock (s), with the anchor in force
        when it was captured (one received after a slip does not move the captures before it)."""
        if not self.simulated:
            return t_bus
        t_ns = t_bus * 1e9
        with self._lock:
            a = next((a for a in reversed(self._anchors) if a.t_ns <= t_ns), self._anchors[0])
        return (a.mono_ns + (t_ns - a.t_ns) / a.factor) * 1e-9

    def local_now(self, now_bus: float) -> float:
        """This host's clock now (s): the clock the vehicle link measures TIMESYNC on."""
        return self._monotonic_ns() * 1e-9 if self.simulated else now_bus

    def close(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
