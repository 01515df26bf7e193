"""arcflight: the ground-station command line (also `python -m ground`).

Talks to a vehicle the way PX4 tools do: MAVLink on UDP from the ground's endpoint
(SITL or hardware alike; --url picks another link, e.g. a serial radio path), through
the client of ground/mavlink_client.py; this module only parses and prints.

exit codes: 0 done, 1 refused by the vehicle (the reason is printed), 2 bad usage or
input, 3 no vehicle / timeout, 4 a run that did not fly its scenario (the reason is printed),
130 interrupted.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from params.faults import FaultError, add_fault_options
from params.signing_key import SigningKeyError

from .mavlink_client import (DEFAULT_URL, EXIT_INTERRUPTED, EXIT_NO_VEHICLE, EXIT_OK, EXIT_REFUSED, EXIT_USAGE, CliError,
                             Vehicle, tool_actuators, tool_limits)

EXAMPLES = {
    "sitl": "arcflight sitl --scenario circle --seed 3\n  arcflight sitl --vehicle vt3 --scenario spiral   # seed 2.5\n  arcflight sitl --scenario idle --realtime 1   # a world waiting for MAVSDK/MAVProxy\n  arcflight sitl --scenario rig-step   # seed 3.4: the quad on the robot arm (vehicle quad)\n  arcflight sitl --scenario idle --scene board --manipulator   # fly the drilling by hand\n  arcflight sitl --scenario hover --fault firmware-kill@6   # judged: motors off, vehicle lost reported\n  arcflight sitl --scenario circle --radio-loss 0.3 --fault radio-blackout@8,for=2   # docs/faults.md",
    "status": "arcflight status            # live, Ctrl-C to stop\n  arcflight status --once --json",
    "arm": "arcflight arm\n  arcflight arm --force",
    "disarm": "arcflight disarm",
    "takeoff": "arcflight takeoff 1.2",
    "land": "arcflight land",
    "kill": "arcflight kill",
    "fly": "arcflight fly tunnel --seed 2",
    "param": "arcflight param list\n  arcflight param get FS_UPLINK_TO\n  arcflight param set FS_UPLINK_TO 0.8\n  arcflight param save p.json; arcflight param diff p.json",
    "log": "arcflight log list\n  arcflight log info runs/<run>/log.ulg\n  arcflight log plot runs/<run>",
    "teleop": "arcflight teleop --source keyboard",
    "tool": "arcflight tool --arm 90          # manipulator out along +Y^b\n  arcflight tool --force 4         # press 4 N on the surface the tip touches\n  arcflight tool --force 0         # release (anyone may)\n  arcflight tool --spindle 1       # a tool vehicle's drill/screwdriver on (0 stops it)",
    "work": "arcflight sitl --scenario idle --vehicle hquad_drill --scene board --manipulator\n  arcflight work --mark mark_2 --roll 15   # fly to it, align; then arcflight tool --spindle 1 --force 5\n  arcflight work --at 0.1 -0.05            # a point of the board (u, v m from its face centre)\n  arcflight work --clear                   # back off the surface",
}


# ----------------------------------------------------------------------------- subcommands
def cmd_sitl(args) -> int:
    """A run of the world and the programs; SIGTERM stops them all as Ctrl-C does (exit 130)."""
    from .launcher import EXIT_RUN_FAILED, launch, sigterm_as_interrupt
    from .rig_launch import launch_rig
    from .scenarios import is_rig_scenario
    if args.scenario == "idle":
        if getattr(args, "fault", None) or getattr(args, "radio_loss", None) is not None:
            raise CliError("--fault and --radio-loss are for an experiment (--scenario hover, circle, ...)")
        from .launcher import launch_idle
        ports = tuple(int(p) for p in args.gcs_ports.split(","))
        with sigterm_as_interrupt():
            return launch_idle(args.seed, args.out, args.gui, args.realtime or 1.0, args.duration, ports,
                               scene=args.scene, manipulator=args.manipulator, vehicle=args.vehicle or "hquad")
    if getattr(args, "scene", None) is not None or getattr(args, "manipulator", False):
        raise CliError("--scene and --manipulator are for --scenario idle (an experiment has its own)")
    faulted = bool(getattr(args, "fault", None)) or getattr(args, "radio_loss", None) is not None
    if faulted and is_rig_scenario(args.scenario):
        raise CliError("--fault and --radio-loss are not for a rig scenario (the rig's rotor faults: docs/rig.md)")
    try:
        with sigterm_as_interrupt():
            if is_rig_scenario(args.scenario):      # the rig's: ground/rig_launch.py
                summary = launch_rig(args.scenario, args.seed, args.duration, args.out, args.gui, args.realtime,
                                     vehicle=getattr(args, "vehicle", None), quiet=args.json,
                                     links=getattr(args, "links", "default"))
            else:
                summary = launch(args.scenario, args.seed, args.duration, args.out, args.gui, args.realtime,
                                 vehicle=getattr(args, "vehicle", None), quiet=args.json,
                                 links=getattr(args, "links", "default"), faults=getattr(args, "fault", ()),
                                 radio_loss=getattr(args, "radio_loss", None))
    except FaultError as exc:          # checked before anything starts
        raise CliError(str(exc)) from None
    _print(summary, args.json, title=f"{args.scenario}: summary")
    if summary.get("failure"):             # an unscored run is a failed run
        print(f"arcflight sitl: {args.scenario} failed: {summary['failure']}", file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def cmd_status(args) -> int:
    v = Vehicle(args.url)
    state: dict = {}
    types = ["HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "SYS_STATUS", "EXTENDED_SYS_STATE", "STATUSTEXT",
             "NAMED_VALUE_FLOAT"]
    last_print = 0.0
    t_start = time.monotonic()
    named: set[str] = set()
    from pymavlink import mavutil
    armed_flag = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    try:
        while True:
            m = v.conn.recv_match(type=types, blocking=True, timeout=1.0)
            if m is not None and v.is_vehicle(m):
                k = m.get_type()
                if k == "HEARTBEAT":
                    state["armed"] = bool(m.base_mode & armed_flag)
                    state["mode"] = mavutil.mode_string_v10(m)
                elif k == "ATTITUDE":
                    state["attitude_deg"] = [round(math.degrees(x), 2) for x in (m.roll, m.pitch, m.yaw)]
                elif k == "LOCAL_POSITION_NED":
                    state["position_ned_m"] = [round(x, 3) for x in (m.x, m.y, m.z)]
                elif k == "SYS_STATUS":
                    state["link_drop_rate_pct"] = m.drop_rate_comm / 100.0
                    state["load_pct"] = m.load / 10.0
                elif k == "EXTENDED_SYS_STATE":
                    state["landed_state"] = m.landed_state
                elif k == "STATUSTEXT":
                    state["last_text"] = m.text
                elif k == "NAMED_VALUE_FLOAT" and m.name in STATUS_VALUES:
                    named.add(m.name)
                    if math.isfinite(m.value):       # NaN: not reported by this vehicle
                        key, fmt = STATUS_VALUES[m.name]
                        state[key] = fmt(m.value)
            # the loop figures come at 1 Hz: a snapshot waits for them (a vehicle without them: 1.5 s)
            complete = named == set(STATUS_VALUES) or time.monotonic() - t_start > 1.5
            if time.monotonic() - last_print > 0.5 and "mode" in state and (complete or not args.once):
                last_print = time.monotonic()
                if args.json:
                    print(json.dumps(state), flush=True)
                else:
                    print("  ".join(f"{k}={v}" for k, v in state.items()), flush=True)
                if args.once:
                    return EXIT_OK
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


#: the endpoint's NAMED_VALUE_FLOATs (ground/gcs/px4_persona.py NAMED_VALUES) as status shows them
STATUS_VALUES = {
    "FW_CYC_P50": ("fw_cycle_p50_us", round), "FW_CYC_P99": ("fw_cycle_p99_us", round),
    "FW_CYC_MAX": ("fw_cycle_max_us", round), "FW_OVERRUN": ("fw_overruns", int),
    "GND_CYC_US": ("ground_cycle_us", round), "GND_CYC_99": ("ground_cycle_p99_us", round),
    "ALLOC_SAT": ("saturated", bool), "GCS_REJECT": ("gcs_rejected", int), "MOCAP_DROP": ("mocap_dropped", int),
    "TOOL_ARM": ("tool_arm_deg", lambda x: round(x, 1)), "TOOL_F": ("tool_force_n", lambda x: round(x, 2)),
    "TOOL_SPIN": ("tool_spindle", lambda x: round(x, 2)), "WORK_STAGE": ("work_stage", int),
    "RADIO_UP": ("radio_up_drop_pct", lambda x: round(x, 2)), "RADIO_DOWN": ("radio_down_drop_pct", lambda x: round(x, 2)),
    "SIG_REJ_UP": ("radio_rejected_up", int), "SIG_REJ_DN": ("radio_rejected_down", int),   # frames failing signing
}


def _command(args, what: str, send) -> int:
    """Connect, send one command (``send(vehicle) -> (ok, reason)``), print what the vehicle answered."""
    v = Vehicle(args.url)
    ok, reason = send(v)
    result = {"command": what, "accepted": ok, "reason": reason}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{what}: {'accepted' if ok else 'refused'}{(' - ' + reason) if reason else ''}")
    return EXIT_OK if ok else EXIT_REFUSED


def cmd_arm(args) -> int:
    return _command(args, "arm", lambda v: v.arm(args.force))


def cmd_disarm(args) -> int:
    return _command(args, "disarm", lambda v: v.disarm(args.force))


def cmd_takeoff(args) -> int:
    """As MAVSDK does with PX4: the altitude goes to MIS_TAKEOFF_ALT (NAV_TAKEOFF's param7 is AMSL)."""
    if args.alt is not None and not (0.2 <= args.alt <= 2.5):
        raise CliError(f"takeoff altitude {args.alt} m outside [0.2, 2.5] m")
    if args.alt is not None:
        v = Vehicle(args.url)
        ok, reason, _ = v.param_set("MIS_TAKEOFF_ALT", args.alt)
        if not ok:
            print(f"takeoff: refused - MIS_TAKEOFF_ALT {args.alt}: {reason or 'refused'}")
            return EXIT_REFUSED
        v.conn.close()
    return _command(args, "takeoff", Vehicle.takeoff)


def cmd_land(args) -> int:
    return _command(args, "land", Vehicle.land)


def cmd_kill(args) -> int:
    return _command(args, "kill", Vehicle.kill)


def cmd_tool(args) -> int:
    if args.arm is None and args.force is None and args.spindle is None:
        raise CliError("tool needs --arm DEG, --force N and/or --spindle FRACTION")
    v = Vehicle(args.url)
    arm, force = tool_actuators(tool_limits(v), args.arm, args.force)
    v.conn.close()
    spindle = math.nan if args.spindle is None else args.spindle
    return _command(args, "tool", lambda v: v.set_actuators(arm, force, spindle))


def cmd_work(args) -> int:
    """Chapter 5's work target on the board (MAV_CMD_ARCFLIGHT_WORK_TARGET); the vehicle checks it."""
    if sum(x is not None and x is not False for x in (args.mark, args.at, args.clear)) != 1:
        raise CliError("work needs one of --mark NAME, --at U V, --clear")
    if args.clear:
        u = v_ = math.nan
    elif args.at is not None:
        u, v_ = args.at
    else:
        from params import load_scene                  # the marks of the board scene the world flies
        marks = {m.name: m.position for m in load_scene(args.scene).board.marks or ()}
        if args.mark not in marks:
            raise CliError(f"no mark {args.mark!r} on the {args.scene} scene's board (marks: {sorted(marks)})")
        u, v_ = (float(x) for x in marks[args.mark])
    return _command(args, "work", lambda v: v.work_target(u, v_, args.roll))


def cmd_fly(args) -> int:
    args.scenario = args.experiment
    args.duration = args.duration
    return cmd_sitl(args)


def cmd_param(args) -> int:
    from . import param_file
    wanted = None
    try:                     # files first: a bad one is refused before the vehicle hears anything
        if args.action in ("load", "diff"):
            _need(args, 1)
            wanted = param_file.read(args.names[0])
        elif args.action == "save":
            _need(args, 1)
            param_file.check_writable(args.names[0])
    except param_file.ParamFileError as exc:
        raise CliError(str(exc)) from None
    v = Vehicle(args.url)
    if args.action == "list":
        _print(dict(sorted(v.params().items())), args.json, title="parameters")
    elif args.action == "get":
        _need(args, 1)
        _print({args.names[0]: v.param_get(args.names[0])}, args.json)
    elif args.action == "set":
        _need(args, 2)
        try:
            value = float(args.names[1])
        except ValueError:
            raise CliError(f"'{args.names[1]}' is not a number") from None
        ok, reason, now = v.param_set(args.names[0], value)
        _print({"name": args.names[0], "set": ok, "value": now, "reason": reason}, args.json)
        return EXIT_OK if ok else EXIT_REFUSED
    elif args.action == "save":
        try:
            param_file.write(args.names[0], v.params())
        except param_file.ParamFileError as exc:
            raise CliError(str(exc)) from None
        print(f"saved to {args.names[0]}")
    elif args.action in ("load", "diff"):
        current = v.params()
        diff = {k: {"vehicle": current.get(k), "file": x} for k, x in wanted.items()
                if current.get(k) is None or abs(current[k] - x) > 1e-6 * max(1.0, abs(x))}
        if args.action == "diff":
            _print(diff, args.json, title="differences")
            return EXIT_OK
        failed = []
        for name in diff:
            if name not in current:
                failed.append(f"{name}: no such parameter on this vehicle")
                continue
            ok, reason, _ = v.param_set(name, wanted[name])
            if not ok:
                failed.append(f"{name}: {reason or 'refused'}")
        print(f"loaded {len(diff) - len(failed)} of {len(diff)} changed parameters")
        for f in failed:
            print(f"  refused {f}", file=sys.stderr)
        return EXIT_REFUSED if failed else EXIT_OK
    return EXIT_OK


def cmd_log(args) -> int:
    if args.action == "list":
        root = Path(args.path or "runs")
        rows = []
        for d in sorted(root.glob("*")) if root.is_dir() else []:
            s = d / "summary.json"
            if s.exists():
                j = json.loads(s.read_text())
                rows.append({"run": str(d), "scenario": j.get("scenario"), "seed": j.get("seed"),
                             "position_rms_m": j.get("position_rms_m"), "sim_s": j.get("sim_s")})
        if args.json:
            print(json.dumps(rows, indent=2))
        else:
            for r in rows:
                print(f"{r['run']:50s} {r['scenario']:14s} seed {r['seed']}  rms {r['position_rms_m']}")
            if not rows:
                print(f"no runs under {root}")
        return EXIT_OK
    if not args.path:
        raise CliError(f"log {args.action} needs a path")
    p = Path(args.path)
    if args.action == "info":
        ulg = p / "log.ulg" if p.is_dir() else p
        if not ulg.exists():
            raise CliError(f"no ULog at {ulg}")
        from pyulog import ULog
        log = ULog(str(ulg))
        info = {"file": str(ulg), "duration_s": (log.last_timestamp - log.start_timestamp) * 1e-6,
                "topics": {d.name: len(d.data["timestamp"]) for d in log.data_list},
                "info": {k: (v if isinstance(v, (int, float, str)) else str(v)) for k, v in log.msg_info_dict.items()},
                "messages": len(log.logged_messages)}
        _print(info, args.json, title="log")
        return EXIT_OK
    if args.action == "plot":
        if not (p / "summary.json").exists():
            raise CliError(f"{p} is not a run folder (no summary.json)")
        from .plots import plot_run
        from .scenarios import build
        s = json.loads((p / "summary.json").read_text())
        for f in plot_run(p, build(s["scenario"], vehicle=s.get("vehicle", "hquad"))):
            print(f)
        return EXIT_OK
    raise CliError(f"unknown log action {args.action}")


def cmd_teleop(args) -> int:
    from .teleop_client import run_teleop
    return run_teleop(args.url, args.source)


def _need(args, n: int) -> None:
    if len(args.names) < n:
        raise CliError(f"param {args.action} needs {n} argument(s)")


def _print(obj, as_json: bool, title: str | None = None) -> None:
    if as_json:
        print(json.dumps(obj, indent=2, sort_keys=True, default=float))
        return
    if title:
        print(title)
    for k, v in obj.items():
        if isinstance(v, float):
            v = f"{v:.6g}"
        print(f"  {k:28s} {v}")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="arcflight", description=__doc__.split("\n\n")[0],
                                 epilog=__doc__.split("\n\n", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="command")

    def add(name, func, help_):
        p = sub.add_parser(name, help=help_, description=help_, epilog="examples:\n  " + EXAMPLES[name],
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.set_defaults(func=func)
        p.add_argument("--json", action="store_true", help="machine-readable output")
        if name not in ("sitl", "fly", "log"):
            p.add_argument("--url", default=DEFAULT_URL, help=f"MAVLink link to the vehicle (default {DEFAULT_URL})")
        return p

    scen = ["hover", "circle", "tunnel", "pickup", "drill-guided", "contact-force", "drill", "screw", "drill-vision",
            "spiral", "idle", "rig-damping", "rig-compensation", "rig-teleop", "rig-motor-failure", "rig-hover", "rig-step"]
    p = add("sitl", cmd_sitl, "start the world, firmware and ground together and fly a scenario")
    p.add_argument("--scenario", default="circle", choices=scen)
    p.add_argument("--vehicle", help="vehicle file or name (params/vehicles/): hquad, vt3, vt6, ...; default: the "
                                      "scenario's (chapter 5: hquad_drill, hquad_screw; idle: hquad)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration", type=float)
    p.add_argument("--out", type=Path)
    p.add_argument("--gui", action="store_true", help="PyBullet's window")
    p.add_argument("--realtime", type=float, default=0.0, help="real-time factor (0: lockstep, as fast as it goes)")
    p.add_argument("--links", default="default",
                   help="the emulated links' file (params/links/ name or path: baud, radio loss, latency)")
    p.add_argument("--gcs-ports", default="14550,14540", help="scenario idle: UDP ports for a GCS and an API client")
    add_fault_options(p)
    p.add_argument("--scene", choices=["open", "board", "shelf", "tunnel"],
                   help="scenario idle: the world around the vehicle (default open)")
    p.add_argument("--manipulator", action="store_true",
                   help="scenario idle: the vehicle carries its 1-DOF arm (arcflight tool / DO_SET_ACTUATOR)")
    add("status", cmd_status, "live vehicle status: mode, armed, position, attitude, link, loop timing, "
        "saturation, tool").add_argument(
        "--once", action="store_true", help="print one snapshot and exit")
    add("arm", cmd_arm, "arm the vehicle (pre-arm checks apply)").add_argument("--force", action="store_true")
    add("disarm", cmd_disarm, "disarm the vehicle").add_argument("--force", action="store_true")
    add("takeoff", cmd_takeoff, "take off to an altitude (m) and hold").add_argument("alt", nargs="?", type=float)
    add("land", cmd_land, "land where the vehicle is")
    add("kill", cmd_kill, "flight termination: motors off now")
    p = add("fly", cmd_fly, "fly an experiment of seed 4.5.3 in SITL")
    p.add_argument("experiment", choices=scen[:-1])
    p.add_argument("--vehicle", default="hquad", help="vehicle file or name (params/vehicles/)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration", type=float)
    p.add_argument("--out", type=Path)
    p.add_argument("--gui", action="store_true")
    p.add_argument("--realtime", type=float, default=0.0)
    p = add("param", cmd_param, "vehicle parameters: list, get, set, save, load, diff")
    p.add_argument("action", choices=["list", "get", "set", "save", "load", "diff"])
    p.add_argument("names", nargs="*")
    p = add("log", cmd_log, "run logs: list, info, plot")
    p.add_argument("action", choices=["list", "info", "plot"])
    p.add_argument("path", nargs="?")
    p = add("tool", cmd_tool, "the manipulator angle and the drilling force (4.5.3)")
    p.add_argument("--arm", type=float, metavar="DEG", help="manipulator angle about +X^b (0 down, 90 along +Y^b)")
    p.add_argument("--force", type=float, metavar="N", help="push along the tool, applied once it touches")
    p.add_argument("--spindle", type=float, metavar="FRACTION",
                   help="a tool vehicle's spindle, -1..1 of its supply (+ drilling / driving in; 0 stops it)")
    p = add("work", cmd_work, "chapter 5: a work target on the board (fly to it and align; the push is then --force)")
    p.add_argument("--mark", help="a cross mark of the board (params/scenes/<scene>.yaml)")
    p.add_argument("--at", nargs=2, type=float, metavar=("U", "V"), help="face coordinates, m from the centre")
    p.add_argument("--clear", action="store_true", help="clear the target: the tool backs off the surface")
    p.add_argument("--roll", type=float, default=0.0, metavar="DEG", help="the roll to work at (default 0)")
    p.add_argument("--scene", default="board", help="the scene whose marks --mark names (default board)")
    add("teleop", cmd_teleop, "fly with a gamepad (keyboard fallback)").add_argument(
        "--source", default="auto", choices=["auto", "gamepad", "keyboard"])
    from . import deploy_cmd, fc_setup      # commands with modules of their own (docs/deploy.md)
    deploy_cmd.register(sub), fc_setup.register(sub)
    from . import signing                   # the radio's signing key (docs/radio.md)
    signing.register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CliError as exc:
        print(f"arcflight {args.cmd}: {exc}", file=sys.stderr)
        return exc.code
    except RuntimeError as exc:     # a program of the run died: its log is named in the message
        print(f"arcflight {args.cmd}: {exc}", file=sys.stderr)
        return EXIT_NO_VEHICLE
    except SigningKeyError as exc:  # sitl: the radio's signing key given is not usable
        print(f"arcflight {args.cmd}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
