"""drill-vision's figures in summary.json (``vision``), against the world's truth.

From sitl.json's ``camera`` (where the world drew the marks, ``marks``: [u, v] m of the face;
frames rendered, their cost, the vision process's answers) and ``vision`` (the ground vision
process's record, ground/vision/service.py: each frame's status, target, track; counts, latency):

* per operation (``per_mark``): ``prior_error_mm``, how far the true mark was from the scene
  file's (all the ground knew before the camera); ``vision_error_mm``, the vision estimate at
  the touch (the mean of the OK targets of the TOUCH_WINDOW s before it) from the true mark, in
  the face's plane; ``vision_samples`` behind that mean;
* ``detections``, ``track_losses``, ``frames``, ``ok_frames``, ``vision_latency_ms`` (median,
  frame received to target sent, wall), ``vision_latency_p95_ms``, ``vision_fps`` (frames a second the
  pipeline can run: 1 s over its median compute time a frame), ``render_ms`` (the world's median),
  ``answer_timeouts`` (frames the vision process did not answer within the world's wait).
"""
from __future__ import annotations

import numpy as np

from params import load_scene
from params.scene_schema import board_mark, face_axes, face_point

from .mission import Phase

TOUCH_WINDOW = 0.5   # s


def vision_metrics(work, exp, sitl: dict) -> dict:
    """The ``vision`` object of summary.json (module docstring); ``work`` a scoring.WorkLog."""
    cam, rec = sitl.get("camera") or {}, sitl.get("vision") or {}
    board = load_scene(exp.scene).board
    marks = cam.get("marks") or {}
    records = [r for r in rec.get("records", []) if r["status"] == 0 and r["target"] is not None]
    t_ok = np.array([r["t_exposure_ns"] * 1e-9 for r in records])
    x_ok = np.array([r["target"] for r in records]).reshape(-1, 3)
    normal = face_axes(board.normal)[0]
    per = []
    for k, op in enumerate(exp.mission.ops):
        true_uv = marks.get(op.mark)
        truth = face_point(board, true_uv) if true_uv is not None else None
        nominal = np.asarray(board_mark(board, op.mark).position, dtype=float)
        touch = np.flatnonzero((work.flight == k) & (work.phase == int(Phase.WORK)))
        entry = {"mark": op.mark, "prior_error_mm": None if true_uv is None
                 else float(np.linalg.norm(np.asarray(true_uv) - nominal) * 1e3),
                 "vision_error_mm": None, "vision_samples": 0}
        if touch.size and truth is not None and t_ok.size:
            t_touch = float(work.t[touch[0]])
            sel = (t_ok <= t_touch) & (t_ok >= t_touch - TOUCH_WINDOW)
            if sel.any():
                d = x_ok[sel].mean(axis=0) - truth
                entry["vision_error_mm"] = float(np.linalg.norm(d - (d @ normal) * normal) * 1e3)
                entry["vision_samples"] = int(sel.sum())
        per.append(entry)
    return {"per_mark": per, "detections": rec.get("detections"), "track_losses": rec.get("track_losses"),
            "frames": rec.get("frames"), "ok_frames": rec.get("ok"), "vision_latency_ms": rec.get("latency_ms_median"),
            "vision_latency_p95_ms": rec.get("latency_ms_p95"), "vision_fps": rec.get("fps"),
            "render_ms": cam.get("render_ms_median"), "answer_timeouts": cam.get("answer_timeouts"),
            "frames_rendered": cam.get("frames")}
