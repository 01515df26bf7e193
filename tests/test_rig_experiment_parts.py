"""The pieces of seed 3.4's experiments: the z reference, the teleop adapter, metrics, figures."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import params
from ground.rig import figures, metrics
from ground.rig.scenarios import SCENARIOS, TELEOP_SCRIPT, scripted_pad
from ground.rig.teleop import RigTeleop
from ground.rig.trajectory import RampSine
from ground.teleop.mapping import OperatorCommand, TeleopMapper
from params.quad_gains_schema import load_quad_gains
from params.rig_schema import load_region


def test_ramp_then_sine_is_smooth_and_its_derivatives_are_exact():
    ref = RampSine(0.68)
    t_join = ref.t_sine
    z, zd, zdd = ref(t_join - 1e-9)
    z2, zd2, zdd2 = ref(t_join + 1e-9)
    assert z2 - z == pytest.approx(0.0, abs=1e-6) and zd2 - zd == pytest.approx(0.0, abs=0.01 * zd2)
    assert ref(t_join)[0] - 0.68 == pytest.approx(0.06, abs=2e-4)             # the rise
    assert ref(0.0) == (0.68, 0.0, 0.0)
    h = 1e-6
    for t in (0.1, 0.4, t_join + 0.3, 3.7):
        assert (ref(t + h)[0] - ref(t - h)[0]) / (2 * h) == pytest.approx(ref(t)[1], abs=1e-6)
        assert (ref(t + h)[1] - ref(t - h)[1]) / (2 * h) == pytest.approx(ref(t)[2], abs=1e-4)
    t = t_join + 1.0                                                          # a quarter period in
    assert ref(t)[0] == pytest.approx(ref(t_join)[0] + 0.1, abs=1e-12)


def _cmd(t, vz=0.0, yaw_rate=0.0, nudge=(0.0, 0.0), hold=False):
    return OperatorCommand(t=t, source="gamepad", vz=vz, yaw_rate=yaw_rate, roll=0.0, roll_clamped=False,
                           nudge=nudge, manipulator=0.0, drilling=False, drill_force=0.0, hold=hold)


def test_teleop_adapter_integrates_climb_and_yaw_and_maps_the_right_stick_to_tilt():
    teleop = params.load_teleop("xbox")
    tilt = math.radians(3)
    a = RigTeleop(teleop, tilt, z0=0.7)
    a.setpoint(_cmd(0.0))
    sp = a.setpoint(_cmd(1.0, vz=0.2, yaw_rate=0.5, nudge=(teleop.limits.nudge_max, -teleop.limits.nudge_max)))
    assert sp.z == pytest.approx(0.9) and sp.yaw == pytest.approx(0.5) and sp.xy is None
    assert sp.pitch == pytest.approx(tilt) and sp.roll == pytest.approx(tilt)     # forward: nose down; right: +roll
    held = a.setpoint(_cmd(2.0, vz=0.2, nudge=(0.1, 0.1), hold=True))
    assert held.z == pytest.approx(0.9) and held.roll == held.pitch == 0.0


def test_scripted_pad_goes_through_the_real_mapper():
    mapper = TeleopMapper(params.load_teleop("xbox"))
    cmds = [mapper.step(scripted_pad(k / 100)) for k in range(0, 1300)]
    climbs = [c.vz for c in cmds if 1.0 <= c.t < 2.0]
    assert min(climbs) > 0.05 and not any(c.kill or c.hold for c in cmds[:1200])
    assert all(t1 <= 13.0 for _, t1, _ in TELEOP_SCRIPT)


def test_metrics_on_known_arrays():
    t = np.linspace(0, 4, 401)
    force = np.zeros((401, 3))
    force[t >= 2, 2] = 0.3
    force[t < 2, 2] = 5.0                       # take-off: not scored
    torque = np.zeros((401, 3))
    torque[:, 0] = 0.02
    region = load_region("iiwa14")
    pos = np.tile([0.6, 0.0, 0.75], (401, 1))
    pos[100, 1] = 0.305
    s = metrics.summary_fields(t, force, torque, pos, region, ["rig stopped: y 0.3 m", "other"], 2.0,
                               eta=np.zeros((401, 3)))
    assert s["residual_force_rms_N"] == pytest.approx(0.3) and s["residual_force_max_N"] == pytest.approx(0.3)
    assert s["residual_torque_rms_Nm"] == pytest.approx(0.02)
    assert s["region_excursion_m"] == pytest.approx(0.005)
    assert s["safety_trips"] == 1 and s["trip_reasons"] == ["y 0.3 m"]
    assert s["region_attitude_excursion_deg"] == 0.0


def test_every_scenarios_figures_are_written(tmp_path):
    t = np.linspace(0, 3, 301)
    n = len(t)
    a = {"t": t, "force": np.random.default_rng(0).normal(0, 0.05, (n, 3)), "torque": np.zeros((n, 3)),
         "position": np.tile([0.6, 0.0, 0.7], (n, 1)), "eta": np.zeros((n, 3)), "setpoint_z": np.full(n, 0.7),
         "storage": np.zeros(n), "storage_rate": np.zeros(n), "dissipation": np.zeros(n)}
    region = load_region("iiwa14")
    expected = {"rig-damping": {"fig_3_6.png"}, "rig-compensation": {"fig_3_6.png"},
                "rig-teleop": {"fig_3_7.png", "fig_3_8.png", "fig_3_9.png"}, "rig-motor-failure": {"fig_3_10.png"},
                "rig-hover": {"fig_3_6.png"}, "rig-step": {"fig_3_6.png"}}
    for name in SCENARIOS:
        out = tmp_path / name
        out.mkdir()
        paths = figures.save_all(out, name, a, region, 2.0)
        assert {p.name for p in paths} == expected[name] | {"fig_3_storage.png"}
        assert all(p.stat().st_size > 5000 for p in paths)
    assert figures.fig_3_6(tmp_path / "ab.png", {"(A)": a, "(B)": a}).exists()
