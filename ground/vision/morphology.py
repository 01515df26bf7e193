"""The centre of a cross mark by morphology (5.5.3), in an undistorted image patch.

Structuring elements, each isolating one part of the mark:

1. a disc about three strokes wide: the black-hat (closing minus image) keeps the dark
   structures thinner than it -- the ink -- and flattens the wood's shading and grain;
   Otsu's threshold on it gives the ink mask;
2. the cross's orientation theta from the ink's edges: a cross's edge normals point along
   theta + k pi/2, so theta = arg(sum |grad|^2 e^{4 i phi}) / 4; the patch is turned by
   -theta so that the strokes lie along the axes;
3. two line elements, horizontal and vertical, about half a span long: an opening with
   each keeps only the stroke along it (dots, rings and short scribbles do not survive);
4. their intersection is the cross's centre square: the component nearest the patch
   centre picks the mark and its two strokes;
5. sub-pixel: the centre line of each stroke by least squares over its columns (rows) of
   black-hat-weighted centroids, and the centre where the two lines meet.  Straight lines
   stay straight under perspective, so the meeting point is the mark's centre exactly (a
   centroid of the blob would not be).  A cross's strokes meet near both middles; where they
   meet more than MAX_ASYMMETRY of the way from a stroke's middle to its end the shape is an
   L or a T (two strokes that touch without crossing), not a cross, and it is refused (the
   marks of the drill-vision flights measured at most ~0.5; an L 1.8, a T 3.7).

The uncertainty of the centre comes from the scatter of the stroke centroids about their
lines; the arm ends (on the lines, at the strokes' extremes) serve the span check.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MAX_ASYMMETRY = 0.75    # where the strokes meet: 0 at both middles, 1 at a stroke's end


@dataclass(frozen=True)
class CrossFit:
    """A found cross, in the patch's pixels: centre, orientation (rad), the four arm ends, sigma (px)."""
    centre: tuple[float, float]
    angle: float
    ends: np.ndarray            # 4 x 2: stroke 1 ends, stroke 2 ends
    sigma_px: float
    symmetry: float             # 0 when the centre is mid-way along both strokes, 1 at an end


def _odd(x: float) -> int:
    n = max(int(round(x)), 3)
    return n if n % 2 else n + 1


def _orientation(bh: np.ndarray) -> float:
    gx = cv2.Sobel(bh, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(bh, cv2.CV_32F, 0, 1, ksize=3)
    w = gx * gx + gy * gy
    phi = np.arctan2(gy, gx)
    z = np.sum(w * np.exp(4j * phi))
    return float(np.angle(z) / 4.0)


def _component_at(mask: np.ndarray, x: float, y: float) -> np.ndarray | None:
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    h, w = mask.shape
    xi, yi = int(round(x)), int(round(y))
    for r in range(0, 4):
        win = labels[max(yi - r, 0):min(yi + r + 1, h), max(xi - r, 0):min(xi + r + 1, w)]
        ids = win[win > 0]
        if ids.size:
            return labels == np.bincount(ids).argmax()
    return None


def _stroke_line(weights: np.ndarray, comp: np.ndarray, centre: float, exclude: float):
    """Fit y = a + b x through the column centroids of a horizontal stroke; (a, b, rms, x_min, x_max, n)."""
    band = cv2.dilate(comp.astype(np.uint8), np.ones((3, 1), np.uint8)) > 0
    wts = np.where(band, weights, 0.0)
    cols = np.flatnonzero(comp.any(axis=0))
    cols = cols[np.abs(cols - centre) > exclude]
    if cols.size < 4:
        return None
    ys = np.arange(weights.shape[0], dtype=np.float64)
    s = wts[:, cols].sum(axis=0)
    good = s > 0
    cols, s = cols[good], s[good]
    if cols.size < 4:
        return None
    yc = (ys[:, None] * wts[:, cols]).sum(axis=0) / s
    a_mat = np.column_stack([np.ones(cols.size), cols.astype(np.float64)])
    sw = np.sqrt(s)
    coef, *_ = np.linalg.lstsq(a_mat * sw[:, None], yc * sw, rcond=None)
    resid = yc - a_mat @ coef
    rms = float(np.sqrt(np.average(resid ** 2, weights=s)))
    return float(coef[0]), float(coef[1]), rms, float(cols.min()), float(cols.max()), int(cols.size)


def find_cross(patch: np.ndarray, span_px: float, stroke_ratio: float) -> CrossFit | str:
    """The cross nearest the patch centre, or a string saying why none was found.

    ``span_px``: the cross's expected span in this patch (pixels), ``stroke_ratio``: stroke / span.
    """
    g = patch.astype(np.float32)
    h, w = g.shape
    stroke_px = max(span_px * stroke_ratio, 1.2)
    if min(h, w) < 0.6 * span_px or span_px < 8:
        return "patch too small"
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (_odd(3.0 * stroke_px + 2), _odd(3.0 * stroke_px + 2)))
    bh = cv2.morphologyEx(g, cv2.MORPH_BLACKHAT, disc)
    if float(bh.max()) < 8.0:
        return "no ink"
    scale = 255.0 / float(bh.max())
    thr, ink0 = cv2.threshold(np.clip(bh * scale, 0, 255).astype(np.uint8), 0, 255,
                              cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    near_ink = cv2.dilate(ink0, np.ones((3, 3), np.uint8)) > 0
    theta = _orientation(np.where(near_ink, bh, 0.0).astype(np.float32))   # the ink's edges only, not the grain's
    c = ((w - 1) / 2.0, (h - 1) / 2.0)
    rot = cv2.getRotationMatrix2D(c, float(np.degrees(theta)), 1.0)
    bh_r = cv2.warpAffine(bh, rot, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    thr_level = float(thr) / scale
    ink = ((bh_r > thr_level) * 255).astype(np.uint8)
    length = max(int(round(0.45 * span_px)), 3)
    horiz = cv2.morphologyEx(ink, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_RECT, (length, 1))) > 0
    vert = cv2.morphologyEx(ink, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_RECT, (1, length))) > 0
    crossing = (horiz & vert).astype(np.uint8)
    n, _, stats, cents = cv2.connectedComponentsWithStats(crossing, connectivity=8)
    if n < 2:
        return "no crossing strokes"
    k = 1 + int(np.argmin(np.hypot(cents[1:, 0] - c[0], cents[1:, 1] - c[1])))
    cx0, cy0 = cents[k]
    comp_h, comp_v = _component_at(horiz, cx0, cy0), _component_at(vert, cx0, cy0)
    if comp_h is None or comp_v is None:
        return "strokes not connected"
    weights = np.maximum(bh_r - 0.5 * thr_level, 0.0).astype(np.float64)
    exclude = 1.5 * stroke_px + 2.0
    fh = _stroke_line(weights, comp_h, cx0, exclude)
    fv = _stroke_line(weights.T, comp_v.T, cy0, exclude)
    if fh is None or fv is None:
        return "strokes too short"
    a, b, rms_h, x_lo, x_hi, n_h = fh
    cc, d, rms_v, y_lo, y_hi, n_v = fv
    x = (cc + d * a) / (1.0 - d * b)
    y = a + b * x
    ends_r = np.array([[x_lo, a + b * x_lo], [x_hi, a + b * x_hi], [cc + d * y_lo, y_lo], [cc + d * y_hi, y_hi]])
    symmetry = max(abs((x_lo + x_hi) / 2 - x) / max(x_hi - x_lo, 1.0),
                   abs((y_lo + y_hi) / 2 - y) / max(y_hi - y_lo, 1.0)) * 2.0
    if symmetry > MAX_ASYMMETRY:
        return f"not a cross: the strokes meet {symmetry:.2f} of the way from a stroke's middle to its end (an L, a T)"
    inv = cv2.invertAffineTransform(rot)
    pts = np.column_stack([np.vstack([[x, y], ends_r]), np.ones(5)]) @ inv.T
    sigma = float(np.hypot(rms_h / np.sqrt(n_h), rms_v / np.sqrt(n_v)))
    return CrossFit((float(pts[0, 0]), float(pts[0, 1])), theta, pts[1:], max(sigma, 0.05), float(symmetry))
