"""The floor of the mocap-to-actuator chain in lockstep SITL, from the params alone.

    python -m tools.latency_floor [--links default] [--sensors default] [--channels 6]

What sitl/latency.py measures is, for one mocap capture, the time until the servo controller
has the first actuator frame computed from the setpoint that answers it.  With no queueing
anywhere the chain is (each term from the params; the terms are printed):

1. ``mocap``: the OptiTrack's latency (sensors ``mocap.latency``);
2. ``ground_phase``: the wait for the ground's 120 Hz tick after the sample is published (the
   world publishes at the first physics step at or after capture + latency; the mean over one
   second of the two schedules);
3. ``uplink_uart``: the setpoint frame (MAVLink 2, signed, payload at its full length) through
   the ground's UART into its XBee; ``packetization``: the XBee's RO character times of silence;
   ``air``: the packet's air time plus ``air_latency`` (the MAC time holds the channel only);
   ``downlink_uart``: the frame out of the far XBee's UART into the firmware;
4. ``firmware_phase``: half the firmware's period (the frame lands at a uniformly spread phase
   of its 300 Hz cycle);
5. ``servo_frame``: the Maestro frame of ``channels`` channels on the actuator UART.
"""
from __future__ import annotations

import argparse
import math

from firmware.app import LOOP_HZ
from firmware.hal.maestro import frame_length
from params.link_schema import load_links
from params.mavlink_dialect import dialect
from params.radio_timing import BITS_PER_BYTE, RadioTiming
from params.sensor_schema import load_sensors

GROUND_HZ = 120
PHYSICS_HZ = 1200
MAVLINK2_OVERHEAD = 10 + 2 + 13   # header, CRC, signature


def _ground_phase_s(rate_hz: float, latency_s: float) -> float:
    """Mean wait from a sample's publication to the ground tick that reads it, over one second."""
    waits = []
    for k in range(int(rate_hz)):
        ready = k / rate_hz + latency_s
        published = math.ceil(ready * PHYSICS_HZ - 1e-9) / PHYSICS_HZ
        read = math.ceil(published * GROUND_HZ - 1e-9) / GROUND_HZ
        waits.append(read - ready)
    return sum(waits) / len(waits)


def floor_terms(links: str = "default", sensors: str = "default", channels: int = 6) -> dict[str, float]:
    """The chain's terms (ms) and their sum, ``floor``."""
    lk, sn = load_links(links), load_sensors(sensors)
    radio = RadioTiming.from_params(lk.radio)      # the clock sync's model of the same radio
    frame = dialect().MAVLink_arcflight_tilt_setpoint_message.unpacker.size + MAVLINK2_OVERHEAD
    uart = frame * radio.char_s
    terms = {"mocap": sn.mocap.latency,
             "ground_phase": _ground_phase_s(sn.mocap.rate, sn.mocap.latency),
             "uplink_uart": uart,
             "packetization": radio.packetization_timeout * radio.char_s,
             "air": radio.air_time_s(frame) + radio.air_latency,
             "downlink_uart": uart,
             "firmware_phase": 0.5 / LOOP_HZ,
             "servo_frame": frame_length(channels) * BITS_PER_BYTE / lk.actuators.baud + lk.actuators.latency}
    out = {k: v * 1e3 for k, v in terms.items()}
    out["floor"] = sum(out.values())
    out["setpoint_frame_bytes"] = frame
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.latency_floor", description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", default="default")
    ap.add_argument("--sensors", default="default")
    ap.add_argument("--channels", type=int, default=6)
    args = ap.parse_args(argv)
    for k, v in floor_terms(args.links, args.sensors, args.channels).items():
        print(f"{k:22s} {v:8.3f}" + ("" if k == "setpoint_frame_bytes" else " ms"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
