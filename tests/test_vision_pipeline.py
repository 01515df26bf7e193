"""The ground's vision pipeline on frames rendered by the SITL camera, against the rendered truth:
target-centre error at 0.3 m, a moving view tracked, re-detection, and every kind of bad input."""
from __future__ import annotations

import numpy as np
import pytest

from ground.vision.backproject import BoardPlane
from ground.vision.detector import Detector, DetectorError
from ground.vision.pipeline import VisionPipeline
from params import camera_wire as wire
from sitl.vision_data import board_world

#: seed 5.6 / issue 12: the target's centre within 1 mm of the truth at 0.3 m
CENTRE_ERROR_M = 1e-3


@pytest.fixture(scope="module")
def world():
    w = board_world(seed=21)
    yield w
    w.close()


@pytest.fixture(scope="module")
def pipeline_cfg(world):
    return world.cfg


# (mark, off-normal deg, azimuth deg, roll deg, aim offset m): straight on, oblique, rolled, the mark off-centre
VIEWS = [(0, 0, 0, 0, (0.0, 0.0)), (0, 25, 40, 15, (0.0, 0.0)), (0, 35, 200, -35, (0.02, 0.0)),
         (1, 15, 110, 70, (0.0, 0.0)), (2, 10, 300, 0, (-0.09, -0.05))]


def test_target_centre_within_1_mm_at_0_3_m(world):
    errors = []
    for k, off, az, roll, aim in VIEWS:
        r, p = world.view(k, 0.3, off, az, roll, aim)
        for _ in range(2):                       # let the auto-exposure settle on this view
            frame = world.cam.capture(r, p, 0)
        pipe = VisionPipeline(world.cfg, world.design)
        hint = world.pixel(r, p, k)
        res = pipe.process(frame.image, frame.seq, frame.t_exposure_ns, r, p, BoardPlane(*world.plane()), hint=hint)
        assert res.status == wire.OK, (k, off, az, roll, res.message)
        assert res.detected and res.track_id == 1
        err = np.linalg.norm(res.target - world.truth(k))
        errors.append(err)
        assert np.allclose(res.normal, world.n)
        sigma = np.sqrt(np.trace(res.covariance))
        assert 1e-5 < sigma < 2e-3 and 0.0 < res.quality <= 1.0
        assert np.isfinite(wire.decode_target(res.encode(frame.t_exposure_ns + 1)).target).all()
    print(f"centre errors at 0.3 m: {[f'{e * 1e3:.3f}' for e in errors]} mm")
    assert max(errors) <= CENTRE_ERROR_M


def test_tracker_follows_a_moving_view(world):
    """An approach at 0.15 m/s and 45 deg/s of roll: tracked every frame, the target to 1 mm throughout."""
    pipe = VisionPipeline(world.cfg, world.design, redetect_s=10.0)
    plane = BoardPlane(*world.plane())
    track_err, target_err = [], []
    for k in range(16):
        t = k / 30.0
        r, p = world.view(0, 0.36 - 0.15 * t, 12, 60, 45 * t, (0.04 - 0.09 * t, 0.02))
        frame = world.cam.capture(r, p, round(t * 1e9))
        res = pipe.process(frame.image, frame.seq, frame.t_exposure_ns, r, p, plane)
        assert res.status == wire.OK, (k, res.message)
        assert res.detected == (k == 0) and res.track_id == 1           # one detection, then the tracker alone
        if k > 0:   # frame 0's prediction is the detector's box centre; from then on the warp's
            track_err.append(np.linalg.norm(res.stages["predicted"] - world.pixel(r, p, 0)))
        target_err.append(np.linalg.norm(res.target - world.truth(0)))
    assert pipe.counts["track_losses"] == 0 and pipe.counts["detections"] == 1
    assert max(track_err) < 3.0, track_err            # the warp carries the centre within the morphology's reach
    assert max(target_err) <= CENTRE_ERROR_M, target_err


def test_lost_track_is_redetected_and_excluded_marks_are_skipped(world):
    pipe = VisionPipeline(world.cfg, world.design)
    plane = BoardPlane(*world.plane())
    r, p = world.view(0, 0.3)
    f = world.cam.capture(r, p, 0)
    first = pipe.process(f.image, f.seq, f.t_exposure_ns, r, p, plane)
    assert first.status == wire.OK and np.linalg.norm(first.target - world.truth(0)) < CENTRE_ERROR_M
    # the view jumps to another mark: the far one, 0.3 m away (the scene's crosses are identical and 0.15 m
    # apart: a jump to the neighbour, 124 px at 0.3 m, is within the pyramidal LK's reach and followed onto it)
    r, p = world.view(2, 0.3, 10, 0, 20)
    for k in range(1, 5):                              # the track is lost, then the detector takes over
        f = world.cam.capture(r, p, 33_000_000 * k)
        jumped = pipe.process(f.image, f.seq, f.t_exposure_ns, r, p, plane)
        if jumped.status == wire.OK:
            break
    assert jumped.status == wire.OK and jumped.track_id == 2 and k <= 2
    assert pipe.counts["track_losses"] >= 1
    assert np.linalg.norm(jumped.target - world.truth(2)) < CENTRE_ERROR_M
    pipe2 = VisionPipeline(world.cfg, world.design)
    pipe2.exclude = [world.truth(0)]                   # mark 0 done: the pipeline takes another
    r, p = world.view(0, 0.55, aim_offset=(-0.1, 0.09))
    f = world.cam.capture(r, p, 0)
    other = pipe2.process(f.image, f.seq, f.t_exposure_ns, r, p, plane, hint=world.pixel(r, p, 0))
    assert other.status == wire.OK
    assert min(np.linalg.norm(other.target - world.truth(k)) for k in (1, 2)) < 2e-3


def test_bad_input_gives_a_status_never_an_exception(world, tmp_path):
    plane = BoardPlane(*world.plane())
    r, p = world.view(0, 0.3)
    good = world.cam.capture(r, p, 0).image
    pipe = VisionPipeline(world.cfg, world.design)
    for image, words in ((good[:240, :320], "(480, 640"), (good.astype(np.float32), "uint8"), (None, "uint8"),
                         (good[..., :2], "(480, 640")):
        res = pipe.process(image, 0, 0, r, p, plane)
        assert res.status == wire.BAD_FRAME and words in res.message
    assert pipe.process(good, 0, 0, r * np.nan, p, plane).status == wire.BAD_FRAME
    assert pipe.process(good, 0, 0, r, p, BoardPlane(plane.point, plane.normal * 2)).status == wire.BAD_FRAME
    assert pipe.counts["bad_frames"] == 6
    assert pipe.silence(5, 123).status == wire.NO_FRAMES
    ok = pipe.process(good, 1, 0, r, p, plane)
    assert ok.status == wire.OK                        # it recovers on the next good frame
    blank = np.full_like(good, 128)
    assert pipe.process(blank, 2, 0, r, p, plane).status in (wire.LOST, wire.OK)
    assert VisionPipeline(world.cfg, world.design).process(blank, 0, 0, r, p, plane).status == wire.SEARCHING

    missing = VisionPipeline(world.cfg, world.design, model_path=tmp_path / "none.onnx")
    res = missing.process(good, 0, 0, r, p, plane)
    assert res.status == wire.NO_MODEL and "does not exist" in res.message
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"\x08\x07not a model" * 50)
    res = VisionPipeline(world.cfg, world.design, model_path=corrupt).process(good, 0, 0, r, p, plane)
    assert res.status == wire.NO_MODEL and "cannot be loaded" in res.message
    with pytest.raises(DetectorError, match="does not exist"):
        Detector(tmp_path / "none.onnx")


def test_a_slide_onto_the_neighbouring_cross_is_a_lost_track_not_the_same_target(world):
    """The crosses are identical and 0.15 m apart: a view that jumps onto the neighbour in one frame
    (124 px at 0.3 m: within the pyramidal LK's reach) carries the warp onto it.  The
    mark does not move in {e}: the innovation of the new centre against the track's estimate (both
    covariances and the pose's process noise) refuses it, the track is reported lost, and the next
    acquisition is a new track id -- never the neighbour under the old id."""
    pipe = VisionPipeline(world.cfg, world.design, redetect_s=10.0)
    plane = BoardPlane(*world.plane())
    statuses = []
    for k, aim in enumerate((0.0, 0.0, 0.15, 0.15, 0.15)):
        r, p = world.view(0, 0.3, aim_offset=(aim, 0.0))
        f = world.cam.capture(r, p, 33_000_000 * k)
        res = pipe.process(f.image, f.seq, f.t_exposure_ns, r, p, plane)
        statuses.append((res.status, res.track_id))
        if res.status == wire.OK and res.track_id == 1:
            assert np.linalg.norm(res.target - world.truth(0)) < CENTRE_ERROR_M, (k, res.target)
    assert pipe.counts["track_losses"] >= 1, statuses
    assert wire.LOST in [s for s, _ in statuses], statuses
    assert statuses[-1] == (wire.OK, 2), statuses          # the neighbour, as a new track
    assert np.linalg.norm(res.target - world.truth(1)) < CENTRE_ERROR_M
