"""Schema of the serial-link files (``params/links/*.yaml``) and their loader.

A links file describes the three emulated serial links of SITL:

* ``radio``: the XBee 802.15.4 pair in transparent mode between ground and
  firmware (MAVLink 2), modelled per direction by :class:`sitl.link_models.XBeeRadio`;
* ``flight_controller``: the Pixhawk's UART carrying the AHRS stream to the
  companion computer, a plain wire (:class:`sitl.link_models.UartWire`);
* ``actuators``: the UART from the companion computer to the servo/ESC
  controller (Pololu Maestro compact protocol), a plain wire.

Every number is a ``{value, unit, source}`` quantity.  Rates are integers in
``baud``; the air rate of the radio is written in ``baud`` too, meaning bit/s
(the loader has no bit/s unit; on a binary channel the two coincide).

The actuator UART belongs to the vehicle as much as to the link: a vehicle file may state its Maestro's
baud rate (``actuators.baud``, the vector-thrust family: vt6's 39-byte frame at 300 Hz needs more than
115200 baud), and :func:`load_links` with that vehicle then times the actuator link's bytes at it.
"""
from __future__ import annotations

from pathlib import Path

from .loader import ParamError, Qty, Str, Tree, load, resolve

DEFAULT_ACTUATOR_BAUD = 115200      # params/links/default.yaml's actuator link, for a vehicle that states none
_BAUD = Qty("baud", 300.0, 20e6, integer=True)
_UART = {
    "baud": _BAUD,
    "latency": Qty("s", 0.0, 1.0),
}
_XBEE = {
    "uart_baud": _BAUD,
    "buffer": Qty("B", 1.0, 65536.0, integer=True),
    "packet_size": Qty("B", 1.0, 65536.0, integer=True),
    "packetization_timeout": Qty("1", 0.0, 255.0, integer=True),
    "air_rate": Qty("bit/s", 1000.0, 1e9, integer=True),
    "air_overhead": Qty("B", 0.0, 1024.0, integer=True),
    "mac_time": Qty("s", 0.0, 1.0),
    "air_latency": Qty("s", 0.0, 10.0),
    "p_loss": Qty("1", 0.0, 1.0),
    "ber": Qty("1", 0.0, 0.5),
}
LINKS = {
    "schema": Str(choices=("arcflight.links/1",)),
    "radio": _XBEE,
    "flight_controller": _UART,
    "actuators": _UART,
}


def actuator_baud(vehicle: Tree) -> int | None:
    """The baud rate of the vehicle's actuator UART (its Maestro's fixed rate), None if its file states none."""
    section = vehicle.get("actuators")
    return None if section is None else int(section.baud)


def load_links(path: str | Path = "default", vehicle: Tree | None = None) -> Tree:
    """Load and validate a links file (a path, or a bare name under params/links/); with ``vehicle``, the
    actuator link at the vehicle's :func:`actuator_baud` when its file states one."""
    p = resolve(path, "links")
    links = load(p, LINKS)
    radio = links.radio
    if radio.packet_size > radio.buffer:
        raise ParamError(f"{p}: radio.packet_size: {radio.packet_size:g} B cannot exceed "
                         f"the radio buffer ({radio.buffer:g} B)")
    baud = None if vehicle is None else actuator_baud(vehicle)
    if baud is not None:
        actuators = Tree(dict(links.actuators, baud=float(baud)), "actuators")
        links = Tree(dict(links, actuators=actuators))
    return links
