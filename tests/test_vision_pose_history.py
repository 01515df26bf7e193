"""The body pose at a frame's exposure (ground/vision/pose_history.py) from noisy, late mocap samples.

drill-vision's three-flight run put 0.6 mm (1 sigma per axis) on every vision target, nearly all of
it from the camera pose: the newest mocap sample was one period before the exposure (6 ms latency,
lockstep), and carrying it on at the last two samples' velocity multiplied the position noise by
sqrt(5).  These tests fly a known trajectory past a mocap of the SITL's noise (0.2 mm, 0.05 deg)
and check the pose at the exposure against the truth; the two-sample extrapolation fails them
(position 2.2 sigma, attitude 1.0 sigma of one sample).
"""
from __future__ import annotations

import numpy as np

from firmware.frames import rot_from_quat
from ground.vision.pose_history import PoseHistory

RATE = 120.0
POS_SIGMA = 0.2e-3                    # m, params/sensors/default.yaml mocap position_noise
ANGLE_SIGMA = np.radians(0.05)        # rad, angle_noise
VELOCITY = np.array([0.02, -0.01, 0.005])   # m/s: an align's re-aim is slower
RATE_Z = np.radians(2.0)              # rad/s of yaw


def _quat_z(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def _noisy_quat(angle: float, rng) -> np.ndarray:
    """The yaw ``angle`` turned by a small random rotation of ANGLE_SIGMA per axis."""
    d = rng.normal(0.0, ANGLE_SIGMA, 3)
    w, x, y, z = _quat_z(angle)
    dw, dx, dy, dz = 1.0, d[0] / 2, d[1] / 2, d[2] / 2
    q = np.array([w * dw - x * dx - y * dy - z * dz, w * dx + x * dw + y * dz - z * dy,
                  w * dy - x * dz + y * dw + z * dx, w * dz + x * dy - y * dx + z * dw])
    return q / np.linalg.norm(q)


def _angle_error(r_est: np.ndarray, r_true: np.ndarray) -> np.ndarray:
    """The small rotation vector of r_true^T r_est (rad)."""
    e = r_true.T @ r_est
    return 0.5 * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])


def _errors(trials: int, lag_periods: float, noise: bool, seed: int = 7):
    """Position (m) and attitude (rad) errors at exposures ``lag_periods`` of a mocap period after the newest sample."""
    rng = np.random.default_rng(seed)
    dp, da = [], []
    period_ns = round(1e9 / RATE)
    for k in range(trials):
        h = PoseHistory()
        t0 = 1_000_000_000 + k * 7_919_000
        for i in range(30):
            t = t0 + i * period_ns
            s = t * 1e-9
            p = VELOCITY * s + (rng.normal(0.0, POS_SIGMA, 3) if noise else 0.0)
            q = _noisy_quat(RATE_Z * s, rng) if noise else _quat_z(RATE_Z * s)
            h.add({"t_ns": t, "position": p, "quat": q})
        t_exp = t0 + 29 * period_ns + round(lag_periods * period_ns)
        r, p = h.at(t_exp)
        dp.append(p - VELOCITY * t_exp * 1e-9)
        da.append(_angle_error(r, rot_from_quat(_quat_z(RATE_Z * t_exp * 1e-9))))
    return np.array(dp), np.array(da)


def test_noise_free_motion_is_followed_past_the_newest_sample():
    dp, da = _errors(20, 1.0, noise=False)
    assert np.abs(dp).max() < 1e-8
    assert np.abs(da).max() < 1e-8


def test_one_period_past_the_newest_sample_the_pose_has_less_noise_than_a_sample():
    """The lockstep case: the exposure one mocap period after the newest sample."""
    dp, da = _errors(400, 1.0, noise=True)
    pos_sigma, ang_sigma = dp.std(axis=0), da.std(axis=0)
    assert np.all(pos_sigma < 0.75 * POS_SIGMA), pos_sigma / POS_SIGMA     # measured ~0.6
    assert np.all(ang_sigma < 0.75 * ANGLE_SIGMA), ang_sigma / ANGLE_SIGMA
    assert np.all(np.abs(dp.mean(axis=0)) < 4 * pos_sigma / np.sqrt(len(dp)))   # no bias


def test_between_samples_the_pose_averages_the_noise_down():
    """The hardware case: samples on both sides of the exposure (here it sits between the last two)."""
    dp, da = _errors(400, -0.5, noise=True)
    assert np.all(dp.std(axis=0) < 0.6 * POS_SIGMA)
    assert np.all(da.std(axis=0) < 0.6 * ANGLE_SIGMA)


def test_no_sample_near_the_exposure_gives_no_pose():
    h = PoseHistory()
    assert h.at(1_000_000_000) is None
    h.add({"t_ns": 1_000_000_000, "position": np.zeros(3), "quat": np.array([1.0, 0.0, 0.0, 0.0])})
    r, p = h.at(1_010_000_000)            # one sample, 10 ms away: held
    assert np.allclose(r, np.eye(3)) and np.allclose(p, 0.0)
    assert h.at(1_060_000_000) is None    # 60 ms from the only sample: too far
