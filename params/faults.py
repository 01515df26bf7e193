"""The faults a SITL run can be given (``--fault NAME@T[,key=value...]``, ``--radio-loss P``): names,
their options, and the one parser that refuses a bad one with a sentence saying why.

A fault is injected by the world (sitl/fault_injection.py) at sim time ``T`` s from the start of
the run, and judged from the run's log by ground/fault_criteria.py (docs/faults.md).  Each entry
of :data:`FAULTS` names what the fault does and its options with their defaults; ``for`` is the
fault's length in s (0: from T to the end of the run).

    firmware-kill@6                  SIGKILL of the firmware (as a crash or the OOM killer)
    radio-blackout@6,for=2           no packet crosses the radio in either direction for 2 s
    rotor-loss@6,rotor=2,fraction=0  rotor 2 (1-based, as PX4's ``failure motor off -i 2``) gives 0 of its thrust
    vision-kill@spindle+0.25         SIGKILL of the vision process 0.25 s after the tool's spindle first starts

``T`` is either s of sim time or ``EVENT+DT``: DT s after the world first sees one of :data:`EVENTS`
(a phase of the flight the world can tell from what it is commanded, so that a fault aimed at a
phase follows it when the flight's timing changes).  A fault whose event never comes is never
injected, and its judgement says so.

This module is pure (no I/O but :func:`write_radio_loss_links`), so that the launcher, the world and
the tests parse a fault the same way.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .loader import read_yaml, resolve


class FaultError(ValueError):
    """A fault or radio-loss option that cannot be injected; the message says why."""


@dataclass(frozen=True)
class FaultKind:
    """One named fault: what it does, its options (name -> (default, min, max)), and the program
    it stops (``process``: a lockstep participant whose loss the world then survives)."""
    summary: str
    options: dict = field(default_factory=dict)
    process: str | None = None
    signal: str | None = None


_FOR = {"for": (0.0, 0.0, 600.0)}
FAULTS: dict[str, FaultKind] = {
    "firmware-kill": FaultKind("SIGKILL of the firmware", process="firmware", signal="SIGKILL"),
    "firmware-hang": FaultKind("SIGSTOP of the firmware (a hung loop)", process="firmware", signal="SIGSTOP"),
    "ground-kill": FaultKind("SIGKILL of the ground program (its position loop and the GCS endpoint)",
                             process="ground", signal="SIGKILL"),
    "logger-kill": FaultKind("SIGKILL of the logger (the ULog must stay readable to its last flush)",
                             process="logger", signal="SIGKILL"),
    "vision-kill": FaultKind("SIGKILL of the ground vision process (drill-vision: no contact without its target)",
                             process="vision", signal="SIGKILL"),
    "radio-blackout": FaultKind("no radio packet crosses, either direction", {"for": (2.0, 0.0, 600.0)}),
    "radio-corrupt": FaultKind("bit errors on the radio at rate ber, either direction",
                               {"for": (2.0, 0.0, 600.0), "ber": (1e-3, 0.0, 0.5)}),
    "radio-latency": FaultKind("every radio packet arrives delay s later, either direction",
                               {"for": (2.0, 0.0, 600.0), "delay": (0.2, 0.0, 5.0)}),
    "mocap-dropout": FaultKind("no motion-capture sample is published", {"for": (1.0, 0.0, 600.0)}),
    "mocap-freeze": FaultKind("the last motion-capture sample is published again and again",
                              {"for": (1.0, 0.0, 600.0)}),
    "ahrs-dropout": FaultKind("the flight controller's AHRS stream stops", {"for": (1.0, 0.0, 600.0)}),
    "ahrs-freeze": FaultKind("the AHRS repeats its last frames, byte for byte (a frozen stream)",
                             {"for": (1.0, 0.0, 600.0)}),
    "ahrs-nan": FaultKind("the AHRS sends ATTITUDE with NaN angles and rates", {"for": (1.0, 0.0, 600.0)}),
    "rotor-loss": FaultKind("one rotor gives a fraction of its commanded thrust",
                            {"rotor": (1, 1, 64), "fraction": (0.0, 0.0, 1.0), **_FOR}),
    "servo-stuck": FaultKind("one arm servo holds the angle it has at T", {"servo": (1, 1, 8), **_FOR}),
    "thrust-sag": FaultKind("every rotor's thrust falls linearly to a fraction over ramp s (battery sag)",
                            {"fraction": (0.8, 0.0, 1.0), "ramp": (3.0, 0.0, 600.0)}),
}
_INTEGER = {"rotor", "servo"}
#: what the world can see happen, for ``NAME@EVENT+DT`` (sitl/fault_injection.py watches for it)
EVENTS = {"spindle": "the tool's spindle first commanded on (|command| >= 0.1 at the actuator board): "
                     "a tool mission's first approach starts (ground/work/mission.py turns it on there)"}


@dataclass(frozen=True)
class Fault:
    """A fault to inject: ``name`` at ``t`` s of sim time (or ``t`` s after the event ``after``, one of
    :data:`EVENTS`), with every option of its kind."""
    name: str
    t: float
    options: tuple = ()          # ((key, value), ...) sorted, defaults filled in
    after: str | None = None

    @property
    def kind(self) -> FaultKind:
        return FAULTS[self.name]

    def get(self, key: str):
        return dict(self.options)[key]

    @property
    def end(self) -> float:
        """When the fault ends (inf: it lasts): sim time, or s after its event as ``t`` is."""
        d = dict(self.options).get("for", 0.0)
        return self.t + d if d > 0 else math.inf

    def text(self) -> str:
        """The option text that parses back to this fault."""
        opts = "".join(f",{k}={v:g}" for k, v in self.options)
        at = f"{self.after}+{self.t:g}" if self.after else f"{self.t:g}"
        return f"{self.name}@{at}{opts}"


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise FaultError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise FaultError(f"{what}: {text!r} is not a finite number")
    return v


def parse_fault(text: str, duration: float | None = None) -> Fault:
    """``NAME@T[,key=value...]`` (T: s of sim time, or ``EVENT+DT``) into a :class:`Fault`; FaultError naming
    the problem (an unknown name, event or option, a T or DT that is not a finite time within the run's
    ``duration``, an option out of range)."""
    name, at, rest = text.partition("@")
    name = name.strip()
    if name not in FAULTS:
        raise FaultError(f"--fault {text!r}: unknown fault {name!r} (one of {', '.join(FAULTS)})")
    if not at:
        raise FaultError(f"--fault {text!r}: no time: write {name}@T, T in s of sim time")
    t_text, *pairs = rest.split(",")
    head, plus, delay = t_text.partition("+")
    after, what = None, "T"
    if t_text.strip() in EVENTS or (plus and head.strip()[:1].isalpha()):     # EVENT or EVENT+DT
        after, what = head.strip(), "DT"
        if after not in EVENTS:
            raise FaultError(f"--fault {text!r}: unknown event {after!r} (one of {', '.join(EVENTS)})")
        t_text = delay if plus else "0"
    t = _number(t_text, f"--fault {text!r}: {what}")
    if t < 0.0 or (duration is not None and t >= duration):
        within = f" and before the run's end ({duration:g} s)" if duration is not None else ""
        raise FaultError(f"--fault {text!r}: {what} = {t:g} s must be >= 0{within}")
    kind = FAULTS[name]
    values = {k: default for k, (default, _, _) in kind.options.items()}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        key = key.strip()
        if key not in kind.options or not eq:
            known = ", ".join(f"{k}=" for k in kind.options) or "none"
            raise FaultError(f"--fault {text!r}: {name} takes no option {pair!r} (its options: {known})")
        _, lo, hi = kind.options[key]
        v = _number(value, f"--fault {text!r}: {key}")
        if not lo <= v <= hi or (key in _INTEGER and v != int(v)):
            kind_of = "an integer" if key in _INTEGER else "a number"
            raise FaultError(f"--fault {text!r}: {key} = {value} must be {kind_of} in [{lo:g}, {hi:g}]")
        values[key] = int(v) if key in _INTEGER else v
    return Fault(name, t, tuple(sorted(values.items())), after)


def check_faults(faults, duration: float | None = None, rotors: int | None = None,
                 servos: int | None = None) -> tuple[Fault, ...]:
    """Parse each text (a Fault passes through); FaultError for a rotor or servo the vehicle does not have,
    or two faults that stop the same program."""
    out = tuple(f if isinstance(f, Fault) else parse_fault(f, duration) for f in faults)
    for f in out:
        opts = dict(f.options)
        if rotors is not None and opts.get("rotor", 1) > rotors:
            raise FaultError(f"--fault {f.text()}: the vehicle has {rotors} rotors")
        if servos is not None and "servo" in opts and opts["servo"] > servos:
            raise FaultError(f"--fault {f.text()}: the vehicle has {servos} arm servos")
    stopped = [f.text() for f in out if f.kind.process]
    if len(stopped) > 1:     # the world needs one lockstep participant left to keep time with
        raise FaultError(f"at most one fault that stops a program a run, not {', '.join(stopped)}")
    return out


def check_radio_loss(p) -> float | None:
    """The radio's packet loss probability for ``--radio-loss``: a number in [0, 1] (None passes)."""
    if p is None:
        return None
    v = _number(str(p), "--radio-loss")
    if not 0.0 <= v <= 1.0:
        raise FaultError(f"--radio-loss {p}: the packet loss must be in [0, 1]")
    return v


def write_radio_loss_links(base: str | Path, p_loss: float, out: Path) -> Path:
    """A copy of the links file ``base`` whose radio loses each packet with ``p_loss`` (both directions,
    each its own seeded stream: sitl/link_models.py's XBeeRadio), written to ``out``."""
    tree, _ = read_yaml(resolve(base, "links"))
    tree["radio"]["p_loss"] = {"value": check_radio_loss(p_loss), "unit": "1",
                               "source": f"--radio-loss {p_loss} (from {base})"}
    out.write_text(yaml.safe_dump(tree, sort_keys=False))
    return out


def add_fault_options(ap: argparse.ArgumentParser) -> None:
    """--fault and --radio-loss, as `arcflight sitl` and ``python -m ground.launcher`` take them."""
    ap.add_argument("--fault", action="append", default=[], metavar="NAME@T[,key=value]",
                    help=f"inject a fault at T s of sim time (or at EVENT+DT: {', '.join(EVENTS)}), judged in the "
                         f"summary (repeatable; docs/faults.md): "
                         f"{', '.join(FAULTS)}")
    ap.add_argument("--radio-loss", type=float, metavar="P",
                    help="the radio loses each packet with probability P (both directions, seeded)")
