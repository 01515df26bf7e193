"""The chapter-4 experiments flown end to end in SITL: world, firmware, ground and logger as real processes.

Sensor noise, radio latency, loss and bit errors, and motor and servo lag are on
(the defaults of params/sensors and params/links).  Thresholds are the issue's:
circle RMS position error <= 2 cm and roll/yaw RMS <= 1 deg (and issue 16's smoothness aims:
test_circle_smooth); the tunnel passed with
no contact; the pick-up mass estimate within 5 % of the true mass within 3 s of the
attach.  `make experiments` flies the full-length versions.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ground.launcher import launch


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return tmp_path_factory.mktemp("runs")


@pytest.fixture(scope="module")
def circle(runs):
    """The full circle (16 s: take-off, the roll ramp, one lap; scored from 9.8 s)."""
    return launch("circle", seed=1, out=runs / "circle", quiet=True)


def test_circle(runs, circle):
    s = circle
    assert s["position_rms_m"] <= 0.02, s
    assert s["attitude_rms_deg"]["roll"] <= 1.0 and s["attitude_rms_deg"]["yaw"] <= 1.0, s
    assert s["contacts"] == 0
    assert (runs / "circle" / "log.ulg").stat().st_size > 10_000


def test_circle_smooth(circle):
    """Issue 16's aims on the circle, noise, lags and the radio on: rotor thrusts' HF std
    <= 0.1 N, body rates' HF std <= 1 deg/s (ground/smoothness.py: deviation from the 0.1 s moving
    average, the largest rotor / axis), position RMS <= 5 mm, roll and yaw RMS <= 0.5 deg
    (docs/smoothness.md has where the smoothness comes from; before: 0.55 N, 5.7 deg/s, 7 mm)."""
    s = circle
    assert s["thrust_hf_std_N"] <= 0.1, s["thrust_hf_std_N_rotors"]
    assert s["rate_hf_std_deg_s"] <= 1.0, s["rate_hf_std_deg_s_axes"]
    assert s["position_rms_m"] <= 0.005, s["position_rms_m"]
    assert s["attitude_rms_deg"]["roll"] <= 0.5 and s["attitude_rms_deg"]["yaw"] <= 0.5, s["attitude_rms_deg"]


def test_circle_latency_at_its_floor(runs, circle):
    """Issue 16's latency aim: mocap-to-actuator p50 within 2 ms of the modelled chain's floor
    (tools/latency_floor.py, run as its users run it), and the stamps' clock error, the ground's
    TIMESYNC offset as the firmware sees it, within half a firmware cycle (ground/clock_sync.py;
    Cristian's symmetric estimate was 6.67 ms off here, and the probe, one mocap period off, read 16.3 ms)."""
    latency = json.loads((runs / "circle" / "sitl.json").read_text())["mocap_to_actuator_ms"]
    out = subprocess.run([sys.executable, "-m", "tools.latency_floor"], capture_output=True, text=True, timeout=60,
                         check=True).stdout
    floor = next(float(line.split()[1]) for line in out.splitlines() if line.startswith("floor"))
    assert latency["clock_error_ambiguous"] == 0, latency
    assert abs(latency["clock_error_ms"]) <= 0.5e3 / 300, latency
    assert abs(latency["p50"] - floor) <= 2.0, (latency, floor)


def test_tunnel(runs):
    s = launch("tunnel", seed=2, out=runs / "tunnel", quiet=True)
    assert s["contacts"] == 0, s
    assert s["tunnel_min_clearance_m"] > 0.0, s
    assert s["tunnel_min_roll_deg"] >= 55.0, s      # flipped up while inside


def test_pickup_mass_estimate_converges(runs):
    """The magnet catches the box from the rolled pose among the clutter, nothing else is touched,
    and once the box has left the shelf (its weight is the vehicle's: the world's
    payload_attached_s) the mass estimate is within 5 % of the true mass within 3 s (the issue's
    threshold; 0.34 s measured, 1.74 s before the velocity filter's innovation test: the 1 s bound
    guards that)."""
    s = launch("pickup", seed=3, out=runs / "pickup", quiet=True)
    assert s["contacts"] == 0, s
    assert s["mass_true_kg"] > s["mass_initial_kg"] + 0.1, s        # the box is held
    assert s["mass_settle_s"] is not None and s["mass_settle_s"] <= 1.0, s
    assert abs(s["mass_estimate_kg"] - s["mass_true_kg"]) <= 0.05 * s["mass_true_kg"], s
    assert s["position_rms_m"] <= 0.08, s      # the box drags on the shelf board during the retreat


def test_guided_drilling_force(runs):
    s = launch("drill-guided", seed=4, out=runs / "drill", quiet=True)
    assert s["contacts"] == 0, s
    assert abs(s["force_achieved_N"] - s["force_cmd_N"]) <= 0.1 * s["force_cmd_N"], s


def test_same_seed_same_run(runs):
    a = launch("hover", seed=5, duration=6.0, out=runs / "hover-a", quiet=True)
    b = launch("hover", seed=5, duration=6.0, out=runs / "hover-b", quiet=True)
    keep = lambda d: {k: v for k, v in d.items() if k not in ("wall_s", "real_time_factor", "timing")}  # noqa: E731
    assert json.dumps(keep(a), sort_keys=True) == json.dumps(keep(b), sort_keys=True)
    assert (runs / "hover-a" / "log.ulg").read_bytes() == (runs / "hover-b" / "log.ulg").read_bytes()
