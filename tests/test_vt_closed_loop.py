"""Experiment 2.5, short: the vector-thrust plant (PyBullet DIRECT, motor and servo lags on),
the 6-DOF ARC at 300 Hz on noisy attitude/rates and held 120 Hz noisy mocap, and the
minimum-power allocation, in one process (tests/vt_spiral_harness.py), from the seed's initial state
(0.7 m and 0.5 rad off the spiral: sat(e) in the ARC keeps the wrench it asks for reachable).

Thresholds, scored once the start is flown out: position RMS <= 1 cm and attitude RMS <= 0.5
deg per axis, mass within 2 %, r_g within 5 mm, the inertia moments within 10 % (the issue's
aims; the moments start 15 % low, and the composite law of firmware/control/vt_composite.py
brings them within 10 % in 15-20 s of the spiral, 7 % at 20 s for seeds 1-3: the direct law
left them at 15-16 %, tests/test_vt_composite.py shows why), E1 < E2 at every sample, and no
saturation after the start.  vt6 (a hexa, no E2; its gains scaled from vt3's, not tuned) flies
the same from the same start (its r_g starts 22 mm off).
"""
from __future__ import annotations

import pytest

from tests.vt_spiral_harness import run


@pytest.mark.parametrize("vehicle, duration", [("vt3", 20.0), ("vt6", 20.0)])
def test_spiral_from_the_seeds_start_tracks_and_estimates_within_the_aims(vehicle, duration):
    r = run(vehicle, duration=duration, score_from=2.0, noise=True, seed_start=True)
    print(r)
    assert r["position_rms_m"] <= 0.01
    assert max(r["attitude_rms_deg"].values()) <= 0.5
    assert abs(r["mass_estimate_kg"] - r["mass_true_kg"]) <= 0.02 * r["mass_true_kg"]
    assert r["com_error_m"] <= 0.005
    assert r["inertia_error_max_rel"] <= 0.10
    assert r["inertia_error_tensor_rel"] <= 0.10          # products included: the torque I w off by <= 10 %
    assert r["saturated_fraction_scored"] == 0.0
    if vehicle == "vt3":
        assert r["e1_below_e2_fraction"] == 1.0
        assert r["energy_e1_J"] < r["energy_e2_J"]
