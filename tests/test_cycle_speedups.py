"""The fast paths of the firmware and ground cycles give what the slow, obvious code gives.

Each fast path is checked against an independent reference: pymavlink's own parser and packer
for the MAVLink framing (CRC, field layouts, trailing-zero trimming), the Maestro encoder of
firmware/hal/maestro.py, and numpy evaluations of (4.10)-(4.28) written out here from the
matrices of firmware/frames.py.  Tolerances: bytes are compared exactly; floats to 1e-12
relative (a few ulps of reordered sums), except where stated.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.generator.mavcrc import x25crc_slow

import params
from firmware.ahrs_input import AhrsInput
from firmware.control.attitude_arc import VARIANTS, AttitudeArc, adapt_floats
from firmware.control.projection import adapt
from firmware.frames import euler_flip_yz, flip_yz, psi_inverse, psi_inverse_dot, psi_matrix, wrap_pi
from firmware.mavlink_codec import FrameDecoder, FrameEncoder, FrameScanner, x25_crc
from firmware.hal.maestro import set_multiple_targets
from firmware.outputs import MaestroActuators, esc_pulse_us
from firmware.params_store import ParamStore, firmware_param_defs
from ground.control import PitchFilter, PositionArc
from ground.position_loop import VehicleSetpoint
from ground.topics import ESTIMATE, SETPOINT, TELEMETRY
from ground.vehicle_link import VehicleLink
from params.mavlink_dialect import dialect
from tests.fakes.ports import FakePort

d = dialect()


def _random_message(cls, rng):
    """A message of ``cls`` with random field values of the right types (strings printable)."""
    values = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = cls.lengths[cls.orders[cls.fieldnames.index(name)]]
        if ftype == "char":
            size = cls.array_lengths[cls.orders[cls.fieldnames.index(name)]]
            values.append(bytes(rng.integers(65, 91, rng.integers(0, size + 1), dtype=np.uint8)))
            continue
        if ftype in ("float", "double"):
            draw = lambda: float(np.float32(rng.normal(0.0, 100.0)))   # noqa: E731 (float32: exact on the wire)
        else:
            bits = int(ftype.rstrip("_t").lstrip("u").replace("int", ""))
            lo, hi = (0, min(2 ** bits, 2 ** 63) - 1) if ftype.startswith("u") else (-2 ** (bits - 1), 2 ** (bits - 1) - 1)
            draw = lambda lo=lo, hi=hi: int(rng.integers(lo, hi, endpoint=True)) if rng.random() > 0.3 else 0  # noqa: E731
        values.append([draw() for _ in range(n)] if n > 1 else draw())
    return values


# --------------------------------------------------------------------------- MAVLink framing
def test_x25_crc_is_mavlinks_crc():
    rng = np.random.default_rng(1)
    for n in [0, 1, 2, 7, 40, 255, 300]:
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert x25_crc(data) == x25crc_slow(data).crc


OUTBOUND = [d.MAVLink_heartbeat_message, d.MAVLink_attitude_message, d.MAVLink_servo_output_raw_message,
            d.MAVLink_sys_status_message, d.MAVLink_debug_vect_message, d.MAVLink_debug_float_array_message,
            d.MAVLink_statustext_message, d.MAVLink_command_ack_message, d.MAVLink_param_value_message,
            d.MAVLink_timesync_message, d.MAVLink_arcflight_tilt_setpoint_message, d.MAVLink_command_long_message]


@pytest.mark.parametrize("cls", OUTBOUND, ids=lambda c: c.msgname)
def test_frame_encoder_writes_pymavlinks_bytes(cls):
    rng = np.random.default_rng(2)
    mav = d.MAVLink(None, srcSystem=7, srcComponent=42)
    enc = FrameEncoder(7, 42)
    for k in range(200):
        values = _random_message(cls, rng)
        if k % 10 == 0:                                  # all zero: trimmed to one payload byte
            values = [b"" if isinstance(v, bytes) else ([0] * len(v) if isinstance(v, list) else 0) for v in values]
        mav.seq = enc.seq = k % 256
        assert enc.frame(cls, values) == cls(*values).pack(mav), values


def test_frame_scanner_and_decoder_give_pymavlinks_messages_and_count_corruption():
    rng = np.random.default_rng(3)
    tx = d.MAVLink(FakePort(), srcSystem=9, srcComponent=3)
    stream, sent = bytearray(), []
    for k in range(300):
        cls = OUTBOUND[k % len(OUTBOUND)]
        msg = cls(*_random_message(cls, rng))
        tx.seq = k % 256
        frame = msg.pack(tx)
        stream += frame
        sent.append(frame)
    scanner, decoder, reference = FrameScanner(d.mavlink_map), FrameDecoder(d), d.MAVLink(None)
    got = []
    buf = bytearray()
    k = 0
    while k < len(stream):                               # arbitrary read sizes
        n = int(rng.integers(1, 90))
        buf += stream[k:k + n]
        got += [decoder.decode(f) for f in scanner.scan(buf)]
        k += n
    assert scanner.errors == 0 and len(got) == len(sent)
    for m, frame in zip(got, sent):
        ref = reference.decode(bytearray(frame))
        assert m.to_dict() == ref.to_dict()
        assert (m.get_srcSystem(), m.get_srcComponent(), m.get_seq(), m.get_msgId(), m.get_type()) == \
               (ref.get_srcSystem(), ref.get_srcComponent(), ref.get_seq(), ref.get_msgId(), ref.get_type())
        assert m.get_msgbuf() == ref.get_msgbuf() and m.get_payload() == ref.get_payload() and m.get_crc() == ref.get_crc()
    # a flipped bit anywhere after the start byte fails the CRC or the header: rejected, counted, the next frame kept
    for k in range(50):
        frame = bytearray(sent[k])
        frame[int(rng.integers(1, len(frame)))] ^= 1 << int(rng.integers(0, 8))
        before = scanner.errors + scanner.unknown
        buf = bytearray(bytes(frame) + sent[k + 1])
        frames = scanner.scan(buf)
        assert scanner.errors + scanner.unknown > before      # (a flipped id may name no message)
        assert frames and frames[-1].raw == sent[k + 1]


# --------------------------------------------------------------------------- the AHRS stream
def _attitude_values(m):
    return euler_flip_yz((m.roll, m.pitch, m.yaw)), flip_yz((m.rollspeed, m.pitchspeed, m.yawspeed))


def test_ahrs_input_decodes_what_pymavlink_decodes_and_rejects_corrupt_frames():
    rng = np.random.default_rng(4)
    sink = FakePort()
    fc = mavlink2.MAVLink(sink, srcSystem=1, srcComponent=1)
    ahrs, reference = AhrsInput(), mavlink2.MAVLink(None)
    reference.robust_parsing = True
    for k in range(400):
        angles = rng.uniform(-1.5, 1.5, 3)
        fc.attitude_send(k * 3, *angles, *rng.normal(0.0, 2.0, 3))
        if k % 10 == 0:
            fc.vfr_hud_send(0.0, 0.0, 0, 0, 1.0, float(rng.normal(0.0, 1.0)))
        if k % 30 == 0:
            fc.heartbeat_send(2, 12, 0, 0, 3)
        data = sink.take()
        assert ahrs.feed(data, k / 300) == 1
        msgs = reference.parse_buffer(data)
        att = [m for m in msgs if m.get_type() == "ATTITUDE"][-1]
        eta, omega = _attitude_values(att)
        assert np.array_equal(ahrs.latest.eta, eta) and np.array_equal(ahrs.latest.omega, omega)
        assert ahrs.latest.time_boot_ms == att.time_boot_ms
        huds = [m for m in msgs if m.get_type() == "VFR_HUD"]
        if huds:
            assert ahrs.climb == huds[-1].climb and ahrs.climb_t == k / 300
    assert ahrs.parse_errors == 0 and ahrs.rejected == 0 and ahrs.samples == 400
    # a corrupted ATTITUDE (one payload bit) fails its CRC: counted, the last good sample kept
    good = ahrs.latest
    fc.attitude_send(5, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    bad = bytearray(sink.take())
    bad[12] ^= 0x10
    assert ahrs.feed(bytes(bad), 2.0) == 0 and ahrs.parse_errors == 1 and ahrs.latest is good
    # a truncated frame costs only itself: the good frame right behind it is taken
    fc.attitude_send(6, 0.2, 0.1, -0.3, 0.0, 0.0, 0.0)
    whole = sink.take()
    assert ahrs.feed(whole[:20] + whole, 2.1) == 1 and ahrs.parse_errors == 2
    assert ahrs.latest.eta == pytest.approx([0.2, -0.1, 0.3], abs=1e-7)
    # frames of a message outside the common dialect are skipped, not counted (as pymavlink skips them)
    unknown = bytearray(whole)
    unknown[7:10] = (0x39, 0x30, 0x00)                   # msg id 12345
    fc.attitude_send(7, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0)
    after = sink.take()
    assert ahrs.feed(bytes(unknown) + after, 2.2) == 1 and ahrs.parse_errors == 2
    assert ahrs.latest.eta[0] == pytest.approx(0.3, abs=1e-7)


# --------------------------------------------------------------------------- the uplink setpoint (ground)
def _pymavlink_setpoint(link: VehicleLink, sp, hold, manip, seq, spindle=0.0) -> bytes:
    """(bytes, saturated) of the old VehicleLink.send_setpoint: pymavlink's constructor and pack."""
    scales = {"f": 0.01, "eta": 1e-4, "eta_dot": 1e-3, "eta_ddot": 0.05, "yaw": 1e-4}

    def q(x, s):
        n = round(x / s) if math.isfinite(x) else 0
        c = max(-32767, min(32767, n))
        return c, c != n or not math.isfinite(x)
    sat, ints = False, []
    for x, k in [(sp.f_py, "f"), (sp.f_pz, "f"), *[(x, "eta") for x in sp.eta_d], *[(x, "eta_dot") for x in sp.eta_d_dot],
                 *[(x, "eta_ddot") for x in sp.eta_d_ddot], (sp.yaw_mocap, "yaw"), (manip, "eta")]:
        n, s = q(float(x), scales[k])
        ints.append(n)
        sat |= s
    flags = 1 | (2 if sat else 0) | (4 if hold else 0)
    msg = d.MAVLink_arcflight_tilt_setpoint_message(round(sp.t * 1e6) & 0xFFFFFFFF, ints[0], ints[1], ints[2:5],
                                                    ints[5:8], ints[8:11], ints[11], flags, seq & 0xFF, ints[12],
                                                    max(-100, min(100, round(100 * spindle))))
    ref = d.MAVLink(None, 255, 190)
    ref.seq = link.encoder.seq                         # the frame's number: the link numbers every frame it sends
    return msg.pack(ref), sat


def test_vehicle_link_setpoint_bytes_are_pymavlinks():
    rng = np.random.default_rng(5)
    port = FakePort()
    link = VehicleLink(port)
    saturated = 0
    for k in range(500):
        scale = 1.0 if k % 5 else 1e4                    # every fifth saturates
        vec = lambda s: rng.normal(0.0, s, 3) * scale    # noqa: E731
        sp = VehicleSetpoint(t=k / 120, f_py=float(rng.normal(0, 3) * scale), f_pz=float(rng.uniform(0, 60)),
                             eta_d=vec(0.5), eta_d_dot=vec(1.0), eta_d_ddot=vec(10.0), yaw_mocap=float(rng.uniform(-3, 3)),
                             mu=np.zeros(3), theta_r=0.0, downward=False)
        hold, manip = bool(k % 3 == 0), float(rng.uniform(-1, 1))
        spindle = 0.0 if k % 4 else float(rng.uniform(-1.2, 1.2))      # beyond +-1: sent as +-100 %
        if k % 50 == 7:                                  # not finite: not sent at all (NaN would be 0 N)
            bad = VehicleSetpoint(**{**sp.__dict__, "f_pz": math.nan, "yaw_mocap": math.inf})
            seq = link.encoder.seq
            assert link.send_setpoint(bad, hold=hold, manipulator=manip, spindle=spindle) == 0
            assert port.take() == b"" and link.encoder.seq == seq
        expected, sat = _pymavlink_setpoint(link, sp, hold, manip, k, spindle)
        saturated += sat
        link.send_setpoint(sp, hold=hold, manipulator=manip, spindle=spindle)
        assert port.take() == expected
        assert link.encoder.seq == (k + 1) % 256
    assert link.setpoints_saturated == saturated and saturated >= 100     # every fifth
    assert link.setpoints_not_finite == 10


# --------------------------------------------------------------------------- bus layouts
@pytest.mark.parametrize("layout", [SETPOINT, ESTIMATE, TELEMETRY], ids=lambda l: l.topic)
def test_topic_pack_is_the_documented_layout(layout):
    rng = np.random.default_rng(6)
    values, flat = {}, [layout.version]
    for f in layout.fields:
        if f.count > 1:
            v = rng.normal(size=f.count)
            values[f.name] = v if rng.random() < 0.5 else [int(x * 100) for x in v]   # arrays or int lists
            flat += [float(x) for x in values[f.name]]
        else:
            values[f.name] = int(rng.integers(0, 200)) if f.kind in "BIq" else float(rng.normal())
            flat.append(values[f.name])
    assert layout.pack(values) == layout._struct.pack(*flat)
    back = layout.unpack(layout.pack(values))
    assert all(np.array_equal(np.asarray(back[k], float), np.asarray(values[k], float)) for k in values)


# --------------------------------------------------------------------------- Maestro frames
def test_maestro_frames_are_set_multiple_targets(vehicle):
    port = FakePort()
    out = MaestroActuators(port, vehicle, with_manipulator=True)
    rng = np.random.default_rng(7)
    r, s = vehicle.rotors, vehicle.arms.servo
    for k in range(500):
        thrusts = rng.uniform(-1.0, 1.2 * r.thrust_max, 4)
        if k % 50 == 0:
            thrusts[k % 4] = math.nan                    # motor off, never a NaN pulse
        arms = rng.uniform(s.angle_min - 0.3, s.angle_max + 0.3, 2)
        out.write(list(thrusts), list(arms), float(rng.uniform(-2, 2)))
        frame = port.take()
        assert out.pulses()[:4] == [esc_pulse_us(f, vehicle) for f in thrusts]
        assert frame == set_multiple_targets(0, out.pulses(), out._lo_us, out._hi_us)


# --------------------------------------------------------------------------- attitude ARC (4.13)-(4.18)
def _arc_reference_step(arc: AttitudeArc, theta, eta, omega, eta_d, eta_d_dot, eta_d_ddot, dt):
    """(tau, theta_next) of (4.13)-(4.18) and (4.10) in matrix form, with frames' Psi matrices."""
    k1, k2 = np.diag(arc.k_eta1), np.diag(arc.k_eta2)
    e = eta - eta_d
    e[2] = wrap_pi(e[2])
    eta_dot = psi_matrix(eta[0], eta[1]) @ omega
    p_inv, p_inv_dot = psi_inverse(eta[0], eta[1]), psi_inverse_dot(eta[0], eta[1], eta_dot[0], eta_dot[1])
    v_r = eta_d_dot - k1 @ e
    s = omega - p_inv @ v_r
    a_r = p_inv_dot @ v_r + p_inv @ (eta_d_ddot - k1 @ (eta_dot - eta_d_dot))
    w1, w2, w3 = omega
    big_l = np.array([[a_r[0], 0, 0, a_r[1], 0, a_r[2]], [0, a_r[1], 0, a_r[0], a_r[2], 0],
                      [0, 0, a_r[2], 0, a_r[1], a_r[0]]])
    big_w = np.array([[0, -w2 * w3, w2 * w3, -w1 * w3, w2 ** 2 - w3 ** 2, w1 * w2],
                      [w1 * w3, 0, -w1 * w3, w2 * w3, -w1 * w2, w3 ** 2 - w1 ** 2],
                      [-w1 * w2, w1 * w2, 0, w1 ** 2 - w2 ** 2, w1 * w3, -w2 * w3]])
    n = np.hstack([-(big_w + big_l), np.eye(3)])
    lo, hi = np.array(arc._lo), np.array(arc._hi)
    from firmware.control.attitude_arc import NU
    h = (hi - lo) @ np.sqrt(np.sum(n * n, axis=0) + NU) + arc.delta_tau
    tau = -k2 @ s - np.minimum(h * h * arc._inv_4eps, arc.k_ps2_max) * s - n @ theta
    return tau, adapt(theta, np.array(arc._gamma), n.T @ s, lo, hi, dt)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_attitude_arc_step_is_the_matrix_form(variant):
    gains = params.load_gains("hquad")
    arc = AttitudeArc.from_gains(gains, variant=variant)
    rng = np.random.default_rng(8)
    theta = arc.theta_hat_L
    for k in range(600):
        eta = rng.uniform([-1.2, -1.2, -3.1], [1.2, 1.2, 3.1])
        args = (eta, rng.normal(0, 3, 3), eta + rng.normal(0, 0.3, 3), rng.normal(0, 2, 3), rng.normal(0, 30, 3))
        tau_ref, theta_ref = _arc_reference_step(arc, theta, *args, 1 / 300)
        tau = arc.step(*args, 1 / 300)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-12 * np.abs(tau_ref).max())
        np.testing.assert_allclose(arc.theta_hat_L, theta_ref, rtol=1e-12, atol=1e-15)
        theta = theta_ref
    assert arc.e_eta_inf == float(np.max(np.abs(arc.e_eta)))


def test_adapt_floats_is_projection_adapt_at_and_beyond_the_bounds():
    rng = np.random.default_rng(9)
    lo, hi = -np.ones(9), np.ones(9)
    for _ in range(2000):
        theta = rng.choice([-1.0, 1.0, -1.5, 1.5, 0.0, 0.999]) * np.ones(9) * rng.choice([0, 1], 9)
        theta[rng.integers(0, 9)] = rng.uniform(-2, 2)
        gamma, sigma, dt = rng.uniform(0, 5, 9), rng.normal(0, 100, 9), float(rng.choice([1 / 300, 0.1]))
        assert np.array_equal(adapt_floats(theta.tolist(), gamma.tolist(), sigma.tolist(), lo.tolist(), hi.tolist(), dt),
                              adapt(theta, gamma, sigma, lo, hi, dt))


# --------------------------------------------------------------------------- position ARC and pitch filter
def test_position_arc_step_is_the_vector_form():
    gains = params.load_gains("hquad")
    arc = PositionArc.from_gains(gains, mass0=1.5)
    rng = np.random.default_rng(10)
    theta = arc.theta_hat
    g = np.array([0.0, 0.0, -params.GRAVITY])
    for k in range(600):
        r = scipy.linalg.expm(np.cross(np.eye(3), rng.normal(0, 0.8, 3)))
        pos, vel, pos_d, vel_d, acc_d = rng.normal(0, 1, (5, 3))
        out = arc.step(pos, vel, r, pos_d, vel_d, acc_d, 1 / 120, adapt_on=k % 7 != 0)
        e, e_dot = pos - pos_d, vel - vel_d
        s = e_dot + arc.k1 * e
        mu_a = -(g - acc_d + arc.k1 * e_dot + r @ theta[1:]) / theta[0]
        h = (arc.gamma_lambda * arc._norm_hm1 + arc._norm_hm) * math.sqrt(mu_a @ mu_a + 1) + arc.hi[0] * arc.delta_F
        mu = mu_a - arc.k2 * s / arc.lo[0] - (1 + arc.gamma_lambda) * h * h / (4 * arc.lo[0] * arc.eps) * s
        np.testing.assert_allclose(out.mu, mu, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out.s, s, rtol=1e-12, atol=1e-14)
        if k % 7 != 0:
            theta = adapt(theta, arc.gamma_H, np.concatenate(([mu_a @ s], r.T @ s)), arc.lo, arc.hi, 1 / 120)
        np.testing.assert_allclose(arc.theta_hat, theta, rtol=1e-12, atol=1e-15)


def test_pitch_filter_with_varying_intervals_is_the_exact_discretisation():
    """More distinct intervals than the filter caches, interleaved: every step is the zero-order-hold
    solution of (4.28) for its own dt (scipy's expm of the augmented matrix)."""
    zeta, wn = 0.707, 100.0
    filt = PitchFilter(zeta, wn, theta0=0.1)
    a = np.array([[0.0, 1.0], [-wn ** 2, -2 * zeta * wn]])
    b = np.array([0.0, wn ** 2])
    x = np.array([0.1, 0.0])
    rng = np.random.default_rng(11)
    dts = [1 / 120 * (1 + 1e-3 * j) for j in range(12)]
    for k in range(500):
        dt, theta_r = dts[int(rng.integers(0, len(dts)))], float(rng.normal(0, 0.2))
        out = filt.step(theta_r, dt)
        np.testing.assert_allclose(out, (x[0], x[1], a[1] @ x + b[1] * theta_r), rtol=1e-9, atol=1e-9)
        m = scipy.linalg.expm(np.block([[a, b[:, None]], [np.zeros((1, 3))]]) * dt)
        x = m[:2, :2] @ x + m[:2, 2] * theta_r


# --------------------------------------------------------------------------- cached parameters
def test_param_store_version_counts_accepted_sets_only(vehicle):
    store = ParamStore(firmware_param_defs(vehicle, params.load_gains("hquad")))
    v0 = store.version
    assert store.set("ATT_KETA1_R", 5.0)[0] and store.version == v0 + 1
    assert not store.set("ATT_KETA1_R", -5.0)[0] and store.version == v0 + 1
    assert not store.set("NO_SUCH", 1.0)[0] and store.version == v0 + 1


def test_gain_and_telemetry_rate_changes_apply_at_the_next_cycle():
    from tests.fakes.firmware import make_firmware
    fw, fc, radio, act = make_firmware()
    fw.cycle(0.0, None)
    fw.store.set("ATT_KETA2_P", 0.3)
    fw.store.set("TEL_ATT_HZ", 0.0)
    fw.cycle(1 / 300, None)
    assert fw.arc.k_eta2[1] == pytest.approx(0.3, rel=1e-7)
    radio.take()
    rx = d.MAVLink(None)
    kinds = set()
    for k in range(2, 330):                           # over a second: a heartbeat is due
        fw.cycle(k / 300, None)
        kinds |= {m.get_type() for m in rx.parse_buffer(radio.take()) or []}
    assert "ATTITUDE" not in kinds and {"SERVO_OUTPUT_RAW", "HEARTBEAT", "SYS_STATUS"} <= kinds


def test_a_repeated_attitude_sample_is_no_fresh_attitude():
    """Found by the fault matrix (ahrs-freeze@6,for=0.5): a stream stuck on its last frames -- the same
    bytes, time_boot_ms not advancing -- kept the AHRS 'fresh', and the firmware flew on a frozen attitude.
    The repeat is refused and counted, so the sample ages and the commander's AHRS failsafe acts."""
    ahrs, mav = AhrsInput(), mavlink2.MAVLink(None)
    frame = mavlink2.MAVLink_attitude_message(1000, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav)
    assert ahrs.feed(frame, 1.0) == 1
    for k in range(1, 30):
        assert ahrs.feed(frame, 1.0 + k / 300) == 0
    assert ahrs.rejected == 29 and ahrs.age(1.1) == pytest.approx(0.1)
    later = mavlink2.MAVLink_attitude_message(1004, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav)
    assert ahrs.feed(later, 1.2) == 1 and ahrs.age(1.2) == 0.0
