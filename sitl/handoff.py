"""The world's half of each lockstep tick: what the participants wrote enters the links when first needed.

At a tick the world sends the TICKs (sitl/lockstep.py ``begin_ticks``) and steps on; each
participant's DONE is collected, and the bytes it wrote read from its ptys and fed into the
link models stamped with the tick's time, only when they are first needed (:data:`COLLECT_AT`).
Meanwhile the world changes nothing the participant reads: its ptys are written only at
ticks, and each bus sample it reads is counted in its TICK.  The physics, the bytes and
their times are those of waiting for every DONE at once; the programs compute while the
world steps.
"""
from __future__ import annotations

import time

#: when the world first needs what a participant wrote at a tick, and so collects its DONE:
#: "step", at the next physics step (the firmware's actuator bytes reach the board one byte
#: time, >= 87 us, after the tick: inside the next step); "tick", at the next tick of anyone
#: (the ground writes only the radio, whose models move at ticks only); "now" (the rig
#: program, whose arm commands act in the same step, and any other participant)
COLLECT_AT = {"firmware": "step", "ground": "tick"}
_AT_STEP = frozenset(name for name, when in COLLECT_AT.items() if when == "step")


class Handoff:
    """The participants ticked and not yet collected, and their collection into the world's links.

    ``world``: the :class:`~sitl.world.World` whose lockstep server, links, latency probe, counts
    of bytes delivered since each participant's last tick and statistics it uses."""

    def __init__(self, world) -> None:
        self.world = world
        self.in_flight: dict[str, int] = {}   # participant -> the time of the tick it is answering

    def begin(self, t_ns: int, due: list[str], counts: dict) -> bytes:
        """TICK the participants ``due`` at t; those collected "now" are; returns the actuator
        bytes they sent that reached the board by t (none: a byte takes its line time)."""
        w = self.world
        due = w.server.begin_ticks(t_ns, counts)        # less one a fault injection has just dropped
        for name in due:
            self.in_flight[name] = t_ns
            w.stats.ticks[name] = w.stats.ticks.get(name, 0) + 1
            for k in w._pending.get(name, ()):
                w._pending[name][k] = 0
        return self.collect([n for n in due if COLLECT_AT.get(n, "now") == "now"])

    def at_step(self) -> bytes:
        """Before a physics step's actuator delivery: collect those whose bytes are due by then."""
        if not self.in_flight.keys() & _AT_STEP:    # (most steps: a set test, no list)
            return b""
        return self.collect([n for n in self.in_flight if n in _AT_STEP])

    def collect(self, names: list[str] | None = None) -> bytes:
        """Collect the DONEs of ``names`` (default: all in flight) and feed what they wrote into
        the link models at their tick times; returns actuator bytes that reached the board by then."""
        names = list(self.in_flight) if names is None else names
        if not names:
            return b""
        w = self.world
        w0 = time.perf_counter()
        out = w.server.collect(names)
        w.stats.wait_s += time.perf_counter() - w0
        ready = w._poller.ready()
        radio, act = w.radio, w.actuators
        data = b""
        for name in names:
            t_ns, wrote = self.in_flight.pop(name), out.get(name)
            if wrote is None:        # dropped (an expendable participant a fault killed): wrote nothing
                continue
            if name == "rig":
                w.rig.take(t_ns, wrote)
            elif name == "firmware":
                w.latency.firmware_tick(t_ns, wrote.get("actuators", 0) * w._act_byte_ns)
                w._pending["firmware"]["radio"] += radio.pump(
                    t_ns, expect=(0, wrote.get("radio", 0)), read=(False, radio.b in ready)).into_b
                data += act.received(t_ns, expect=wrote.get("actuators", 0), read=act.endpoint in ready)
            elif name == "ground":
                w._pending["ground"]["radio"] += radio.pump(
                    t_ns, expect=(wrote.get("radio", 0), 0), read=(radio.a in ready, False)).into_a
        return data
