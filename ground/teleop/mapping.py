"""Operator input -> operator command: the pure part of teleop (no pygame).

A device reader (:mod:`ground.teleop.devices`) turns a gamepad or the keyboard
into a :class:`RawInput` snapshot of *logical* controls; :class:`TeleopMapper`
turns the stream of snapshots into :class:`OperatorCommand` s.  Time comes from
the caller (the ground clock), never from the wall clock.

Logical controls (the Xbox layout of seed 3.4, Figure 3.7, and 4.5.3, Figure 4.10):

============  ==============================================  =====================
control       gamepad                                         keyboard fallback
============  ==============================================  =====================
vz            left stick vertical (``ly``, up = climb)        W / S
yaw rate      left stick horizontal (``lx``, right = CW)      A / D
nudge         right stick (``rx``, ``ry``)                    arrow keys
roll          triggers: RT rolls right (+), LT left (-)       E / Q
drill force   RT deflection (drilling mode only)              X / Z raise / lower
manipulator   RB up (+), LB down (-)                          R / F
arm           A held ``arm_hold_time`` (1 s)                  Enter held 1 s
disarm        B                                               Backspace
kill          Back + Start together                           K twice in 0.5 s
drilling      Y toggles                                       Y toggles
============  ==============================================  =====================

Frames and signs: SI, the seed's frames ({e} Z up, {b} X forward, Y left).
``vz`` is the vertical velocity along Z^e; ``yaw_rate`` is d(psi)/dt about
Z^e (CCW positive, so the stick to the right gives a negative rate); ``roll``
is the absolute roll target phi_d (positive = rotation about X^b, right side
down); ``nudge`` is the horizontal motion of the position setpoint in the
*yaw-aligned* frame {h} (X^h = heading projected on the horizontal plane, Y^h
to its left, Z^h = Z^e): stick up moves the setpoint ahead of the vehicle,
whatever its yaw, which is how an operator behind a turned vehicle thinks.
:meth:`OperatorCommand.nudge_world` rotates it into {e} by psi.  The
manipulator angle follows the vehicle file: rotation about +X^b, 0 = pointing
down, + lifts the tip toward +Y^b.  ``drill_force`` is F_pd^e along Y^e of
4.5.3 (the operator's contact-force command), 0 unless ``drilling``.

Shaping: a *radial* deadzone per stick (magnitude r <= deadzone -> 0, then
rescaled so the output magnitude runs continuously 0 -> 1 over r in
(deadzone, 1]), then expo on the magnitude, out = (1 - e) m + e m^3, keeping
the stick's direction; a 1-D deadzone on the triggers, rescaled the same way.

Rate limits: roll moves at ``roll_rate`` times the trigger difference and is
clamped to +-``roll_limit`` (``roll_clamped`` flags a request beyond it); the
manipulator moves at ``manipulator_rate`` within the vehicle's range; the
force follows its target at most force_max / ``force_ramp_time`` per second.
The gamepad's force target is absolute (RT fraction x force_max) so that
letting go of RT withdraws the force, as a drill's trigger does; the keyboard,
having no analog control, moves a force level up and down with X / Z.  In
drilling mode the triggers command the force, so roll is frozen.

Safety events (each ``True`` for one sample):

* arm: A (Enter) held continuously for ``arm_hold_time`` with the left stick
  centred (no arming with a climb or yaw command in), once per press;
* disarm: on the press of B (Backspace); whether the vehicle may disarm in
  flight is the firmware's decision;
* kill: on the sample where the second of Back + Start goes down while the
  first is held, or the second K press within ``kill_tap_window``.  No single
  press can kill, and there is no hold time: it is instant once meant.  A
  kill cancels an arm or disarm of the same sample and leaves drilling mode.

Dead-man: ``hold`` becomes True when no stick or trigger is outside its
deadzone and no button is down for longer than ``deadman_time``, and at once
when the input source changes (a gamepad unplugged: the keyboard takes over);
any input releases it.  While holding, velocities and nudges are zero (no
stick is out of its deadzone, or the hold would have been released) and the
drilling force is withdrawn (the ground program holds the position setpoint);
roll and manipulator targets are kept.  Button edges are only taken between
two samples of the same source, so a button held across a device change or at
start fires nothing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from params import Tree

SOURCES = ("gamepad", "keyboard")


@dataclass(frozen=True)
class RawInput:
    """One snapshot of the logical controls.

    Sticks ``lx, ly, rx, ry`` in [-1, 1] (+ right, + up: the reader flips SDL's
    y), triggers ``lt, rt`` in [0, 1] (0 released), ``buttons`` the names of
    the logical buttons held down (``a b x y lb rb back start`` from a gamepad;
    ``roll_left roll_right force_up force_down kill_key`` and the gamepad names
    it mirrors from the keyboard).
    """
    t: float
    source: str
    lx: float = 0.0
    ly: float = 0.0
    rx: float = 0.0
    ry: float = 0.0
    lt: float = 0.0
    rt: float = 0.0
    buttons: frozenset[str] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"RawInput.source must be one of {SOURCES}, got {self.source!r}")
        for name in ("t", "lx", "ly", "rx", "ry", "lt", "rt"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"RawInput.{name} is not finite: {getattr(self, name)!r}")


@dataclass(frozen=True)
class OperatorCommand:
    """What the operator asks for at time ``t`` (SI; frames in the module docstring)."""
    t: float
    source: str
    vz: float                      # m/s along Z^e
    yaw_rate: float                # rad/s about Z^e
    roll: float                    # rad, absolute roll target within +-roll_limit
    roll_clamped: bool             # the operator pushed roll beyond the limit
    nudge: tuple[float, float]     # m/s of setpoint motion in the yaw-aligned frame {h}
    manipulator: float             # rad, manipulator angle target
    drilling: bool                 # drilling mode: drill_force is meaningful
    drill_force: float             # N along Y^e, 0..force_max
    arm_request: bool = False
    disarm_request: bool = False
    kill: bool = False
    hold: bool = False

    def nudge_world(self, psi: float) -> tuple[float, float]:
        """The nudge in {e} (m/s) for a vehicle at yaw ``psi`` (rad): R_z(psi) applied to {h}."""
        c, s = math.cos(psi), math.sin(psi)
        x, y = self.nudge
        return (c * x - s * y, s * x + c * y)


# --------------------------------------------------------------------------- shaping
def expo(m: float, e: float) -> float:
    """RC expo on a magnitude m in [0, 1]: (1 - e) m + e m^3 (e = 0 linear, 1 cubic)."""
    return (1.0 - e) * m + e * m**3


def shape_stick(x: float, y: float, deadzone: float, e: float) -> tuple[float, float]:
    """Radial deadzone, rescale and expo of one stick; the output magnitude is in [0, 1].

    r = |(x, y)| (clipped to 1: square gates reach ~1.41 in the corners);
    r <= deadzone gives (0, 0); otherwise the magnitude becomes
    expo((r - deadzone) / (1 - deadzone)) along the stick's direction.
    """
    r = math.hypot(x, y)
    if r <= deadzone:
        return 0.0, 0.0
    m = expo((min(r, 1.0) - deadzone) / (1.0 - deadzone), e)
    return m * x / r, m * y / r


def shape_trigger(v: float, deadzone: float) -> float:
    """1-D deadzone and rescale of a trigger in [0, 1]."""
    v = min(max(v, 0.0), 1.0)
    return 0.0 if v <= deadzone else (v - deadzone) / (1.0 - deadzone)


def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


def slew(current: float, target: float, max_step: float) -> float:
    """Move ``current`` toward ``target`` by at most ``max_step``."""
    return current + _clip(target - current, -max_step, max_step)


# --------------------------------------------------------------------------- mapper
class TeleopMapper:
    """Stateful map from :class:`RawInput` snapshots to :class:`OperatorCommand` s.

    ``params`` is a teleop file (:func:`params.teleop_schema.load_teleop`);
    ``vehicle`` (optional) gives the manipulator's range, without one (or
    without a manipulator) the bumpers do nothing.  ``roll`` and
    ``manipulator`` seed the targets (bumpless hand-over from a trajectory).
    """

    def __init__(self, params: Tree, vehicle: Tree | None = None, roll: float = 0.0,
                 manipulator: float = 0.0):
        self.p = params
        m = vehicle.manipulator if vehicle is not None else None
        self._manip_range = (m.angle_min, m.angle_max) if m is not None else (0.0, 0.0)
        self._t: float | None = None
        self._source: str | None = None
        self._buttons: frozenset[str] = frozenset()
        self._idle_since = 0.0
        self._hold = False
        self._arm_since: float | None = None
        self._arm_fired = False
        self._kill_tap: float | None = None
        self._drilling = False
        self._force = 0.0
        self._force_level = 0.0
        self.reset(roll, manipulator)

    @property
    def roll_target(self) -> float:
        return self._roll

    def reset(self, roll: float, manipulator: float) -> None:
        """Set the roll and manipulator targets (clamped to their ranges)."""
        lim = self.p.limits.roll_limit
        self._roll = _clip(roll, -lim, lim)
        self._manip = _clip(manipulator, *self._manip_range)

    def step(self, raw: RawInput) -> OperatorCommand:
        """Advance to ``raw.t`` and return the command.  Time must not go backwards."""
        p = self.p
        lim, sh, saf = p.limits, p.shaping, p.safety
        if self._t is not None and raw.t < self._t:
            raise ValueError(f"teleop time went backwards: {raw.t} s after {self._t} s")
        first = self._source is None
        changed = not first and raw.source != self._source
        dt = 0.0 if first else min(raw.t - self._t, saf.max_dt)
        pressed = frozenset() if first or changed else raw.buttons - self._buttons
        self._t, self._source, self._buttons = raw.t, raw.source, raw.buttons

        lx, ly = shape_stick(raw.lx, raw.ly, sh.stick_deadzone, sh.left_expo)
        rx, ry = shape_stick(raw.rx, raw.ry, sh.stick_deadzone, sh.right_expo)
        lt = shape_trigger(raw.lt, sh.trigger_deadzone)
        rt = shape_trigger(raw.rt, sh.trigger_deadzone)

        # dead-man
        if lx or ly or rx or ry or lt or rt or raw.buttons or first:
            self._idle_since, self._hold = raw.t, False
        elif changed:
            self._idle_since, self._hold = raw.t, True
        elif raw.t - self._idle_since > saf.deadman_time:
            self._hold = True
        hold = self._hold

        kill = self._kill(raw, pressed)
        arm = self._arm(raw, lx == 0.0 and ly == 0.0) and not kill
        disarm = "b" in pressed and not kill
        if kill or "y" in pressed:
            self._drilling = not kill and not self._drilling
            self._force = self._force_level = 0.0

        # roll: moved by a rate, frozen in drilling mode (the triggers then command the force)
        clamped = False
        if not self._drilling:
            keys = ("roll_right" in raw.buttons) - ("roll_left" in raw.buttons)
            request = self._roll + lim.roll_rate * _clip(rt - lt + keys, -1.0, 1.0) * dt
            clamped = abs(request) > lim.roll_limit
            self._roll = _clip(request, -lim.roll_limit, lim.roll_limit)

        direction = ("rb" in raw.buttons) - ("lb" in raw.buttons)
        self._manip = _clip(self._manip + direction * lim.manipulator_rate * dt, *self._manip_range)

        if self._drilling and not hold:
            keys = ("force_up" in raw.buttons) - ("force_down" in raw.buttons)
            self._force_level = _clip(self._force_level + keys * dt / p.keyboard.force_ramp_time, 0.0, 1.0)
            target = _clip(rt + self._force_level, 0.0, 1.0) * lim.force_max
            self._force = slew(self._force, target, lim.force_max / lim.force_ramp_time * dt)
        else:
            self._force = self._force_level = 0.0

        return OperatorCommand(
            t=raw.t, source=raw.source,
            vz=lim.vz_max * ly, yaw_rate=-lim.yaw_rate_max * lx + 0.0,   # + 0.0: no -0.0
            roll=self._roll, roll_clamped=clamped,
            nudge=(lim.nudge_max * ry, -lim.nudge_max * rx + 0.0),
            manipulator=self._manip,
            drilling=self._drilling, drill_force=self._force,
            arm_request=arm, disarm_request=disarm, kill=kill, hold=hold)

    def _kill(self, raw: RawInput, pressed: frozenset[str]) -> bool:
        """Back + Start (the second one's press), or the second K press within the tap window."""
        if {"back", "start"} <= raw.buttons and pressed & {"back", "start"}:
            return True
        if "kill_key" in pressed:
            if self._kill_tap is not None and raw.t - self._kill_tap <= self.p.safety.kill_tap_window:
                self._kill_tap = None
                return True
            self._kill_tap = raw.t
        return False

    def _arm(self, raw: RawInput, left_centred: bool) -> bool:
        """True once per press when A has been held arm_hold_time with the left stick centred."""
        if "a" not in raw.buttons:
            self._arm_since, self._arm_fired = None, False
            return False
        if not left_centred:
            self._arm_since = None
            return False
        if self._arm_since is None:
            self._arm_since = raw.t
        if not self._arm_fired and raw.t - self._arm_since >= self.p.safety.arm_hold_time:
            self._arm_fired = True
            return True
        return False
