"""The vector-thrust vehicle's interactive attitude reference (ground/jerk_limited.py, ground/vt_interactive.py)
and the turn a GCS asks for, flown in the deterministic closed loop of tests/test_vt_failsafe.py.

A 90 deg yaw turn at 1 rad/s is MAVSDK's offboard ``PositionNedYaw(..., 90)``.  The reference reaches the
firmware at 20 Hz and is extrapolated there at constant acceleration (firmware/vt_uplink.py); the radio
holds it 27 ms on the way (8 firmware cycles, the stack's state age).  With the old rate-clipped
second-order filter, whose acceleration jumps and was a backward difference, the reference the ARC
flew stepped in rate at each message, and vt3's servo-slew-limited yaw went into a limit cycle:
5.4 deg RMS, 8.6 deg peak in this rig, a spin and a KILL in the real-time stack.  Thresholds: the
yaw within 0.5 deg RMS and 1.5 deg peak of the reference over the turn, the body within 1 deg of level.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from firmware.frames import wrap_pi
from firmware.vt_uplink import VtReference
from ground.jerk_limited import JerkLimited
from ground.vt_interactive import ACC_MAX, JERK_MAX, RATE_MAX, AttitudeFilter
from tests.test_vt_failsafe import VtRig

GROUND_HZ = 120.0


def _run(f: JerkLimited, target, seconds: float, dt: float = 1.0 / GROUND_HZ) -> np.ndarray:
    rows = []
    for _ in range(round(seconds / dt)):
        f.step(target, dt)
        rows.append(np.concatenate([f.x, f.rate, f.acc]))
    return np.array(rows)


def test_the_reference_keeps_its_bounds_and_stops_at_the_target_without_overshoot():
    f = JerkLimited(3, RATE_MAX, ACC_MAX, JERK_MAX)
    f.reset([0.0, 0.2, -1.0])
    target = [math.pi / 2, -0.3, 2.0]
    rows = _run(f, target, 6.0)
    x, rate, acc = rows[:, :3], rows[:, 3:6], rows[:, 6:]
    assert np.max(np.abs(rate)) <= RATE_MAX * 1.02
    assert np.max(np.abs(acc)) <= ACC_MAX + 1e-9
    jerk = np.diff(acc, axis=0) * GROUND_HZ
    assert np.max(np.abs(jerk)) <= JERK_MAX + 1e-6
    np.testing.assert_allclose(x[-1], target, atol=1e-4)
    overshoot = np.max((x - np.array(target)) * np.sign(np.array(target) - [0.0, 0.2, -1.0]), axis=0)
    assert np.all(overshoot < math.radians(0.2))


def test_the_derivatives_are_those_of_the_reference_so_extrapolating_them_is_accurate():
    """What the firmware does between 20 Hz messages, 77 ms at most (50 ms + 27 ms late): within the
    jerk bound's jerk T^2 / 2 in rate and jerk T^3 / 6 in angle of where the reference really is."""
    f = AttitudeFilter()
    f.reset([0.0, 0.0, 0.0])
    rows = _run(f, [0.0, 0.0, -math.pi / 2], 3.0)
    T = round(0.077 * GROUND_HZ)
    dt = T / GROUND_HZ
    for k in range(0, len(rows) - T, 3):
        ref = VtReference(t_rx=0.0, t=0.0, seq=0, chi=np.r_[np.zeros(3), rows[k, :3]],
                          chi_dot=np.r_[np.zeros(3), rows[k, 3:6]], chi_ddot=np.r_[np.zeros(3), rows[k, 6:]])
        chi, chi_dot, _ = ref.at(dt)
        assert abs(chi[5] - rows[k + T, 2]) <= JERK_MAX * dt ** 3 / 6 + 1e-9
        assert abs(chi_dot[5] - rows[k + T, 5]) <= JERK_MAX * dt ** 2 / 2 + 1e-9


def test_the_yaw_target_is_taken_the_short_way_round():
    f = AttitudeFilter()
    f.reset([0.0, 0.0, 3.0])
    rows = _run(f, [0.0, 0.0, -3.0], 4.0)
    assert np.all(np.diff(rows[:, 2]) >= -1e-6)                   # up through pi, not down through 0
    assert abs(wrap_pi(rows[-1, 2] + 3.0)) < 1e-3


def test_bad_bounds_are_refused():
    with pytest.raises(ValueError):
        JerkLimited(3, 1.0, 0.0, 10.0)


def _turn(rig: VtRig, reference_delay_cycles: int, seconds: float = 4.0) -> tuple[np.ndarray, float]:
    """The rig hovering at 1 m turned 90 deg (seed yaw -pi/2) by the interactive reference, the reference
    messages held ``reference_delay_cycles`` firmware cycles on the radio; (yaw errors, max tilt in deg)."""
    held: list[tuple[int, bytes]] = []
    put = rig.radio.put

    def radio_put(data: bytes) -> None:
        due = b"".join(b for k, b in held if k <= rig.k)
        held[:] = [(k, b) for k, b in held if k > rig.k]
        put(data + due)
    rig.radio.put = radio_put
    rig.run(0.1)
    rig.cycle(rig.commands.arm())
    rig.run(3.0)
    t0 = rig.t
    attitude = AttitudeFilter()
    attitude.reset([0.0, 0.0, 0.0])
    send, last = rig.link.send_reference, [t0]

    def send_reference(t, chi, chi_dot, chi_ddot, attitude_flag=False):
        attitude.step([0.0, 0.0, -math.pi / 2], t - last[0])
        last[0] = t
        n = send(t, np.r_[chi[:3], attitude.eta], np.r_[chi_dot[:3], attitude.rate],
                 np.r_[chi_ddot[:3], attitude.acc], attitude_flag)
        held.append((rig.k + reference_delay_cycles, rig.ground_port.take()))
        return n
    rig.link.send_reference = send_reference
    errors = []
    for _ in range(round(seconds * 300)):
        rig.cycle()
        ref = rig.fw.uplink.reference
        errors.append(wrap_pi(rig.trace[-1][3][2] - ref.at(rig.t)[0][5]))
    tilt = max(max(abs(r[3][0]), abs(r[3][1])) for r in rig.after(t0))
    return np.array(errors), math.degrees(tilt)


def test_a_90_deg_turn_with_the_reference_27_ms_late_tracks_without_a_limit_cycle():
    rig = VtRig(z0=1.0)
    errors, tilt = _turn(rig, reference_delay_cycles=8)
    rms, peak = math.degrees(float(np.sqrt(np.mean(errors ** 2)))), math.degrees(float(np.max(np.abs(errors))))
    print(f"\nvt3 90 deg turn, reference 27 ms late: yaw error {rms:.2f} deg RMS, {peak:.2f} deg peak, tilt {tilt:.2f} deg")
    assert rms < 0.5 and peak < 1.5 and tilt < 1.0
    assert abs(wrap_pi(rig.trace[-1][3][2] + math.pi / 2)) < math.radians(1.0)
