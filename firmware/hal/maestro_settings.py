"""The Pololu Maestro's own settings for a vehicle: what the controller must do alone when the firmware stops.

The compact serial protocol sets targets; it cannot change a Maestro's settings.  Two of them
are the vehicle's last line of defence when the firmware dies or hangs (Pololu Maestro Servo
Controller User's Guide, "Serial Settings" and "Errors"): the **serial timeout** -- an error
when no valid command has arrived for that long (0.01 s resolution; 0, the factory setting,
disables it) -- and each channel's **home** ("on startup or error": Off, Ignore, or Go to a
target).  On any error the Maestro sends every channel home.  Without the timeout a Maestro
holds the last pulses forever: the motors keep hover thrust while the vehicle tumbles.

The settings live in the device and are written over USB by Pololu's Maestro Control Center
or by its command-line tool from the settings file this module writes::

    python -m firmware.hal.maestro_settings --vehicle hquad --out maestro-hquad.xml
    UscCmd --configure maestro-hquad.xml

For a vehicle: serial timeout :data:`SERIAL_TIMEOUT_S` (30 cycles of the 300 Hz loop); the ESC
channels 0..3 home at ``rotors.esc.pwm_min`` (motors off, a pulse the ESCs keep armed on); the
servo channels (arms 4, 5, manipulator 6) Ignore: they hold; min/max on the device's 16 us grid
around the firmware's pulse ranges; a 3 ms servo period (333 Hz, the Mini Maestro's fastest, so
that the 300 Hz loop's ESC commands are not held back by a 20 ms default period; the ESCs and
the digital servos must accept it); a TTL UART at a fixed baud rate.  A vector-thrust vehicle
(firmware/vt_outputs.py): its n ESCs on channels 0..n-1 home at motors off, its 2n tilt servos
(alpha_1..n, beta_1..n) Ignore, on the smallest Mini Maestro with 3n channels.

What the firmware sends itself: a Set Multiple Targets frame every cycle, which keeps the timeout
from firing while it runs, and Go Home (:data:`firmware.hal.maestro.GO_HOME`) when it stops
(Ctrl-C, SIGTERM).  After a SIGKILL or a hang only the serial timeout is left, so the repo ships
this file for each vehicle (``params/maestro/<vehicle>.xml``), SITL's Maestro is configured from
it, and a test checks that it is this module's output.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from params import ParamError, load_vehicle
from params.link_schema import DEFAULT_ACTUATOR_BAUD, actuator_baud

SERIAL_TIMEOUT_S = 0.10
"""The Maestro's serial timeout: long against a cycle (3.3 ms) and a scheduling hiccup, short against a
tumble at hover thrust."""
CHANNELS = 12                       # Mini Maestro 12
SERVO_PERIOD_QUS = 4 * 3000         # 3 ms
_GRID_QUS = 64                      # min and max are stored in units of 16 us
_HEADER = "<!--Pololu Maestro servo controller settings file, http://www.pololu.com/catalog/product/1350-->"


def _wired(vehicle) -> tuple[int, list[tuple[str, bool, float, float]]]:
    """(the Maestro's channel count, its wired channels from 0: (name, is_esc, pwm_min, pwm_max) in s)."""
    esc = vehicle.rotors.esc
    if vehicle.get("family", "hquad") == "vector_thrust":      # n ESCs, n alpha, n beta (firmware/vt_outputs.py)
        from ..vt_outputs import maestro_for
        n, s = vehicle.geometry.arms, vehicle.tilt.servo
        servos = [(f"{axis}{i + 1}", False, s.pwm_min, s.pwm_max) for axis in ("alpha", "beta") for i in range(n)]
        return maestro_for(vehicle), [(f"esc{i + 1}", True, esc.pwm_min, esc.pwm_max) for i in range(n)] + servos
    servo = vehicle.arms.servo
    servos = 0 if "pwm_min" not in servo else (3 if vehicle.get("manipulator") is not None else 2)  # rig quad: 0
    names = ("arm_alpha", "arm_beta", "manipulator")[:servos]
    return CHANNELS, ([(f"esc{i + 1}", True, esc.pwm_min, esc.pwm_max) for i in range(4)]
                      + [(name, False, servo.pwm_min, servo.pwm_max) for name in names])


def settings_xml(vehicle, serial_timeout_s: float = SERIAL_TIMEOUT_S, baud: int | None = None) -> str:
    """The settings file for ``vehicle`` (a loaded vehicle tree), in the Maestro Control Center's format:
    the H-quad's channels 0..3 the ESCs, then the arm servos and the manipulator's when the vehicle has
    them; a vector-thrust vehicle's n ESCs, then its n alpha and n beta servos, on the smallest Mini
    Maestro with 3n channels.  ``baud``: the UART's fixed rate (default: the vehicle file's actuators.baud,
    else 115200)."""
    baud = baud or actuator_baud(vehicle) or DEFAULT_ACTUATOR_BAUD
    units = round(serial_timeout_s / 0.01)
    if not 1 <= units <= 65535:
        raise ValueError(f"serial timeout {serial_timeout_s} s is not in [0.01, 655.35] s")
    channels, wired = _wired(vehicle)

    def span(lo_s: float, hi_s: float) -> tuple[int, int]:
        return (_GRID_QUS * math.floor(4e6 * lo_s / _GRID_QUS + 1e-9),
                _GRID_QUS * math.ceil(4e6 * hi_s / _GRID_QUS - 1e-9))
    rows = []
    for ch in range(channels):
        if ch < len(wired):         # an ESC: home at its motors-off pulse; a servo: holds
            name, is_esc, pwm_min, pwm_max = wired[ch]
            home_mode, home = ("Goto", round(4e6 * pwm_min)) if is_esc else ("Ignore", 0)
            lo, hi = span(pwm_min, pwm_max)
        else:                       # unused: the factory setting
            name, home_mode, home, lo, hi = "", "Off", 0, 3968, 8000
        rows.append(f'    <Channel name="{name}" mode="Servo" min="{lo}" max="{hi}" homemode="{home_mode}" '
                    f'home="{home}" speed="0" acceleration="0" neutral="6000" range="1905" />')
    return "\n".join([
        _HEADER,
        '<UscSettings version="1">',
        "  <NeverSuspend>false</NeverSuspend>",
        "  <SerialMode>UART_FIXED_BAUD_RATE</SerialMode>",
        f"  <FixedBaudRate>{baud}</FixedBaudRate>",
        f"  <SerialTimeout>{units}</SerialTimeout>",
        "  <EnableCrc>false</EnableCrc>",
        "  <SerialDeviceNumber>12</SerialDeviceNumber>",
        "  <SerialMiniSscOffset>0</SerialMiniSscOffset>",
        f'  <Channels MiniMaestroServoPeriod="{SERVO_PERIOD_QUS}" ServoMultiplier="1">',
        *rows,
        "  </Channels>",
        "  <Sequences />",
        '  <Script ScriptDone="true" />',
        "</UscSettings>",
        ""])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m firmware.hal.maestro_settings",
                                 description="write the Maestro settings file of a vehicle "
                                             "(load it with: UscCmd --configure FILE)")
    ap.add_argument("--vehicle", default="hquad", help="vehicle file or name (params/vehicles/)")
    ap.add_argument("--baud", type=int, help="the UART's fixed baud rate (firmware --actuators-baud; default: "
                                             "the vehicle file's actuators.baud, else 115200)")
    ap.add_argument("--timeout", type=float, default=SERIAL_TIMEOUT_S, help="serial timeout, s")
    ap.add_argument("--out", type=Path, help="file to write (default: stdout)")
    args = ap.parse_args(argv)
    try:
        text = settings_xml(load_vehicle(args.vehicle), args.timeout, args.baud)
        if args.out is None:
            sys.stdout.write(text)
        else:
            args.out.write_text(text)
    except (ParamError, ValueError, OSError) as exc:   # ParamError is a ValueError
        print(f"maestro_settings: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
