"""The ground program's flight loop: mocap in, position loop, setpoint out over the radio (4.5.1).

    python -m ground.flight --vehicle hquad --scenario circle --radio /dev/pts/N \\
        [--lockstep 127.0.0.1:4560] [--bus tcp/127.0.0.1:7447]

The loop is triggered by mocap samples.  In SITL lockstep each 120 Hz TICK says
how many radio bytes and mocap samples were delivered; the loop reads exactly
those, so a run is deterministic.  In real time it waits for the next mocap
sample (a late or missing sample is counted and the last setpoint repeated,
never crashed on).  Everything the loop knows goes on the ground bus
(ground/topics.py) for the logger and the operator's tools.

The radio is MAVLink 2 signed with the key of --signing-key (default
~/.config/arcflight/signing.key, `arcflight signing init`; docs/radio.md, "Signing").
--links names the radio's configuration (params/links/, default: the XBee pair of docs/radio.md),
from which the TIMESYNC offset models the uplink's delay (docs/radio.md, "Clock sync").
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import queue
import sys
import time

import numpy as np

from firmware.mavlink_codec import REJECTIONS, Signing
from firmware.setpoint import SetpointLimits
from params import ParamError, bus, flown_mass, load_gains, load_scene, load_vehicle, standing_height
from params.link_schema import load_links
from params.lockstep_client import LockstepClient, LockstepError, SimulationEnded
from params.lockstep_port import carried, open_port
from params.radio_timing import RadioTiming
from params.signing_key import RADIO_LINK_ID, SigningKeyError, default_key_path, load_key, open_signing
from params.signing_key import add_arguments as add_signing_arguments

from . import topics
from .control.pitch_filter import PitchFilter
from .control.position_arc import PositionArc
from .control.velocity_estimator import EstimatorParams, VelocityKalman
from .experiments import ARM_AT
from .bus_clock import BusClock
from .gcs import GcsListen
from .interactive import Interactive
from .mocap_input import PoseInput
from .position_loop import PositionLoop
from .rejoin import Rejoin
from .run_clock import RunClock
from .rig.kill_relay import RigKillRelay
from .scenarios import build, ground_program
from .vehicle_link import VehicleLink
from .work.operator import operator_work
from .work.vision_guide import VisionGuide

RATE_HZ = 120
log = logging.getLogger("ground.flight")
ADAPT_ABOVE = 0.08   # m above the ground before the position ARC adapts
MOCAP_HOLD_S = 0.25  # s without a good pose during which the last setpoint is repeated (a burst loses 0.1 s)


def setpoint_finite(sp, manipulator: float) -> bool:
    """Every number of a vehicle setpoint is finite (the radio's int16 encoding turns NaN into 0 N)."""
    return all(math.isfinite(x) for x in (sp.f_py, sp.f_pz, sp.yaw_mocap, manipulator)) and all(
        np.isfinite(v).all() for v in (sp.eta_d, sp.eta_d_dot, sp.eta_d_ddot))


class GroundFlight:
    """One vehicle's position loop, its radio and its bus topics."""

    def __init__(self, vehicle, gains, experiment, radio, session, gcs: GcsListen = GcsListen(),
                 with_manipulator: bool = False, scene=None, signing: Signing | None = None,
                 radio_timing: RadioTiming | None = None):
        """``experiment``: an Experiment script, or None for the interactive scenario (a GCS flies, on
        the endpoint ``gcs`` says;
        ``with_manipulator``: the vehicle carries its arm, which the GCS then commands; ``scene``: the
        world's scene file, whose registered board a tool vehicle works on, chapter 5);
        ``signing``: the radio's MAVLink 2 signing (None: unsigned); ``radio_timing``: the radio's
        configuration, which the TIMESYNC offset models (ground/clock_sync.py)."""
        self.v = vehicle
        wants_arm = experiment.with_manipulator if experiment is not None else with_manipulator
        carries_arm = wants_arm and vehicle.manipulator is not None
        self.loop = PositionLoop(PositionArc.from_gains(gains, mass0=flown_mass(vehicle, carries_arm)),
                                 PitchFilter.from_gains(gains), VelocityKalman(EstimatorParams.from_gains(gains)))
        self.theta_H0 = self.loop.arc.theta_hat      # each interactive flight starts from it
        # the setpoint's forces saturated to what the firmware accepts (its limits, from the same file)
        self.link = VehicleLink(radio, signing,
                                thrust_total=SetpointLimits.for_vehicle(vehicle, tilt_max=math.pi).f_pz_max,
                                radio_timing=radio_timing)
        self.interactive = None if experiment is not None else Interactive(
            self.link, standing_height(vehicle), gcs,
            vehicle.manipulator if carries_arm else None,
            operator_work(vehicle, gains, scene) if carries_arm else None)
        self.exp = experiment if experiment is not None else self.interactive
        self.work = getattr(self.exp, "work", None)      # chapter 5's mode (ground/work/), if the scenario is one
        if self.work is not None and getattr(self.exp, "vision", False):   # drill-vision: the camera aims it
            self.work.guide = VisionGuide(session, vehicle.name, load_scene(self.exp.scene).board)
        self._open_bus(session, vehicle.name,
                       (topics.ESTIMATE.topic, *((topics.WORK.topic,) if self.work is not None else ())))
        self.armed_requested = False
        self._arm = None                              # the script's arm command while it waits for an answer
        self.seq = 0
        self.late = 0
        self.missing = 0
        self.poses = PoseInput()
        self.run_clock = RunClock()
        self.rejoin = Rejoin()
        self.last_pose: dict | None = None
        self.last_pose_at: float | None = None      # ground time the last good pose was taken
        self._last_sent: tuple | None = None         # (VehicleSetpoint, manipulator, spindle) sent last
        self._lost_announced = False
        self.z_start: float | None = None

    def _open_bus(self, session, name: str, own_topics: tuple[str, ...]) -> None:
        """The mocap subscription, the liveliness token, the rig's kill relay and the publishers (the shared
        topics and the family's ``own_topics``)."""
        self.session = session
        self.mocap: queue.Queue = queue.Queue()
        self._sub = session.declare_subscriber(bus.key_expr(name, bus.MOCAP_POSE),
                                               lambda s: self.mocap.put(bytes(s.payload)))
        # after the subscriber, on the same link: SITL waits for this token before its first tick
        self._alive = session.liveliness().declare_token(bus.key_expr(name, "ground/alive"))
        self.rig_kill = RigKillRelay(session, name, self.link)   # the rig's safety module cuts the motors
        self._pubs = {t: bus.declare_publisher(session, name, t, record=t in topics.RECORDS) for t in
                      (topics.SETPOINT.topic, *own_topics, topics.TIMING.topic, topics.TELEMETRY.topic,
                       topics.EVENTS)}

    # ------------------------------------------------------------------ one cycle
    def cycle(self, now: float, pose: dict | None) -> None:
        """One 120 Hz cycle at ground time ``now`` for the newest good mocap ``pose`` (None: none came)."""
        t0 = time.perf_counter()
        self._check_vehicle(now)
        for kill in self.rig_kill.poll():
            self._pubs["ground/events"].put(f"{now:.4f} rig kill relayed: {kill.reason}"[:topics.EVENT_MAX].encode())
        if pose is None:
            self.missing += 1
            self._hold(now, t0)
            return
        self.last_pose, self.last_pose_at, self._lost_announced = pose, now, False
        t_cap = pose["t_ns"] * 1e-9
        paused = self.run_clock.paused_s
        run_t = self.run_clock.time(t_cap)            # the experiment's time: 0 at its first sample
        if getattr(self.exp, "auto_arm", True) and not self.armed_requested and run_t >= ARM_AT:
            self._arm = self.link.arm()               # resent until the firmware answers
            self.armed_requested = True
        self._report_arm(now)
        if self.work is not None:                     # chapter 5's mode, on the experiment's time
            self.work.update(run_t, pose, self.loop, self.link)
        if self.interactive is not None:              # the GCS endpoint runs on the ground's own clock
            sp = self.interactive.step(now, pose["position"], self.loop.vel, self.loop.eta, self.link.view.omega)
        else:
            sp = self.exp.setpoint(run_t)
            if self.run_clock.paused_s != paused:     # after a gap: from where the vehicle is, back onto the script
                self.rejoin.start(run_t, pose["position"], sp.pos)
            sp = self.rejoin.apply(run_t, sp)
        if self.z_start is None:
            self.z_start = float(pose["position"][2])
        airborne = pose["position"][2] > self.z_start + ADAPT_ABOVE
        if self.interactive is not None and not self.link.view.armed:
            # disarmed (on the ground, or falling after a kill): nothing to learn without thrust, and
            # the next flight starts from the initial estimate, as PX4 resets its integrators on arming
            self.loop.arc.reset(self.theta_H0)
            airborne = False
        push = self.exp.push(run_t, pose["position"], self.loop.vel)
        # no adaptation on the ground, nor while pushing on a surface (the contact force is no disturbance)
        thrust = self.work.state.thrust if self.work is not None else None   # the impedance law's, in contact
        out = self.loop.step(t_cap, pose["position"], pose["quat"], sp,
                             adapt_on=airborne and push is None and thrust is None, push=push, thrust=thrust)
        if self.interactive is not None and self.interactive.idle_on_ground():
            out = dataclasses.replace(out, f_py=0.0, f_pz=0.0)        # armed, waiting for the take-off: idle
        manip = self.exp.manipulator(run_t) if self.exp.manipulator else 0.0
        spindle = self.work.state.spindle if self.work is not None else 0.0
        if setpoint_finite(out, manip):
            self.link.send_setpoint(out, manipulator=manip, spindle=spindle)
            self._last_sent = (out, manip, spindle)
        elif self._last_sent is not None:             # never a NaN (-> zero thrust) to the vehicle
            self.link.send_setpoint(self._last_sent[0], manipulator=self._last_sent[1], spindle=self._last_sent[2])
        self.link.heartbeat(now)
        t_ns = pose["t_ns"]
        self._pubs[topics.SETPOINT.topic].put(topics.SETPOINT.pack({
            "seq": self.seq, "t_ns": t_ns, "pos_d": sp.pos, "vel_d": sp.vel, "acc_d": sp.acc,
            "eta_d": out.eta_d, "eta_d_dot": out.eta_d_dot, "eta_d_ddot": out.eta_d_ddot,
            "f_py": out.f_py, "f_pz": out.f_pz, "mu": out.mu, "theta_r": out.theta_r, "mode": int(airborne)}))
        arc = self.loop.arc
        self._pubs[topics.ESTIMATE.topic].put(topics.ESTIMATE.pack({
            "t_ns": t_ns, "theta_hat_H": arc.theta_hat, "mass_estimate": arc.mass_estimate,
            "position": self.loop.position, "velocity": self.loop.vel, "eta": self.loop.eta,
            "s_lambda": self.loop.last_output.s}))
        self._publish_telemetry(now, self.link.view.theta_hat_L, self.link.view.wrench)
        if self.work is not None:
            self._pubs[topics.WORK.topic].put(topics.WORK.pack(self.work.record(t_ns, self.link.view.spindle_us)))
        self._relay_texts(now)
        self.seq += 1
        cycle_us = (time.perf_counter() - t0) * 1e6
        if self.interactive is not None:
            self.interactive.backend.ground_cycles.record(cycle_us)
        self._publish_timing(now, cycle_us, (now - t_cap) * 1e3)

    def _publish_telemetry(self, now: float, theta_hat_L, wrench) -> None:
        """The firmware's telemetry onto the bus (``theta_hat_L``, ``wrench``: the H-quad's (4.8), (4.30))."""
        v = self.link.view
        self._pubs[topics.TELEMETRY.topic].put(topics.TELEMETRY.pack({
            "t_ns": round(now * 1e9), "armed": int(v.armed), "mode": v.custom_mode & 0xFF, "eta": v.eta,
            "omega": v.omega, "servo_us": v.servo_us, "theta_hat_L": theta_hat_L, "wrench": wrench,
            "radio_messages": v.messages, "radio_parse_errors": v.parse_errors,
            "cycle_p50_us": v.cycle.get("p50_us", 0.0), "cycle_p99_us": v.cycle.get("p99_us", 0.0),
            "cycle_max_us": v.cycle.get("max_us", 0.0), "overruns": v.cycle.get("overruns", 0),
            "saturated": int(v.saturated),
            **{f"uplink_{r}": v.uplink_rejected.get(r, 0) for r in REJECTIONS},
            **{f"downlink_{r}": v.rejected[r] for r in REJECTIONS}}))

    def _hold(self, now: float, t0: float) -> None:
        """A cycle without a good pose: hold the last good state -- the last setpoint again, for at
        most MOCAP_HOLD_S -- then send none, so the firmware's uplink-loss failsafe (FS_UPLINK_TO:
        level, descend, disarm on the ground) takes over; never a setpoint computed from nothing.  The
        GCS endpoint goes on (on the ground's clock: its position health turns false)."""
        if self.interactive is not None:
            self.interactive.idle(now)
        held = self.last_pose_at is not None and now - self.last_pose_at <= MOCAP_HOLD_S
        if held and self._last_sent is not None:
            self.link.send_setpoint(self._last_sent[0], manipulator=self._last_sent[1], spindle=self._last_sent[2])
        elif self.last_pose_at is not None and not self._lost_announced:
            self._lost_announced = True
            text = f"{now:.4f} mocap lost for {now - self.last_pose_at:.2f} s: setpoints stopped, the vehicle's failsafe"
            self._pubs["ground/events"].put(text[:topics.EVENT_MAX].encode())
        self.link.heartbeat(now)
        if self.last_pose_at is not None:   # nothing on the bus before the world's first sample (after its recorders)
            self._relay_texts(now)
            self._publish_timing(now, (time.perf_counter() - t0) * 1e6, math.nan)

    def _report_arm(self, now: float) -> None:
        """The script's arm command, once the firmware has answered it (or never did): an event of the
        run's log, which the summary reads (a run that never armed is a failed run)."""
        if self._arm is None or self._arm.outcome() is None:
            return
        ok, reason = self._arm.outcome()
        text = f"{now:.4f} arm accepted by the vehicle" if ok else f"{now:.4f} ARM FAILED: {reason}"
        self._pubs["ground/events"].put(text[:topics.EVENT_MAX].encode())
        self._arm = None

    def _relay_texts(self, now: float) -> None:
        """The firmware's STATUSTEXTs and the endpoint's log lines onto ground/events (and to the GCS)."""
        v = self.link.view
        while v.texts:
            _, severity, text = v.texts.popleft()
            self._pubs["ground/events"].put(f"{now:.4f} firmware: {text}"[:topics.EVENT_MAX].encode())
            if self.interactive is not None:
                self.interactive.backend.relay(text, severity)   # to the GCS, as PX4 forwards its texts
        events = self.work if self.work is not None else self.interactive
        for text in events.take_events() if events is not None else ():
            self._pubs["ground/events"].put(f"{now:.4f} {text}"[:topics.EVENT_MAX].encode())

    def _check_vehicle(self, now: float) -> None:
        """The firmware's heartbeat: a lost vehicle (link.view.lost, VEHICLE_LOST_S) is said in the ground's
        log, on ground/events (the ULog's logged messages) and to the GCS."""
        text = self.link.check_lost(now)
        if text is None:
            return
        log.warning(text)
        self._pubs["ground/events"].put(f"{now:.4f} {text}"[:topics.EVENT_MAX].encode())
        if self.interactive is not None:
            d = self.link.d
            severity = d.MAV_SEVERITY_CRITICAL if self.link.view.lost else d.MAV_SEVERITY_INFO
            self.interactive.backend.relay(text, severity)

    def _publish_timing(self, now: float, cycle_us: float, mocap_age_ms: float) -> None:
        rejected = self.poses.rejected_total
        if self.interactive is not None:
            self.interactive.backend.mocap_rejected = rejected
        self._pubs[topics.TIMING.topic].put(topics.TIMING.pack({
            "t_ns": round(now * 1e9), "cycle_us": cycle_us, "mocap_age_ms": mocap_age_ms, "late": self.late,
            "missing_mocap": self.missing, "rejected_mocap": rejected, "loop_restarts": self.loop.restarts}))

    def take_mocap(self, count: int | None, timeout: float, now: float = 0.0) -> dict | None:
        """The newest good one of ``count`` mocap samples (lockstep: exactly that many), or of those
        waiting; every sample is checked (ground/mocap_input.py), a bad one dropped and counted."""
        payloads = []
        if count is None:
            try:
                payloads.append(self.mocap.get(timeout=timeout))
            except queue.Empty:
                return None
            while not self.mocap.empty():
                payloads.append(self.mocap.get_nowait())
        else:
            payloads = [self.mocap.get(timeout=timeout) for _ in range(count)]
        latest = None
        for payload in payloads:
            latest = self.poses.check(payload, now) or latest
        return latest

    def close(self) -> None:
        if self.interactive is not None:
            self.interactive.close()
        if self.work is not None and getattr(self.work, "guide", None) is not None:
            self.work.guide.close()
        self._alive.undeclare()
        self._sub.undeclare()
        self.rig_kill.close()


def run_lockstep(flight: GroundFlight, radio, address) -> int:
    client = LockstepClient(address, "ground", RATE_HZ, reads=("radio", "mocap"), writes=("radio",),
                            carried=carried(radio))
    try:
        while True:
            tick = client.wait_tick()
            now = tick.t
            n = tick.reads["radio"]
            if n:
                flight.link.feed(radio.read_exact(n, 5.0), now)
            before = flight.link.bytes_out
            pose = flight.take_mocap(tick.reads["mocap"], 5.0, now) if tick.reads["mocap"] else None
            flight.cycle(now, pose)
            client.done({"radio": flight.link.bytes_out - before})
    except SimulationEnded:
        return 0
    finally:
        client.close()


def run_realtime(flight: GroundFlight, radio, duration: float) -> int:
    """The loop on the bus clock (ground/bus_clock.py), for ``duration`` s of this host's clock."""
    clock = BusClock(flight.session, flight.v.name)
    clock.start()
    flight.link.clock = clock
    try:
        t_end = time.monotonic() + duration
        while time.monotonic() < t_end:
            flight.link.feed(radio.read_available(), clock.now())
            pose = flight.take_mocap(None, timeout=2.5 / RATE_HZ, now=clock.now())
            if pose is None:
                flight.late += 1
            flight.cycle(clock.now(), pose)
    finally:
        clock.close()
    return 0


def main(argv: list[str] | None = None, make_flight=None, module: str = "ground.flight") -> int:
    """The program.  ``make_flight(vehicle, experiment, radio, session, gcs, signing, radio_timing=)``: another family's
    loop in place of :class:`GroundFlight` (ground/vt_flight.py's program is this one with its own)."""
    ap = argparse.ArgumentParser(prog=f"python -m {module}", description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicle", default="hquad")
    ap.add_argument("--gains", help="gains file or name (params/gains/; default: the vehicle's name); "
                                    "it must name the vehicle")
    ap.add_argument("--scenario", default="circle")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--radio", required=True, help="serial device of the ground's radio (a pty in SITL, or "
                                                   "lockstep:radio when the world carries it in its lockstep frames)")
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("--links", default="default",
                    help="the radio's configuration (params/links/ name or path: the XBee's baud, packetisation and "
                         "air rate), from which the TIMESYNC offset models the uplink's delay")
    ap.add_argument("--lockstep", help="SITL lockstep address host:port (omit on hardware / real time)")
    ap.add_argument("--bus", default=bus.DEFAULT_ENDPOINT, help="Zenoh endpoint of the ground bus hub")
    ap.add_argument("--gcs-ports", default="14550,14540",
                    help="scenario idle: UDP ports the PX4-persona endpoint sends to (GCS, API client)")
    ap.add_argument("--gcs-host", default="127.0.0.1",
                    help="scenario idle: the address the endpoint's links bind (beyond loopback they require "
                         "MAVLink 2 signing: --gcs-signing-key)")
    ap.add_argument("--gcs-signing-key", help="the endpoint's MAVLink 2 key file (32 bytes or 64 hex digits; "
                                              "`arcflight signing passphrase` makes MAVProxy's and QGC's)")
    ap.add_argument("--manipulator", action="store_true",
                    help="scenario idle: the vehicle carries its 1-DOF arm (commanded with DO_SET_ACTUATOR)")
    add_signing_arguments(ap, "ground")
    ap.add_argument("--scene", help="scenario idle: the world's scene (a tool vehicle takes work targets on its board)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")   # to the run's ground.log
    radio = state_file = signing = None
    try:
        vehicle = load_vehicle(args.vehicle)
        if ground_program(vehicle) != module:
            raise ValueError(f"vehicle '{vehicle.name}' flies with python -m {ground_program(vehicle)}")
        gains = None if make_flight is not None else load_gains(args.gains or vehicle.name, vehicle)
        exp = None if args.scenario == "idle" else build(args.scenario, args.duration, vehicle)
        scene = load_scene(args.scene) if args.scene else None
        gcs = GcsListen(tuple(int(p) for p in args.gcs_ports.split(",")), args.gcs_host,
                        load_key(args.gcs_signing_key) if args.gcs_signing_key else None)
        if not args.unsigned:
            key, state_file = open_signing(args.signing_key, args.signing_state, "ground")
            signing = Signing(key, RADIO_LINK_ID, time.time, store=state_file)
        radio_timing = RadioTiming.from_params(load_links(args.links).radio)
        radio = open_port(args.radio, args.baud, "radio")
        if carried(radio) and not args.lockstep:
            raise ValueError(f"--radio {args.radio} is carried by the lockstep link: it needs --lockstep")
        session = bus.open_session(connect=[args.bus])
    except (ParamError, ValueError, OSError, bus.BusError, SigningKeyError) as exc:
        print(f"ground: error: {exc}", file=sys.stderr)
        if radio is not None:
            radio.close()
        return 2
    if state_file is not None:
        print(f"ground: radio signed with {args.signing_key or default_key_path()} "
              f"(fingerprint {state_file.fingerprint})", file=sys.stderr)
        if warning := state_file.take_warning():
            logging.getLogger("ground.radio").warning("%s", warning)
    if args.unsigned:
        logging.getLogger("ground.radio").warning("the radio is unsigned (--unsigned): anyone on its channel "
                                                  "can command the vehicle")
    if make_flight is not None:
        flight = make_flight(vehicle, exp, radio, session, gcs, signing, radio_timing=radio_timing)
    else:
        flight = GroundFlight(vehicle, gains, exp, radio, session, gcs, with_manipulator=args.manipulator,
                              scene=scene, signing=signing, radio_timing=radio_timing)
    try:
        if args.lockstep:
            return run_lockstep(flight, radio, args.lockstep)
        return run_realtime(flight, radio, args.duration if args.duration is not None
                            else (exp.duration if exp is not None else 3600.0))
    except LockstepError as exc:
        print(f"ground: lockstep: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        return 130
    finally:
        flight.close()
        session.close()
        radio.close()
        if signing is not None:
            state_file.close(signing.state())


if __name__ == "__main__":
    sys.exit(main())
