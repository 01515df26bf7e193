"""Seed 2.5's spiral flown by vt3 end to end: world, firmware (the 6-DOF ARC and the minimum-power
allocation at 300 Hz), ground and logger as real processes, over the emulated ptys and radio.

The short version of `make experiments`' run (docs/vector_thrust.md has the full one's figures):
from the seed's initial state (0.87 m and 0.5 rad per axis off the spiral), 4 s of spiral, scored from
2 s after its start, with sensor noise, radio latency and loss, and motor and servo lags on.  Thresholds
are the issue's aims -- position RMS <= 1 cm, attitude RMS <= 0.5 deg per axis, the mass within 2 %, r_g
within 5 mm, E1 < E2 at every scored sample -- and no saturation once the start is flown out.  The inertia
is not asserted (it does not converge on this trajectory, docs/vector_thrust.md).  vt6 (the hexa: 18
Maestro channels, its 39-byte frame on the vehicle file's 200 000-baud actuator UART) flies the same
spiral with the same thresholds but r_g's: it starts 22 mm off and has to be approaching (<= 20 mm).
"""
from __future__ import annotations

import json

import pytest

from ground.launcher import launch


@pytest.fixture(scope="module")
def spiral(tmp_path_factory):
    out = tmp_path_factory.mktemp("vt") / "spiral"
    return launch("spiral", seed=1, duration=4.0, out=out, vehicle="vt3", quiet=True), out


def test_spiral_tracks_position_and_attitude(spiral):
    s, _ = spiral
    assert s["scored_samples"] >= 200, s
    assert s["position_rms_m"] <= 0.01, s
    for axis in ("roll", "pitch", "yaw"):
        assert s["attitude_rms_deg"][axis] <= 0.5, s
    assert s["contacts"] == 0, s
    assert s["saturated_fraction"] == 0.0, s


def test_spiral_estimates_and_power(spiral):
    s, _ = spiral
    assert abs(s["mass_estimate_kg"] - s["mass_true_kg"]) <= 0.02 * s["mass_true_kg"], s
    assert s["com_error_m"] <= 0.005, s
    assert s["e1_below_e2_fraction"] == 1.0, s
    assert 0.0 < s["energy_e1_J"] < s["energy_e2_J"], s


def test_spiral_run_folder(spiral):
    _, out = spiral
    assert (out / "log.ulg").stat().st_size > 10_000
    for fig in ("fig_2_7", "fig_2_9", "fig_2_10"):
        assert (out / f"{fig}.png").stat().st_size > 5_000


def test_vt6_flies_the_spiral_on_its_200000_baud_actuator_uart(tmp_path):
    s = launch("spiral", seed=1, duration=4.0, out=tmp_path / "vt6", vehicle="vt6", quiet=True)
    assert s["scored_samples"] >= 200, s
    assert s["position_rms_m"] <= 0.01, s
    for axis in ("roll", "pitch", "yaw"):
        assert s["attitude_rms_deg"][axis] <= 0.5, s
    assert abs(s["mass_estimate_kg"] - s["mass_true_kg"]) <= 0.02 * s["mass_true_kg"], s
    assert s["com_error_m"] <= 0.020, s
    assert s["saturated_fraction"] == 0.0 and s["contacts"] == 0, s
    assert s["links"]["maestro_errors"] == 0 and s["links"]["maestro_timeouts"] == 0, s
    act = json.loads((tmp_path / "vt6" / "sitl.json").read_text())["links"]["actuators"]
    assert act["bytes_delivered"] >= 39 * 300 * s["sim_s"] * 0.9, act          # a frame every cycle
    assert act["latency_max_ms"] == pytest.approx(39 * 10 / 200_000 * 1e3, abs=0.05), act   # timed at 200 000 baud
