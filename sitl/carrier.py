"""SITL's end of a device carried in the lockstep frames, in place of a pty (``python -m sitl --carry``).

A lockstep world may hand a participant's device bytes over inside the protocol's own frames
instead of through ptys (docs/lockstep.md, "Carried devices"): the bytes the world delivered
into the device since the participant's last tick ride in its TICK, the bytes it wrote in
its cycle in its DONE.  A :class:`CarriedEndpoint` stands where a
:class:`~sitl.pty.PtyEndpoint` would, with the methods the link pumps of sitl/links.py use
(``write``, ``pending``, ``read_exact``, ``read_available``, ``close``): the link models,
their byte timing and the counts in the frames are the same either way, so are the bytes
and the ticks they belong to.  The lockstep server (sitl/lockstep.py) empties it into each
TICK (:meth:`take`) and fills it from each DONE (:meth:`put`).  Real-time worlds, HIL and the
interop runs keep the ptys (a program on a real serial adapter has nothing else).
"""
from __future__ import annotations

#: the path a program is given for a carried device: ``lockstep:<device>`` (params/lockstep_port.py)
PREFIX = "lockstep:"
#: bytes for the program held for one TICK at most; more waits for the next one, as bytes a pty's
#: buffer has no room for do (PtyEndpoint.write); far above any link's bytes per tick
MAX_TICK_BYTES = 8192


class CarriedEndpoint:
    """A carried device (see the module docstring); ``device`` is its name in the participant's
    HELLO (``fc``, ``actuators``, ``radio``)."""

    def __init__(self, device: str) -> None:
        self.device = device
        self.path = PREFIX + device
        self._out = bytearray()       # for the program: the next TICK's
        self._pending = bytearray()   # for the program, beyond what one TICK carries
        self._in = bytearray()        # from the program: what its DONEs carried, not read yet
        self.closed = False

    @property
    def pending(self) -> int:
        """Bytes accepted by :meth:`write` that no TICK can carry yet."""
        return len(self._pending)

    def write(self, data: bytes) -> int:
        """Give bytes to the program; returns how many its next TICK takes (older pending first)."""
        if not data and not self._pending:
            return 0
        self._pending += data
        k = min(len(self._pending), MAX_TICK_BYTES - len(self._out))
        self._out += self._pending[:k]
        del self._pending[:k]
        return k

    def take(self) -> bytes:
        """The bytes for the program's TICK (the server's)."""
        out = bytes(self._out)
        self._out.clear()
        return out

    def put(self, data: bytes) -> None:
        """The bytes the program's DONE carried (the server's)."""
        self._in += data

    def read_available(self) -> bytes:
        """Whatever the program's DONEs carried and was not read yet."""
        out = bytes(self._in)
        self._in.clear()
        return out

    def read_exact(self, n: int, timeout: float = 0.0) -> bytes:
        """Exactly ``n`` bytes the program wrote; they came with its DONE, so there is nothing to
        wait for (``timeout`` is the pty's): fewer raises TimeoutError, as the pty's would."""
        if len(self._in) < n:
            raise TimeoutError(f"{self.path}: {len(self._in)} of {n} bytes came with the DONE")
        out = bytes(self._in[:n])
        del self._in[:n]
        return out

    def close(self) -> None:
        self.closed = True

    def __repr__(self) -> str:
        return f"CarriedEndpoint({self.path})"


class Carriage:
    """A participant's carried devices by their place in its HELLO's lists: what its TICKs carry,
    where its DONEs' bytes go.  ``endpoints``: {device: :class:`CarriedEndpoint`}."""

    def __init__(self, endpoints, reads, writes) -> None:
        self.into = [(d, endpoints[d]) for d in reads if d in endpoints]
        self.out_of = [(j, endpoints[d]) for j, d in enumerate(writes) if d in endpoints]

    def tick_data(self, counts) -> bytes:
        """The TICK's bytes ({device: count} as the TICK says); ValueError if a count is not its bytes'."""
        parts = []
        for dev, ep in self.into:
            parts.append(ep.take())
            if len(parts[-1]) != counts.get(dev, 0):
                raise ValueError(f"{len(parts[-1])} bytes to carry into {dev!r}, its count says {counts.get(dev, 0)}")
        return b"".join(parts)

    def done_data(self, counts, data: bytes) -> None:
        """Share a DONE's bytes out by its counts; ValueError if they are not the counts' sum."""
        want = sum(counts[j] for j, _ in self.out_of)
        if len(data) != want:
            raise ValueError(f"DONE carries {len(data)} device bytes, its counts say {want}")
        at = 0
        for j, ep in self.out_of:
            ep.put(data[at:at + counts[j]])
            at += counts[j]
