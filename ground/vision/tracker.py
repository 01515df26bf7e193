"""The KLT tracker of 5.5.2: Shi-Tomasi corners in the detected box, pyramidal Lucas-Kanade,
and the similarity warp (5.23)-(5.24) fitted robustly.

At the start (:meth:`SimilarityTracker.start`) good features to track (Shi and Tomasi's
minimum-eigenvalue corners, [83]) are picked inside the detector's box: the template
points x.  Each frame, pyramidal Lucas-Kanade moves every point from the previous frame
to this one (Bouguet's pyramid, minimising the patch difference of (5.25) per point), a
forward-backward check drops the points that do not come back where they started, and the
warp

    W(x; p) = [[a, -b, t_x], [b, a, t_y]] [x, y, 1]^T,   p = [t_x, t_y, a, b]^T      (5.24)

i.e. x' = [s R | t] x_bar with s = sqrt(a^2 + b^2), R the rotation by atan2(b, a) (5.23),
is fitted from the *template* points to their current places by RANSAC
(cv2.estimateAffinePartial2D: a 4-parameter similarity), so the warp does not drift with
the frame-to-frame steps.  Outliers are dropped from the track.

Points lost on the way are replenished: when fewer than a third of the starting number remain,
new corners are picked in the tracked box and carried back to the template by W^-1, so the
warp stays continuous.  The track is declared lost (the pipeline then re-detects) when fewer than ``min_points``
inliers remain, the share of the followed points that agree with the warp falls below ``min_inlier_ratio``, the scale changes by
more than ``max_scale_step`` in one frame, or the box leaves the image.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

_LK = dict(winSize=(21, 21), maxLevel=3, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01))
#: LK runs on the part of both frames around the points: their extent plus this margin (px, and of the extent)
_MARGIN_PX, _MARGIN_REL = 48, 0.5


@dataclass(frozen=True)
class TrackState:
    """The warp W of (5.24) (2 x 3, template -> frame), its parts, and the track's health."""
    ok: bool
    warp: np.ndarray
    inliers: int
    inlier_ratio: float
    reason: str = ""

    @property
    def scale(self) -> float:
        return float(np.hypot(self.warp[0, 0], self.warp[1, 0]))

    @property
    def angle(self) -> float:
        return float(np.arctan2(self.warp[1, 0], self.warp[0, 0]))

    def apply(self, pts: np.ndarray) -> np.ndarray:
        """Template points (N x 2) -> frame points."""
        p = np.atleast_2d(np.asarray(pts, dtype=float))
        return p @ self.warp[:, :2].T + self.warp[:, 2]


class SimilarityTracker:
    """Tracks one template box from frame to frame (grey uint8 frames)."""

    def __init__(self, max_corners: int = 80, min_points: int = 8, min_inlier_ratio: float = 0.5,
                 max_scale_step: float = 0.25, ransac_px: float = 1.5):
        self.max_corners, self.min_points = max_corners, min_points
        self.min_inlier_ratio, self.max_scale_step, self.ransac_px = min_inlier_ratio, max_scale_step, ransac_px
        self.active = False
        self._template = self._points = self._prev = None
        self.box = np.zeros(4)
        self.state: TrackState | None = None

    @property
    def points(self) -> np.ndarray:
        """The KLT points in the last frame (N x 2; empty before a start)."""
        return np.zeros((0, 2)) if self._points is None else np.asarray(self._points, dtype=float).reshape(-1, 2)

    def start(self, grey: np.ndarray, box) -> bool:
        """Pick the corners inside ``box`` [x0, y0, x1, y1]; False (inactive) if too few."""
        h, w = grey.shape
        x0, y0 = max(int(np.floor(box[0])), 0), max(int(np.floor(box[1])), 0)
        x1, y1 = min(int(np.ceil(box[2])), w), min(int(np.ceil(box[3])), h)
        self.active = False
        if x1 - x0 < 8 or y1 - y0 < 8:
            return False
        pts = self._corners(grey, (x0, y0, x1, y1), None, min(x1 - x0, y1 - y0))
        if len(pts) < self.min_points:
            return False
        self._template = pts
        self._points = self._template.copy()
        self._prev = grey
        self.box = np.array([x0, y0, x1, y1], dtype=float)
        self._n_start = len(pts)
        self.state = TrackState(True, np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), len(pts), 1.0)
        self.active = True
        return True

    def _corners(self, grey: np.ndarray, rect, mask: np.ndarray | None, size: float) -> np.ndarray:
        """Shi-Tomasi corners in ``rect`` (x0, y0, x1, y1; under ``mask`` of that size if given), N x 2
        float32 in frame pixels, spaced by about a twentieth of ``size``."""
        x0, y0, x1, y1 = rect
        pts = cv2.goodFeaturesToTrack(grey[y0:y1, x0:x1], self.max_corners, 0.005, max(3, int(size / 20)),
                                      mask=mask, blockSize=5)
        if pts is None:
            return np.zeros((0, 2), np.float32)
        return (pts.reshape(-1, 2) + np.array([x0, y0], np.float32)).astype(np.float32)

    def _replenish(self, grey: np.ndarray, state: TrackState) -> None:
        """New corners in the tracked box, away from the points kept, carried back to the template by W^-1."""
        corners = state.apply(np.array([[self.box[0], self.box[1]], [self.box[2], self.box[1]],
                                        [self.box[2], self.box[3]], [self.box[0], self.box[3]]]))
        h, w = grey.shape
        x0, y0 = np.clip(np.floor(corners.min(axis=0)).astype(int), 0, [w - 1, h - 1])
        x1, y1 = np.clip(np.ceil(corners.max(axis=0)).astype(int) + 1, 1, [w, h])
        if x1 - x0 < 8 or y1 - y0 < 8:
            return
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, np.round(corners - [x0, y0]).astype(np.int32), 255)
        for x, y in self._points - [x0, y0]:
            cv2.circle(mask, (int(round(x)), int(round(y))), 4, 0, -1)
        new = self._corners(grey, (x0, y0, x1, y1), mask,
                            state.scale * min(self.box[2] - self.box[0], self.box[3] - self.box[1]))
        if len(new) == 0:
            return
        inv = cv2.invertAffineTransform(state.warp)
        self._template = np.vstack([self._template, (new @ inv[:, :2].T + inv[:, 2]).astype(np.float32)])
        self._points = np.vstack([self._points, new])

    def _lost(self, reason: str, inliers: int = 0, ratio: float = 0.0) -> TrackState:
        self.active = False
        self.state = TrackState(False, self.state.warp if self.state else np.eye(2, 3), inliers, ratio, reason)
        return self.state

    def update(self, grey: np.ndarray) -> TrackState:
        """Track into the next frame; the state says whether the track holds."""
        if not self.active:
            return self._lost("not tracking")
        h, w = grey.shape
        lo, hi = self._points.min(axis=0), self._points.max(axis=0)
        pad = _MARGIN_PX + _MARGIN_REL * (hi - lo)
        x0, y0 = np.clip(np.floor(lo - pad).astype(int), 0, [w - 1, h - 1])
        x1, y1 = np.clip(np.ceil(hi + pad).astype(int), 1, [w, h])
        origin = np.array([x0, y0], np.float32)
        prev, cur = self._prev[y0:y1, x0:x1], grey[y0:y1, x0:x1]
        local = (self._points - origin).reshape(-1, 1, 2)
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(prev, cur, local, None, **_LK)
        back, st_b, _ = cv2.calcOpticalFlowPyrLK(cur, prev, nxt, None, **_LK)
        fb = np.linalg.norm(back.reshape(-1, 2) - local.reshape(-1, 2), axis=1)
        nxt = nxt.reshape(-1, 2) + origin
        good = (st.ravel() == 1) & (st_b.ravel() == 1) & (fb < 1.0)
        if good.sum() < self.min_points:
            return self._lost("too few points followed", int(good.sum()), float(good.mean()))
        tmpl, cur = self._template[good], nxt[good]
        warp, inl = cv2.estimateAffinePartial2D(tmpl, cur, method=cv2.RANSAC,
                                                ransacReprojThreshold=self.ransac_px, confidence=0.995)
        if warp is None:
            return self._lost("no similarity fits")
        inl = inl.ravel().astype(bool)
        n_in, ratio = int(inl.sum()), float(inl.sum()) / len(tmpl)   # geometric agreement of the points followed
        if n_in < self.min_points or ratio < self.min_inlier_ratio:
            return self._lost("too few inliers", n_in, ratio)
        prev_scale = self.state.scale
        state = TrackState(True, warp, n_in, ratio)
        if abs(state.scale / prev_scale - 1.0) > self.max_scale_step:
            return self._lost("scale jumped", n_in, ratio)
        corners = state.apply(np.array([[self.box[0], self.box[1]], [self.box[2], self.box[3]]]))
        h, w = grey.shape
        centre = corners.mean(axis=0)
        if not (0 <= centre[0] < w and 0 <= centre[1] < h):
            return self._lost("left the image", n_in, ratio)
        self._template, self._points = tmpl[inl], cur[inl].astype(np.float32)
        if len(self._points) < max(2 * self.min_points, self._n_start / 3):
            self._replenish(grey, state)
        self._prev = grey
        self.state = state
        return state
