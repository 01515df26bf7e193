"""vt3's yaw after a disturbance, in the deterministic closed loop of tests/test_vt_failsafe.py: the cap on
the ARC's yaw torque (firmware/control/yaw_authority.py) keeps the servo-tilted yaw out of its limit cycle.

A yaw-rate kick is put into the plant's body (PyBullet's base velocity), in the hover and in the failsafe's
descent just before the touch-down.  Without the cap, a 2 rad/s kick left vt3 in a +-9 deg, 2.5 Hz yaw
oscillation with the total thrust swinging 2.5-8.4 N about its 5.0 N hover.  A 3 rad/s kick 0.4 s before the
touch-down made it hop on its feet and end in a KILL.  Thresholds: after a kick of 2 or 4 rad/s the yaw is
back within 0.05 deg of the held yaw 1.5 s later, and the total thrust stays between 0.5 and 1.6 of hover.
After a kick in the descent the vehicle stays on the ground once down (not 5 mm above its standing height),
with less than hover thrust, and it is disarmed as after a calm landing.
"""
from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

import params
from firmware.commander import Limits, Mode
from firmware.allocation.vector_thrust import VectorThrustAllocator
from firmware.control.yaw_authority import yaw_torque_per_thrust
from params.vt_gain_schema import load_vt_gains
from params.vt_schema import inertia_origin_matrix
from tests.test_vt_failsafe import VtRig

from .conftest import ROOT

LIMITS = Limits()


def kick(rig: VtRig, yaw_rate: float) -> None:
    """The body's yaw rate set to ``yaw_rate`` (rad/s), its linear velocity kept."""
    p = rig.plant
    v, _ = pb.getBaseVelocity(p.body_id, physicsClientId=p.client)
    pb.resetBaseVelocity(p.body_id, v, (0.0, 0.0, yaw_rate), physicsClientId=p.client)


@pytest.mark.parametrize("yaw_rate", [2.0, 4.0])
def test_a_yaw_rate_kick_in_the_hover_dies_out(yaw_rate):
    rig = VtRig.hovering(2.0)
    t_kick = rig.t
    kick(rig, yaw_rate)
    rig.run(2.0)
    after = rig.after(t_kick)
    late = [r for r in after if r[0] >= t_kick + 1.5]
    total = np.array([r[5].sum() for r in after])
    hover = rig.v.mass * params.GRAVITY
    print(f"\nvt3 yaw kick {yaw_rate} rad/s: peak yaw {math.degrees(max(abs(r[3][2]) for r in after)):.1f} deg, "
          f"after 1.5 s {math.degrees(max(abs(r[3][2]) for r in late)):.4f} deg; total thrust "
          f"{total.min():.2f}-{total.max():.2f} N (hover {hover:.2f})")
    assert all(r[1] == Mode.ARMED for r in after)
    assert max(abs(r[3][2]) for r in late) < math.radians(0.05)
    assert 0.5 * hover < total.min() and total.max() < 1.6 * hover


def test_a_yaw_kick_before_the_failsafe_touch_down_lands_without_a_hop():
    rig = VtRig.hovering(2.0)
    t_loss = rig.t
    rig.uplink = False
    while rig.plant.state().position[2] > rig.z_ground + 0.2:      # 0.4 s above the ground at 0.5 m/s
        rig.cycle()
    kick(rig, 3.0)
    rig.run(4.0)
    tr = rig.after(t_loss)
    t_down = next(r[0] for r in tr if r[2][2] < rig.z_ground)                # the feet's first contact
    t_off = next((r[0] for r in tr if r[1] == Mode.DISARMED), None)
    down = [r for r in tr if r[0] > t_down + 0.3 and r[1] == Mode.FAILSAFE]
    hover = rig.v.mass * params.GRAVITY
    print(f"\nvt3 yaw kick 3 rad/s 0.2 m up: max height after the touch-down "
          f"{max(r[2][2] for r in tr if r[0] > t_down) - rig.z_ground:.4f} m above standing, max thrust on the "
          f"ground {max(r[5].sum() for r in down):.2f} N, disarmed {None if t_off is None else round(t_off - t_down, 2)} "
          f"s after it, texts {rig.texts[-2:]}")
    assert max(r[2][2] for r in tr if r[0] > t_down) < rig.z_ground + 0.005
    assert max(r[5].sum() for r in down) < hover
    assert not any(r[1] == Mode.TERMINATED for r in tr)
    assert t_off is not None and t_off <= t_down + LIMITS.landed_time + 1.5


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_the_cap_asks_the_tilt_the_servos_follow_at_the_yaw_loops_frequency(name):
    """The allocation (an independent model: every rotor's thrust vector and drag torque) makes the capped
    yaw torque in the hover with tilts of at most slew / omega_n, the module's linear limit."""
    v = params.load_vehicle(name)
    g = load_vt_gains(name).arc
    k1, k2, k_s2 = float(g.k1[5]), float(g.k2[5]), float(g.k_s2_max[5])
    hover = v.mass * params.GRAVITY
    cap = hover * yaw_torque_per_thrust(v, k1, k2, k_s2)
    omega_n = math.sqrt(k1 * (k2 + k_s2) / inertia_origin_matrix(v)[2, 2])
    linear = v.tilt.servo.slew_rate / omega_n
    alloc = VectorThrustAllocator.from_vehicle(v).allocate(np.array([0, 0, hover, 0, 0, cap]))
    tilt = max(np.max(np.abs(alloc.alpha)), np.max(np.abs(alloc.beta)))
    print(f"\n{name}: tau_z cap {cap:.3f} N m, tilt {math.degrees(tilt):.1f} deg, slew / omega_n "
          f"{math.degrees(linear):.1f} deg")
    assert not alloc.saturated and alloc.wrench[5] == pytest.approx(cap, rel=1e-6)
    assert 0.7 * linear < tilt <= linear
    assert hover * yaw_torque_per_thrust(v, k1, 2 * k2, 2 * k_s2) < cap     # a stiffer loop: less the servos follow


def test_the_tilt_of_the_cap_stays_inside_the_cone(tmp_path):
    text = (ROOT / "params" / "vehicles" / "vt3.yaml").read_text()
    assert "slew_rate: {value: 300," in text
    (tmp_path / "fast.yaml").write_text(text.replace("slew_rate: {value: 300,", "slew_rate: {value: 5000,"))
    v = params.load_vehicle(tmp_path / "fast.yaml")                # servos as good as no slew limit
    assert yaw_torque_per_thrust(v, 12.0, 0.45, 0.2) == pytest.approx(v.geometry.arm_length * math.tan(v.tilt.cone))
