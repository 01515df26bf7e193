"""Emulated serial links: pty devices joined through link models, pumped in simulation time.

SITL holds each pty's master (:mod:`sitl.pty`) and moves the bytes through a one-way
link model per direction (:mod:`sitl.link_models`: UART wire, XBee radio).

**Pumping.**  :meth:`Link.pump` (two ptys, e.g. ground <-> firmware radio) and
:meth:`DeviceLink.pump` (SITL is the device on the far end, e.g. the Maestro
or the flight controller's AHRS stream) read what the programs wrote into
their ptys, stamp it with the pump time ``t``, feed the models, and write the
bytes due by ``t`` into the destination ptys, returning how many bytes went
into each pty.  The lockstep protocol passes those counts on, so that a program
reads exactly that many bytes before it reports its tick done.  Pumping is
cheap when nothing happens: a pump before the link's ``next_due_ns`` moves no
byte, and a :class:`~sitl.pty.PtyPoller` says which ptys hold bytes to read
(``read=False`` for the others).
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from params.loader import Tree

from .carrier import CarriedEndpoint
from .link_models import LinkModel, UartWire, XBeeRadio, _time
from .pty import PtyEndpoint

def _ingest(endpoint: PtyEndpoint, model: LinkModel, t: int, expect: int, timeout: float, read: bool) -> None:
    """Feed what the program wrote (at least ``expect`` bytes; with ``read`` False and nothing
    expected the pty is known to hold nothing, see :class:`PtyPoller`) into ``model`` at ``t``."""
    if expect:
        model.write(t, endpoint.read_exact(expect, timeout) + endpoint.read_available())
    elif read:
        model.write(t, endpoint.read_available())


class Pumped(NamedTuple):
    """Bytes a :meth:`Link.pump` wrote into each pty."""
    into_a: int
    into_b: int


class Link:
    """Two pty endpoints joined through two one-way models (e.g. ground <-> firmware radio)."""

    def __init__(self, a: PtyEndpoint, b: PtyEndpoint, a_to_b: LinkModel, b_to_a: LinkModel):
        self.a, self.b = a, b
        self.a_to_b, self.b_to_a = a_to_b, b_to_a
        self.tap_b = None   # optional callable(bytes): a sniffer of what reaches b (sitl.latency)

    @classmethod
    def open(cls, a_to_b: LinkModel, b_to_a: LinkModel,
             symlinks: tuple[str | Path | None, str | Path | None] = (None, None)) -> "Link":
        a = PtyEndpoint(symlinks[0])
        try:
            b = PtyEndpoint(symlinks[1])
        except BaseException:
            a.close()
            raise
        return cls(a, b, a_to_b, b_to_a)

    def pump(self, t, expect: tuple[int, int] = (0, 0), timeout: float = 1.0,
             read: tuple[bool, bool] = (True, True)) -> Pumped:
        """Move bytes at sim time ``t`` (ns); ``expect``: bytes the programs on a, b are known
        to have written (waited for up to ``timeout`` s); ``read``: whether to look for more
        in each pty (False: a :class:`PtyPoller` found none).  Returns bytes written into each pty."""
        t = _time(t)
        _ingest(self.a, self.a_to_b, t, expect[0], timeout, read[0])
        _ingest(self.b, self.b_to_a, t, expect[1], timeout, read[1])
        to_b = self.a_to_b.deliver(t)
        if to_b and self.tap_b is not None:
            self.tap_b(to_b)
        into_b = self.b.write(to_b)
        into_a = self.a.write(self.b_to_a.deliver(t))
        return Pumped(into_a, into_b)

    @property
    def next_due_ns(self) -> int:
        """Before this sim time a pump with nothing new to read moves no byte (ns)."""
        if self.a.pending or self.b.pending:
            return 0
        return min(self.a_to_b.next_due_ns, self.b_to_a.next_due_ns)

    def close(self) -> None:
        self.a.close()
        self.b.close()

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class DeviceLink:
    """A pty whose far end is a device SITL emulates (Maestro, flight controller).

    ``to_program``: the device's output direction (SITL calls :meth:`send`);
    ``from_program``: what the program writes, which SITL takes with :meth:`received`.
    """

    def __init__(self, endpoint: PtyEndpoint, to_program: LinkModel, from_program: LinkModel):
        self.endpoint = endpoint
        self.to_program, self.from_program = to_program, from_program

    @classmethod
    def open(cls, to_program: LinkModel, from_program: LinkModel,
             symlink: str | Path | None = None) -> "DeviceLink":
        return cls(PtyEndpoint(symlink), to_program, from_program)

    @property
    def path(self) -> str:
        return self.endpoint.path

    def send(self, t, data: bytes) -> None:
        """The device emits ``data`` at sim time ``t`` (ns); it reaches the pty via pump."""
        self.to_program.write(t, data)

    def received(self, t, expect: int = 0, timeout: float = 1.0, read: bool = True) -> bytes:
        """Bytes from the program that have reached the device by ``t`` (ns).

        Reads the pty first (stamping new bytes with ``t``; at least ``expect`` of them;
        ``read`` False: a :class:`PtyPoller` found nothing more there)."""
        t = _time(t)
        _ingest(self.endpoint, self.from_program, t, expect, timeout, read)
        return self.from_program.deliver(t)

    def pump(self, t, expect: int = 0, timeout: float = 1.0, read: bool = True) -> int:
        """Read the program's bytes at ``t`` (ns) and write the device's bytes due by ``t``
        into the pty; returns how many bytes went into the pty (``read`` as for :meth:`received`)."""
        t = _time(t)
        _ingest(self.endpoint, self.from_program, t, expect, timeout, read)
        return self.endpoint.write(self.to_program.deliver(t))

    @property
    def next_due_ns(self) -> int:
        """Before this sim time a pump with nothing new to read moves no byte into the pty (ns)."""
        return 0 if self.endpoint.pending else self.to_program.next_due_ns

    def close(self) -> None:
        self.endpoint.close()

    def __enter__(self) -> "DeviceLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------- from a links file
def open_radio(links: Tree, rng: np.random.Generator,
               symlinks: tuple[str | Path | None, str | Path | None] = (None, None), carried: bool = False) -> Link:
    """The ground (a) <-> firmware (b) radio of a links file; each direction its own child RNG.
    ``carried``: both ends are device ``radio`` carried in the lockstep frames (sitl/carrier.py), no ptys."""
    up, down = rng.spawn(2)
    models = XBeeRadio.from_params(links.radio, up), XBeeRadio.from_params(links.radio, down)
    if carried:
        return Link(CarriedEndpoint("radio"), CarriedEndpoint("radio"), *models)
    return Link.open(*models, symlinks)


def open_device(uart: Tree, symlink: str | Path | None = None, carried_as: str | None = None) -> DeviceLink:
    """A device on a plain UART section of a links file (``flight_controller``, ``actuators``);
    ``carried_as``: the device's name in the lockstep frames that carry it instead of a pty."""
    models = UartWire.from_params(uart), UartWire.from_params(uart)
    if carried_as is not None:
        return DeviceLink(CarriedEndpoint(carried_as), *models)
    return DeviceLink.open(*models, symlink)
