"""The quad's cascaded PID in the firmware (firmware/quad_firmware.py), its setpoints on the radio, its
allocation and failsafes, flying the quad plant in free air (tests/quad_firmware_harness.py: every byte real).

Step responses against the cascade's linear model: the altitude and horizontal loops are
position P -> velocity PI on a double integrator, Y/R = k_v k_p (s + k_i / k_v) /
(s^3 + k_v s^2 + (k_v k_p + k_i) s + k_i k_p) with the gains file's numbers (z: k_p 3, k_v 6,
k_i 5; x: 1.2, 3, 1), and yaw the attitude P over the rate loop (first order, 1/k_att = 0.25 s).
The steps are small enough that no speed or rate limit binds.  A flight may overshoot at most 5
percentage points more than its model, and settle (2 %) at most 0.6 s later: the motors' 30 ms lag,
the 120 Hz state and the 20 Hz reference are not in the model.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from firmware.allocation.quad_mixer import QuadMixer
from firmware.commander import Mode
from firmware.control.quad_pid import QuadSetpoint
from firmware.quad_uplink import reference_of, setpoint_of
from ground.rig.metrics import step_metrics

from .quad_firmware_harness import QuadFirmwareFlight

OVERSHOOT_MARGIN = 0.05          # fraction of the step beyond the model's
SETTLING_MARGIN_S = 0.6
Z0, Z_STEP, X_STEP, YAW_STEP = 1.0, 0.1, 0.2, 0.2
T_Z, T_X, T_YAW, T_END = 4.0, 8.0, 12.0, 15.0


def model_step(kp: float, kv: float, ki: float) -> dict:
    """Overshoot and 2 % settling of the position-P / velocity-PI loop on a double integrator."""
    t = np.linspace(0.0, 10.0, 10001)
    _, y = signal.step(([kv * kp, ki * kp], [1.0, kv, kv * kp + ki, ki * kp]), T=t)
    return step_metrics(t, y, 0.0, 0.0, 1.0)


def _arm_at(flight, t_arm: float):
    armed = []

    def hook(now: float) -> None:
        if now >= t_arm and not armed:
            armed.append(flight.link.arm())
    return hook, armed


@pytest.fixture(scope="module")
def steps():
    """One flight: arm, hover at Z0, then a z step, an x step and a yaw step."""
    f = QuadFirmwareFlight(start=(0.0, 0.0, Z0))

    def setpoint(t: float) -> QuadSetpoint:
        return QuadSetpoint(z=Z0 + Z_STEP * (t >= T_Z), yaw=YAW_STEP * (t >= T_YAW), xy=(X_STEP * (t >= T_X), 0.0))
    hook, armed = _arm_at(f, 0.02)
    try:
        log = f.fly(T_END, setpoint, hook)
        yield f, log, armed
    finally:
        f.close()


def test_the_setpoint_crosses_the_radio_in_both_modes():
    for sp in (QuadSetpoint(z=1.2, yaw=0.3, vz=0.1, az=-0.2, yaw_rate=0.05, xy=(0.4, -0.1), vxy=(0.2, 0.0),
                            axy=(0.0, 0.3)),
               QuadSetpoint(z=0.9, yaw=-1.0, vz=-0.05, yaw_rate=0.2, roll=0.03, pitch=-0.04)):
        assert setpoint_of(*reference_of(sp)) == sp


def test_the_firmware_arms_and_holds_the_hover(steps):
    f, log, armed = steps
    assert armed and armed[0].outcome() == (True, "")
    t, p = log["t"], log["position"]
    hover = (t > 3.0) & (t < T_Z)
    assert np.abs(p[hover, 2] - Z0).max() <= 0.01          # within 1 cm after the take-off transient
    assert f.fw.link.counters.setpoints_rejected == 0


@pytest.mark.parametrize("axis, t0, t1, y0, step, gains", [
    ("z", T_Z, T_X, Z0, Z_STEP, (3.0, 6.0, 5.0)),
    ("x", T_X, T_YAW, 0.0, X_STEP, (1.2, 3.0, 1.0)),
])
def test_position_steps_match_the_cascades_linear_model(steps, axis, t0, t1, y0, step, gains):
    f, log, _ = steps
    t = log["t"]
    m = t < t1
    y = log["position"][m, "xyz".index(axis)]
    got, model = step_metrics(t[m], y, t0, y0, y0 + step), model_step(*gains)
    print(axis, "flight", got, "model", model)
    assert got["overshoot"] <= model["overshoot"] + OVERSHOOT_MARGIN
    assert got["settling_s"] <= model["settling_s"] + SETTLING_MARGIN_S


def test_yaw_step_settles_as_its_first_order_model(steps):
    f, log, _ = steps
    got = step_metrics(log["t"], log["eta"][:, 2], T_YAW, 0.0, YAW_STEP)
    tau = 1.0 / float(f.fw.cascade.g.attitude.kp[2])
    print("yaw", got, "model settling", 4.0 * tau)
    assert got["overshoot"] <= OVERSHOOT_MARGIN
    assert got["settling_s"] <= -math.log(0.02) * tau + SETTLING_MARGIN_S


def test_the_board_makes_the_wrench_the_firmware_asked_for(steps):
    """The four ESC pulses, decoded by SITL's board, give back [T, tau] through the mixer's forward model."""
    f, _, _ = steps
    mixer = QuadMixer.from_vehicle(f.vehicle)
    assert not f.fw.saturated
    np.testing.assert_allclose(mixer.wrench(f.board.thrusts), f.fw.wrench, atol=0.02)
    assert abs(f.fw.wrench[0] - 9.81 * float(f.vehicle.mass)) <= 0.3       # hovering: T ~ m g


def test_uplink_loss_levels_and_descends_then_kill_cuts_the_motors():
    f = QuadFirmwareFlight(start=(0.0, 0.0, 2.0))
    t_loss, t_kill = 3.0, 6.0
    hook, armed = _arm_at(f, 0.02)
    killed = []

    def events(now: float) -> None:
        hook(now)
        f.uplink = now < t_loss
        if now >= t_kill and not killed:
            killed.append(f.link.kill())
    try:
        log = f.fly(6.5, lambda t: QuadSetpoint(z=2.0, yaw=0.0, xy=(0.0, 0.0)), events)
    finally:
        f.close()
    t, mode, p, eta = log["t"], log["mode"], log["position"], log["eta"]
    timeout = float(f.store.get("FS_UPLINK_TO"))
    fs = np.nonzero(mode == int(Mode.FAILSAFE))[0]
    assert fs.size and t_loss + timeout - 0.02 <= t[fs[0]] <= t_loss + timeout + 0.05
    descending = (t > t[fs[0]] + 1.0) & (t < t_kill)
    vz = np.polyfit(t[descending], p[descending, 2], 1)[0]
    assert vz == pytest.approx(-float(f.store.get("FS_DESC_RATE")), abs=0.1)
    assert np.degrees(np.abs(eta[descending, :2])).max() <= 2.0
    term = np.nonzero(mode == int(Mode.TERMINATED))[0]
    assert term.size and t[term[0]] - t_kill <= 0.05
    assert np.all(log["thrusts"][term[0] + 1:] == 0.0)
