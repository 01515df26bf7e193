"""The SITL world: plant, scene, sensors, emulated devices and the clock, stepped together.

Everything the firmware and the ground read from hardware, the world
produces; everything they write to hardware, it consumes:

=============  =====================================  ==========================================
device         far end (the program opens the path)   what SITL does with it
=============  =====================================  ==========================================
``fc``         firmware: the Pixhawk UART              AHRS stream (sitl.sensors.ahrs), UART model
``actuators``  firmware: the Maestro's UART            decodes Maestro frames -> plant commands
``radio``      ground and firmware: the two XBees      XBee radio model in both directions
``mocap``      ground: Zenoh ``mocap/pose``            OptiTrack bridge (sitl.sensors.mocap)
=============  =====================================  ==========================================

A tool vehicle in the board scene (seed ch. 5) works on the board through the
:class:`~sitl.work_cell.WorkCell`: its drill or screwdriver model steps inside every
physics step with the spindle command of the actuator board's spindle channel, and the
board's F/T sensor publishes ``board/wrench`` (for the logger and the scoring only).

Per physics step at sim time t (integer ns): sensors sample the true state
when due and push their output into the link models; the participants due at
t get a lockstep TICK carrying the bytes delivered into each of their devices
since their last tick (``mocap`` counts samples published); their DONE says
what they wrote, which the world reads exactly and stamps with t (when it
is first needed: sitl/handoff.py); actuator bytes reach the actuator board
when the UART model says; the plant steps.

A rig world (``WorldConfig.rig``, docs/rig.md) flies the vehicle on the robot arm instead:
sitl/rig/stage.py's rig is the plant, its pose output takes the mocap's place on
``mocap/pose``, the ESC board's thrusts pass its rotor faults, and the rig program is the
lockstep participant ``rig`` (it reads ``arm``, the arm states published on the bus since its
last tick, and writes ``arm`` and ``kill``, whose payloads the world waits for).

In real-time mode there is no lockstep: the world paces itself by the wall
clock, the programs run on their own clocks, and bytes are stamped with the
sim time at which the world finds them.  A lockstep world with no participant
registered moves the devices' bytes the same way, at every step (nobody to wait for).

The world is on the critical path of a lockstep run, so a step does only what is due:
each sensor and link model says when its next event is (a sample, a release, a
byte arriving), the lockstep server when the next tick is, and one ``epoll``
(:class:`~sitl.pty.PtyPoller`) whether a program wrote into a pty; a step
before all of these skips that part, which would have done nothing.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pybullet as pb

from params import Tree, bus, standing_height

from .aero import Wind
from .contacts import ContactMonitor
from .devices.maestro_settings import MaestroSettings
from .families import make_board, make_plant
from .links import DeviceLink, Link, open_device, open_radio
from .handoff import Handoff
from .latency import LatencyProbe
from .lockstep import LockstepServer
from .clock_publisher import ClockPublisher
from .pacer import RealTimePacer
from .payload import Magnet
from .pty import PtyEndpoint, PtyPoller
from .rig.stage import RigStage
from .scene import Scene, build_scene
from .sensors import Ahrs, Mocap, Truth
from .sensors.camera_feed import camera_feed
from .sensors.timing import NEVER
from .work_cell import WorkCell, carries_tool

#: devices each participant reads and writes, as it declares them in its HELLO
FIRMWARE_READS, FIRMWARE_WRITES = ("fc", "radio"), ("actuators", "radio")
GROUND_READS, GROUND_WRITES = ("radio", "mocap"), ("radio",)


@dataclass
class WorldConfig:
    vehicle: Tree
    sensors: Tree
    links: Tree
    scene: Tree | None = None
    seed: int = 1
    physics_hz: float = 1200.0
    gui: bool = False
    lockstep: bool = True                    # False: real-time mode
    realtime_factor: float = 1.0             # real-time mode: sim seconds per wall second
    lockstep_bind: object = ("127.0.0.1", 0)  # port 0: any free port
    lockstep_timeout_s: float = 5.0
    carry: bool = False                      # lockstep: devices' bytes in the lockstep frames, no ptys (sitl/carrier.py)
    bus_listen: str = bus.DEFAULT_ENDPOINT
    dev_dir: Path | None = None              # symlinks dev/<name> to the pty paths, for people
    start_position: tuple = (0.0, 0.0, 0.0)  # body origin, {e}; z 0: standing on the ground
    with_manipulator: bool = False
    planned_contacts: tuple = ("ground",)    # scene bodies the experiment touches on purpose
    wind_mean: tuple = (0.0, 0.0, 0.0)
    wind_gust_std: float = 0.0
    wind_gust_tau: float = 1.0
    maestro: MaestroSettings | None = None   # the servo controller's settings (None: no serial timeout)
    rig: Tree | None = None                  # a rig file: the vehicle flies on the arm (sitl/rig/stage.py)
    rotor_faults: tuple = ()                 # on a rig: (rotor, speed fraction, from t) triples
    camera: Tree | None = None               # a camera file: its frames of the board (sitl/sensors/camera_feed.py)
    camera_rate: float = 10.0                # Hz


@dataclass
class WorldStats:
    sim_s: float = 0.0
    wall_s: float = 0.0
    steps: int = 0
    wait_s: float = 0.0          # wall time spent waiting for the participants' DONE
    ticks: dict = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("nan")


class World:
    """See the module docstring.  The constructor opens everything; close with :meth:`close`."""

    def __init__(self, cfg: WorldConfig):
        self.cfg = cfg
        self._closers: list = []
        self.server: LockstepServer | None = None
        try:
            self._open(cfg)
        except BaseException:   # e.g. the bus port is taken: free what was opened (ptys, their symlinks)
            self.close()
            raise

    def _open(self, cfg: WorldConfig) -> None:
        seeds = np.random.SeedSequence(cfg.seed).spawn(7)
        rng = [np.random.default_rng(s) for s in seeds]
        v = cfg.vehicle
        wind = Wind(cfg.wind_mean, cfg.wind_gust_std, cfg.wind_gust_tau, rng[0])
        z_rest = standing_height(v)
        x0, y0, z0 = cfg.start_position
        self.rig = None
        if cfg.rig is not None:   # the vehicle on the arm: the rig's plant, no scene
            self.rig = RigStage(cfg.rig, v, physics_hz=cfg.physics_hz, seed=cfg.seed,
                                pose_rate=cfg.sensors.mocap.rate, faults=cfg.rotor_faults, gui=cfg.gui)
            self._closers.append(self.rig.close)
            self.plant = self.rig.plant
            self.cfg = cfg = replace(cfg, scene=None)
        else:
            self.plant = make_plant(v, physics_hz=cfg.physics_hz, gui=cfg.gui, z0=max(z0, z_rest),   # by family
                                    with_manipulator=cfg.with_manipulator, wind=wind, ground=cfg.scene is None)
            self._closers.append(self.plant.close)
            self.plant.set_pose((x0, y0, max(z0, z_rest)), (1.0, 0.0, 0.0, 0.0))
        self.scene: Scene | None = build_scene(self.plant.client, cfg.scene) if cfg.scene is not None else None
        self.contacts = ContactMonitor(self.plant.client, self.plant.body_id, self.scene,
                                       expected=set(cfg.planned_contacts)) if self.scene is not None else None
        self.magnet = None
        if self.scene is not None and self.scene.payload is not None and self.plant.with_manipulator:
            self.magnet = Magnet(self.plant, v.manipulator.magnet_range)
            self.magnet.enabled = True   # a permanent magnet, as in 4.5.3
        self.work: WorkCell | None = None
        if carries_tool(v, self.plant.with_manipulator, cfg.scene):
            self.work = WorkCell(self.plant, self.scene.board.body_id, v, cfg.scene.board,
                                 cfg.sensors.force_torque, rng[5])

        self.ahrs = Ahrs(cfg.sensors.ahrs, rng[1], baud=cfg.links.flight_controller.baud)
        self.mocap = Mocap(cfg.sensors.mocap, rng[2]) if self.rig is None else self.rig.pose_output
        self.truth = Truth(cfg.sensors.truth)
        self.board = make_board(v, cfg.maestro)

        dev = cfg.dev_dir
        if dev is not None:
            Path(dev).mkdir(parents=True, exist_ok=True)
        link = lambda name: (Path(dev) / name) if dev is not None else None  # noqa: E731
        carry = cfg.carry and cfg.lockstep
        self.fc: DeviceLink = open_device(cfg.links.flight_controller, link("fc"), "fc" if carry else None)
        self._closers.append(self.fc.close)
        self.actuators: DeviceLink = open_device(cfg.links.actuators, link("actuators"), "actuators" if carry else None)
        self._closers.append(self.actuators.close)
        self.radio: Link = open_radio(cfg.links, rng[3], (link("radio-ground"), link("radio-firmware")), carry)
        self._closers.append(self.radio.close)
        self._poller = PtyPoller([ep for ep in (self.fc.endpoint, self.actuators.endpoint, self.radio.a, self.radio.b)
                                  if isinstance(ep, PtyEndpoint)])
        self._closers.append(self._poller.close)

        self.session = bus.open_session(listen=[cfg.bus_listen], connect=[], mode="peer")
        self._closers.append(self.session.close)
        if self.rig is not None:
            self.rig.serve(self.session)
        self._pub_mocap, self._pub_truth = self._pub(bus.MOCAP_POSE), self._pub(bus.SIM_TRUTH, record=True)
        self._pub_wrench = self._pub(bus.BOARD_WRENCH, record=True) if self.work is not None else None
        self.camera = camera_feed(cfg, self.scene is not None, rng[6], self.session, self._closers)

        if cfg.lockstep:
            self.server = LockstepServer(cfg.lockstep_bind, timeout_s=cfg.lockstep_timeout_s)
            self.server.start()
            self._closers.append(self.server.close)
            if carry:
                self.server.carry("firmware", {"fc": self.fc.endpoint, "radio": self.radio.b,
                                               "actuators": self.actuators.endpoint})
                self.server.carry("ground", {"radio": self.radio.a})
        self.pacer = None if cfg.lockstep else RealTimePacer(cfg.realtime_factor)
        self._clock = None if cfg.lockstep else ClockPublisher(self.pacer, self._pub(bus.SIM_CLOCK))
        # bytes delivered into each participant's devices since its last tick
        self._pending = {"firmware": {"fc": 0, "radio": 0}, "ground": {"radio": 0, "mocap": 0}, "rig": {"arm": 0}}
        # before these sim times (ns) nothing can happen: no sensor samples or releases, no
        # participant is due, no device has bytes due (when no participant ticks the devices)
        self._sense_due = 0
        self._tick_due = NEVER
        self._devices_due = 0
        self._ticking = False    # participants registered: bytes move at their ticks only
        self._handoff = Handoff(self)   # the participants ticked whose DONE is not collected yet
        self.stats = WorldStats()
        # what the experiments are scored on, measured on the true plant
        self.tunnel_min_clearance: float | None = None
        self.board_force: list[tuple[float, float]] = []   # (t, normal force vehicle-board, N) at 120 Hz
        self.payload_lifted_s: float | None = None          # when a caught payload left the shelf
        self.latency = LatencyProbe(cfg.sensors.mocap.rate)
        self.radio.tap_b = self.latency.uplink
        self._act_byte_ns = round(10e9 / cfg.links.actuators.baud)
        self._score_every = max(1, round(cfg.physics_hz / 120.0))
        self.mass_initial = self.plant.describe()["mass_kg"]

    # ------------------------------------------------------------------ wiring facts
    def _pub(self, topic: str, record: bool = False):
        return bus.declare_publisher(self.session, self.cfg.vehicle.name, topic, record=record)

    @property
    def device_paths(self) -> dict[str, str]:
        """Paths the programs open: fc, actuators, radio-ground, radio-firmware."""
        return {"fc": self.fc.path, "actuators": self.actuators.path,
                "radio-ground": self.radio.a.path, "radio-firmware": self.radio.b.path}

    @property
    def lockstep_address(self):
        return None if self.server is None else self.server.address

    def wait_for_participants(self, names, timeout_s: float = 20.0) -> None:
        """Wait for the lockstep participants (the world ticks those registered here) and, if the
        ground is one, for its mocap subscription: a Zenoh publication with no known subscriber
        is dropped, and the ground's first tick counts on the samples published before it."""
        if self.server is None:
            return
        if "rig" in names and self.rig is None:
            raise RuntimeError("a rig program is expected but this world is no rig (start it with a rig file)")
        try:
            self.server.wait_for_participants(names, timeout_s)
        finally:   # also those registered before a timeout are ticked
            self._ticking = bool(self.server.participants)
            self._tick_due = self.server.next_due_ns() if self._ticking else NEVER
        if "ground" in names:
            # the ground declares its liveliness token after its mocap subscriber, on the same
            # link to this hub: once the token is seen here, so is the subscription
            self._wait_token(bus.key_expr(self.cfg.vehicle.name, "ground/alive"), "the ground's", timeout_s)
        if "rig" in names:   # the rig program's, after its arm-state subscriber
            self._wait_token(self.rig.wait_key(), "the rig program's", timeout_s)

    def _wait_token(self, key: str, whose: str, timeout_s: float) -> None:
        if bus.wait_for_tokens(self.session, [key], timeout_s):
            raise RuntimeError(f"{whose} bus subscription did not appear within {timeout_s} s "
                               f"(is it connected to the bus at {self.cfg.bus_listen}?)")

    # ------------------------------------------------------------------ stepping
    def _sense(self, t_ns: int) -> None:
        ahrs, mocap, truth = self.ahrs, self.mocap, self.truth
        if min(ahrs.next_sample_ns, mocap.next_sample_ns, truth.next_sample_ns) <= t_ns:
            state = self.plant.state()
            ahrs.sample(state)
            mocap.sample(state)
            truth.sample(state)
        data = ahrs.emit(t_ns)
        if data:
            self.fc.send(t_ns, data)
            self._devices_due = min(self._devices_due, self.fc.next_due_ns)
        for payload in mocap.emit(t_ns):
            self._pub_mocap.put(payload)
            self._pending["ground"]["mocap"] += 1
        for payload in truth.emit(t_ns):
            self._pub_truth.put(payload)
        self._sense_due = min(ahrs.next_event_ns, mocap.next_event_ns, truth.next_event_ns)

    def _deliver(self, t_ns: int, ready) -> None:
        """Devices' bytes due by t into the ptys (counted for the next ticks); the ptys in
        ``ready`` (a :class:`~sitl.pty.PtyPoller`'s answer) are read first.  A link with
        no byte due and no pty to read is left alone (its pump would do nothing)."""
        fc, radio = self.fc, self.radio
        read_fc = fc.endpoint in ready
        if read_fc or t_ns >= fc.next_due_ns:
            self._pending["firmware"]["fc"] += fc.pump(t_ns, read=read_fc)
        if t_ns >= fc.from_program.next_due_ns:   # commands to the Pixhawk (fc-setup): PX4 answers
            self.ahrs.receive(t_ns, fc.from_program.deliver(t_ns))
            self._sense_due = min(self._sense_due, self.ahrs.next_event_ns)
        read_a, read_b = radio.a in ready, radio.b in ready
        if read_a or read_b or t_ns >= radio.next_due_ns:
            into = radio.pump(t_ns, read=(read_a, read_b))
            self._pending["ground"]["radio"] += into.into_a
            self._pending["firmware"]["radio"] += into.into_b

    def _tick(self, t_ns: int, due: list[str]) -> bytes:
        """Tick the participants ``due`` at t; returns the actuator bytes that reached the board by t.
        The DONEs are collected when first needed (sitl/handoff.py): the world steps on meanwhile."""
        early = self._handoff.collect()     # the radio moves now: everyone's bytes first
        self._deliver(t_ns, self._poller.ready())
        counts = {name: dict(self._pending[name]) for name in due if name in self._pending}
        early += self._handoff.begin(t_ns, due, counts)
        self._tick_due = self.server.next_due_ns()
        wire = self.actuators.from_program
        return early + (wire.deliver(t_ns) if t_ns >= wire.next_due_ns else b"")

    def _run_devices(self, t_ns: int) -> bytes:
        """Real time, or lockstep with nobody to wait for: the devices run on their own, every
        step (a step in which no pty was written and no byte is due moves nothing)."""
        ready = self._poller.ready()
        if not ready and t_ns < self._devices_due:
            return b""
        self._deliver(t_ns, ready)
        act = self.actuators
        wire = act.from_program
        read = act.endpoint in ready
        data = act.received(t_ns, read=read) if read or t_ns >= wire.next_due_ns else b""
        self._devices_due = min(self.fc.next_due_ns, self.fc.from_program.next_due_ns, self.radio.next_due_ns,
                                wire.next_due_ns)
        return data

    def step(self) -> None:
        """One physics step (see the module docstring)."""
        plant = self.plant
        t_ns = plant.t_ns
        if t_ns >= self._sense_due:
            self._sense(t_ns)
        if self.camera is not None and t_ns >= self.camera.next_ns:
            self.camera.step(t_ns, plant.state())
        if self.rig is not None:
            self._pending["rig"]["arm"] += self.rig.publish_arm(t_ns)
        if not self._ticking:
            data = self._run_devices(t_ns)
            if self.rig is not None:
                self.rig.take(t_ns, None)
        elif t_ns >= self._tick_due and (due := self.server.due(t_ns)):
            data = self._tick(t_ns, due)
        else:   # bytes only move at ticks
            data = self._handoff.at_step()
            wire = self.actuators.from_program
            data += wire.deliver(t_ns) if t_ns >= wire.next_due_ns else b""
        board, t = self.board, plant.t
        changed = board.feed(data, t) if data else False
        if t >= board.timeout_at:      # the controller's serial timeout: no command from the firmware
            changed = board.expire(t) or changed
        if changed:
            if self.rig is not None:
                self.rig.command_rotors(board.thrusts)   # the rotor faults act here
            else:
                plant.command(board.thrusts, board.arm_angles, board.manipulator_angle)
            if self.work is not None:
                self.work.spindle_command = board.spindle
        if self.magnet is not None and self.magnet.held is None:
            p = self.scene.payload
            self.magnet.update([(p.body_id, self.scene.magnet_point())])
        if self.rig is not None:
            self.rig.step()
        else:
            plant.step()
        if self.work is not None:
            self._work_step(plant)
        if self.contacts is not None:
            self.contacts.update(plant.t, plant.base_velocity(), plant.base_com())
            if plant.step_index % self._score_every == 0:
                self._score()
        if self._clock is not None:
            self._clock.pace(plant.t_ns)

    def _work_step(self, plant: Plant) -> None:
        """After a physics step with the work cell: its F/T payloads onto the bus; a screw for a
        screwdriver standing on the ground with its motors off."""
        for payload in self.work.emit(plant.t_ns):
            self._pub_wrench.put(payload)
        motors_off = max(self.board.thrusts) <= 0.0
        on_ground = motors_off and plant.state().position[2] < standing_height(self.cfg.vehicle) + 0.01
        self.work.on_ground(plant.t, on_ground)

    def _score(self) -> None:
        """Tunnel clearance near the tunnel; normal force on the board (sim-only scoring)."""
        sc = self.scene
        if sc.tunnel is not None:
            x = self.plant.state().position[0]
            if sc.tunnel.entry_x - 0.6 <= x <= sc.tunnel.exit_x + 0.6:
                c = self.contacts.clearance(sc.tunnel.body_names, max_distance=0.3)
                if self.tunnel_min_clearance is None or c < self.tunnel_min_clearance:
                    self.tunnel_min_clearance = c
        if sc.board is not None:
            pts = pb.getContactPoints(self.plant.body_id, sc.board.body_id, physicsClientId=self.plant.client)
            self.board_force.append((self.plant.t, float(sum(p[9] for p in pts))))
        if self.magnet is not None and self.magnet.held is not None and self.payload_lifted_s is None:
            # the payload's weight is the vehicle's once the box has left everything it rested on
            box = sc.payload.body_id
            if not any(p[2] not in (box, self.plant.body_id)
                       for p in pb.getContactPoints(bodyA=box, physicsClientId=self.plant.client)):
                self.payload_lifted_s = self.plant.t

    @property
    def mass_true(self) -> float:
        """The vehicle's true mass now: the plant's links plus a held payload."""
        held = self.magnet is not None and self.magnet.held is not None
        return self.mass_initial + (self.scene.payload.mass if held else 0.0)

    def run(self, duration_s: float, on_step=None) -> WorldStats:
        """Step for ``duration_s`` of sim time; ``on_step(world)`` after each step may return True to stop."""
        n = round(duration_s * self.cfg.physics_hz)
        wall0 = time.perf_counter()
        t0 = self.plant.t
        try:
            for _ in range(n):
                self.step()
                if on_step is not None and on_step(self):
                    break
            self._handoff.collect()   # the last ticks' bytes enter the links (and their statistics)
        finally:   # also when a participant is lost: the summary says how far the run got
            self.stats.wall_s += time.perf_counter() - wall0
            self.stats.sim_s += self.plant.t - t0
            self.stats.steps = self.plant.step_index
        return self.stats

    def link_stats(self) -> dict:
        """Each direction's counters, and its byte latency (sender's write to delivery, sim time)."""
        def d(s):
            return {**{k: getattr(s, k) for k in ("bytes_in", "bytes_delivered", "packets", "packets_lost",
                                                   "bit_errors", "overflow_bytes", "max_buffer_fill")},
                    "latency_mean_ms": s.mean_latency_s * 1e3, "latency_max_ms": s.max_latency_s * 1e3}
        return {"radio_up": d(self.radio.a_to_b.stats), "radio_down": d(self.radio.b_to_a.stats),
                "fc": d(self.fc.to_program.stats), "actuators": d(self.actuators.from_program.stats),
                "maestro_errors": self.board.decoder.errors, "maestro_timeouts": self.board.maestro.timeouts}

    def close(self, reason: str = "world closed") -> None:
        if self.server is not None:
            try:
                self.server.shutdown(reason)
            except Exception:
                pass
        while self._closers:
            closer = self._closers.pop()
            try:
                closer()
            except Exception:
                pass

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
