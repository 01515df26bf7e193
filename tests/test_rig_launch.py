"""`make sitl SCENARIO=rig-*` short (ground/rig_launch.py): the rig world, the quad's firmware on the signed
radio, the ground, the rig program and the logger as separate processes in lockstep, scored from the run.

Thresholds: hovering on the rig with damping + desired compensation (3.8), the spring's residual force
after take-off at most the issue's 0.35 N (seed 3.4: within 0.7 N) and the vehicle within 1 cm of its
setpoint, no trip, nothing touched; after seed 3.4's motor failure (rotors 1 and 4 at half speed from
2 s) the safety module trips once within 0.5 s, the vehicle never more than 1 cm outside Omega, nothing
touched, the arm at rest, and the firmware cut its motors on the relayed kill (its flight termination in
the run's log).  Full lengths: make rig-experiments.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from pyulog import ULog

from ground.rig_launch import launch_rig

FORCE_RMS_MAX = 0.35       # N, the aim for (B)
TRACKING_RMS_MAX = 0.01    # m
EXCURSION_MAX = 0.01       # m outside Omega_x
ARM_REST_MAX = 0.01        # rad/s, every joint at the end

pytestmark = pytest.mark.timeout(300)


def _run(tmp_path, scenario: str, duration: float) -> tuple[dict, list[str]]:
    out = tmp_path / scenario
    summary = launch_rig(scenario, duration=duration, out=out, quiet=True)
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(summary))
    texts = [m.message for m in ULog(str(out / "log.ulg")).logged_messages]
    return summary, texts


def test_rig_hover_flies_the_quad_on_the_arm_with_a_small_residual_force(tmp_path):
    s, texts = _run(tmp_path, "rig-hover", 4.0)
    print({k: s[k] for k in ("residual_force_rms_N", "residual_force_max_N", "tracking_rms_m", "wall_s")})
    assert s["failure"] is None and s["scored_samples"] > 700           # 2 s at the arm's 400 Hz
    assert s["residual_force_rms_N"] <= FORCE_RMS_MAX
    assert s["tracking_axes"] == "xyz" and s["tracking_rms_m"] <= TRACKING_RMS_MAX
    assert s["safety_trips"] == 0 and s["rig_mode"] == "follow" and s["contacts"] == []
    assert s["region_excursion_m"] == 0.0
    assert any("arm accepted" in t for t in texts)
    assert (tmp_path / "rig-hover" / "fig_3_6.png").stat().st_size > 5000
    _passivity_recorded(tmp_path / "rig-hover", 4.0)


def _passivity_recorded(out, duration: float) -> None:
    """The rig program's record of 3.3: a sample every cycle, V >= 0 (a quadratic form in the spring's
    wrench), and the figure drawn from it."""
    a = np.load(out / "rig-passivity.npz")
    assert len(a["t"]) > 0.8 * duration * 400 and np.all(np.diff(a["t"]) > 0)
    assert np.all(a["storage"] >= 0.0) and np.all(np.isfinite(a["storage_rate"])) and np.all(a["dissipation"] >= 0.0)
    assert (out / "fig_3_storage.png").stat().st_size > 5000


def test_rig_motor_failure_trips_the_safety_module_and_the_firmware_cuts_its_motors(tmp_path):
    s, texts = _run(tmp_path, "rig-motor-failure", 3.0)
    print({k: s[k] for k in ("rig_stop_t_s", "trip_reasons", "region_excursion_m", "wall_s")})
    assert s["failure"] is None
    assert s["safety_trips"] == 1 and 2.0 < s["rig_stop_t_s"] <= 2.5
    assert s["region_excursion_m"] <= EXCURSION_MAX and s["contacts"] == []
    assert s["arm_rest_speed_rad_s"] <= ARM_REST_MAX
    assert any("rig kill relayed" in t for t in texts)
    assert any("firmware: flight termination" in t for t in texts)
    assert (tmp_path / "rig-motor-failure" / "fig_3_10.png").stat().st_size > 5000
