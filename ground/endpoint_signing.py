"""MAVLink 2 signing for one UDP link of the GCS endpoint (ground/gcs): the policy and the per-link check.

DESIGN.md ("Security"): the endpoint is unsigned on loopback by default, as PX4 SITL is (MAVSDK has no
signing), and requires signing when it listens beyond loopback, where QGroundControl and MAVProxy sign.
:func:`link_signing` is that rule for one link; :class:`EndpointSigning` does the work on the frames
the endpoint's pymavlink parser and packer already handle, with the radio's rules
(:class:`firmware.mavlink_codec.Signing`: signature, per-stream timestamps, the one-minute window of a
new stream; only RADIO_STATUS unsigned):

* :meth:`EndpointSigning.accept` on each parsed message: "" to take it, else the verdict (the
  message is dropped and counted in ``rejected``);
* :meth:`EndpointSigning.sign` on each packed frame before it is sent: the frame signed.

ground/gcs/endpoint.py gives each link the :func:`link_signing` of its host (``GcsEndpoint(signing_key=...)``).

MAVProxy and QGroundControl make their key from a passphrase (SHA-256 of it: MAVProxy's
``signing setup PASSPHRASE``, ``~/.mavproxy/signing.keys``): :func:`key_from_passphrase`.
"""
from __future__ import annotations

import hashlib
import ipaddress
import time
from collections import Counter
from typing import Callable

from firmware.mavlink_codec import Frame, Signing, sign_frame


def is_loopback(host: str) -> bool:
    """``host`` (an address or "localhost") is on the loopback interface only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy and QGroundControl derive from a signing passphrase (SHA-256 of it)."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


class EndpointSigning:
    """Signing on one UDP link: every frame out signed, every message in checked (see the module docstring).

    ``crc_extra``: message id -> CRC_EXTRA of the endpoint's dialect (its ``mavlink_map``), to re-seal
    the header of what pymavlink packed unsigned."""

    def __init__(self, key: bytes, link_id: int, mavlink_map: dict, clock: Callable[[], float] = time.time):
        self.signing = Signing(key, link_id, clock)
        self._crc_extra = {msg_id: cls.crc_extra for msg_id, cls in mavlink_map.items()}
        self.rejected: Counter = Counter()

    def accept(self, msg) -> str:
        """"" if the parsed pymavlink message may be acted on (and routed); else why not (counted)."""
        h = msg.get_header()                  # a MAVLink 1 header has incompat_flags 0: unsigned
        frame = Frame(msg.get_msgId(), b"", (h.incompat_flags, h.compat_flags, h.mlen, h.seq, h.srcSystem,
                                             h.srcComponent), bytes(msg.get_msgbuf()))
        verdict = self.signing.check(frame)
        if verdict:
            self.rejected[verdict] += 1
        return verdict

    def sign(self, frame: bytes) -> bytes:
        """A frame the endpoint packed (unsigned MAVLink 2), signed; an already signed one (routed) as it is."""
        if frame[0] != 0xFD or frame[2] & 0x01:
            return frame
        msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
        return sign_frame(frame, self._crc_extra[msg_id], self.signing)


def link_signing(host: str, key: bytes | None, link_id: int, mavlink_map: dict, *, require: bool | None = None,
                 clock: Callable[[], float] = time.time) -> EndpointSigning | None:
    """The signing of a link bound on ``host``: None (unsigned) on loopback unless ``require``; required
    beyond loopback unless ``require`` is False (explicitly open); ValueError if required without a key."""
    required = (not is_loopback(host)) if require is None else require
    if not required:
        return None
    if key is None:
        raise ValueError(f"a GCS link listening on {host} (beyond loopback) requires MAVLink 2 signing: "
                         f"give it a signing key, or bind 127.0.0.1")
    return EndpointSigning(key, link_id, mavlink_map, clock)
