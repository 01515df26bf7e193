"""The firmware's 300 Hz loop in-process: fake devices, a test clock calling Firmware.cycle.

Bytes in are what the devices send (tools/bench_firmware.py: the Pixhawk's MAVLink 2 common
ATTITUDE/VFR_HUD in NED/FRD, the ground's ARCFLIGHT_TILT_SETPOINT and COMMAND_LONG in the arcflight
dialect); bytes out are parsed back with the dialect.  The closed loop at the end flies the
firmware on SITL's plant through SITL's actuator board.
"""
from __future__ import annotations

import gc
import math
import os

import numpy as np
import pytest

import params
from firmware.__main__ import Terminated
from firmware.app import LOOP_HZ, CycleStats, Devices, Firmware, run
from firmware.hal.clock import Clock, Cycle, SimulationEnded
from firmware.commander import Mode
from firmware.control.attitude_arc import INERTIA_KNOWN
from firmware.hal.maestro import frame_length
from firmware.params_store import ParamStore, firmware_param_defs
from params.mavlink_dialect import dialect
from sitl.devices.actuator_board import ActuatorBoard
from sitl.plant import Plant
from tests.fakes.devices import AhrsStream, GroundStream
from tests.fakes.firmware import FakeActuators, make_firmware
from tests.fakes.ports import FakePort

d = dialect()
DT = 1.0 / LOOP_HZ
DEG = math.pi / 180.0
G = params.GRAVITY


class Rig:
    """A Firmware on fake devices, stepped by a test clock at 300 Hz."""

    def __init__(self):
        self.v, self.g = params.load_vehicle("hquad"), params.load_gains("hquad")
        store = ParamStore(firmware_param_defs(self.v, self.g))
        self.fc, self.radio, self.act = FakePort(), FakePort(), FakeActuators()
        self.fw = Firmware(self.v, self.g, store, Devices(self.fc, self.radio, self.act))
        self.ahrs, self.ground = AhrsStream(), GroundStream()
        self._rx = d.MAVLink(None, 255, 190)
        self.received: list = []
        self.k = 0
        self.n_setpoints = 0
        self.uplink = True                  # the ground sends its 120 Hz setpoints
        self.eta = np.zeros(3)              # the attitude the AHRS reports (seed frames)
        self.climb: float | None = 0.0      # VFR_HUD climb at 30 Hz (None: not sent)
        self.hover = self.v.mass * G
        self.f_pz: float | None = None      # the setpoints' F_pz (None: hover)

    @property
    def t(self) -> float:
        return self.k * DT

    def cycle(self, fc_extra: bytes = b"", radio_extra: bytes = b"") -> dict:
        t = self.t
        self.fc.put(self.ahrs.attitude_eta(t, self.eta))
        if self.climb is not None and self.k % 10 == 0:
            self.fc.put(self.ahrs.climb(self.climb))
        self.fc.put(fc_extra)
        while self.n_setpoints / 120.0 <= t + 1e-12:
            if self.uplink:
                self.radio.put(self.ground.setpoint(0.0, self.hover if self.f_pz is None else self.f_pz,
                                                    [0.0, 0.0, 0.0]))
            self.n_setpoints += 1
        self.radio.put(radio_extra)
        written = self.fw.cycle(t, None)
        out = self.radio.take()
        assert written == {"actuators": frame_length(6), "radio": len(out)}
        self.received += self._rx.parse_buffer(out) or []
        self.k += 1
        return written

    def run(self, seconds: float, each=None) -> None:
        for _ in range(round(seconds / DT)):
            if each is not None:
                each(self)
            self.cycle()

    @property
    def thrusts(self) -> tuple:
        return self.act.commands[-1][0]

    def of_type(self, kind: str) -> list:
        return [m for m in self.received if m.get_type() == kind]

    def texts(self) -> list[str]:
        return [m.text for m in self.of_type("STATUSTEXT")]

    def acks(self, command: int) -> list[int]:
        return [m.result for m in self.of_type("COMMAND_ACK") if m.command == command]

    def arm(self) -> None:
        self.cycle(radio_extra=self.ground.arm())
        assert self.acks(d.MAV_CMD_COMPONENT_ARM_DISARM)[-1] == d.MAV_RESULT_ACCEPTED
        assert self.fw.mode == Mode.ARMED


ARM = d.MAV_CMD_COMPONENT_ARM_DISARM


def test_disarmed_motors_are_off_and_arming_is_acknowledged():
    rig = Rig()
    rig.run(0.5)
    assert all(c[0] == (0.0,) * 4 and c[1] == (0.0, 0.0) for c in rig.act.commands)
    hb = rig.of_type("HEARTBEAT")[-1]
    assert not hb.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == d.MAV_STATE_STANDBY
    rig.arm()
    rig.run(0.3)
    f = np.array(rig.thrusts)
    assert np.all(f > 0) and f.sum() == pytest.approx(rig.hover, rel=0.02)     # level hover: sum F_i = m g
    rig.run(1.0)
    hb = rig.of_type("HEARTBEAT")[-1]
    assert hb.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == d.MAV_STATE_ACTIVE


def test_arming_is_refused_without_a_setpoint_or_when_tilted():
    rig = Rig()
    rig.uplink = False
    rig.run(0.1)
    rig.cycle(radio_extra=rig.ground.arm())
    assert rig.acks(ARM) == [d.MAV_RESULT_DENIED] and rig.fw.mode == Mode.DISARMED
    assert any("no setpoint from the ground" in t for t in rig.texts())
    rig.uplink, rig.eta = True, np.array([15 * DEG, 0.0, 0.0])
    rig.run(0.1)
    rig.cycle(radio_extra=rig.ground.arm())
    assert rig.acks(ARM)[-1] == d.MAV_RESULT_DENIED
    assert any("not level: tilt 15.0 deg" in t for t in rig.texts())
    assert all(c[0] == (0.0,) * 4 for c in rig.act.commands)


def test_bad_bytes_are_counted_the_last_good_value_kept_and_the_loop_never_raises():
    rig = Rig()
    rig.run(0.1)
    rig.arm()
    rig.eta = np.array([3 * DEG, -2 * DEG, 0.5])
    rig.run(0.1)
    good = rig.fw.ahrs.latest.eta.copy()
    assert good == pytest.approx(rig.eta, abs=1e-6)
    rng = np.random.default_rng(5)
    a, g = rig.ahrs, rig.ground
    nan_att = a.raw_attitude(rig.t, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)
    fast = a.raw_attitude(rig.t, 0.0, 0.0, 0.0, 80.0, 0.0, 0.0)          # 80 rad/s: beyond any gyro
    bad_climb = a.climb(math.inf)
    truncated_sp = g.setpoint(0.0, rig.hover, [0.0, 0.0, 0.0])[:20]
    negative_sp = g.setpoint(0.0, -5.0, [0.0, 0.0, 0.0])
    before = (rig.fw.ahrs.rejected, rig.fw.ahrs.parse_errors, rig.fw.link.counters.parse_errors,
              rig.fw.link.counters.setpoints_rejected)
    # the bad samples arrive *instead of* the cycle's good one: the attitude must stay the last good one
    rig.eta = None
    for extra_fc, extra_radio in [(nan_att, b""), (fast, bytes(rng.integers(0, 256, 300, dtype=np.uint8))),
                                  (bad_climb, truncated_sp), (b"\xfd\x1c\x00" + nan_att[3:30], negative_sp)]:
        rig.fc.put(extra_fc)
        rig.radio.put(extra_radio)
        rig.fw.cycle(rig.t, None)
        rig.received += rig._rx.parse_buffer(rig.radio.take()) or []
        rig.k += 1
        assert np.array_equal(rig.fw.ahrs.latest.eta, good)
    fw = rig.fw
    assert fw.ahrs.rejected - before[0] == 3                     # NaN roll, 80 rad/s, inf climb
    assert fw.link.counters.parse_errors > before[2]             # junk and the truncated setpoint
    assert fw.link.counters.setpoints_rejected - before[3] == 1  # F_pz = -5 N
    assert any(t.startswith("setpoint rejected") for t in rig.texts())
    assert fw.stats.errors == 0 and fw.mode == Mode.ARMED
    # and the stream goes on: good samples are taken again
    rig.eta = np.array([1 * DEG, 0.0, 0.2])
    rig.run(0.05)
    assert fw.ahrs.latest.eta == pytest.approx(rig.eta, abs=1e-6) and fw.mode == Mode.ARMED
    assert fw.ahrs.parse_errors > before[1]                     # the truncated ATTITUDE cost a frame, counted


def test_an_exception_inside_the_cycle_is_counted_and_cuts_the_motors_for_that_cycle():
    rig = Rig()
    rig.run(0.1)
    rig.arm()
    rig.run(0.1)

    class Broken:
        def allocate(self, wrench):
            raise ZeroDivisionError("injected")
    real, rig.fw.allocator = rig.fw.allocator, Broken()
    rig.cycle()
    assert rig.fw.stats.errors == 1 and rig.thrusts == (0.0,) * 4
    assert "cycle error (1x): ZeroDivisionError: injected" in rig.texts()
    rig.fw.allocator = real
    rig.cycle()
    assert min(rig.thrusts) > 0 and rig.fw.mode == Mode.ARMED


@pytest.mark.parametrize("stop", [Terminated, KeyboardInterrupt])
@pytest.mark.parametrize("where", ["fc read", "allocation", "actuator write", "radio write"])
def test_a_stop_signal_landing_inside_a_guarded_step_ends_the_cycle(where, stop):
    """SIGTERM's handler (firmware/__main__.py) and Ctrl-C raise wherever the main thread is; inside
    the cycle's guards, which count and survive every error, the stop must still get out."""
    rig = Rig()
    rig.run(0.1)
    rig.arm()
    rig.run(0.1)

    def signalled(*_):
        raise stop
    if where == "fc read":
        rig.fc.read_available = signalled
    elif where == "allocation":
        rig.fw.allocator = type("Signalled", (), {"allocate": signalled})()
    elif where == "actuator write":
        rig.act.write = signalled
    else:
        rig.fw.dev.radio.write = signalled
        rig.fw.link.poll = lambda now: b"x"
    with pytest.raises(stop):
        rig.cycle()
    assert rig.fw.stats.errors == 0


class _FiveCycles(Clock):
    """A test clock: five cycles, then the simulation ends."""

    def __init__(self):
        self.k = 0

    def now(self) -> float:
        return self.k * DT

    def next_cycle(self, period: float) -> Cycle:
        if self.k == 5:
            raise SimulationEnded("five cycles")
        self.k += 1
        return Cycle(self.k, self.k * period, 0.0, 0, None)


def test_a_refused_real_time_priority_or_cpu_is_said_on_stderr_and_the_radio_and_the_loop_runs(capsys):
    rig = Rig()
    before = len(rig.act.commands)
    try:
        with pytest.raises(SimulationEnded):
            run(rig.fw, _FiveCycles(), rt_priority=10_000, cpu=4096)      # beyond SCHED_FIFO's 99; no such CPU
    finally:
        gc.unfreeze()                                                     # run() froze this test's heap
    err = capsys.readouterr().err
    assert "firmware: warning: no real-time priority:" in err and "firmware: warning: no CPU pinning:" in err
    rig.received += rig._rx.parse_buffer(rig.radio.take()) or []
    said = rig.texts()
    assert any(t.startswith("no real-time priority") for t in said) and any(t.startswith("no CPU pinning") for t in said)
    assert len(rig.act.commands) - before == 5 and os.sched_getscheduler(0) == os.SCHED_OTHER


def test_kill_cuts_the_motors_in_the_same_cycle_and_only_disarm_clears_it():
    rig = Rig()
    rig.run(0.1)
    rig.arm()
    rig.run(0.3)
    assert min(rig.thrusts) > 1.0
    rig.cycle(radio_extra=rig.ground.kill())
    assert rig.thrusts == (0.0,) * 4 and rig.fw.mode == Mode.TERMINATED
    assert rig.acks(d.MAV_CMD_DO_FLIGHTTERMINATION) == [d.MAV_RESULT_ACCEPTED]
    n = len(rig.act.commands)
    rig.run(1.0)                                               # setpoints keep coming: motors stay off
    assert all(c[0] == (0.0,) * 4 for c in rig.act.commands[n:])
    assert rig.of_type("HEARTBEAT")[-1].system_status == d.MAV_STATE_FLIGHT_TERMINATION
    rig.cycle(radio_extra=rig.ground.arm())
    assert rig.acks(ARM)[-1] == d.MAV_RESULT_DENIED and rig.fw.mode == Mode.TERMINATED
    rig.cycle(radio_extra=rig.ground.disarm())
    assert rig.fw.mode == Mode.DISARMED
    rig.arm()


def test_armed_on_a_zero_thrust_setpoint_the_rotors_idle_and_the_arc_learns_nothing_until_the_take_off():
    """The ground's idle on the ground (armed, waiting for a take-off) sends F = 0: with no thrust the
    attitude has no authority, so an attitude error there (a vehicle standing 0.2 rad off its yaw
    reference) must not wind the ARC's estimates up (stepped, the yaw's hit its bound and flipped the
    vehicle at the take-off in SITL).  The take-off starts from theta_L0."""
    rig = Rig()
    rig.f_pz = 0.0
    rig.run(0.1)
    rig.arm()
    rig.eta = np.array([0.05, -0.05, 0.2])
    rig.run(2.0)
    assert rig.fw.mode == Mode.ARMED
    assert rig.thrusts == (0.0,) * 4
    np.testing.assert_array_equal(rig.fw.arc.theta_hat_L, rig.fw.arc.theta_L0)
    rig.f_pz = None                                            # take-off: hover thrust
    rig.run(0.05)
    assert sum(rig.thrusts) > 0.5 * rig.hover                  # flying (and turning to its reference)
    assert np.abs(rig.fw.arc.theta_hat_L - rig.fw.arc.theta_L0).max() > 0.0   # in flight it learns again


def test_cycle_stats_percentiles_over_the_window():
    stats = CycleStats(period_s=1e-3, window=1000)
    assert stats.percentiles() == (0.0, 0.0)
    rng = np.random.default_rng(8)
    samples = rng.gamma(3.0, 60e-6, 2500)                    # s; the window keeps the last 1000
    for x in samples:
        stats.add(float(x))
    want = np.percentile(samples[-1000:] * 1e6, (50, 99), method="inverted_cdf")   # nearest rank
    assert stats.percentiles() == pytest.approx(tuple(want), rel=1e-12)
    assert stats.max_us == pytest.approx(samples.max() * 1e6) and stats.overruns == int((samples > 1e-3).sum())


def test_an_overrun_is_a_cycle_longer_than_its_period_and_sys_status_reports_the_load(monkeypatch):
    """The cycle's compute time on a clock the test scripts: 1, 3.3 and 3.4 ms cycles among 0.1 ms ones;
    only the 3.4 ms one is longer than 1/300 s (3.333 ms) and counts as an overrun, in SYS_STATUS
    errors_count1 too; SYS_STATUS load is the median compute time over the period (0.1 ms: 3.0 %)."""
    import types

    import firmware.app
    rig = Rig()
    cost = {100: 1e-3, 200: 3.3e-3, 300: 3.4e-3}
    clock = {"t": 0.0, "calls": 0}

    def perf_counter() -> float:      # each cycle reads it at its start and at its end
        clock["calls"] += 1
        if clock["calls"] % 2 == 0:
            clock["t"] += cost.get(clock["calls"] // 2, 1e-4)
        return clock["t"]
    monkeypatch.setattr(firmware.app, "time", types.SimpleNamespace(perf_counter=perf_counter))
    rig.run(0.1)
    rig.arm()
    rig.run(1.5)
    assert rig.fw.stats.overruns == 1 and rig.fw.stats.max_us == pytest.approx(3400.0)
    status = rig.of_type("SYS_STATUS")[-1]
    assert status.errors_count1 == 1 and status.load == 30


class Vertical:
    """1-D vertical model of the vehicle for the failsafe test: m z'' = sum F_i cos(arm_i) - m g - c z'.

    Rotor thrusts follow the commands with the vehicle file's first-order motor lag; the ground at
    z = 0 stops the fall.  Integrated at 1200 Hz (4 steps per firmware cycle)."""

    def __init__(self, vehicle, z0: float, drag: float = 0.1):
        self.m, self.tau = vehicle.mass, vehicle.rotors.time_constant
        self.c = drag
        self.z, self.vz = z0, 0.0
        self.f = np.full(4, vehicle.mass * G / 4)

    def step(self, commands, arms, dt: float, n: int = 4) -> None:
        cos = np.cos([arms[0], arms[1], arms[1], arms[0]])        # rotors 1, 4 on alpha; 2, 3 on beta
        for _ in range(n):
            h = dt / n
            self.f += (np.asarray(commands) - self.f) * (h / self.tau)
            acc = (float(self.f @ cos) - self.m * G - self.c * self.vz) / self.m
            self.vz += acc * h
            self.z += self.vz * h
            if self.z <= 0.0:
                self.z, self.vz = 0.0, max(self.vz, 0.0)


def test_uplink_loss_failsafe_descends_at_fs_desc_rate_and_disarms_on_the_ground():
    rig = Rig()
    store = rig.fw.store
    store.set("FS_DESC_RATE", 0.6)                               # m/s; not the default, to see it is used
    rate, timeout = float(store.get("FS_DESC_RATE")), float(store.get("FS_UPLINK_TO"))
    body = Vertical(rig.v, z0=3.0)
    rng = np.random.default_rng(11)
    trace = []

    def fly(r):
        c = r.act.commands[-1] if r.act.commands else ((0.0,) * 4, (0.0, 0.0), None)
        body.step(c[0], c[1], DT)
        r.climb = body.vz + float(rng.normal(0.0, 0.02))       # the flight controller's vertical speed
        trace.append((r.t, r.fw.mode, body.z, body.vz, sum(c[0])))

    rig.run(0.1, fly)
    body.z, body.vz, body.f[:] = 3.0, 0.0, rig.hover / 4      # take-off: hovering at 3 m when armed
    rig.arm()
    rig.run(1.0, fly)
    assert abs(body.z - 3.0) < 0.02                              # F_pz = m g hovers
    t_loss = rig.t
    rig.uplink = False
    rig.run(8.0, fly)

    tr = [(t, m, z, vz, f) for t, m, z, vz, f in trace if t >= t_loss]
    t_fs = next(t for t, m, *_ in tr if m == Mode.FAILSAFE)
    assert t_loss + timeout < t_fs <= t_loss + timeout + 2 * DT
    assert any(t.startswith("uplink lost for") for t in rig.texts())
    assert all(m == Mode.ARMED for t, m, *_ in tr if t < t_fs)
    # the climb-rate loop first drops the thrust below hover, then holds the descent
    assert min(f for t, m, z, vz, f in tr if m == Mode.FAILSAFE and t < t_fs + 0.2) < 0.95 * rig.hover
    t_ground = next(t for t, m, z, *_ in tr if z <= 0.0)
    steady = [vz for t, m, z, vz, f in tr if t_ground - 1.0 <= t < t_ground]
    assert len(steady) > 200
    assert np.mean(steady) == pytest.approx(-rate, abs=0.05)     # settles at FS_DESC_RATE ...
    assert np.max(np.abs(np.array(steady) + rate)) < 0.1        # ... within 0.1 m/s
    # on the ground: stopped for the landed time -> disarmed, motors off
    t_off = next(t for t, m, *_ in tr if m == Mode.DISARMED)
    assert t_ground < t_off <= t_ground + 1.5
    assert "failsafe descent on the ground: disarmed" in rig.texts()
    assert all(f == 0.0 for t, m, z, vz, f in tr if t > t_off + DT)


def test_failsafe_parameters_apply_while_running():
    """A PARAM_SET of FS_UPLINK_TO over the radio changes the failsafe at the next cycle."""
    rig = Rig()
    rig.run(0.1)
    rig.arm()
    rig.cycle(radio_extra=rig.ground.param_set("FS_UPLINK_TO", 1.5))
    assert any(m.param_id == "FS_UPLINK_TO" and m.param_value == pytest.approx(1.5)
               for m in rig.of_type("PARAM_VALUE"))
    rig.run(0.1)
    t_loss = rig.t
    rig.uplink = False
    rig.run(1.0)
    assert rig.fw.mode == Mode.ARMED                            # 1 s of silence < 1.5 s
    rig.run(0.6)
    assert rig.fw.mode == Mode.FAILSAFE and rig.t - t_loss > 1.5


def test_attitude_gains_apply_while_running():
    """ATT_EPS and ATT_KETA2_R set over the radio reach the attitude ARC at the next cycle."""
    rig = Rig()
    rig.run(0.1)
    assert rig.fw.arc.eps_eta != pytest.approx(40.0)
    rig.cycle(radio_extra=rig.ground.param_set("ATT_EPS", 40.0) + rig.ground.param_set("ATT_KETA2_R", 0.3))
    rig.run(0.02)
    assert rig.fw.arc.eps_eta == pytest.approx(40.0)
    assert rig.fw.arc.k_eta2[0] == pytest.approx(0.3)


def test_the_attitude_arc_is_built_from_the_parameter_store(tmp_path):
    """Saved ATT_* values (not the gains file's) are the ARC's from its construction, before any cycle,
    and ATT_VARIANT picks the variant; the gains file gives the rest (Gamma_L, bounds, theta_L0)."""
    v, g = params.load_vehicle("hquad"), params.load_gains("hquad")
    path = tmp_path / "params.json"
    store = ParamStore(firmware_param_defs(v, g), path)
    for name, value in (("ATT_KETA1_P", 7.5), ("ATT_KETA2_Y", 0.6), ("ATT_EPS", 33.0), ("ATT_VARIANT", 1)):
        assert store.set(name, value)[0]
    store.save()
    fw, *_ = make_firmware(store_path=path)
    arc = fw.arc
    assert arc.k_eta1.tolist() == [10.0, 7.5, 10.0] and arc.eps_eta == 33.0
    assert arc.k_eta2[2] == pytest.approx(0.6, rel=1e-7) and arc.k_eta2[2] != g.attitude.k_eta2[2]
    assert np.array_equal(arc.adapted, INERTIA_KNOWN)
    assert np.array_equal(arc.theta_hat_L, g.attitude.theta_L0)


def test_the_failsafe_hover_thrust_counts_the_manipulator():
    """Before the flight has its own samples the failsafe's hover thrust is the flown mass's weight:
    the vehicle file's mass, plus the manipulator's when it is carried."""
    v, g = params.load_vehicle("hquad"), params.load_gains("hquad")
    for carried, mass in ((False, v.mass), (True, v.mass + v.manipulator.mass)):
        fw = Firmware(v, g, ParamStore(firmware_param_defs(v, g)), Devices(FakePort(), FakePort(), FakeActuators()),
                      with_manipulator=carried)
        assert fw.hover_thrust == pytest.approx(mass * 9.81, rel=1e-12)


# ============================================================================ closed loop on the SITL plant
def test_attitude_arc_converges_on_the_sitl_plant():
    """Firmware (fake devices) on sitl.plant.Plant (ideal=False: motor lag, servo lag and slew, drag;
    z0 2 m, gravity on): physics 1200 Hz, firmware 300 Hz.  The plant's true state goes to the
    firmware as AHRS bytes; the firmware's Maestro frames go through SITL's ActuatorBoard to the
    plant.  The 'ground' holds F_pz = m g, F_py = 0 and steps the roll setpoint to 20 deg and back.

    Thresholds: after 0.6 s of settling from each step, roll error RMS < 0.5 deg (max < 1 deg) and
    pitch/yaw within 0.5 deg (measured: 0.04 deg RMS, 0.1 deg max); theta_hat_L inside its bounds at
    every cycle."""
    fw, fc, radio, act = make_firmware()
    v, g = fw.v, params.load_gains("hquad")
    lo, hi = np.array(g.attitude.theta_L_min), np.array(g.attitude.theta_L_max)
    plant = Plant(v, physics_hz=1200.0, ideal=False, z0=2.0)
    board = ActuatorBoard(v)
    ahrs, ground = AhrsStream(), GroundStream()
    steps = [(0.0, 0.0), (0.3, 20 * DEG), (1.6, 0.0)]
    t_end = 2.9
    log = []
    try:
        n_sp = 0
        for k in range(round(t_end * LOOP_HZ)):
            t = k / LOOP_HZ
            phi_d = [p for t0, p in steps if t >= t0 - 1e-12][-1]
            s = plant.state()
            fc.put(ahrs.attitude(t, s.quat, s.body_rates))
            if k % 10 == 0:
                fc.put(ahrs.climb(float(s.velocity[2]), float(s.position[2])))
            psi = math.atan2(2 * (s.quat[0] * s.quat[3] + s.quat[1] * s.quat[2]),
                             1 - 2 * (s.quat[2] ** 2 + s.quat[3] ** 2))
            while n_sp / 120.0 <= t + 1e-12:
                radio.put(ground.setpoint(0.0, v.mass * G, [phi_d, 0.0, 0.0], yaw_mocap=psi,
                                          time_us=round(t * 1e6)))
                n_sp += 1
            if k == 1:
                radio.put(ground.arm())
            fw.cycle(t, None)
            radio.take()
            if board.feed(act.take(), t):
                plant.command(board.thrusts, board.arm_angles)
            if k >= 2:
                assert fw.mode == Mode.ARMED, f"t={t:.3f}: {fw.mode.name}"
                th = fw.arc.theta_hat_L
                assert np.all(th >= lo - 1e-12) and np.all(th <= hi + 1e-12), f"t={t:.3f}: {th}"
            eta = fw.estimate.eta(fw.ahrs.latest.eta)
            log.append((t, phi_d, *eta, s.position[2]))
            for _ in range(4):
                plant.step()
    finally:
        plant.close()
    log = np.array(log)
    t, phi_d, phi, theta, psi, z = log.T
    for t0, t1 in ((0.3 + 0.6, 1.6), (1.6 + 0.6, t_end)):
        w = (t >= t0) & (t < t1)
        err = np.degrees(phi[w] - phi_d[w])
        assert np.sqrt(np.mean(err ** 2)) < 0.5 and np.abs(err).max() < 1.0, (t0, err)
        assert np.abs(np.degrees(theta[w])).max() < 0.5 and np.abs(np.degrees(psi[w])).max() < 0.5
    assert np.degrees(phi).max() < 22.0                       # overshoot of the 20 deg step below 2 deg
    assert z.min() > 0.2                                       # stayed in the air (F_pz = m g at 20 deg sinks)
    assert np.abs(fw.arc.theta_hat_L - fw.arc.theta_L0).max() > 1e-4     # the estimates did move (Ixx: 3 %)
