"""The vision pipeline of seed 5.5, one frame at a time: detect, track, find the centre, back-project.

Per frame (grey or BGR, as the camera gives it: distorted):

1. **detect** (5.5.1, :mod:`.detector`) when there is no track, when the track is lost or
   degrades, and every ``redetect_s`` to catch drift: the cross nearest the hint (the image
   centre, or the tracked centre when re-checking) that the morphology confirms is the
   target, not one of ``exclude`` (points in {e} already worked); the marked region around
   it is the template;
2. **track** (5.5.2, :mod:`.tracker`): the similarity warp W (5.24) carries the template's
   cross centre into this frame;
3. **morphology** (5.5.3, :mod:`.morphology`) in the undistorted patch around that centre:
   the cross's centre to a small fraction of a pixel;
4. **back-projection** (5.26, :mod:`.backproject`): the centre's ray meets the registered
   board plane: the target in {e}, the plane's normal, a covariance; the cross's span
   measured on the plane must match the design (a wrong plane or a false mark fails here);
5. **gate** (:mod:`.gate`): the mark is fixed in {e}, so a centre whose innovation against the
   track's estimate fails the chi-square test (the warp slid onto an identical neighbour) drops
   the track (LOST); the next acquisition is a new ``track_id``.

Bad input never raises out of :meth:`VisionPipeline.process`: a frame of the wrong size or
type, a pose or plane that is not finite, a missing or corrupt model (the detector is then
``None``) each give a result with its status (params.camera_wire: BAD_FRAME, NO_MODEL, ...)
and a message; :meth:`VisionPipeline.silence` is the answer when no frame came in time.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from params import camera_wire as wire
from params.loader import Tree
from params.scene_schema import REGION_SPANS, MarkDesign

from .backproject import BoardPlane, intersect, span_consistency, target_covariance
from .calibration import Calibration
from .detector import DEFAULT_MODEL, Detection, Detector, DetectorError
from .gate import MarkGate
from .morphology import CrossFit, find_cross
from .tracker import SimilarityTracker

REGION, CROSS = 0, 1
SPAN_TOLERANCE = (0.8, 1.25)      # measured / designed span accepted on the plane
MAX_CENTRE_MISSES = 3             # frames without a centre before the track is dropped
MAX_CANDIDATES = 5                # detections checked by the morphology before giving up on a frame
#: candidates are the detector's boxes down to this fraction of its own score threshold (the threshold
#: chosen on the training tool's val set, evaluation.best_threshold): each is confirmed by the morphology before it is taken, so a
#: weak but true cross near the hint is not lost to a stronger one farther away
CANDIDATE_SCORE_FRACTION = 0.5


@dataclass(frozen=True)
class VisionResult:
    """What one frame gave; ``target``/``normal``/``covariance`` only when ``status`` is OK."""
    status: int
    seq: int
    t_exposure_ns: int
    target: np.ndarray | None = None
    normal: np.ndarray | None = None
    covariance: np.ndarray | None = None
    quality: float = 0.0
    pixel: tuple[float, float] | None = None      # undistorted pixel of the centre
    n_crosses: int = 0
    detected: bool = False
    track_id: int = 0
    message: str = ""
    stages: dict = field(default_factory=dict)    # boxes and points of each step (figures), timings (ms)

    def encode(self, t_ns: int) -> bytes:
        """The ``vision/target`` payload of this result, published at bus time ``t_ns``."""
        return wire.encode_target(self.status, self.seq, self.t_exposure_ns, t_ns, self.target, self.normal,
                                  self.covariance, self.quality, self.pixel, self.n_crosses, self.track_id,
                                  self.detected)


class VisionPipeline:
    """The pipeline of the module docstring for one camera (``cfg``: params/sensors/camera.yaml) looking
    for crosses of ``design`` (the scene's: :func:`params.scene_schema.mark_design` of its board)."""

    def __init__(self, cfg: Tree, design: MarkDesign, model_path: str | Path = DEFAULT_MODEL,
                 redetect_s: float = 1.0, exclude_radius: float = 0.02):
        self.calib = Calibration(cfg)
        self.span, self.stroke_ratio = float(design.span), float(design.stroke / design.span)
        self.redetect_ns = int(redetect_s * 1e9)
        self.exclude_radius = exclude_radius
        self.exclude: list[np.ndarray] = []
        try:
            self.detector: Detector | None = Detector(model_path)
            self.model_error = ""
        except DetectorError as exc:
            self.detector, self.model_error = None, str(exc)
        self.tracker = SimilarityTracker()
        self.gate = MarkGate()
        self._template_centre = np.zeros(2)
        self._last_detect_ns = -(1 << 62)
        self._misses = 0
        self.track_id = 0
        self.counts = {"frames": 0, "detections": 0, "track_losses": 0, "bad_frames": 0}

    # ------------------------------------------------------------------ input checks
    def _check(self, image, r_c_e, p_c_e, plane: BoardPlane) -> str:
        c = self.calib
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
            return f"frame must be a uint8 array, got {type(image).__name__} {getattr(image, 'dtype', '')}"
        if image.shape[:2] != (c.height, c.width) or image.ndim not in (2, 3) or \
                (image.ndim == 3 and image.shape[2] != 3):
            return f"frame is {image.shape}, the camera gives ({c.height}, {c.width}[, 3])"
        pose_ok = np.shape(r_c_e) == (3, 3) and np.shape(p_c_e) == (3,) and \
            np.all(np.isfinite(r_c_e)) and np.all(np.isfinite(p_c_e))
        if not pose_ok:
            return "camera pose is not a finite rotation and position"
        n = np.asarray(plane.normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or abs(np.linalg.norm(n) - 1.0) > 1e-6 \
                or not np.all(np.isfinite(plane.point)):
            return "board plane is not a finite point and unit normal"
        return ""

    def silence(self, seq: int, t_ns: int) -> VisionResult:
        """The result when the camera gave no frame in time (NO_FRAMES); the track is dropped."""
        self.tracker.active = False
        return VisionResult(wire.NO_FRAMES, seq, t_ns, message="no camera frame", track_id=self.track_id)

    # ------------------------------------------------------------------ steps
    def _candidates(self, dets: list[Detection], hint, r_c_e, p_c_e, plane) -> list[tuple[Detection, np.ndarray]]:
        """The crosses nearest ``hint`` first, none near an excluded point, each with its region box."""
        out = []
        for d in (d for d in dets if d.cls == CROSS):
            if self.exclude:
                u, v = self.calib.undistort_points(np.array([d.centre]))[0]
                x = intersect(self.calib, r_c_e, p_c_e, plane, u, v)
                if x is not None and self._excluded(x):
                    continue
            cx, cy = d.centre
            regions = [g for g in dets if g.cls == REGION and g.box[0] <= cx <= g.box[2] and g.box[1] <= cy <= g.box[3]]
            if regions:
                region = np.array(min(regions, key=lambda g: np.hypot(*np.subtract(g.centre, d.centre))).box)
            else:
                half = 0.5 * REGION_SPANS * max(d.box[2] - d.box[0], d.box[3] - d.box[1])
                region = np.array([cx - half, cy - half, cx + half, cy + half])
            out.append((float(np.hypot(cx - hint[0], cy - hint[1])), d, region))
        return [(d, region) for _, d, region in sorted(out, key=lambda t: t[0])]

    def _excluded(self, x: np.ndarray) -> bool:
        """Whether a point in {e} is within ``exclude_radius`` of a mark already worked."""
        return any(np.linalg.norm(x - e) < self.exclude_radius for e in self.exclude)

    def _detect(self, grey, hint, r_c_e, p_c_e, plane, t_ns: int) -> tuple[bool, int, str]:
        """(started a track, crosses seen, why not).  A detection is taken only once the morphology
        confirms a cross there (nearest the hint first, at most MAX_CANDIDATES tried): a false box
        (a line, an L) is passed over instead of being tracked."""
        self._last_detect_ns = t_ns
        threshold = self.detector.score_threshold
        dets = self.detector.detect(grey, threshold=CANDIDATE_SCORE_FRACTION * threshold)
        n = sum(1 for d in dets if d.cls == CROSS and d.score >= threshold)
        candidates = self._candidates(dets, hint, r_c_e, p_c_e, plane)
        if not candidates:
            return False, n, "no cross in view" if n == 0 else "only excluded crosses in view"
        why = ""
        for cross, region in candidates[:MAX_CANDIDATES]:
            fit, x0, y0, _ = self._centre(grey, cross.centre, r_c_e, p_c_e, plane)
            found = self._finish(fit, x0, y0, r_c_e, p_c_e, plane, 1.0)
            if isinstance(found, str):
                why = f"no cross confirmed: {found}"
                continue
            if self._excluded(found[0]):
                why = "only excluded crosses in view"
                continue
            if not self.tracker.start(grey, region):
                why = "too few corners in the marked region"
                continue
            self._template_centre = self.calib.distort_points(np.array([found[3]]))[0]
            self._misses = 0
            self.counts["detections"] += 1
            return True, n, ""
        return False, n, why

    def _centre(self, grey, centre_distorted, r_c_e, p_c_e, plane) -> tuple[CrossFit | str, int, int, float]:
        """Morphology around a predicted centre: (fit or reason, patch x0, y0, expected span px)."""
        u, v = self.calib.undistort_points(np.array([centre_distorted]))[0]
        x = intersect(self.calib, r_c_e, p_c_e, plane, u, v)
        if x is None:
            return "the centre's ray misses the board plane", 0, 0, 0.0
        span_px = self.calib.focal * self.span / float(np.linalg.norm(x - p_c_e))
        half = int(np.ceil(0.75 * span_px + 2.0 * self.stroke_ratio * span_px + 4))
        patch, x0, y0 = self.calib.undistorted_patch(grey, int(round(u)) - half, int(round(v)) - half,
                                                     int(round(u)) + half + 1, int(round(v)) + half + 1)
        if patch.size == 0:
            return "the mark is outside the image", x0, y0, span_px
        return find_cross(patch, span_px, self.stroke_ratio), x0, y0, span_px

    # ------------------------------------------------------------------ one frame
    def process(self, image: np.ndarray, seq: int, t_exposure_ns: int, r_c_e: np.ndarray, p_c_e: np.ndarray,
                plane: BoardPlane, hint=None) -> VisionResult:
        """Run the pipeline on one frame taken at ``t_exposure_ns`` from camera pose (R_c^e, p_c^e)."""
        self.counts["frames"] += 1
        bad = self._check(image, r_c_e, p_c_e, plane)
        if bad:
            self.counts["bad_frames"] += 1
            return VisionResult(wire.BAD_FRAME, seq, t_exposure_ns, message=bad, track_id=self.track_id)
        if self.detector is None:
            return VisionResult(wire.NO_MODEL, seq, t_exposure_ns, message=self.model_error)
        r_c_e, p_c_e = np.asarray(r_c_e, dtype=float), np.asarray(p_c_e, dtype=float)
        try:
            return self._process(image, seq, t_exposure_ns, r_c_e, p_c_e, plane, hint)
        except cv2.error as exc:   # OpenCV refuses an input the checks above did not foresee
            self.tracker.active = False
            self.counts["bad_frames"] += 1
            return VisionResult(wire.BAD_FRAME, seq, t_exposure_ns, message=f"OpenCV: {str(exc).strip()[-120:]}")

    def _process(self, image, seq, t_ns, r_c_e, p_c_e, plane, hint) -> VisionResult:
        timing: dict[str, float] = {}
        t0 = time.perf_counter()
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        detected, n_crosses, why = False, 0, ""
        was_tracking = self.tracker.active
        if self.tracker.active:
            state = self.tracker.update(grey)
            if not state.ok:
                self.counts["track_losses"] += 1
        timing["track_ms"] = (time.perf_counter() - t0) * 1e3
        recheck = self.tracker.active and t_ns - self._last_detect_ns >= self.redetect_ns
        if not self.tracker.active or recheck:
            t1 = time.perf_counter()
            if recheck:
                hint = self.tracker.state.apply(self._template_centre)[0]
            elif hint is None:
                hint = ((self.calib.width - 1) / 2.0, (self.calib.height - 1) / 2.0)
            keep = self.tracker.active
            detected, n_crosses, why = self._detect(grey, hint, r_c_e, p_c_e, plane, t_ns)
            if not detected and keep:   # a failed re-check keeps the running track
                self.tracker.active = True
            if detected and not recheck:   # a new acquisition (a confirmed re-check keeps its id)
                self.track_id += 1
                self.gate.reset()
            timing["detect_ms"] = (time.perf_counter() - t1) * 1e3
            if not self.tracker.active:
                status = wire.LOST if was_tracking else wire.SEARCHING
                return VisionResult(status, seq, t_ns, n_crosses=n_crosses, detected=False,
                                    track_id=self.track_id, message=why, stages={"timing": timing})
        state = self.tracker.state
        predicted = state.apply(self._template_centre)[0]
        t2 = time.perf_counter()
        fit, x0, y0, span_px = self._centre(grey, predicted, r_c_e, p_c_e, plane)
        timing["morphology_ms"] = (time.perf_counter() - t2) * 1e3
        stages = {"timing": timing, "tracked_box": state.apply(np.array(
            [[self.tracker.box[0], self.tracker.box[1]], [self.tracker.box[2], self.tracker.box[1]],
             [self.tracker.box[2], self.tracker.box[3]], [self.tracker.box[0], self.tracker.box[3]]])),
            "predicted": predicted}
        result = self._finish(fit, x0, y0, r_c_e, p_c_e, plane, state.inlier_ratio)
        if isinstance(result, str):
            self._misses += 1
            if self._misses >= MAX_CENTRE_MISSES:
                self.tracker.active = False
                self.counts["track_losses"] += 1
            return VisionResult(wire.LOST, seq, t_ns, n_crosses=n_crosses, detected=detected, track_id=self.track_id,
                                message=result, stages=stages)
        target, cov, quality, pixel = result
        if self._excluded(target):   # the box led to a mark already worked: drop it, look again next frame
            self.tracker.active = False
            return VisionResult(wire.SEARCHING, seq, t_ns, n_crosses=n_crosses, detected=detected,
                                track_id=self.track_id, message="only excluded crosses in view", stages=stages)
        if not self.gate.accept(target, cov):   # the warp slid onto another (identical) cross
            self.tracker.active = False
            self.counts["track_losses"] += 1
            return VisionResult(wire.LOST, seq, t_ns, n_crosses=n_crosses, detected=detected, track_id=self.track_id,
                                message=f"the centre moved in {{e}}: innovation d^2 {self.gate.d2:.0f} > "
                                        f"{self.gate.gate:.1f}", stages=stages)
        self._misses = 0
        stages["centre"] = pixel
        # the found centre becomes the template's: W^-1 of its place in this (distorted) frame
        found = self.calib.distort_points(np.array([pixel]))[0]
        inv = cv2.invertAffineTransform(state.warp)
        self._template_centre = inv[:, :2] @ found + inv[:, 2]
        timing["total_ms"] = (time.perf_counter() - t0) * 1e3
        return VisionResult(wire.OK, seq, t_ns, target, np.asarray(plane.normal, dtype=float), cov, quality, pixel,
                            max(n_crosses, 1), detected, self.track_id, "", stages)

    def _finish(self, fit, x0, y0, r_c_e, p_c_e, plane, inlier_ratio: float):
        """(target, covariance, quality, pixel) from a morphology fit, or the reason it is refused."""
        if isinstance(fit, str):
            return fit
        u, v = fit.centre[0] + x0, fit.centre[1] + y0
        target = intersect(self.calib, r_c_e, p_c_e, plane, u, v)
        cov = target_covariance(self.calib, r_c_e, p_c_e, plane, u, v, fit.sigma_px)
        ratio = span_consistency(self.calib, r_c_e, p_c_e, plane, fit.ends + [x0, y0], self.span)
        if target is None or cov is None or ratio is None:
            return "the centre's ray misses the board plane"
        if not SPAN_TOLERANCE[0] <= ratio <= SPAN_TOLERANCE[1]:
            return f"the cross spans {ratio:.2f} of its design on the board plane"
        quality = float(np.clip(inlier_ratio, 0, 1) * np.clip(1.0 - fit.symmetry, 0, 1)
                        * np.exp(-((ratio - 1.0) / 0.1) ** 2) * np.exp(-(fit.sigma_px / 0.5) ** 2))
        return target, cov, quality, (float(u), float(v))
