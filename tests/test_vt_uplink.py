"""The vector-thrust uplink end to end in memory: the ground's encoder (ground/vt_link.py) into the firmware's
decoder and checks (firmware/vt_uplink.py), and the state predictor (firmware/vt_predict.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import params
from firmware.app import Devices
from firmware.family import parts
from firmware.notice import STAMPS_AFTER
from firmware.params_store import ParamStore
from firmware.vt_predict import StatePredictor
from firmware.vt_uplink import ETA_SCALE, POSITION_SCALE, VELOCITY_SCALE
from ground.vt_link import VtVehicleLink
from params.physics import GRAVITY

from .fakes.ports import FakePort


@pytest.fixture
def pair():
    """(ground link, firmware) of vt3 joined by nothing: the test carries the bytes."""
    v = params.load_vehicle("vt3")
    fam = parts(v)
    fw = fam.firmware(v, fam.gains, ParamStore(fam.param_defs, None),
                      Devices(FakePort(), FakePort(), fam.actuators(FakePort(), v)))
    ground_port = FakePort()
    return VtVehicleLink(ground_port), ground_port, fw


def _carry(ground_port, fw, now):
    fw.link.feed(ground_port.take(), now)


def test_state_and_reference_cross_the_radio_within_their_quantum(pair):
    link, port, fw = pair
    link.send_state(1.000, [0.51234, -1.2, 2.5], [0.4, -0.25, 0.1], 0.3, adapt=True)
    chi = np.array([0.5, 1.0, 1.5, 0.5, -0.4, 3.0])
    chi_dot = np.array([0.5, -0.2, 0.1, 0.5, 0.5, -0.5])
    chi_ddot = np.array([-0.25, 0.0, 0.0, -0.25, 0.1, 0.2])
    link.send_reference(1.000, chi, chi_dot, chi_ddot)
    _carry(port, fw, 1.015)
    st, ref = fw.uplink.state, fw.uplink.reference
    assert st is not None and ref is not None
    assert np.allclose(st.position, [0.51234, -1.2, 2.5], atol=POSITION_SCALE / 2 + 1e-12)
    assert np.allclose(st.velocity, [0.4, -0.25, 0.1], atol=VELOCITY_SCALE / 2 + 1e-12)
    assert st.yaw == pytest.approx(0.3, abs=ETA_SCALE) and st.adapt
    assert st.t == pytest.approx(1.000, abs=2e-6)          # the capture time, not the arrival
    assert np.allclose(ref.chi, chi, atol=ETA_SCALE)
    assert np.allclose(ref.chi_dot, chi_dot, atol=1e-3) and np.allclose(ref.chi_ddot, chi_ddot, atol=1e-3)
    c, d, a = ref.at(1.1)                                   # constant acceleration from its time
    assert np.allclose(c, ref.chi + 0.1 * ref.chi_dot + 0.005 * ref.chi_ddot)
    c_late, d_late, _ = ref.at(5.0)                          # a stopped stream: held where it ended, at rest
    assert np.all(d_late == 0.0) and np.allclose(c_late, ref.at(1.25)[0])
    assert fw.link.counters.setpoints_accepted == 2 and fw.link.counters.setpoints_rejected == 0


def test_unflyable_or_clamped_samples_are_refused_counted_and_said(pair):
    link, port, fw = pair
    tilt = math.radians(80.0)                                # beyond FS_ATT_MAX (75 deg)
    link.send_reference(1.0, [0, 0, 1, tilt, 0, 0], np.zeros(6), np.zeros(6))
    link.send_state(1.0, [7.0, 0.0, 1.0], np.zeros(3), 0.0, adapt=False)   # beyond +-6.55 m: clamped, flagged
    link.send_reference(1.0, [0, 0, 1, 0, 0, 0], [0, 0, 25.0, 0, 0, 0], np.zeros(6))   # 25 m/s
    _carry(port, fw, 1.01)
    assert fw.uplink.state is None and fw.uplink.reference is None
    assert fw.link.counters.setpoints_rejected == 3
    assert "velocity" in fw.uplink.last_rejection
    assert link.clamped == 1
    out = fw.link.poll(1.02)
    assert out.count(b"setpoint rejected") == 1                # one text for the burst, not three


def test_predictor_integrates_the_commanded_acceleration():
    pred = StatePredictor(horizon_s=0.1, loop_hz=300.0)
    R = np.eye(3)
    mass = 0.5
    force = np.array([1.0, 0.0, mass * GRAVITY + 0.5])        # a = (2, 0, 1) m/s^2 in {e}
    for k in range(50):                                       # one a cycle up to now
        pred.record(k / 300.0, R, force, mass)
    p0, v0 = np.array([0.0, 1.0, 1.0]), np.array([0.5, 0.0, 0.0])
    t_cap, now = 41 / 300.0, 50 / 300.0                       # 30 ms old
    p, v = pred.predict(t_cap, p0, v0, now)
    dt, a = now - t_cap, np.array([2.0, 0.0, 1.0])
    assert np.allclose(v, v0 + a * dt, atol=1e-12)
    assert np.allclose(p, p0 + v0 * dt + 0.5 * a * dt * dt, atol=1e-12)
    p_old, v_old = pred.predict(-1.0, p0, v0, now)            # older than the horizon: 0.1 s of it only
    assert np.allclose(v_old, v0 + a * 0.1, atol=1e-12)
    pred.clear()                                              # motors off: nothing known, velocity held
    p_c, v_c = pred.predict(t_cap, p0, v0, now)
    assert np.allclose(v_c, v0) and np.allclose(p_c, p0 + v0 * dt)


def test_a_stamp_not_believed_takes_the_typical_age_of_those_believed_and_a_run_of_them_is_said(pair):
    """A stamp in the future (a clock re-synchronising) costs the sample its own age, not the whole
    latency compensation: it is taken to be as old as the median of the last believed ones (25 ms here);
    a run of STAMPS_AFTER is said on the radio."""
    link, port, fw = pair
    for k in range(20):
        link.send_state(1.0 + k / 120, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], 0.0, adapt=False)
        _carry(port, fw, 1.025 + k / 120)
    assert fw.uplink.stamp_fallbacks == 0
    t_rx = 1.025 + 20 / 120
    link.send_state(t_rx + 0.2, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], 0.0, adapt=False)      # 0.2 s ahead
    _carry(port, fw, t_rx)
    assert fw.uplink.stamp_fallbacks == 1
    assert fw.uplink.state.t == pytest.approx(t_rx - 0.025, abs=2e-6)
    for k in range(STAMPS_AFTER + 10):
        link.send_state(t_rx + 0.2 + k / 120, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], 0.0, adapt=False)
        _carry(port, fw, t_rx + k / 120)
    out = fw.link.poll(t_rx + 3.0)
    assert out.count(f"uplink stamp not believed ({STAMPS_AFTER}x)".encode()) == 1
