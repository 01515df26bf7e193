"""The failsafe descent's touch-down: the ground contact of PX4's land detector, as the wrench's scale.

Without a position, the vector-thrust failsafe descends on the flight controller's climb rate at
FS_DESC_RATE (firmware/vt_firmware.py).  On the ground it went on asking for that descent, at about
40 % of hover thrust, with full attitude authority.  In real time the yaw and the ground fought: the
vehicle hopped 1-4.5 cm, its yaw swung +-50 deg, and the landed check (|climb| < 0.15 m/s for 1 s)
was not met for 5.5 s.  PX4 meets the same thing with its land detector: ground contact, then
maybe-landed, then landed, while the thrust goes to idle.

Here, with the full descent rate asked for:

* ground contact: the climb rate has stayed within ``speed`` (the commander's landed speed) for
  ``settle`` s.  The descent cannot stop in the air at this thrust: the ARC asks less than hover
  while the climb rate is short of the descent rate, so the vehicle speeds up downwards;
* then the wrench is scaled from 1 to 0 over ``ramp`` s, thrust and torques together (no "air
  mode" on the ground), and stays at 0 until the commander disarms;
* a false contact (the vehicle falls faster than the descent rate by ``fall``) is dropped.  The
  wrench goes back to 1 and the descent is flown again.
"""
from __future__ import annotations


class GroundContact:
    def __init__(self, speed: float = 0.15, settle: float = 0.1, ramp: float = 0.5, fall: float = 0.3):
        self.speed, self.settle, self.ramp, self.fall = speed, settle, ramp, fall
        self.reset()

    def reset(self) -> None:
        self._stopped_since: float | None = None
        self.since: float | None = None           # when the contact was found (None: flying)

    def scale(self, now: float, climb: float | None, descending: bool, descent_rate: float) -> float:
        """The factor on this cycle's wrench: 1 in the air, then down to 0 over ``ramp`` after the contact.
        ``descending``: the failsafe asks its full descent rate; ``climb`` None: no fresh climb rate."""
        if self.since is not None:
            if climb is not None and climb < -(descent_rate + self.fall):
                self.reset()
                return 1.0
            return max(0.0, 1.0 - (now - self.since) / self.ramp)
        if not descending or climb is None or abs(climb) >= self.speed:
            self._stopped_since = None
            return 1.0
        if self._stopped_since is None:
            self._stopped_since = now
        if now - self._stopped_since >= self.settle - 1e-9:
            self.since = now
        return 1.0
