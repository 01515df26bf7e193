"""The firmware's clock offset from TIMESYNC exchanges over the radio, its asymmetry modelled.

The ground sends TIMESYNC(tc1 = 0, ts1 = its clock); the firmware answers tc1 = its clock when it
read the request.  Cristian's estimate ``tc1 - (ts1 + rtt / 2)`` assumes the two one-way delays
equal.  Over the XBee they are not, and in a way no choice of exchange removes: the request leaves
at the end of the ground's cycle, behind that cycle's setpoint in the same radio packet, so its
uplink is the whole burst's transit (setpoint and request through both UARTs and the air) plus the
wait for the firmware's next 300 Hz cycle, while the answer comes back alone.  In lockstep SITL
(both clocks the sim's, the true offset 0) Cristian's estimate read +6.67 ms in every exchange:
uplink 23.33 ms, downlink 10.0 ms; every stamp the ground sent was that late on the firmware's clock.

So the uplink is modelled: ``uplink = transit(burst) + firmware_period / 2`` from the radio's
configuration (params/radio_timing.py), and ``offset = tc1 - ts1 - uplink``.  The burst is the
bytes the ground wrote in the request's cycle plus those of earlier cycles still in its UART (the
ground knows what it wrote, when, and the UART's rate: a cycle's state and reference can take
longer than the 120 Hz period on the UART, and vt6's requests then queued 3.3 ms behind them in
every exchange, which put the offset 2.8 ms off before the backlog was counted).  The model is held to the physical bounds of the exchange (each
one-way delay in [0, rtt]), so a radio faster or slower than its file cannot put the offset
outside what the exchange proves.  Queueing beyond the model (a busy uplink, a downlink burst) is
what the least round trip among the last ``window`` answers filters, as before.  With no radio
model (``uplink=None``) the estimate is Cristian's.
"""
from __future__ import annotations

from collections import deque

from params.radio_timing import RadioTiming

TIMESYNC_WINDOW = 8          # TIMESYNC answers (1 Hz) whose least round trip gives the clock offset
FIRMWARE_LOOP_HZ = 300.0     # DESIGN.md: the onboard loop; the firmware reads its radio once a cycle
RESTART_JUMP_S = 0.5         # an offset this far from the last: either program restarted


class ClockSync:
    """The offset (s) of the firmware's clock from this host's, from TIMESYNC answers."""

    def __init__(self, uplink: RadioTiming | None = None, firmware_hz: float = FIRMWARE_LOOP_HZ,
                 window: int = TIMESYNC_WINDOW):
        self.uplink = uplink
        self.read_phase_s = 0.5 / firmware_hz    # the mean wait for the firmware's next cycle
        self._answers: deque[tuple[float, float]] = deque(maxlen=window)   # (rtt, offset)
        self._pending: tuple[int, int] | None = None   # (ts1 ns, burst bytes) of the request in flight
        self._uart_free = 0.0                    # s: when the bytes written so far have crossed the UART
        self.offset_s: float | None = None

    @property
    def answers(self) -> int:
        return len(self._answers)

    def sent(self, ts1_ns: int, t: float, burst_bytes: int) -> None:
        """A request stamped ``ts1_ns`` went out at ``t`` (s, this host's clock) last of the ``burst_bytes``
        bytes (itself included) written so far in its cycle, behind what earlier cycles left in the UART."""
        backlog = 0 if self.uplink is None else round(max(0.0, self._uart_free - t) / self.uplink.char_s)
        self._pending = (ts1_ns, backlog + burst_bytes)

    def wrote(self, t: float, n_bytes: int) -> None:
        """A cycle at ``t`` (s, this host's clock) wrote ``n_bytes`` to the radio in all (requests included)."""
        if self.uplink is not None and n_bytes:
            self._uart_free = max(t, self._uart_free) + n_bytes * self.uplink.char_s

    def answer(self, ts1_ns: int, tc1_ns: int, t_local: float) -> bool:
        """The firmware's answer, received at ``t_local`` (s, this host's clock); False if it answers no
        request in flight (a stale or foreign one)."""
        if self._pending is None or tc1_ns == 0 or ts1_ns != self._pending[0]:
            return False
        burst = self._pending[1]
        self._pending = None
        ts1, tc1 = ts1_ns * 1e-9, tc1_ns * 1e-9
        rtt = t_local - ts1
        if self.uplink is None or burst <= 0:
            up = 0.5 * rtt
        else:
            up = min(max(self.uplink.transit_s(burst) + self.read_phase_s, 0.0), max(rtt, 0.0))
        offset = tc1 - ts1 - up
        if self.offset_s is not None and abs(offset - self.offset_s) > RESTART_JUMP_S:
            self._answers.clear()
        self._answers.append((rtt, offset))
        self.offset_s = min(self._answers)[1]
        return True
