"""Arming, modes and failsafes of the onboard firmware (pure logic, evaluated every cycle).

Modes::

    DISARMED --arm (pre-arm checks pass)--> ARMED
    ARMED --uplink silent > FS_UPLINK_TO--> FAILSAFE (level, controlled descent, disarm on the ground)
    FAILSAFE --link back and FS_RESUME--> ARMED
    any --kill, |roll|/|pitch| > FS_ATT_MAX, |e_eta| > FS_ERR_MAX for FS_ERR_TIME--> TERMINATED (motors off)
        (the time beyond FS_ERR_MAX is counted up while beyond and down as fast while within, so a
        vehicle spinning about yaw, whose error passes through zero once a turn, is terminated too)
    ARMED/FAILSAFE --no AHRS sample for ahrs_lost (0.5 s)--> TERMINATED (no attitude: nothing can be flown)
    ARMED/FAILSAFE --disarm--> DISARMED;  TERMINATED --disarm--> DISARMED (clears the latch)

Kill always wins: it is checked first and nothing but a disarm leaves TERMINATED.
Every transition and refusal leaves a human sentence in :attr:`Commander.events`
for STATUSTEXT.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class Mode(enum.IntEnum):
    DISARMED = 0
    ARMED = 1
    FAILSAFE = 2
    TERMINATED = 3


@dataclass
class Limits:
    uplink_timeout: float = 0.5      # s, FS_UPLINK_TO
    attitude_max: float = math.radians(80.0)   # rad, FS_ATT_MAX (the tunnel flies at 60 deg)
    error_max: float = math.radians(30.0)      # rad, FS_ERR_MAX
    error_time: float = 0.5          # s, FS_ERR_TIME
    descent_rate: float = 0.5        # m/s, FS_DESC_RATE
    resume: bool = True              # FS_RESUME
    arm_max_tilt: float = math.radians(10.0)   # rad, ARM_MAX_TILT
    ahrs_timeout: float = 0.1        # s, ARM_AHRS_TO
    landed_speed: float = 0.15       # m/s: |climb| below this counts as stopped
    landed_time: float = 1.0         # s stopped in the descent before disarming
    # s without an AHRS sample in flight that terminate; a shorter gap is ridden through (the loop idles
    # the motors once the sample is older than ARM_AHRS_TO, and flies again when the stream is back)
    ahrs_lost: float = 0.5


@dataclass
class Inputs:
    """What the commander looks at in one cycle (ages in s, angles in rad)."""
    now: float
    ahrs_age: float
    uplink_age: float
    roll: float
    pitch: float
    error_inf: float                 # |e_eta|_inf of the attitude controller
    climb: float | None              # vertical speed from the flight controller, m/s up
    params_valid: bool = True


class Commander:
    def __init__(self, limits: Limits):
        self.limits = limits
        self.mode = Mode.DISARMED
        self.events: list[str] = []
        self._error_over = 0.0           # s beyond FS_ERR_MAX, net of the time back within it
        self._stopped_since: float | None = None
        self._last: Inputs | None = None
        self.failsafe_started: float | None = None

    # ---------------------------------------------------------------- requests
    def prearm_failures(self, x: Inputs) -> list[str]:
        lim = self.limits
        bad = []
        if x.ahrs_age > lim.ahrs_timeout:
            bad.append(f"no fresh attitude from the flight controller (last {x.ahrs_age:.2f} s ago)")
        tilt = max(abs(x.roll), abs(x.pitch))
        if tilt > lim.arm_max_tilt:
            bad.append(f"not level: tilt {math.degrees(tilt):.1f} deg > {math.degrees(lim.arm_max_tilt):.0f} deg")
        if x.uplink_age > lim.uplink_timeout:
            bad.append("no setpoint from the ground")
        if not x.params_valid:
            bad.append("parameters invalid")
        return bad

    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self.mode == Mode.TERMINATED:
            return False, "flight terminated: disarm first to clear the kill"
        if self.mode in (Mode.ARMED, Mode.FAILSAFE):
            return True, "already armed"
        x = self._last
        if x is None:
            return False, "firmware not running yet"
        bad = self.prearm_failures(x)
        if bad and not force:
            reason = "; ".join(bad)      # the caller says what was refused ("arm refused: ...")
            self.events.append("arming refused: " + reason)
            return False, reason
        self._enter(Mode.ARMED, "armed" + (" (forced)" if bad else ""))
        return True, "armed"

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if self.mode == Mode.DISARMED:
            return True, "already disarmed"
        self._enter(Mode.DISARMED, "disarmed" + (" (forced)" if force else ""))
        return True, "disarmed"

    def terminate(self, reason: str = "flight termination commanded") -> None:
        if self.mode != Mode.TERMINATED:
            self._enter(Mode.TERMINATED, f"KILL: {reason}: motors off")

    # ---------------------------------------------------------------- per cycle
    def update(self, x: Inputs) -> Mode:
        """Evaluate the failsafes for this cycle; returns the mode to fly."""
        dt = 0.0 if self._last is None else max(x.now - self._last.now, 0.0)
        self._last = x
        lim = self.limits
        if self.mode in (Mode.ARMED, Mode.FAILSAFE):
            if x.ahrs_age > lim.ahrs_lost:   # latched: the motors must not restart when it comes back
                self.terminate(f"AHRS silent for {x.ahrs_age:.2f} s")
                return self.mode
            if max(abs(x.roll), abs(x.pitch)) > lim.attitude_max:
                self.terminate(f"attitude beyond {math.degrees(lim.attitude_max):.0f} deg "
                               f"(roll {math.degrees(x.roll):.0f}, pitch {math.degrees(x.pitch):.0f})")
                return self.mode
            beyond = x.error_inf > lim.error_max
            self._error_over = max(self._error_over + (dt if beyond else -dt), 0.0)
            if beyond and self._error_over >= lim.error_time - 1e-9:
                self.terminate(f"runaway attitude error {math.degrees(x.error_inf):.0f} deg "
                               f"for {lim.error_time:.1f} s")
                return self.mode
        if self.mode == Mode.ARMED and x.uplink_age > lim.uplink_timeout:
            self._enter(Mode.FAILSAFE, f"uplink lost for {x.uplink_age:.2f} s: levelling and descending "
                                       f"at {lim.descent_rate:.1f} m/s")
            self.failsafe_started = x.now
        elif self.mode == Mode.FAILSAFE:
            if x.uplink_age <= lim.uplink_timeout and lim.resume:
                self._enter(Mode.ARMED, "uplink back: resuming the ground's setpoints")
            elif self._landed(x):
                self._enter(Mode.DISARMED, "failsafe descent on the ground: disarmed")
        return self.mode

    def _landed(self, x: Inputs) -> bool:
        lim = self.limits
        moving = x.climb is None or abs(x.climb) > lim.landed_speed
        settling = self.failsafe_started is not None and x.now - self.failsafe_started < 1.0
        if moving or settling:
            self._stopped_since = None
            return False
        if self._stopped_since is None:
            self._stopped_since = x.now
        return x.now - self._stopped_since >= lim.landed_time

    def _enter(self, mode: Mode, why: str) -> None:
        self.mode = mode
        self._error_over = 0.0
        self._stopped_since = None
        self.events.append(why)

    def take_events(self) -> list[str]:
        out, self.events = self.events, []
        return out
