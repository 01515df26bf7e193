"""Real-time pacing of a simulation: sim time held to wall time at a target factor, and the factor achieved.

The world in real-time mode (sitl/world.py) calls :meth:`RealTimePacer.pace` before each
physics step; in lockstep there is no pacer (the participants' answers are the clock).
"""
from __future__ import annotations

import time
from collections import deque
from typing import Optional


class RealTimePacer:
    """Paces sim time to wall time at ``factor`` x real time (0: as fast as possible)
    and measures the achieved real-time factor over the last ``window_s`` of wall time.

    ``pace(t_ns)`` before running the step that ends at sim time ``t_ns`` sleeps until
    wall time has caught up with it.  A sim that falls more than ``max_lag_s`` of wall
    time behind is re-anchored (counted in ``slips``) instead of sprinting to catch up.
    The wall clock is ``monotonic_ns`` and ``sleep`` (the monotonic clock; a test may give its own).
    """

    def __init__(self, factor: float = 1.0, window_s: float = 1.0, max_lag_s: float = 0.1, *,
                 monotonic_ns=time.monotonic_ns, sleep=time.sleep) -> None:
        if factor < 0:
            raise ValueError(f"real-time factor must be >= 0, got {factor}")
        self.factor, self.window_ns, self.max_lag_ns = factor, int(window_s * 1e9), int(max_lag_s * 1e9)
        self._monotonic_ns, self._sleep = monotonic_ns, sleep
        self.slips = 0
        self._anchor: Optional[tuple[int, int]] = None  # (wall_ns, sim t_ns)
        self._samples: deque[tuple[int, int]] = deque()
        self._first: Optional[tuple[int, int]] = None

    def pace(self, t_ns: int) -> None:
        wall = self._monotonic_ns()
        if self._anchor is None:
            self._anchor = (wall, t_ns)
        elif self.factor > 0:
            target = self._anchor[0] + int((t_ns - self._anchor[1]) / self.factor)
            if wall < target:
                self._sleep((target - wall) * 1e-9)
                wall = self._monotonic_ns()
            elif wall - target > self.max_lag_ns:
                self._anchor = (wall, t_ns)
                self.slips += 1
        self._record(wall, t_ns)

    def _record(self, wall: int, t_ns: int) -> None:
        if self._first is None:
            self._first = (wall, t_ns)
        self._samples.append((wall, t_ns))
        while len(self._samples) > 2 and wall - self._samples[1][0] >= self.window_ns:
            self._samples.popleft()

    @property
    def anchor(self) -> Optional[tuple[int, int]]:
        """(wall ns, sim t_ns) of the current pacing anchor: sim time t maps to wall
        wall + (t - t_ns) / factor until the next slip (None before the first ``pace``)."""
        return self._anchor

    @staticmethod
    def _ratio(a: Optional[tuple[int, int]], b: tuple[int, int]) -> Optional[float]:
        if a is None or b[0] <= a[0]:
            return None
        return (b[1] - a[1]) / (b[0] - a[0])

    @property
    def achieved(self) -> Optional[float]:
        """Sim seconds per wall second over the last window (None before two samples)."""
        return self._ratio(self._samples[0], self._samples[-1]) if len(self._samples) > 1 else None

    @property
    def overall(self) -> Optional[float]:
        """Sim seconds per wall second since the first ``pace`` call."""
        return self._ratio(self._first, self._samples[-1]) if self._samples else None
