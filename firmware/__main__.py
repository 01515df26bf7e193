"""python -m firmware: the onboard flight program (companion computer / MCU), unchanged on hardware and in SITL.

The radio is MAVLink 2 signed: the key is --signing-key (default ~/.config/arcflight/signing.key,
made by `arcflight signing init`, mode 0600); frames that are unsigned, wrongly signed or replayed
are dropped and counted (docs/radio.md, "Signing").  --unsigned runs the radio without (bench only).

examples:
  # on the vehicle: Pixhawk on ttyAMA0, XBee on ttyUSB0, Maestro on ttyACM0, real time
  python -m firmware --vehicle hquad --fc /dev/ttyAMA0 --radio /dev/ttyUSB0 --actuators /dev/ttyACM0 \\
      --params-file /var/lib/arcflight/params.json --rt-priority 80 --cpu 1
  # in SITL (make sitl starts it like this), time from the simulator, the run's own key
  python -m firmware --vehicle hquad --fc /dev/pts/3 --radio /dev/pts/6 --actuators /dev/pts/4 \\
      --lockstep 127.0.0.1:4560 --signing-key runs/<run>/signing.key
  # in SITL with the devices' bytes carried in the lockstep frames (python -m sitl --carry: no ptys)
  python -m firmware --vehicle hquad --fc lockstep:fc --radio lockstep:radio --actuators lockstep:actuators \\
      --lockstep 127.0.0.1:4560 --signing-key runs/<run>/signing.key
  # before starting it (the deployed unit does this): devices, parameters, real-time rights, loop timing
  python -m firmware --check --fc /dev/ttyAMA0 --radio /dev/ttyUSB0 --actuators /dev/ttyACM0 --rt-priority 80 --cpu 1

--check exit status: 0 ready, else the sum of 4 params, 8 a device missing, 16 a device unusable
(permission, not a tty, baud), 32 real-time priority or CPU not allowed, 64 loop timing over budget;
2 bad usage (firmware/selfcheck.py).  Run exit status: 0 done, 2 bad files or devices, 3 lockstep,
130 interrupted (Ctrl-C), 143 stopped by SIGTERM; a device failing in flight does not end the loop (it is
counted and said on the radio, firmware/app.py), and a stop sends the Maestro home (docs/actuators.md).
"""
from __future__ import annotations

import argparse
import signal
import sys
import time

from params import ParamError, load_vehicle, signing_key


def _vehicle_actuator_baud(name: str) -> int:
    """The vehicle file's actuator baud rate (params/link_schema.actuator_baud), else the default's."""
    from params.link_schema import DEFAULT_ACTUATOR_BAUD, actuator_baud
    try:
        return actuator_baud(load_vehicle(name)) or DEFAULT_ACTUATOR_BAUD
    except ParamError:               # the vehicle's own load below says what is wrong with the file
        return DEFAULT_ACTUATOR_BAUD


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m firmware", description="arcflight onboard 300 Hz loop",
                                 epilog=__doc__.split("examples:", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicle", default="hquad", help="vehicle file or name (params/vehicles/)")
    ap.add_argument("--gains", help="gains file or name (params/gains/; default: the vehicle's name); "
                                    "it must name the vehicle")
    ap.add_argument("--fc", required=True, help="serial device of the flight controller's attitude stream "
                    "(lockstep:fc in a SITL run whose world carries the devices' bytes in its lockstep frames)")
    ap.add_argument("--fc-baud", type=int, default=921600)
    ap.add_argument("--radio", required=True, help="serial device of the XBee radio")
    ap.add_argument("--radio-baud", type=int, default=115200)
    ap.add_argument("--actuators", required=True, help="serial device of the Maestro servo/ESC controller")
    ap.add_argument("--actuators-baud", type=int, help="the Maestro's UART (default: the vehicle file's "
                                                       "actuators.baud, else 115200)")
    ap.add_argument("--manipulator", action="store_true", help="the vehicle carries its 1-DOF manipulator")
    ap.add_argument("--params-file", help="where parameters persist (default: defaults only, not saved)")
    ap.add_argument("--lockstep", help="SITL lockstep address host:port: take time from the simulator")
    ap.add_argument("--rt-priority", type=int, help="SCHED_FIFO priority (real time, needs the right to)")
    ap.add_argument("--cpu", type=int, help="pin the loop to this CPU")
    ap.add_argument("--check", action="store_true", help="check devices, params, real-time rights and loop "
                    "timing with these arguments, print one line each and exit (status below)")
    ap.add_argument("--check-seconds", type=float, default=1.0, help="--check: length of the timing trial")
    signing_key.add_arguments(ap, "firmware")
    args = ap.parse_args(argv)
    if args.actuators_baud is None:
        args.actuators_baud = _vehicle_actuator_baud(args.vehicle)
    if args.check:
        from .selfcheck import run_checks
        return run_checks(args)

    from .app import LOOP_HZ, Devices, run
    from .family import parts
    from .hal.clock import LockstepClock, LockstepError, MonotonicClock, SimulationEnded
    from params.lockstep_port import carried, open_port
    from params.serial_port import SerialPortError
    from .hal.maestro_settings import SERIAL_TIMEOUT_S
    from .params_store import ParamStore, ParamStoreError
    from params.signing_key import RADIO_LINK_ID, SigningKeyError, default_key_path, open_signing
    from .mavlink_codec import Signing

    ports = []
    signing = state_file = None
    try:
        vehicle = load_vehicle(args.vehicle)
        family = parts(vehicle, args.gains)          # the vehicle family's gains, parameters, loop and outputs
        store = ParamStore(family.param_defs, args.params_file)
        fc = open_port(args.fc, args.fc_baud, "fc"); ports.append(fc)
        radio = open_port(args.radio, args.radio_baud, "radio"); ports.append(radio)
        act = open_port(args.actuators, args.actuators_baud, "actuators"); ports.append(act)
        if carried(*ports) and not args.lockstep:
            raise ValueError(f"devices carried by the lockstep link ({', '.join(carried(*ports))}) need --lockstep")
        if not args.unsigned:
            key, state_file = open_signing(args.signing_key, args.signing_state, "firmware")
            signing = Signing(key, RADIO_LINK_ID, time.time, store=state_file)
        outputs = family.actuators(act, vehicle, args.manipulator)
        if outputs.frame_bytes * 10 * LOOP_HZ > args.actuators_baud:
            raise ValueError(f"the actuator frame of {outputs.frame_bytes} B at {LOOP_HZ} Hz needs "
                             f"{outputs.frame_bytes * 10 * LOOP_HZ} baud, more than --actuators-baud "
                             f"{args.actuators_baud}")
        fw = family.firmware(vehicle, family.gains, store, Devices(fc, radio, outputs),
                             with_manipulator=args.manipulator, signing=signing)
    except (ParamError, ParamStoreError, SerialPortError, SigningKeyError, ValueError) as exc:
        print(f"firmware: error: {exc}", file=sys.stderr)
        for p in ports:
            p.close()
        return 2
    if state_file is not None:
        print(f"firmware: radio signed with {args.signing_key or default_key_path()} "
              f"(fingerprint {state_file.fingerprint})", file=sys.stderr)
        if warning := state_file.take_warning():
            print(f"firmware: warning: {warning}", file=sys.stderr)
    if args.unsigned:
        print("firmware: warning: the radio is unsigned (--unsigned): anyone on its channel can command "
              "the vehicle", file=sys.stderr)
    print(f"firmware: the Maestro on {args.actuators} must carry the settings of params/maestro/{vehicle.name}.xml "
          f"(python -m firmware.hal.maestro_settings; serial timeout {SERIAL_TIMEOUT_S:.2f} s, ESCs home at "
          f"motors-off), loaded with UscCmd --configure: the compact protocol cannot set them", flush=True)
    try:
        clock = (LockstepClock(args.lockstep, "firmware", LOOP_HZ, reads=("fc", "radio"),
                               writes=("actuators", "radio"), carried=carried(*ports))
                 if args.lockstep else MonotonicClock())
    except LockstepError as exc:
        print(f"firmware: lockstep: {exc}", file=sys.stderr)
        return 3
    signal.signal(signal.SIGTERM, _terminated)
    try:
        run(fw, clock, args.rt_priority, args.cpu)
    except SimulationEnded:
        return 0
    except LockstepError as exc:
        print(f"firmware: lockstep: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        return 130
    except Terminated:
        return 143
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)    # stopping already
        try:
            outputs.stop()                               # Go Home: motors off now, not at the serial timeout
        except OSError:
            pass
        clock.close()
        for p in ports:
            p.close()
        store.close(2.0)                                 # the parameter saves still pending
        if signing is not None:
            state_file.close(signing.state())
            if warning := state_file.take_warning():
                print(f"firmware: warning: {warning}", file=sys.stderr)
    return 0


class Terminated(BaseException):
    """SIGTERM (systemd, the launcher, kill): stop as on Ctrl-C.  A BaseException, as KeyboardInterrupt
    is: the cycle's guards (firmware/app.py) count and survive every ``Exception``, so a SIGTERM landing
    inside one of them would otherwise be swallowed as a device error and the program fly on."""


def _terminated(signum, frame) -> None:
    raise Terminated


if __name__ == "__main__":
    sys.exit(main())
