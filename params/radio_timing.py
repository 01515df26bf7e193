"""The radio's transit time for a burst of bytes, from its configuration alone (no loss, no queueing).

One direction of the XBee pair in transparent mode (the links file's ``radio`` section, as
docs/radio.md configures the real radios): the sender writes a burst of ``burst`` bytes at once;
they cross its UART into the radio one character (10 bits) apart; a packet of up to
``packet_size`` bytes leaves when the channel is free and either that many bytes wait or the UART
has been silent for ``packetization_timeout`` characters (the XBee's RO); it holds the channel
for its air time ``(n + air_overhead) * 8 / air_rate`` plus ``mac_time``, reaches the far radio
``air_latency`` after its air time, and the far radio serialises it out of its UART in order.

:meth:`RadioTiming.transit_s` is the time from the write until byte ``end`` of the burst has left
the far UART.  It is the same device as sitl's event-driven emulator (sitl/link_models.XBeeRadio),
in closed form for one burst on an idle radio: tests/test_radio_timing.py checks the two against
each other.  The ground's clock sync models the TIMESYNC request's uplink with it
(ground/clock_sync.py), and tools/latency_floor.py the setpoint's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .loader import Tree

BITS_PER_BYTE = 10          # UART: start, 8 data, stop


@dataclass(frozen=True)
class RadioTiming:
    uart_baud: int
    packet_size: int = 100
    packetization_timeout: int = 3       # characters of silence (RO)
    air_rate: int = 250_000              # bit/s
    air_overhead: int = 17               # bytes of each packet's PHY and MAC framing
    mac_time: float = 0.0                # s the channel stays held after the air time
    air_latency: float = 0.0             # s from the end of the air time to the far UART

    @classmethod
    def from_params(cls, radio: Tree) -> "RadioTiming":
        """From the ``radio`` section of a links file (params/link_schema.py)."""
        return cls(uart_baud=int(radio.uart_baud), packet_size=int(radio.packet_size),
                   packetization_timeout=int(radio.packetization_timeout), air_rate=int(radio.air_rate),
                   air_overhead=int(radio.air_overhead), mac_time=float(radio.mac_time),
                   air_latency=float(radio.air_latency))

    @property
    def char_s(self) -> float:
        """One UART character, s."""
        return BITS_PER_BYTE / self.uart_baud

    def air_time_s(self, n: int) -> float:
        """Air time of a packet of ``n`` payload bytes, s."""
        return (n + self.air_overhead) * 8 / self.air_rate

    def transit_s(self, burst: int, end: int | None = None) -> float:
        """Seconds from writing ``burst`` bytes at once into an idle radio until byte ``end`` (1-based;
        default the last) leaves the far radio's UART."""
        end = burst if end is None else end
        if not 1 <= end <= burst:
            raise ValueError(f"byte {end} is not in a burst of {burst}")
        c = self.char_s
        channel_free = far_uart_free = 0.0
        sent = 0                                      # bytes already in packets
        while True:
            if not self.packetization_timeout:        # RO = 0: whatever has arrived, at once
                ready = (sent + 1) * c
            elif sent + self.packet_size <= burst:    # a full packet's last byte, else the silence after the burst
                ready = (sent + self.packet_size) * c
            else:
                ready = (burst + self.packetization_timeout) * c
            start = max(channel_free, ready)
            arrived = min(burst, math.floor(start / c + 1e-9))
            n = min(self.packet_size, arrived - sent)
            air = self.air_time_s(n)
            channel_free = start + air + self.mac_time
            out = max(start + air + self.air_latency, far_uart_free)
            far_uart_free = out + n * c
            if end <= sent + n:
                return out + (end - sent) * c
            sent += n
