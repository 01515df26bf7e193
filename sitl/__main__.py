"""python -m sitl: run the SITL world as a process (the launcher starts firmware and ground beside it).

The world opens its devices and its lockstep port, writes them to
``<run>/sitl-devices.json`` (paths, lockstep address, bus endpoint), waits for
the named participants, runs for ``--duration`` s of sim time, shuts the
participants down and writes ``<run>/sitl.json`` (real-time factor, contacts,
link statistics).

examples:
  python -m sitl --scene open --run runs/demo --duration 10 --wait firmware ground
  python -m sitl --scene open --run runs/demo --duration 10 --carry      # device bytes in the lockstep frames
  python -m sitl --scene tunnel --run runs/t --duration 30 --gui --realtime 1
  python -m sitl --vehicle quad --rig iiwa14 --rotor-fault 1,0.5,2 --run runs/r --duration 5 --wait firmware ground rig
"""
from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

from params import ParamError, bus, load_links, load_scene, load_sensors, load_vehicle
from params.camera_schema import load_camera
from params.faults import FAULTS, FaultError, check_faults
from params.loader import PARAMS_DIR
from params.rig_schema import load_rig


_STOP_SIGNAL: list[int] = []     # the signal that stopped the run, once one came


def _terminate(signum, frame) -> None:
    """SIGTERM and Ctrl-C: stop the run.  The KeyboardInterrupt can land inside a library's lock
    handling and come out as another error (RuntimeError "release unlocked lock"): the run was
    interrupted all the same, which :data:`_STOP_SIGNAL` remembers."""
    _STOP_SIGNAL.append(signum)
    # stopping from here on: the second signal (Ctrl-C reaches the whole group, then the launcher
    # terminates its children) must not land in the summary's finally and cut sitl.json short
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def _numbers(n: int):
    """An argparse type: ``n`` comma-separated finite numbers."""
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        if len(values) != n or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {text!r}")
        return values
    return parse


def _maestro_settings(path: Path | None, vehicle, links):
    """The emulated Maestro's settings: ``path``, or the vehicle's shipped file; None (with a warning)
    when there is none.  A fixed baud rate must be the actuator link's."""
    from .devices.maestro_settings import load_settings
    if path is None:
        path = PARAMS_DIR / "maestro" / f"{vehicle.name}.xml"
        if not path.exists():
            print(f"sitl: warning: no Maestro settings for vehicle '{vehicle.name}' ({path}): the emulated "
                  f"Maestro has no serial timeout (the motors hold if the firmware dies)", file=sys.stderr)
            return None
    settings = load_settings(path)
    if settings.serial_mode == "UART_FIXED_BAUD_RATE" and settings.fixed_baud != round(links.actuators.baud):
        raise ValueError(f"{path}: the Maestro's FixedBaudRate {settings.fixed_baud} is not the actuator "
                         f"link's {links.actuators.baud:g} baud")
    return settings


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl", description=__doc__.split("\n\n")[0],
                                 epilog="examples:" + __doc__.split("examples:", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicle", default="hquad")
    ap.add_argument("--scene", default="open")
    ap.add_argument("--sensors", default="default")
    ap.add_argument("--links", default="default")
    ap.add_argument("--run", required=True, type=Path, help="run folder")
    ap.add_argument("--duration", type=float, required=True, help="sim seconds")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--start", default="0,0", type=_numbers(2), help="x,y of the take-off point, m")
    ap.add_argument("--manipulator", action="store_true", help="build the vehicle with its 1-DOF arm")
    ap.add_argument("--planned", nargs="*", default=["ground"],
                    help="scene bodies whose contacts are planned (counted apart from unplanned ones)")
    ap.add_argument("--gui", action="store_true", help="PyBullet's window (needs a display)")
    ap.add_argument("--realtime", type=float, default=0.0,
                    help="real-time mode at this factor (0: lockstep, as fast as the programs allow)")
    ap.add_argument("--bus", default=bus.DEFAULT_ENDPOINT, help="Zenoh endpoint the world listens on")
    ap.add_argument("--carry", action="store_true",
                    help="lockstep: carry the devices' bytes in the lockstep frames instead of ptys (sitl/carrier.py; "
                         "the programs are given lockstep:<device> paths)")
    ap.add_argument("--wait", nargs="*", default=["firmware", "ground"], help="lockstep participants")
    ap.add_argument("--recorders", nargs="*", default=[],
                    help="bus recorders (the logger) to wait for before anything is published: each declares "
                         "the liveliness token arcflight/<vehicle>/recorder/<name> once it listens")
    ap.add_argument("--physics-hz", type=float, default=1200.0)
    ap.add_argument("--camera", help="camera file (params/sensors/, e.g. camera): the eye-in-hand camera's frames "
                                     "of the board on camera/frame (sitl/sensors/camera_feed.py)")
    ap.add_argument("--camera-rate", type=float, default=10.0, help="Hz of the rendered frames")
    ap.add_argument("--mark-spread", type=float, default=0.0,
                    help="m: the board's marks drawn by the seed up to this far from the scene file's (along u, v)")
    ap.add_argument("--wind", default="0,0,0", type=_numbers(3), help="mean wind in {e}, m/s")
    ap.add_argument("--gust", type=float, default=0.0, help="gust standard deviation, m/s")
    ap.add_argument("--maestro", type=Path,
                    help="the servo controller's settings file (default params/maestro/<vehicle>.xml, if any)")
    ap.add_argument("--rig", help="rig file (params/rig/): the vehicle flies on the arm (docs/rig.md); no scene")
    ap.add_argument("--rotor-fault", action="append", default=[], type=_numbers(3), metavar="ROTOR,SPEED,T",
                    help="on a rig: rotor ROTOR at fraction SPEED of its commanded speed from T s (repeatable)")
    ap.add_argument("--fault", action="append", default=[], metavar="NAME@T[,key=value]",
                    help=f"inject a fault at T s of sim time (repeatable; docs/faults.md): {', '.join(FAULTS)}")
    args = ap.parse_args(argv)
    if args.carry and args.realtime > 0.0:
        ap.error("--carry carries the devices in the lockstep frames: it needs lockstep (--realtime 0)")

    from .lockstep import LockstepError

    try:
        vehicle, sensors = load_vehicle(args.vehicle), load_sensors(args.sensors)
        links, scene = load_links(args.links, vehicle), load_scene(args.scene)   # the vehicle's actuator baud
        if args.mark_spread > 0.0 and scene.board is not None:
            from .sensors.camera_feed import moved_marks
            scene = moved_marks(scene, np.random.default_rng([args.seed, 12]), args.mark_spread)
        maestro = _maestro_settings(args.maestro, vehicle, links)
        faults = check_faults(args.fault, args.duration)
        # pybullet prints its banner on import: only once the files are good, so that a bad
        # file's message stays one line
        from .fault_injection import FaultInjector
        from .world import World, WorldConfig
        x0, y0 = args.start
        cfg = WorldConfig(vehicle=vehicle, sensors=sensors, links=links, scene=scene, seed=args.seed,
                          physics_hz=args.physics_hz, gui=args.gui, lockstep=args.realtime <= 0.0,
                          realtime_factor=args.realtime or 1.0, bus_listen=args.bus, carry=args.carry,
                          dev_dir=args.run / "dev", start_position=(x0, y0, 0.0),
                          with_manipulator=args.manipulator, planned_contacts=tuple(args.planned), wind_mean=args.wind,
                          wind_gust_std=args.gust, maestro=maestro,
                          rig=load_rig(args.rig) if args.rig else None, rotor_faults=tuple(args.rotor_fault),
                          camera=load_camera(args.camera) if args.camera else None, camera_rate=args.camera_rate)
        args.run.mkdir(parents=True, exist_ok=True)
        world = World(cfg)
        try:
            injector = FaultInjector(world, faults, args.run / "pids.json")
        except FaultError:              # a rotor or servo this vehicle does not have
            world.close("refused")
            raise
    except (ParamError, FaultError, ValueError, OSError, bus.BusError) as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)
    info = {"devices": world.device_paths, "lockstep": list(world.lockstep_address or ()), "bus": args.bus}
    tmp = args.run / "sitl-devices.json.tmp"
    tmp.write_text(json.dumps(info, indent=2))
    tmp.replace(args.run / "sitl-devices.json")
    code, reason = 0, "run complete"
    wall0 = time.perf_counter()
    try:
        if world.server is not None and args.wait:
            world.wait_for_participants(args.wait, timeout_s=60.0)
        missing = bus.wait_for_tokens(world.session, [bus.key_expr(vehicle.name, f"{bus.RECORDER_READY}/{name}")
                                                      for name in args.recorders], timeout_s=60.0)
        if missing:
            raise RuntimeError(f"the recorders {missing} did not say they listen within 60 s")
        world.run(args.duration)
    except (LockstepError, RuntimeError) as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        code, reason = (130, "interrupted") if _STOP_SIGNAL else (3, str(exc))
    except KeyboardInterrupt:
        code, reason = 130, "interrupted"
    finally:
        # stopping already: a second signal (Ctrl-C reaches the whole process group, the launcher
        # then terminates its children) must not cut the summary short
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        summary = {"sim_s": world.stats.sim_s, "wall_s": world.stats.wall_s,
                   "wall_total_s": time.perf_counter() - wall0,
                   "real_time_factor": world.stats.real_time_factor, "ticks": world.stats.ticks,
                   "participants_wait_s": world.stats.wait_s,
                   "final_position_m": world.plant.state().position.tolist(),
                   "contacts": world.contacts.summary() if world.contacts else None,
                   "links": world.link_stats(), "exit": reason,
                   "payload_caught_s": (world.magnet.attach_time if world.magnet else None),
                   "payload_attached_s": world.payload_lifted_s,
                   "mass_true_kg": world.mass_true,
                   "mass_initial_kg": world.mass_initial,
                   "mocap_to_actuator_ms": world.latency.summary(),
                   "tunnel_min_clearance_m": world.tunnel_min_clearance,
                   "board_force": world.board_force,
                   "work": world.work.summary() if world.work is not None else None,
                   "faults": {**injector.summary(),
                              "participants_dropped": world.server.dropped if world.server else {}},
                   "camera": world.camera.summary() if world.camera is not None else None}
        if world.rig is not None:
            summary["rig"] = world.rig.summary()
        (args.run / "sitl.json").write_text(json.dumps(summary, indent=2, default=float))   # the record first
        if world.rig is not None:
            world.rig.save_truth(args.run / "rig-truth.npz")
        world.close(reason)
    return code


if __name__ == "__main__":
    sys.exit(main())
