"""The ground's MAVLink UDP endpoint for standard tools (MAVSDK, MAVProxy, QGroundControl).

Like PX4 SITL, each link is a UDP socket bound on 127.0.0.1 that always sends to its own
default remote port (14550 for a GCS, 14540 for an API client: a GCS there may only listen),
and also to whoever else it heard in the last ``peer_timeout_s`` (so a client may also connect
to the bound port, udpout-style); a new sender never takes a link's stream away from its
listener.  Messages are routed as PX4's ``Mavlink::forward_message`` does: a well-formed message
(its CRC checked) that is not addressed to this vehicle alone goes byte-for-byte to each other
link on which its target system was seen (a broadcast -- target 0 or no target, e.g. a GCS
heartbeat -- to each link on which anyone was seen); a message claiming this vehicle's own
system id comes from no client of ours and is dropped.  What is for the vehicle goes
to :class:`~ground.gcs.px4_persona.Px4Persona`; its replies go back to the sender, its
STATUSTEXTs to everyone.  Telemetry streams per link at the persona's default rates, changed by
SET_MESSAGE_INTERVAL on that link.

A link that listens beyond loopback requires MAVLink 2 signing (DESIGN.md, "Security";
ground/endpoint_signing.py): every frame it sends is signed with the endpoint's key, and a message it
receives unsigned, wrongly signed or replayed is dropped and counted (GCS_REJECT) before it is
routed or acted on.  On loopback a link is unsigned, as PX4 SITL's (MAVSDK has no signing), unless
its :class:`LinkConfig` asks for signing.  :class:`GcsListen` is what a program's options say:
the ports, the host the links bind and the signing key.

Nothing here reads a clock: :meth:`GcsEndpoint.poll` takes `now`; :class:`PollThread` is the
small helper that calls it (and e.g. a simulated backend's step) from a thread at a fixed rate, for
when the ground loop does not drive it itself.
"""
from __future__ import annotations

import logging
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from ground.endpoint_signing import EndpointSigning, is_loopback, link_signing
from ground.gcs.backend import VehicleBackend
from ground.gcs.config import PersonaConfig
from ground.gcs.px4_persona import Px4Persona
from ground.gcs.telemetry import DEFAULT_RATES_HZ

log = logging.getLogger("ground.gcs")

GCS_PORT = 14550        # QGroundControl / MAVProxy listen here
API_PORT = 14540        # MAVSDK: udpin://127.0.0.1:14540
MAX_PEERS = 8           # addresses a link answers besides its default remote


@dataclass(frozen=True)
class LinkConfig:
    """One UDP link: bound on (host, bind_port) (0 = any free port), default remote port.

    ``signing``: None requires MAVLink 2 signing when ``host`` is beyond loopback; True or False
    requires it or not whatever the host (ground/endpoint_signing.link_signing)."""
    name: str
    remote_port: int
    bind_port: int = 0
    host: str = "127.0.0.1"
    signing: bool | None = None

    @property
    def remote_host(self) -> str:
        """Where the default remote is: the bound host, or loopback for a wildcard bind (0.0.0.0)."""
        return "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host


@dataclass(frozen=True)
class GcsListen:
    """A program's endpoint options: the default remote ports (GCS, API client), the host both links
    bind, and the signing key (32 bytes; required beyond loopback: ValueError here, where a program's
    options are checked, not when its endpoint opens)."""
    ports: tuple[int, int] = (14550, 14540)
    host: str = "127.0.0.1"
    signing_key: bytes | None = field(default=None, repr=False)

    def __post_init__(self):
        if len(self.ports) != 2 or not all(0 < p < 65536 for p in self.ports):
            raise ValueError(f"GCS ports: two UDP ports (GCS, API client), got {self.ports}")
        if not is_loopback(self.host) and self.signing_key is None:
            raise ValueError(f"a GCS endpoint listening on {self.host} (beyond loopback) requires MAVLink 2 "
                             f"signing: give it --gcs-signing-key, or listen on 127.0.0.1")

    def links(self) -> tuple[LinkConfig, LinkConfig]:
        return (LinkConfig("gcs", self.ports[0], host=self.host), LinkConfig("api", self.ports[1], host=self.host))


#: PX4 SITL's layout: GCS link bound on 18570 -> 14550, API/offboard link 14580 -> 14540.
PX4_SITL_LINKS = (LinkConfig("gcs", GCS_PORT, 18570), LinkConfig("api", API_PORT, 14580))


class _Link:
    def __init__(self, cfg: LinkConfig, sysid: int, compid: int, peer_timeout_s: float,
                 signing: EndpointSigning | None = None):
        self.cfg = cfg
        self.signing = signing
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((cfg.host, cfg.bind_port))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.peers: dict[tuple[str, int], float] = {}       # address -> last heard
        self.peer_timeout_s = peer_timeout_s
        self.seen: set[tuple[int, int]] = set()             # (system, component) heard on this link
        self.rates: dict[int, float] = dict(DEFAULT_RATES_HZ)
        self.next_due: dict[int, float] = {}

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def destinations(self, now: float) -> list[tuple[str, int]]:
        """The default remote (a listen-only GCS's port) and every address heard from recently."""
        for addr in [a for a, t in self.peers.items() if now - t > self.peer_timeout_s]:
            del self.peers[addr]
        default = (self.cfg.remote_host, self.cfg.remote_port)
        return [default, *(a for a in self.peers if a != default)]

    def hear(self, addr, now: float) -> None:
        self.peers[addr] = now
        if len(self.peers) > MAX_PEERS:                     # a flood of source ports: keep the newest
            del self.peers[min(self.peers, key=self.peers.get)]

    def has_seen(self, system: int, component: int) -> bool:
        """PX4's component_was_seen: a broadcast needs anyone seen here; else that system (and component)."""
        if system == 0:
            return bool(self.seen)
        return any(s == system and component in (0, c) for s, c in self.seen)

    def send_bytes(self, buf: bytes, addrs) -> None:
        """``buf`` to each of ``addrs``, signed first on a signing link (a routed frame signed by its
        sender goes as it came)."""
        if self.signing is not None:
            buf = self.signing.sign(buf)
        for addr in addrs:
            try:
                self.sock.sendto(buf, addr)
            except OSError as e:       # nobody listening yet (ICMP refused) or buffer full
                log.debug("%s: send to %s failed: %s", self.cfg.name, addr, e)

    def pack(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def receive(self, limit: int):
        """Up to `limit` datagrams as (data, address)."""
        for _ in range(limit):
            try:
                yield self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:      # the ICMP of an earlier send; the socket is fine
                continue


class GcsEndpoint:
    """MAVLink UDP endpoint presenting `backend` as a PX4 autopilot; drive it with :meth:`poll`."""

    def __init__(self, backend: VehicleBackend, links=PX4_SITL_LINKS,
                 config: PersonaConfig = PersonaConfig(), peer_timeout_s: float = 5.0,
                 signing_key: bytes | None = None):
        """``signing_key``: the links' MAVLink 2 key (ValueError for a link that requires signing
        without one); each link signs as its own link id (1, 2, ...)."""
        signing = [link_signing(c.host, signing_key, i + 1, mavlink.mavlink_map, require=c.signing)
                   for i, c in enumerate(links)]            # all checked before a socket is bound
        self.persona = Px4Persona(backend, config)
        self.links = [_Link(c, config.sysid, config.compid, peer_timeout_s, s) for c, s in zip(links, signing)]
        self._waiting: list[tuple] = []      # (link, address, pending, finish): answers the vehicle owes

    @property
    def ports(self) -> dict[str, int]:
        """Bound port of each link, by name."""
        return {lk.cfg.name: lk.port for lk in self.links}

    def close(self) -> None:
        for lk in self.links:
            lk.sock.close()

    def poll(self, now: float, max_datagrams: int = 256) -> None:
        """Receive and answer what arrived, apply the time rules, send due telemetry."""
        for lk in self.links:
            for data, addr in lk.receive(max_datagrams):
                try:
                    msgs = lk.mav.parse_buffer(data) or ()
                except Exception:                # pymavlink raises for some malformed frames
                    self.persona.counters.rejected += 1
                    continue
                for msg in msgs:
                    if msg.get_type() == "BAD_DATA":
                        continue
                    if lk.signing is not None and lk.signing.accept(msg):
                        self.persona.counters.rejected += 1     # unsigned, wrongly signed or replayed
                        continue
                    if msg.get_srcSystem() in (0, self.persona.config.sysid):
                        self.persona.counters.rejected += 1     # not a client: a spoof of this vehicle
                        continue
                    lk.hear(addr, now)
                    lk.seen.add((msg.get_srcSystem(), msg.get_srcComponent()))
                    self._dispatch(lk, addr, msg, now)
        self._answer_waiting(now)
        self._send_all(self.persona.tick(now).to_all, now)
        self._stream(now)

    def _answer_waiting(self, now: float) -> None:
        """The final answers (COMMAND_ACK, PARAM_VALUE) of what the vehicle has answered since."""
        still = []
        for link, addr, pending, finish in self._waiting:
            outcome = pending.outcome()
            if outcome is None:
                still.append((link, addr, pending, finish))
                continue
            reply = finish(outcome)
            for m in reply.to_sender:
                link.send_bytes(link.pack(m), [addr])
            self._send_all(reply.to_all, now)
        self._waiting = still

    def _dispatch(self, link: _Link, addr, msg, now: float) -> None:
        for_vehicle = self.persona.is_for_vehicle(msg)
        target = getattr(msg, "target_system", 0)
        if target != self.persona.config.sysid:          # route, as PX4's forward_message
            raw = bytes(msg.get_msgbuf())
            component = getattr(msg, "target_component", 0)
            for other in self.links:
                if other is not link and other.has_seen(target, component):
                    other.send_bytes(raw, other.destinations(now))
        if not for_vehicle:
            return
        reply = self.persona.handle(msg, now)
        self._waiting += [(link, addr, pending, finish) for pending, finish in reply.later]
        for m in reply.to_sender:
            link.send_bytes(link.pack(m), [addr])
        self._send_all(reply.to_all, now)
        for msg_id, rate in reply.rates.items():
            link.rates[msg_id] = DEFAULT_RATES_HZ[msg_id] if rate is None else rate
            link.next_due.pop(msg_id, None)

    def _send_all(self, msgs, now: float) -> None:
        for m in msgs:
            for lk in self.links:
                lk.send_bytes(lk.pack(m), lk.destinations(now))

    def _stream(self, now: float) -> None:
        status = None
        for lk in self.links:
            for msg_id, rate in lk.rates.items():
                if rate <= 0.0:
                    continue
                due = lk.next_due.get(msg_id, now)
                if now < due:
                    continue
                period = 1.0 / rate
                lk.next_due[msg_id] = due + period if now - due < period else now + period
                if status is None:
                    status = self.persona.backend.status()
                for m in self.persona.build(msg_id, now, status):
                    lk.send_bytes(lk.pack(m), lk.destinations(now))


class PollThread:
    """Calls each step(now) in turn at `rate_hz` from a daemon thread (now = clock()).

    A step that raises stops the thread; :meth:`stop` re-raises its exception."""

    def __init__(self, *steps: Callable[[float], object], rate_hz: float = 200.0,
                 clock: Callable[[], float] = time.monotonic):
        self.steps, self.period, self.clock = steps, 1.0 / rate_hz, clock
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs-poll", daemon=True)
        self.error: BaseException | None = None

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                now = self.clock()
                for step in self.steps:
                    step(now)
                self._stop.wait(max(0.0, now + self.period - self.clock()))
        except BaseException as e:     # surfaced by stop()
            log.exception("poll step failed")
            self.error = e

    def start(self) -> "PollThread":
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout)
        if self.error is not None:
            raise self.error

    def __enter__(self) -> "PollThread":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
