"""Faults injected into a running world at their sim times (params/faults.py names them, docs/faults.md).

:class:`FaultInjector` wraps three of the world's devices so that a fault acts where it would on
the bench -- the flight controller's AHRS stream (:class:`FaultyAhrs`), the motion-capture bridge
(:class:`FaultyMocap`) and the actuator board's outputs to the ESCs and servos
(:class:`FaultyBoard`) -- and at each fault's start and end (:meth:`FaultInjector.apply`, called
by the world's step once ``t_ns >= next_event_ns``):

* process faults signal a program of the run (its pid from ``<run>/pids.json``, written by the
  launcher): SIGKILL, or SIGSTOP for a hang; the lockstep server then drops that participant when
  it is lost (:attr:`expendable`) and time goes on without it, as physics does;
* radio faults set both directions' channel (sitl/link_models.py ``XBeeRadio.set_channel``):
  every packet lost (blackout), bit errors at ``ber`` (corruption) or ``delay`` s more air latency
  (a latency burst: a congested channel, MAC retries), the links file's values back at the end;
* sensor faults drop or replace the AHRS bytes (ATTITUDE frames carrying NaN, with a valid CRC: the
  firmware's edge check must refuse them; or the last bytes again, a frozen stream) and the mocap
  samples (none, or the last one again);
* actuator faults scale a rotor's thrust, hold an arm servo at its angle of T, or ramp every rotor's
  thrust down (battery sag), re-commanding the plant at once.

The events ride on the world's sensing schedule: the wrapped AHRS's ``next_event_ns`` is also the next
fault event's, and its ``emit`` applies the events due first (the world senses first in a step).  A
world without faults is not touched at all (``python -m sitl`` installs the injector, sitl/__main__.py).

A fault given at ``EVENT+DT`` (params/faults.py ``EVENTS``) has no time until the world sees its
event: the wrapped actuator board reports the ``spindle`` event the first time the spindle's command
reaches SPINDLE_ON (the board's sim time of the bytes that set it, :meth:`FaultInjector.saw`); its
start and end are then that time plus DT (and its ``for``), scheduled like any other.

Which state is in force follows from the faults active at ``t`` (start <= t < end), recomputed at
each event, so overlapping faults combine.  :attr:`record` says what was done when, and
:attr:`events` when each event was seen (sitl.json).
"""
from __future__ import annotations

import json
import math
import os
import signal
from pathlib import Path

from params.faults import Fault, check_faults

from .sensors.mavlink2 import Mavlink2Packer
from .sensors.timing import NEVER, to_ns

RAMP_STEP_NS = 10_000_000       # a thrust sag re-commands the rotors every 10 ms while it ramps
SPINDLE_ON = 0.1                # |spindle command| (-1..1) from which the spindle counts as on (EVENTS)


class _Wrapped:
    """A device seen through the faults: every attribute but the overridden ones is the device's."""

    def __init__(self, device, faults: "FaultInjector"):
        self._device, self._faults = device, faults

    def __getattr__(self, name):
        return getattr(self._device, name)


class FaultyAhrs(_Wrapped):
    @property
    def next_event_ns(self) -> int:
        return min(self._device.next_event_ns, self._faults.next_event_ns)

    def emit(self, t_ns: int) -> bytes:
        f = self._faults
        if t_ns >= f.next_event_ns:
            f.apply(t_ns)
        data = self._device.emit(t_ns)
        if not data or not (f.ahrs_dropout or f.ahrs_nan or f.ahrs_freeze):
            f.last_ahrs = data or f.last_ahrs
            return data
        if f.ahrs_freeze and f.last_ahrs:   # the Pixhawk's output stuck: its last bytes again, as often
            f.ahrs_frozen_frames += 1
            return f.last_ahrs
        if f.ahrs_nan:      # the Pixhawk's estimator diverged: its ATTITUDE frames carry NaN
            boot_ms = ((t_ns - self._device.port.boot_ns) // 1_000_000) % (1 << 32)
            f.ahrs_nan_frames += 1
            return f.packer.attitude(boot_ms, *[math.nan] * 6)
        f.ahrs_bytes_dropped += len(data)
        return b""


class FaultyMocap(_Wrapped):
    def emit(self, t_ns: int) -> list[bytes]:
        payloads = self._device.emit(t_ns)
        f = self._faults
        if f.mocap_dropout:
            f.mocap_samples_dropped += len(payloads)
            return []
        if f.mocap_freeze:
            if f.frozen_pose is None and payloads:
                f.frozen_pose = payloads[0]
            f.mocap_samples_frozen += len(payloads)
            return [f.frozen_pose] * len(payloads) if f.frozen_pose is not None else payloads
        if payloads:
            f.last_pose = payloads[-1]
        return payloads


class FaultyBoard(_Wrapped):
    def feed(self, data: bytes, t: float) -> bool:
        changed = self._device.feed(data, t)
        if abs(self._device.spindle) >= SPINDLE_ON:
            self._faults.saw("spindle", to_ns(t))
        return changed

    @property
    def thrusts(self) -> list[float]:
        return [F * k for F, k in zip(self._device.thrusts, self._faults.thrust_scale)]

    @property
    def arm_angles(self):
        angles = list(self._device.arm_angles)
        for i, a in self._faults.stuck_servos.items():
            angles[i] = a
        return angles


class FaultInjector:
    """See the module docstring: installed into ``world`` (a sitl.world.World, before it runs) by
    construction.  ``faults``: parsed (params.faults.check_faults); ``pids_file``: the run's
    ``pids.json`` (process faults)."""

    def __init__(self, world, faults: tuple[Fault, ...], pids_file: Path | None = None):
        n_rotor, n_servo = len(world.board.thrusts), len(world.board.arm_angles)
        self.world, self.pids_file = world, pids_file
        self.faults = check_faults(faults, rotors=n_rotor, servos=n_servo)   # FaultError: not on this vehicle
        self.expendable = {f.kind.process for f in self.faults if f.kind.process}
        self.events: dict[str, float] = {}          # event -> sim time it was first seen (s)
        self._seen_ns: dict[str, int] = {}
        self._events = sorted(({self._start_ns(f) for f in self.faults} | {self._end_ns(f) for f in self.faults})
                              - {NEVER})
        self.next_event_ns = self._events[0] if self._events else NEVER
        self.record: list[dict] = []
        self.packer = Mavlink2Packer(world.cfg.sensors.ahrs.sysid, world.cfg.sensors.ahrs.compid)
        self._radio_base = (world.radio.a_to_b.channel, world.radio.b_to_a.channel)
        self._active: set[int] = set()
        self.ahrs_dropout = self.ahrs_nan = self.ahrs_freeze = self.mocap_dropout = self.mocap_freeze = False
        self.ahrs_bytes_dropped = self.ahrs_nan_frames = self.ahrs_frozen_frames = 0
        self.mocap_samples_dropped = self.mocap_samples_frozen = 0
        self.last_pose = self.frozen_pose = None
        self.last_ahrs = b""
        self.thrust_scale = [1.0] * n_rotor
        self.stuck_servos: dict[int, float] = {}
        self._ramps: list[tuple[Fault, int]] = []
        if self.faults:
            world.ahrs, world.mocap, world.board = (FaultyAhrs(world.ahrs, self), FaultyMocap(world.mocap, self),
                                                    FaultyBoard(world.board, self))
            if world.server is not None:
                world.server.expendable |= self.expendable

    # ------------------------------------------------------------------ events
    def _start_ns(self, f: Fault) -> int:
        """When ``f`` starts (ns of sim time): its T, or DT after its event (NEVER before the event is seen)."""
        if f.after is None:
            return to_ns(f.t)
        seen = self._seen_ns.get(f.after)
        return NEVER if seen is None else seen + to_ns(f.t)

    def _end_ns(self, f: Fault) -> int:
        if not math.isfinite(f.end):
            return NEVER
        if f.after is None:
            return to_ns(f.end)
        start = self._start_ns(f)
        return NEVER if start == NEVER else start + to_ns(f.end - f.t)

    def saw(self, event: str, t_ns: int) -> None:
        """The world saw ``event`` (params.faults.EVENTS) at ``t_ns``: the faults waiting for it are scheduled
        (the first sighting counts; later ones change nothing)."""
        if event in self._seen_ns:
            return
        self._seen_ns[event], self.events[event] = t_ns, t_ns * 1e-9
        waiting = [f for f in self.faults if f.after == event]
        self._events = sorted((set(self._events) | {self._start_ns(f) for f in waiting}
                               | {self._end_ns(f) for f in waiting}) - {NEVER})
        self.next_event_ns = min(self.next_event_ns, self._events[0]) if self._events else self.next_event_ns

    def apply(self, t_ns: int) -> None:
        """The faults' starts and ends due by ``t_ns``, and a ramping sag's next step."""
        while self._events and self._events[0] <= t_ns:
            self._events.pop(0)
        now = t_ns * 1e-9
        active = {i for i, f in enumerate(self.faults) if self._start_ns(f) <= t_ns < self._end_ns(f)}
        stuck_before = dict(self.stuck_servos)
        for i in sorted(active - self._active):
            self._start(self.faults[i], now)
        for i in sorted(self._active - active):
            self.record.append({"fault": self.faults[i].text(), "t": now, "did": "ended"})
        self._active = active
        on = [self.faults[i] for i in sorted(active)]
        names = {f.name for f in on}
        self.ahrs_dropout, self.ahrs_nan = "ahrs-dropout" in names, "ahrs-nan" in names
        self.ahrs_freeze = "ahrs-freeze" in names
        self.mocap_dropout = "mocap-dropout" in names
        if "mocap-freeze" in names and not self.mocap_freeze:
            self.frozen_pose = self.last_pose
        self.mocap_freeze = "mocap-freeze" in names
        self._set_radio(on)
        actuated = self._set_actuators(on, t_ns) or stuck_before != self.stuck_servos
        ramping = any(t_ns < end for _, end in self._ramps)
        nxt = self._events[0] if self._events else NEVER
        self.next_event_ns = min(nxt, t_ns + RAMP_STEP_NS) if ramping else nxt
        if actuated and self.world.rig is None:
            b = self.world.board
            self.world.plant.command(b.thrusts, b.arm_angles, b.manipulator_angle)

    def _start(self, f: Fault, now: float) -> None:
        entry = {"fault": f.text(), "t": now, "did": f.kind.summary}
        if f.kind.process:
            entry.update(self._signal(f.kind.process, f.kind.signal))
        elif f.name == "servo-stuck":            # the servo index was checked against the board's
            i = f.get("servo") - 1
            self.stuck_servos[i] = entry["angle_rad"] = list(self.world.board._device.arm_angles)[i]
        elif f.name == "thrust-sag":
            self._ramps.append((f, self._start_ns(f) + to_ns(f.get("ramp"))))
        self.record.append(entry)

    def _signal(self, name: str, sig: str) -> dict:
        try:
            pid = int(json.loads(self.pids_file.read_text())[name])
            os.kill(pid, getattr(signal, sig))
        except (OSError, KeyError, ValueError, TypeError, AttributeError) as exc:
            return {"error": f"could not send {sig} to {name}: {exc}"}
        return {"pid": pid, "signal": sig}

    def _set_radio(self, on: list[Fault]) -> None:
        radio = self.world.radio
        for model, (p_loss, ber, latency) in zip((radio.a_to_b, radio.b_to_a), self._radio_base):
            for f in on:
                if f.name == "radio-blackout":
                    p_loss = 1.0
                elif f.name == "radio-corrupt":
                    ber = max(ber, f.get("ber"))
                elif f.name == "radio-latency":
                    latency += to_ns(f.get("delay"))
            model.set_channel(p_loss, ber, latency)

    def _set_actuators(self, on: list[Fault], t_ns: int) -> bool:
        """Rotor scales from the faults in force; True when the plant must be commanded again."""
        scale = [1.0] * len(self.thrust_scale)
        for f in on:
            if f.name == "rotor-loss":                 # the rotor index was checked against the board
                scale[f.get("rotor") - 1] *= f.get("fraction")
        for f, end in self._ramps:
            ramp = f.get("ramp")
            start = self._start_ns(f)
            done = 1.0 if ramp <= 0 else min(1.0, (t_ns - start) / (end - start))
            k = 1.0 - done * (1.0 - f.get("fraction"))
            scale = [s * k for s in scale]
        for i in list(self.stuck_servos):
            if not any(f.name == "servo-stuck" and f.get("servo") - 1 == i for f in on):
                del self.stuck_servos[i]
        changed = scale != self.thrust_scale
        self.thrust_scale = scale
        return changed

    def summary(self) -> dict:
        """For sitl.json: what was done when, and what the sensor faults withheld."""
        return {"injected": self.record, "events": self.events, "ahrs_bytes_dropped": self.ahrs_bytes_dropped,
                "ahrs_nan_frames": self.ahrs_nan_frames, "ahrs_frozen_frames": self.ahrs_frozen_frames,
                "mocap_samples_dropped": self.mocap_samples_dropped,
                "mocap_samples_frozen": self.mocap_samples_frozen}
