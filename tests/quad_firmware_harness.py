"""The quad's firmware (firmware.family: QuadFirmware) flying the quad plant in free air, in one process.

Every byte between the parts is the real one: the flight controller's MAVLink (tests/fakes AhrsStream:
ATTITUDE at 300 Hz from the plant's true attitude, VFR_HUD climb), the radio's (ground/vt_link.py's
VtVehicleLink: ARCFLIGHT_VT_STATE every 120 Hz ground cycle from the true position and velocity,
ARCFLIGHT_VT_REFERENCE every 6th, commands), and the Maestro frame decoded by SITL's ESC board
(sitl/devices/actuator_board.py) into the plant's rotor commands.  The test carries the bytes at the
three rates on the plant's clock (1200 Hz).  Used by tests/test_quad_firmware.py.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

import params
from firmware.app import Devices
from firmware.control.quad_pid import QuadSetpoint
from firmware.family import parts
from firmware.params_store import ParamStore
from firmware.quad_uplink import reference_of
from ground.vt_link import REFERENCE_EVERY, VtVehicleLink
from sitl.devices.actuator_board import ActuatorBoard
from sitl.frames import euler_zyx, rot_from_quat
from sitl.plant import Plant

from .fakes.devices import AhrsStream
from .fakes.ports import FakePort

FIRMWARE_HZ, GROUND_HZ = 300, 120


class QuadFirmwareFlight:
    """See the module docstring.  ``start``: the plant's initial position; ``uplink``: False stops the
    ground's state and reference messages (the uplink-loss failsafe's input)."""

    def __init__(self, start=(0.0, 0.0, 1.0), physics_hz: float = 1200.0):
        self.vehicle = v = params.load_vehicle("quad")
        fam = parts(v)
        self.fc, self.radio, self.act = FakePort(), FakePort(), FakePort()
        self.store = ParamStore(fam.param_defs, None)
        self.fw = fam.firmware(v, fam.gains, self.store, Devices(self.fc, self.radio, fam.actuators(self.act, v)))
        self.ground_port = FakePort()
        self.link = VtVehicleLink(self.ground_port)
        self.ahrs = AhrsStream()
        self.board = ActuatorBoard(v)
        self.plant = Plant(v, physics_hz=physics_hz, ground=False)
        self.plant.set_pose(tuple(start), (1.0, 0.0, 0.0, 0.0))
        self.uplink = True
        self._ground_cycles = 0

    def close(self) -> None:
        self.plant.close()

    def _ground(self, now: float, setpoint: QuadSetpoint) -> None:
        link, s = self.link, self.plant.state()
        link.feed(self.radio.take(), now)
        if self.uplink:
            link.send_state(now, s.position, s.velocity, float(euler_zyx(rot_from_quat(s.quat))[2]), adapt=True)
            if self._ground_cycles % REFERENCE_EVERY == 0:
                chi, chi_dot, chi_ddot, attitude = reference_of(setpoint)
                link.send_reference(now, chi, chi_dot, chi_ddot, attitude=attitude)
        link.heartbeat(now)
        self.radio.put(self.ground_port.take())        # the radio carries them to the firmware's next cycle
        self._ground_cycles += 1

    def _firmware(self, now: float) -> None:
        s = self.plant.state()
        self.fc.put(self.ahrs.attitude(now, s.quat, s.body_rates) + self.ahrs.climb(float(s.velocity[2])))
        self.fw.cycle(now, None)
        self.board.feed(self.act.take(), now)
        self.plant.command(self.board.thrusts, (0.0, 0.0))

    def fly(self, duration: float, setpoint: Callable[[float], QuadSetpoint],
            on_ground_cycle: Callable[[float], None] | None = None) -> dict[str, np.ndarray]:
        """Fly ``duration`` s of ``setpoint(t)``; the truth at the firmware's rate: t, position, eta, mode."""
        p = self.plant
        fw_every, ground_every = round(p.physics_hz / FIRMWARE_HZ), round(p.physics_hz / GROUND_HZ)
        log = {"t": [], "position": [], "eta": [], "mode": [], "thrusts": []}
        while p.t < duration - 1e-12:
            k, now = p.step_index, p.t
            if k % ground_every == 0:
                if on_ground_cycle is not None:
                    on_ground_cycle(now)
                self._ground(now, setpoint(now))
            if k % fw_every == 0:
                self._firmware(now)
                s = p.state()
                log["t"].append(now)
                log["position"].append(np.array(s.position))
                log["eta"].append(euler_zyx(rot_from_quat(s.quat)))
                log["mode"].append(int(self.fw.mode))
                log["thrusts"].append(list(self.board.thrusts))
            p.step()
        return {k: np.array(v) for k, v in log.items()}

