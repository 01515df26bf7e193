"""Figure 5.6: the three vision steps of seed 5.5 on frames the SITL camera rendered.

Written by ``make bench`` (tools/bench_vision.py, ``runs/bench/fig_5_6.png``) from the frames of its
slow approach to the board scene's mark at ~0.3 m (beside the run figures of ground/work/figures.py):

(a) **detection** (5.5.1) on the first frame: the detector's boxes above its threshold, the
    marked regions and the crosses, with their scores;
(b) **KLT tracking** (5.5.2) half a second later: the points Lucas-Kanade carried into this frame
    and the template's region box through the similarity warp W (5.24);
(c) **morphology** (5.5.3) in the undistorted patch around the tracked centre: the two strokes'
    centre lines fitted by least squares, their crossing (the centre), and the rendered truth,
    with the back-projected target's error on the board in mm.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .backproject import BoardPlane  # noqa: E402
from .morphology import find_cross  # noqa: E402
from .pipeline import CROSS, VisionPipeline  # noqa: E402
from params import camera_wire as wire  # noqa: E402

TRACK_FRAME = 15     # the tracked frame shown in (b) and (c): 0.5 s after the detection at 30 fps
PATCH_SPANS = 1.6    # (c)'s patch, in cross spans


def figure(frames, world, path: Path) -> dict:
    """Draw the figure from ``frames`` [(CameraFrame, R_c^e, p_c^e)] of mark 0 of ``world`` (a
    sitl.vision_data.BoardWorld); returns the figures it shows (the centre's error, the points)."""
    pipe = VisionPipeline(world.cfg, world.design, redetect_s=1.0)
    plane = BoardPlane(*world.plane())
    f0, r0, p0 = frames[0]
    first = pipe.process(f0.image, f0.seq, f0.t_exposure_ns, r0, p0, plane)
    grey0 = f0.image if f0.image.ndim == 2 else cv2.cvtColor(f0.image, cv2.COLOR_BGR2GRAY)
    boxes = pipe.detector.detect(grey0)
    res = first
    for f, r, p in frames[1:TRACK_FRAME + 1]:
        res = pipe.process(f.image, f.seq, f.t_exposure_ns, r, p, plane)
    fk, rk, pk = frames[TRACK_FRAME]
    if res.status != wire.OK or first.status != wire.OK:
        raise RuntimeError(f"no track to draw: {first.message or res.message}")
    greyk = fk.image if fk.image.ndim == 2 else cv2.cvtColor(fk.image, cv2.COLOR_BGR2GRAY)
    calib = pipe.calib
    u, v = res.pixel
    span_px = calib.focal * pipe.span / float(np.linalg.norm(res.target - pk))
    half = int(np.ceil(PATCH_SPANS * span_px / 2))
    patch, x0, y0 = calib.undistorted_patch(greyk, int(u) - half, int(v) - half, int(u) + half + 1, int(v) + half + 1)
    fit = find_cross(patch, span_px, pipe.stroke_ratio)
    truth_px = calib.undistort_points(np.array([world.pixel(rk, pk, 0)]))[0] - [x0, y0]
    error_mm = 1e3 * float(np.linalg.norm(res.target - world.truth(0)))

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    ax[0].imshow(grey0, cmap="gray", vmin=0, vmax=255)
    for d in boxes:
        colour = "tab:red" if d.cls == CROSS else "tab:green"
        x_0, y_0, x_1, y_1 = d.box
        ax[0].add_patch(plt.Rectangle((x_0, y_0), x_1 - x_0, y_1 - y_0, fill=False, color=colour, lw=1.5))
        ax[0].text(x_0, y_0 - 3, f"{'cross' if d.cls == CROSS else 'region'} {d.score:.2f}", color=colour, fontsize=7)
    ax[0].set_title("(a) detection (5.5.1): marked regions and crosses")
    ax[1].imshow(greyk, cmap="gray", vmin=0, vmax=255)
    pts = pipe.tracker.points
    ax[1].plot(pts[:, 0], pts[:, 1], "+", color="tab:orange", ms=5, label=f"{len(pts)} KLT points")
    quad = np.vstack([res.stages["tracked_box"], res.stages["tracked_box"][:1]])
    ax[1].plot(quad[:, 0], quad[:, 1], "-", color="tab:cyan", lw=1.5, label="region through W (5.24)")
    ax[1].legend(loc="lower right", fontsize=8)
    ax[1].set_title(f"(b) KLT track (5.5.2), {TRACK_FRAME / 30.0:.1f} s later: W's scale {pipe.tracker.state.scale:.2f}")
    ax[2].imshow(patch, cmap="gray", vmin=0, vmax=255)
    if not isinstance(fit, str):
        for k in (0, 2):
            ax[2].plot(fit.ends[k:k + 2, 0], fit.ends[k:k + 2, 1], "-", color="tab:red", lw=1.5)
        ax[2].plot(*fit.centre, "o", mfc="none", color="tab:red", ms=10, label="centre (strokes' lines)")
    ax[2].plot(*truth_px, "x", color="tab:green", ms=10, label="rendered truth")
    ax[2].legend(loc="lower right", fontsize=8)
    ax[2].set_title(f"(c) morphology (5.5.3): target {error_mm:.2f} mm off the truth")
    for a in ax:
        a.set_xticks([]), a.set_yticks([])
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"fig_5_6_error_mm": error_mm, "fig_5_6_klt_points": int(len(pts)), "fig_5_6_boxes": len(boxes)}
