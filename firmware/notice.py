"""A rate-limited notice on the radio: how many times something happened since it was last said.

A loop at 120-300 Hz must not flood the radio with one STATUSTEXT per event: :meth:`Tally.count`
counts each event and returns the count to say once at least ``after`` events are unsaid and
``every`` s have passed since the last one (else None); the caller words and sends it.
"""
from __future__ import annotations

import math

# a run of sample stamps the firmware does not believe: said after 2 s of 120 Hz samples (not the backlog
# of a ground that started before the firmware, 87 samples in the real-time stack), at most every 10 s
STAMPS_AFTER = 240
STAMPS_EVERY_S = 10.0


class Tally:
    def __init__(self, every: float = 1.0, after: int = 1):
        self.every, self.after = float(every), int(after)
        self.total = 0
        self._unsaid = 0
        self._t_said = -math.inf

    def count(self, now: float) -> int | None:
        """One more event at ``now``; the number to say now, or None."""
        self.total += 1
        self._unsaid += 1
        if self._unsaid < self.after or now - self._t_said < self.every:
            return None
        n, self._unsaid, self._t_said = self._unsaid, 0, now
        return n
