"""The ground bus: Zenoh configuration and session opening for every arcflight program.

Zenoh's stock configuration scouts by UDP multicast on every interface and listens on
all addresses.  The project's configuration instead

* turns multicast scouting and gossip off (nothing is discovered; endpoints are named),
* listens and connects on loopback only, unless a deployment explicitly allows remote
  endpoints (``allow_remote=True``) and names them.

Topology (star, docs/bus.md): one *hub* session listens, every other program is a
client that connects to it.  The hub is a Zenoh ``peer`` (it routes for its clients);
a session that only connects is a ``client``.  With gossip off, two peers that both
connect to a third would not hear each other, which is why the spokes are clients.

Default endpoints::

    hub:     open_session(listen=[DEFAULT_ENDPOINT])     # peer on tcp/127.0.0.1:7447
    others:  open_session()                              # client of tcp/127.0.0.1:7447

Key expressions are ``arcflight/<vehicle>/<topic>`` (:func:`key_expr`); the topics and
their binary payloads are documented, versioned, in docs/bus.md.
"""
from __future__ import annotations

import ipaddress
import json
import re
import time
from typing import Iterable

import zenoh

#: Where the hub listens and the clients connect by default (Zenoh's customary port).
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"

#: Topics of docs/bus.md (the part after ``arcflight/<vehicle>/``).
MOCAP_POSE = "mocap/pose"
SIM_TRUTH = "sim/truth"
SIM_CLOCK = "sim/clock"         # params/clock_wire.py: the real-time world's pacing anchor
BOARD_WRENCH = "board/wrench"   # params/wrench_wire.py
CAMERA_FRAME = "camera/frame"
VISION_TARGET = "vision/target"
RECORDER_READY = "recorder"      # liveliness tokens arcflight/<vehicle>/recorder/<name>: "I listen" (the logger)
RIG_ARM_STATE = "rig/arm_state"       # params/rig_wire.py
RIG_ARM_COMMAND = "rig/arm_command"   # params/rig_wire.py
RIG_KILL = "rig/kill"                 # params/rig_wire.py

_PROTOCOLS = ("tcp", "udp")
_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")


class BusError(RuntimeError):
    """A bus configuration or connection problem; the message is for a person."""


def key_expr(vehicle: str, topic: str) -> str:
    """``arcflight/<vehicle>/<topic>``; names are plain chunks (no wildcards, no empty chunks)."""
    chunks = [vehicle, *topic.split("/")]
    for chunk in chunks:
        if not _NAME.match(chunk):
            raise BusError(f"bad key chunk {chunk!r} in vehicle {vehicle!r} / topic {topic!r}: "
                           "use letters, digits, '_' and '-' only")
    return "arcflight/" + "/".join(chunks)


def _check_endpoint(endpoint: str, allow_remote: bool) -> str:
    """``tcp/<host>:<port>`` or ``udp/...``; the host must be loopback unless allow_remote."""
    proto, sep, rest = endpoint.partition("/")
    address = rest.split("?", 1)[0].split("#", 1)[0]
    host, colon, port = address.rpartition(":")
    if not sep or proto not in _PROTOCOLS or not colon or not port.isdigit() or int(port) > 65535:
        raise BusError(f"bad endpoint {endpoint!r}: expected e.g. {DEFAULT_ENDPOINT!r} "
                       f"(protocol one of {list(_PROTOCOLS)})")
    if allow_remote:
        return endpoint
    host = host.strip("[]")
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    if not loopback:
        raise BusError(f"endpoint {endpoint!r} is not on loopback; SITL, tests and CI send nothing "
                       "beyond 127.0.0.1 (a real deployment passes allow_remote=True)")
    return endpoint


def zenoh_config(listen: Iterable[str] = (), connect: Iterable[str] = (), *,
                 mode: str | None = None, allow_remote: bool = False) -> zenoh.Config:
    """A Zenoh config with scouting (multicast and gossip) off and exactly these endpoints.

    ``mode`` defaults to ``peer`` for a session that listens (a hub) and ``client`` for one
    that only connects.  Every endpoint must be on loopback unless ``allow_remote``.
    """
    listen = [_check_endpoint(e, allow_remote) for e in listen]
    connect = [_check_endpoint(e, allow_remote) for e in connect]
    if not listen and not connect:
        raise BusError("a session needs at least one endpoint to listen on or connect to")
    mode = mode or ("peer" if listen else "client")
    if mode not in ("peer", "client"):
        raise BusError(f"mode {mode!r} must be 'peer' or 'client'")
    if mode == "client" and listen:
        raise BusError("a client session cannot listen; use mode='peer' for the hub")
    cfg = zenoh.Config()
    for key, value in (("mode", mode),
                       ("scouting/multicast/enabled", False),
                       ("scouting/gossip/enabled", False),
                       ("listen/endpoints", listen),
                       ("connect/endpoints", connect)):
        cfg.insert_json5(key, json.dumps(value))
    return cfg


def open_session(listen: Iterable[str] | None = None, connect: Iterable[str] | None = None, *,
                 mode: str | None = None, allow_remote: bool = False) -> zenoh.Session:
    """Open a Zenoh session with :func:`zenoh_config`; with no endpoints, a client of the hub.

    Close it with ``session.close()``.  Raises :class:`BusError` if it cannot open (for a
    client: no hub listening at the endpoint).
    """
    if listen is None and connect is None:
        connect = [DEFAULT_ENDPOINT]
    listen, connect = list(listen or ()), list(connect or ())
    cfg = zenoh_config(listen, connect, mode=mode, allow_remote=allow_remote)
    try:
        return zenoh.open(cfg)
    except zenoh.ZError as exc:
        hint = "" if listen else " (is the hub running?)"
        raise BusError(f"cannot open a Zenoh session (listen={listen}, connect={connect}): "
                       f"{str(exc).split(' at ')[0]}{hint}") from None


def declare_publisher(session: zenoh.Session, vehicle: str, topic: str, *, record: bool = False) -> zenoh.Publisher:
    """A publisher on ``arcflight/<vehicle>/<topic>``, blocking under congestion (Zenoh's default
    drops samples when a subscriber lags, which loses log data and makes two runs of one seed
    differ; a dead subscriber does not block).

    Express (not batched: sensor latency) unless ``record``: a topic that only the logger and
    people watch (docs/bus.md, "Express and batched topics") is handed to Zenoh's transmit thread,
    which batches what queues up: ~2 us a put in the caller instead of an express put's own TCP
    send (~25 us, and a wake-up of the hub) on a loop's critical path."""
    return session.declare_publisher(key_expr(vehicle, topic), express=not record,
                                     congestion_control=zenoh.CongestionControl.BLOCK)


def wait_for_tokens(session: zenoh.Session, keys: Iterable[str], timeout_s: float) -> list[str]:
    """Wait until a liveliness token is declared on each key (another session's "I am subscribed":
    it declares the token after its subscriber, on the same link, so once the token is seen here the
    subscription is too); returns the keys still missing after ``timeout_s`` (empty: all there)."""
    missing = list(keys)
    deadline = time.monotonic() + timeout_s
    while missing:
        missing = [k for k in missing if not list(session.liveliness().get(k, timeout=0.2))]
        if not missing or time.monotonic() > deadline:
            break
    return missing
