"""``python -m ground.rig``: the rig controller of seed chapter 3 as its own ground program on the bus.

    python -m ground.rig --scenario rig-compensation [--vehicle quad] [--rig iiwa14] [--region iiwa14]
        [--bus tcp/127.0.0.1:7447] [--lockstep HOST:PORT] [--duration S] [--status FILE]

It reads the arm's joints and the F/T wrench (``rig/arm_state``), runs
:class:`~ground.rig.controller.RigController` (damping (3.6), or damping + desired compensation
(3.8) with the vehicle's desired closed loop (3.12)), commands joint velocities
(``rig/arm_command``) and, when the safety module (3.18) stops the rig, asks for the vehicle's
motors to be cut (``rig/kill``, docs/bus.md; the world or the stack's ground forwards it to the
firmware's kill).  The arm side is whatever serves those topics: SITL's iiwa
(sitl/rig/arm_bus.py) or a bridge to a real arm.

Clock: in lockstep (``--lockstep``) the program is the participant ``rig`` at the controller's
rate; each TICK says how many arm states were published (it waits for exactly those) and its
DONE how many commands and kills it sent (the world waits for those).  Without it, the program
runs on the wall clock, at the controller's rate, with the bus clock's offset taken from the
first arm state.

Start: the program holds until the first arm state with an F/T sample (at most ``--start-timeout``
s); :meth:`RigController.start` then checks joints, region (a region that does not contain the
start pose is refused with the bound violated: the arm never moves) and singularity, and the
scenario's setpoints (ground/rig/scenarios.py) start from the vehicle's pose as the rig measures
it.  Exit codes: 0 the run ended (SHUTDOWN, duration), 2 refused to start, 3 the lockstep link or
the bus failed.  SIGTERM and Ctrl-C stop the arm before the program exits.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np

from params import ParamError, bus, load_vehicle
from params.lockstep_client import LockstepClient, LockstepError, SimulationEnded
from params.quad_gains_schema import load_quad_gains
from params.rig_schema import load_region, load_rig

from .bus_arm import BusArm
from .controller import HOLD, RigController
from .desired_model import DesiredModel
from .safety import RigError
from .scenarios import SCENARIOS

VEHICLE_RATE = 300.0   # the vehicle's controller, which the desired model (3.12) runs at


class RigProgram:
    """One rig run on the bus: the controller, its bus arm and the scenario's setpoints."""

    def __init__(self, scenario: str, vehicle, gains, rig, region, session, start_timeout: float = 2.0):
        self.scenario = SCENARIOS[scenario]
        self.gains, self.start_timeout = gains, start_timeout
        self.now = 0.0
        self.arm = BusArm(session, vehicle.name, len(rig.arm.q_start), lambda: self.now,
                          rig.controller.ft_timeout)
        desired = DesiredModel(vehicle, gains, VEHICLE_RATE) if self.scenario.compensation else None
        self.controller = RigController(rig, region, vehicle, self.arm, self.arm.kill, desired)
        self.rate = float(rig.controller.rate)
        # after the state subscriber, on the same link: the world waits for this token before its first tick
        self._alive = session.liveliness().declare_token(bus.key_expr(vehicle.name, "rig/alive"))
        self.t_start: float | None = None
        self.setpoint = None
        self.cycles = 0
        self.passivity: list[tuple[float, float, float, float]] = []   # (t, V, V_dot, D) of 3.3, each cycle

    def cycle(self, now: float) -> None:
        """One controller cycle at ``now`` (s, bus clock); RigError if the rig may not start."""
        self.now = now
        ctl = self.controller
        if self.t_start is None:
            reading = self.arm.read()
            if reading.wrench is None or reading.fault is not None:
                if now > self.start_timeout:
                    raise RigError(f"cannot start: {reading.fault or 'no F/T sample'} after {now:.2f} s")
                return
            ctl.start()
            self.setpoint = self.scenario.setpoint_source(ctl.vehicle_pose(reading.q, reading.wrench)[0], self.gains)
            self.t_start = now
        t = now - self.t_start
        if ctl.mode == HOLD and t >= self.scenario.engage_at:
            ctl.engage()
        status = ctl.step(self.setpoint(t))
        self.passivity.append((t, status.storage, status.storage_rate, status.dissipation))
        self.cycles += 1

    def report(self) -> dict:
        ctl, arm = self.controller, self.arm
        return {"scenario": self.scenario.name, "mode": ctl.mode, "reason": ctl.reason, "events": list(ctl.events),
                "started_at_s": self.t_start, "cycles": self.cycles,
                "arm_states": arm.received, "arm_states_refused": arm.refused, "commands_sent": arm.sent,
                "kills_sent": arm.kills_sent}

    def save_passivity(self, path: Path) -> None:
        """The storage function of 3.3 each cycle since the start (t from the start, V, V_dot, D) as .npz:
        what fig_3_storage draws (ground/rig/figures.py)."""
        a = np.array(self.passivity, dtype=float).reshape(-1, 4)
        np.savez(path, t=a[:, 0], storage=a[:, 1], storage_rate=a[:, 2], dissipation=a[:, 3])

    def close(self) -> None:
        """Leave the arm at rest (a real arm's own time-out would brake it too)."""
        try:
            if self.t_start is not None and self.controller.mode != "stopped":
                self.arm.stop()
        finally:
            self._alive.undeclare()
            self.arm.close()


def run_lockstep(program: RigProgram, address) -> int:
    arm = program.arm
    client = LockstepClient(address, "rig", round(program.rate), reads=("arm",), writes=("arm", "kill"))
    try:
        while True:
            tick = client.wait_tick()
            sent, kills = arm.sent, arm.kills_sent
            arm.receive(tick.reads["arm"], 5.0)
            program.cycle(tick.t)
            client.done({"arm": arm.sent - sent, "kill": arm.kills_sent - kills})
    except SimulationEnded:
        return 0
    finally:
        client.close()


def run_realtime(program: RigProgram, duration: float) -> int:
    arm, period = program.arm, 1.0 / program.rate
    offset = None   # bus clock = monotonic - offset, from the first arm state
    t0 = next_t = time.monotonic()
    while time.monotonic() - t0 < duration:
        arm.receive(None)
        if offset is None and arm.latest is not None:
            offset = time.monotonic() - arm.latest.t_ns * 1e-9
        program.cycle(time.monotonic() - (t0 if offset is None else offset))
        next_t += period
        time.sleep(max(0.0, next_t - time.monotonic()))
    return 0


def _terminate(*_):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ground.rig", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", required=True, choices=sorted(SCENARIOS))
    ap.add_argument("--vehicle", default="quad", help="the vehicle file (its cascade runs in the desired model)")
    ap.add_argument("--gains", default=None, help="the vehicle's quad gains file (default: params/gains/quad.yaml)")
    ap.add_argument("--rig", default="iiwa14", help="rig file (params/rig/)")
    ap.add_argument("--region", default="iiwa14", help="safety region file (params/regions/)")
    ap.add_argument("--bus", default=bus.DEFAULT_ENDPOINT, help="Zenoh endpoint of the ground bus hub")
    ap.add_argument("--lockstep", help="SITL lockstep address host:port (omit on hardware / real time)")
    ap.add_argument("--duration", type=float, help="real time: run this long (default: the scenario's)")
    ap.add_argument("--start-timeout", type=float, default=2.0, help="s to wait for the first arm state")
    ap.add_argument("--status", type=Path, help="write the run's report (JSON) here on exit")
    ap.add_argument("--passivity", type=Path, help="write the storage function of 3.3, each cycle, here on exit (.npz)")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        vehicle = load_vehicle(args.vehicle)
        gains = load_quad_gains(args.gains or "quad")
        rig, region = load_rig(args.rig), load_region(args.region)
        session = bus.open_session(connect=[args.bus])
    except (ParamError, ValueError, OSError, bus.BusError) as exc:
        print(f"rig: error: {exc}", file=sys.stderr)
        return 2
    code = 0
    program = None
    try:
        program = RigProgram(args.scenario, vehicle, gains, rig, region, session, args.start_timeout)
        if args.lockstep:
            code = run_lockstep(program, args.lockstep)
        else:
            code = run_realtime(program, args.duration or program.scenario.duration)
    except RigError as exc:
        print(f"rig: refused: {exc}", file=sys.stderr)
        code = 2
    except (LockstepError, TimeoutError) as exc:
        print(f"rig: lockstep: {exc}", file=sys.stderr)
        code = 3
    except KeyboardInterrupt:
        code = 130
    finally:
        # stopping already: a second signal (Ctrl-C reaches the whole group, then the launcher's SIGTERM)
        # must not cut the arm's stop and the report short
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if program is not None:
            report = program.report()
            program.close()
            print("rig: " + json.dumps({k: report[k] for k in ("mode", "reason", "cycles", "kills_sent")}),
                  file=sys.stderr)
            if args.status is not None:
                args.status.write_text(json.dumps(report, indent=2) + "\n")
            if args.passivity is not None:
                program.save_passivity(args.passivity)
        session.close()
    return code
