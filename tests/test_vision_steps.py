"""The vision steps on their own: morphology finds a cross's centre, the KLT tracker recovers a
similarity warp (5.24), the calibration undistorts as SITL's independent lens model distorts."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from ground.vision.calibration import Calibration
from ground.vision.morphology import find_cross
from ground.vision.tracker import SimilarityTracker
from params.camera_schema import load_camera
from sitl.sensors.lens import Lens

SS = 16   # supersampling of the synthetic drawings


def _wood(rng, h, w):
    rows = 150 + 25 * np.sin(np.arange(h)[:, None] * 0.9 + rng.uniform(0, 6)) + rng.normal(0, 4, (h, w))
    return np.clip(rows * np.ones((1, w)), 0, 255).astype(np.float32)


def _draw_cross(img, centre, span, stroke, angle, ink=35.0):
    """A cross drawn with exact coverage (supersampled), centre in pixel coordinates (pixel centres integer)."""
    h, w = img.shape
    cover = np.zeros((h * SS, w * SS), np.uint8)
    for a in (angle, angle + np.pi / 2):
        d, q = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        c = (np.asarray(centre) + 0.5) * SS - 0.5
        pts = np.array([c - d * span * SS / 2 - q * stroke * SS / 2, c + d * span * SS / 2 - q * stroke * SS / 2,
                        c + d * span * SS / 2 + q * stroke * SS / 2, c - d * span * SS / 2 + q * stroke * SS / 2])
        cv2.fillPoly(cover, [np.round(pts * 16).astype(np.int32)], 255, lineType=cv2.LINE_8, shift=4)
    alpha = cv2.resize(cover.astype(np.float32) / 255.0, (w, h), interpolation=cv2.INTER_AREA)
    return img * (1 - alpha) + ink * alpha


@pytest.mark.parametrize("centre,angle_deg", [((40.3, 41.7), 0.0), ((38.9, 43.2), 17.0), ((42.55, 39.1), -33.0),
                                              ((41.0, 40.0), 44.0)])
def test_morphology_finds_the_centre_to_a_tenth_of_a_pixel(centre, angle_deg):
    rng = np.random.default_rng(int(angle_deg) + 50)
    img = _draw_cross(_wood(rng, 82, 82), centre, 44.0, 4.4, np.radians(angle_deg))
    img = cv2.GaussianBlur(img, (0, 0), 0.6) + rng.normal(0, 2.0, img.shape)
    fit = find_cross(np.clip(img, 0, 255).astype(np.uint8), 44.0, 0.1)
    assert not isinstance(fit, str), fit
    assert np.hypot(fit.centre[0] - centre[0], fit.centre[1] - centre[1]) < 0.1
    assert abs((np.degrees(fit.angle) - angle_deg + 45) % 90 - 45) < 2.0
    assert fit.symmetry < 0.1


def test_morphology_ignores_distractors_and_says_when_there_is_no_cross():
    rng = np.random.default_rng(3)
    base = _wood(rng, 90, 90)
    cv2.circle(base, (15, 15), 8, 30.0, 3)
    cv2.line(base, (60, 80), (88, 80), 30.0, 4)
    cv2.circle(base, (75, 20), 4, 30.0, -1)
    fit = find_cross(_draw_cross(base.copy(), (44.2, 45.6), 40.0, 4.0, 0.2).astype(np.uint8), 40.0, 0.1)
    assert not isinstance(fit, str) and np.hypot(fit.centre[0] - 44.2, fit.centre[1] - 45.6) < 0.15
    assert isinstance(find_cross(base.astype(np.uint8), 40.0, 0.1), str)
    assert isinstance(find_cross(np.full((90, 90), 128, np.uint8), 40.0, 0.1), str)


def _similarity(s, angle, tx, ty, centre):
    a, b = s * np.cos(angle), s * np.sin(angle)
    m = np.array([[a, -b, 0.0], [b, a, 0.0]])
    m[:, 2] = np.asarray(centre) - m[:, :2] @ centre + [tx, ty]
    return m


def test_klt_recovers_the_similarity_warp_frame_after_frame():
    rng = np.random.default_rng(7)
    h, w = 240, 320
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.float32), (0, 0), 2.0)
    tex = cv2.normalize(tex, None, 20, 235, cv2.NORM_MINMAX)
    base = _draw_cross(tex, (160.0, 120.0), 40.0, 4.0, 0.0).astype(np.uint8)
    box = (110, 70, 210, 170)
    tracker = SimilarityTracker()
    assert tracker.start(base, box)
    centre = np.array([160.0, 120.0])
    for k in range(1, 16):   # a slow approach: growing, turning, sliding
        truth = _similarity(1.0 + 0.012 * k, np.radians(1.5 * k), 1.2 * k, -0.7 * k, centre)
        frame = cv2.warpAffine(base, truth, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        state = tracker.update(frame)
        assert state.ok, state.reason
        probe = np.array([[120.0, 80.0], [200.0, 160.0], [160.0, 120.0]])
        err = np.abs(state.apply(probe) - (probe @ truth[:, :2].T + truth[:, 2])).max()
        # the points drift by LK's bias on a growing, turning texture (~0.04 px a frame here); the pipeline
        # re-anchors the centre on the morphology's find every frame, so the drift never reaches the target
        assert err < 1.0, (k, err)
    assert state.scale == pytest.approx(1.18, abs=0.005)
    assert np.degrees(state.angle) == pytest.approx(22.5, abs=0.5)


def test_klt_says_when_the_view_is_lost():
    rng = np.random.default_rng(8)
    a = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)).astype(np.float32), (0, 0), 2.0).astype(np.uint8)
    b = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)).astype(np.float32), (0, 0), 2.0).astype(np.uint8)
    tracker = SimilarityTracker()
    assert tracker.start(a, (100, 60, 220, 180))
    state = tracker.update(b)
    assert not state.ok and state.reason and not tracker.active
    assert not tracker.start(np.full((240, 320), 100, np.uint8), (100, 60, 220, 180))   # no corners


def test_ground_undistortion_inverts_the_sitl_lens():
    cfg = load_camera()
    lens, calib = Lens(cfg), Calibration(cfg)
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(0, 639, 400), rng.uniform(0, 479, 400)])
    rays = lens.ray(pts[:, 0], pts[:, 1])                              # SITL: pixel -> ray (its Newton solve)
    und = calib.undistort_points(pts)                                  # ground: OpenCV
    expect = rays[:, :2] / rays[:, 2:] * [cfg.intrinsics.fx, cfg.intrinsics.fy] + [cfg.intrinsics.cx, cfg.intrinsics.cy]
    assert np.abs(und - expect).max() < 1e-6
    assert np.abs(calib.distort_points(und) - pts).max() < 1e-6
    proj, front = lens.project(rays * 0.7)
    assert front.all() and np.abs(proj - pts).max() < 1e-6


def test_mark_gate_passes_the_true_mark_and_refuses_its_neighbour():
    """Centres of a fixed mark, each seen with its pixel noise (R) and a pose error of sigma_pose:
    refused at about the gate's 0.1 %; the neighbouring cross 0.15 m away: refused at once."""
    from ground.vision.gate import SIGMA_POSE, MarkGate
    rng = np.random.default_rng(3)
    r = np.diag([0.3e-3, 0.3e-3, 0.5e-3]) ** 2
    gate, refused = MarkGate(), 0
    for _ in range(3000):
        pose_error = rng.normal(0.0, SIGMA_POSE, 3)           # the whole view off by the pose's error this frame
        z = pose_error + rng.multivariate_normal(np.zeros(3), r)
        refused += not gate.accept(z, r)
    assert refused <= 15, refused                            # 0.1 % of 3000 is 3
    assert not gate.accept(np.array([0.15, 0.0, 0.0]), r) and gate.d2 > 100
