"""The vector-thrust firmware's uplink-loss failsafe and kill in a closed loop, in-process and deterministic.

The firmware program's loop (VectorThrustFirmware.cycle at 300 Hz on a test clock) on fake ports: the
flight controller's MAVLink ATTITUDE and VFR_HUD made from the plant's state (tests/fakes/devices.py), the
ground's ARCFLIGHT_VT_STATE / _REFERENCE from the ground's own encoder (ground/vt_link.py, 120 Hz and
20 Hz), its actuator frames into SITL's vector-thrust Maestro board configured from params/maestro/vt3.xml,
driving SITL's PyBullet plant of vt3 (motor and servo lags, ground plane).  The same failsafes flown in
the real-time stack are in tests/experiments/vt3_operators_by_hand.py; here they are measured without scheduling noise.

Thresholds, with the store's defaults (FS_UPLINK_TO 0.5 s, FS_DESC_RATE 0.5 m/s, landed after 1 s at
rest, not in the failsafe's first second): the failsafe starts within two cycles of the timeout; the
body stays within 5 deg of level and 0.3 m of where it was; the descent settles at FS_DESC_RATE within
0.1 m/s, reached without the total thrust dipping below 70 % of hover; the firmware disarms within
2.5 s of touch-down and the motors stay off.  Armed on the ground
when the uplink goes: the vehicle stays on the ground, level, and is disarmed.  A kill: motors off in
the cycle that reads it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import params
from firmware.app import LOOP_HZ, Devices
from firmware.commander import Limits, Mode
from firmware.family import parts
from firmware.frames import euler_from_rot, quat_from_rot, rot_be, rot_from_quat
from firmware.params_store import ParamStore
from ground.flight import ADAPT_ABOVE
from ground.vt_link import VtVehicleLink
from params.mavlink_dialect import dialect
from sitl.devices.maestro_settings import load_settings
from sitl.devices.vt_actuator_board import VtActuatorBoard
from sitl.vt_plant import VectorThrustPlant
from tests.fakes.devices import AhrsStream, GroundStream
from tests.fakes.ports import FakePort

from .conftest import ROOT

DT = 1.0 / LOOP_HZ
PHYSICS_PER_CYCLE = 4                  # 1200 Hz
LIMITS = Limits()


class VtRig:
    """vt3's firmware, Maestro board and plant, and the ground's uplink, stepped at 300 Hz (module docstring)."""

    def __init__(self, z0: float):
        self.v = v = params.load_vehicle("vt3")
        fam = parts(v)
        self.fc, self.radio, self.act = FakePort(), FakePort(), FakePort()
        self.fw = fam.firmware(v, fam.gains, ParamStore(fam.param_defs, None),
                               Devices(self.fc, self.radio, fam.actuators(self.act, v)))
        self.n = v.geometry.arms
        self.board = VtActuatorBoard(v, load_settings(ROOT / "params" / "maestro" / "vt3.xml"))
        self.plant = VectorThrustPlant(v, physics_hz=PHYSICS_PER_CYCLE * LOOP_HZ)
        self.plant.set_pose((0.0, 0.0, z0), quat_from_rot(rot_be(0.0, 0.0, 0.0)))
        self.ground_port = FakePort()
        self.link = VtVehicleLink(self.ground_port)
        self.ahrs, self.commands = AhrsStream(), GroundStream()
        self.z_ground = params.standing_height(v)
        self.target = np.array([0.0, 0.0, z0, 0.0, 0.0, 0.0])
        self.uplink = True
        self.k = self.n_states = 0
        self._rx, self.texts = dialect().MAVLink(None, 255, 190), []
        self.trace: list[tuple] = []         # (t, mode, position, eta, velocity, thrusts)

    @property
    def t(self) -> float:
        return self.k * DT

    def cycle(self, radio_extra: bytes = b"") -> None:
        t, s = self.t, self.plant.state()
        self.fc.put(self.ahrs.attitude(t, s.quat, s.body_rates))
        if self.k % 10 == 0:
            self.fc.put(self.ahrs.climb(float(s.velocity[2])))
        while self.n_states / 120.0 <= t + 1e-12:            # the ground's 120 Hz cycle, a reference every 6th
            if self.uplink:
                eta = euler_from_rot(rot_from_quat(s.quat))
                adapt = s.position[2] > self.z_ground + ADAPT_ABOVE          # the ground's rule (airborne)
                self.link.send_state(t, s.position, s.velocity, float(eta[2]), adapt=adapt)
                if self.n_states % 6 == 0:
                    self.link.send_reference(t, self.target, np.zeros(6), np.zeros(6))
                self.link.heartbeat(t)
            self.n_states += 1
        self.radio.put(self.ground_port.take() + radio_extra)
        self.fw.cycle(t, None)
        self.texts += [m.text for m in self._rx.parse_buffer(self.radio.take()) or [] if m.get_type() == "STATUSTEXT"]
        self.board.feed(self.act.take(), t)
        for _ in range(PHYSICS_PER_CYCLE):
            if self.plant.step_index * self.plant.dt >= self.board.timeout_at:
                self.board.expire(self.board.timeout_at)
            a = self.board.arm_angles
            self.plant.command(self.board.thrusts, a[:self.n], a[self.n:])
            self.plant.step()
        s = self.plant.state()
        self.trace.append((self.t, self.fw.mode, s.position.copy(), euler_from_rot(rot_from_quat(s.quat)),
                           s.velocity.copy(), np.array(s.thrusts)))
        self.k += 1

    @classmethod
    def hovering(cls, seconds: float, z0: float = 1.0) -> "VtRig":
        """A rig whose vehicle starts at ``z0``, is armed after 0.1 s and holds it for ``seconds``."""
        rig = cls(z0=z0)
        rig.run(0.1)
        rig.arm()
        rig.run(seconds)
        return rig

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            self.cycle()

    def arm(self) -> None:
        self.cycle(self.commands.arm())
        assert self.fw.mode == Mode.ARMED, self.texts

    def after(self, t0: float) -> list[tuple]:
        return [r for r in self.trace if r[0] >= t0]


def tilt_deg(eta) -> float:
    return math.degrees(max(abs(eta[0]), abs(eta[1])))


@pytest.fixture(scope="module")
def hover_loss():
    """Hovering at 1 m (3 s), then no uplink for 8 s."""
    rig = VtRig.hovering(3.0)
    t_loss = rig.t
    rig.uplink = False
    rig.run(8.0)
    return rig, t_loss


def test_hovering_the_vehicle_holds_its_pose(hover_loss):
    rig, t_loss = hover_loss
    held = [r for r in rig.trace if t_loss - 1.0 <= r[0] < t_loss]
    print(f"\nvt3 hover: max error {max(np.linalg.norm(r[2] - rig.target[:3]) for r in held):.4f} m, max tilt "
          f"{max(tilt_deg(r[3]) for r in held):.2f} deg")
    assert max(np.linalg.norm(r[2] - rig.target[:3]) for r in held) < 0.05
    assert max(tilt_deg(r[3]) for r in held) < 2.0


def test_uplink_loss_levels_descends_at_fs_desc_rate_lands_and_disarms(hover_loss):
    rig, t_loss = hover_loss
    tr = rig.after(t_loss)
    t_fs = next(r[0] for r in tr if r[1] == Mode.FAILSAFE)
    # the last state arrived in the ground's last cycle before the loss (<= 1/120 s before it)
    assert t_loss + LIMITS.uplink_timeout - 1 / 120 - DT < t_fs <= t_loss + LIMITS.uplink_timeout + 2 * DT
    assert all(r[1] == Mode.ARMED for r in tr if r[0] < t_fs)
    t_down = next(r[0] for r in tr if r[2][2] < rig.z_ground + 0.01)
    steady = [r[4][2] for r in tr if t_fs + 1.0 <= r[0] < t_down - 0.1]
    t_off = next(r[0] for r in tr if r[1] == Mode.DISARMED)
    x0 = tr[0][2]
    print(f"\nvt3 failsafe: descent {np.mean(steady):.3f} m/s over {len(steady) * DT:.2f} s, touch-down "
          f"{t_down - t_loss:.2f} s, disarmed {t_off - t_loss:.2f} s after the loss; max tilt "
          f"{max(tilt_deg(r[3]) for r in tr):.2f} deg, drift {max(np.linalg.norm(r[2][:2] - x0[:2]) for r in tr):.3f} m")
    assert len(steady) * DT >= 0.5
    assert np.mean(steady) == pytest.approx(-LIMITS.descent_rate, abs=0.1)
    assert np.max(np.abs(np.array(steady) + LIMITS.descent_rate)) < 0.2
    assert max(tilt_deg(r[3]) for r in tr) < 5.0
    assert max(np.linalg.norm(r[2][:2] - x0[:2]) for r in tr) < 0.3
    assert t_down < t_off <= t_down + 2.5
    assert all(r[5].max() < 0.02 for r in tr if r[0] > t_off + 0.2)          # N: motors off (lag 20 ms)
    # on the ground the wrench ramps to idle (firmware/ground_contact.py) before the commander disarms
    hover = rig.v.mass * params.GRAVITY
    t_idle = next(r[0] for r in tr if r[0] > t_down and r[5].sum() < 0.05 * hover)
    print(f"motors idle {t_idle - t_down:.2f} s after the touch-down")
    assert t_idle <= t_down + 0.8 and t_idle < t_off
    assert tr[-1][2][2] < rig.z_ground + 0.01
    # flown down, not dropped: the descent rate is reached at FS_DESC_ACCEL (a step asked 2.35 N of 5.0)
    assert min(r[5].sum() for r in tr if r[0] < t_down) > 0.7 * hover


def test_uplink_loss_armed_on_the_ground_stays_there_level_and_disarms():
    rig = VtRig(z0=params.standing_height(params.load_vehicle("vt3")))
    rig.run(0.5)                                  # settled on its feet
    rig.target[2] = rig.plant.state().position[2]
    rig.arm()
    rig.run(1.0)
    t_loss = rig.t
    rig.uplink = False
    rig.run(4.0)
    tr = rig.after(t_loss)
    t_off = next((r[0] for r in tr if r[1] == Mode.DISARMED), None)
    print(f"\nvt3 failsafe on the ground: max height {max(r[2][2] for r in tr) - rig.z_ground:.4f} m above "
          f"standing, max tilt {max(tilt_deg(r[3]) for r in tr):.2f} deg, disarmed "
          f"{None if t_off is None else round(t_off - t_loss, 2)} s after the loss")
    assert max(r[2][2] for r in tr) < rig.z_ground + 0.02
    assert max(tilt_deg(r[3]) for r in tr) < 5.0
    assert t_off is not None and t_off <= t_loss + LIMITS.uplink_timeout + 1.0 + LIMITS.landed_time + 0.5


def test_kill_in_the_hover_cuts_every_motor_in_the_cycle_that_reads_it():
    rig = VtRig.hovering(1.5)
    assert rig.board.thrusts and sum(rig.board.thrusts) > 0.8 * rig.v.mass * params.GRAVITY
    rig.cycle(rig.commands.kill())
    assert rig.fw.mode == Mode.TERMINATED
    assert rig.board.thrusts == [0.0] * rig.n                 # the ESC pulses of that cycle's frame
    t_kill = rig.t
    rig.run(1.0)
    after = rig.after(t_kill)
    assert all(r[1] == Mode.TERMINATED for r in after)
    assert all(r[5].max() < 0.05 for r in after if r[0] > t_kill + 0.1)    # N: the motor lag, 20 ms
    assert min(r[4][2] for r in after) < -2.0                               # it fell
