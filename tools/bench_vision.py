"""Benchmark of the vision pipeline (5.5): ``python -m tools.bench_vision`` (also part of ``make bench``).

Frames of a slow approach to a mark at about 0.3 m are rendered first by the SITL camera
(rendering is not timed), then the ground's pipeline runs over them as it does live:
detection on the first frame and once a second, tracking, morphology and back-projection
on every frame.  Figures (wall time on this machine, medians over the frames):

* ``vision_fps``: frames per second of the pipeline (1 / mean time per frame: detections
  included at their live rate), ``vision_frame_ms_p50`` / ``_p90`` per frame;
  ``vision_cpu_fps``: the same from the process's CPU time (what the pipeline costs when the
  shared machine's other loads take the wall clock);
* ``vision_detect_ms``: one detector pass (preprocess, onnxruntime on one thread, NMS);
* ``vision_track_ms``: a frame without detection (KLT + morphology + back-projection);
* ``camera_render_ms``: one SITL camera frame (TinyRenderer + lens + exposure), for reference;
* ``fig_5_6_error_mm``: the target's error against the rendered truth on the frame of figure 5.6
  (ground/vision/steps_figure.py: the three vision steps, written to ``runs/bench/fig_5_6.png``);
* the ``camera/frame`` transport: raw encode and decode, JPEG (quality 90) encode, decode and
  size, and one raw 640x480 BGR frame from put to callback over a loopback Zenoh pair.
"""
from __future__ import annotations

import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from ground.vision.detector import Detector
from ground.vision.backproject import BoardPlane
from ground.vision.pipeline import VisionPipeline
from ground.vision.steps_figure import figure
from params import bus, camera_wire as wire
from sitl.vision_data import board_world
from tools.bus_timing import loopback_latency

FIGURE = Path("runs/bench/fig_5_6.png")

FRAMES = 90     # 3 s of camera


def _ms(samples) -> float:
    return statistics.median(samples) * 1e3


def _render(world, n: int):
    frames, times = [], []
    for k in range(n):
        t = k / 30.0
        r, p = world.view(0, 0.34 - 0.06 * t / 3.0, 10, 50, 12 * np.sin(t), (0.03 * np.cos(t), 0.02 * np.sin(2 * t)))
        t0 = time.perf_counter()
        f = world.cam.capture(r, p, round(t * 1e9))
        times.append(time.perf_counter() - t0)
        frames.append((f, r, p))
    return frames, _ms(times)


def _transport(image: np.ndarray) -> dict:
    raw_enc, raw_dec, jpg_enc, jpg_dec = [], [], [], []
    payload = jpeg = b""
    for _ in range(30):
        t0 = time.perf_counter()
        payload = wire.encode_frame(1, 0, 0.004, image)
        t1 = time.perf_counter()
        wire.decode_frame(payload, 640, 480)
        t2 = time.perf_counter()
        jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
        t3 = time.perf_counter()
        cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        t4 = time.perf_counter()
        raw_enc.append(t1 - t0), raw_dec.append(t2 - t1), jpg_enc.append(t3 - t2), jpg_dec.append(t4 - t3)
    return {"frame_raw_encode_ms": _ms(raw_enc), "frame_raw_decode_ms": _ms(raw_dec), "frame_raw_bytes": len(payload),
            "frame_jpeg90_encode_ms": _ms(jpg_enc), "frame_jpeg90_decode_ms": _ms(jpg_dec),
            "frame_jpeg90_bytes": len(jpeg), "frame_zenoh_raw_ms": _zenoh_ms(payload)}


def _zenoh_ms(payload: bytes) -> float:
    _, latency = loopback_latency(bus.CAMERA_FRAME, [payload] * 20, wait_s=2.0)
    return _ms(latency) if latency else float("nan")


def run() -> dict:
    world = board_world(seed=5)
    try:
        frames, render_ms = _render(world, FRAMES)
    finally:
        world.close()
    pipe = VisionPipeline(world.cfg, world.design, redetect_s=1.0)
    plane = BoardPlane(*world.plane())
    per_frame, cpu, tracked, ok = [], [], [], 0
    for f, r, p in frames:
        t0, c0 = time.perf_counter(), time.process_time()
        res = pipe.process(f.image, f.seq, f.t_exposure_ns, r, p, plane)
        dt = time.perf_counter() - t0
        cpu.append(time.process_time() - c0)
        per_frame.append(dt)
        if not res.detected:
            tracked.append(dt)
        ok += res.status == wire.OK
    det = Detector()
    detect = []
    for f, _, _ in frames[:30]:
        t0 = time.perf_counter()
        det.detect(f.image)
        detect.append(time.perf_counter() - t0)
    out = {"vision_fps": len(per_frame) / sum(per_frame), "vision_cpu_fps": len(cpu) / max(sum(cpu), 1e-9),
           "vision_frame_ms_p50": _ms(per_frame),
           "vision_frame_ms_p90": float(np.percentile(per_frame, 90) * 1e3), "vision_detect_ms": _ms(detect),
           "vision_track_ms": _ms(tracked) if tracked else float("nan"), "vision_ok_fraction": ok / len(frames),
           "vision_track_losses": pipe.counts["track_losses"], "camera_render_ms": render_ms}
    out.update(_transport(frames[0][0].image))
    out.update(figure(frames, world, FIGURE))
    return out


if __name__ == "__main__":
    for key, value in run().items():
        print(f"{key:28s} {value:.6g}" if isinstance(value, float) else f"{key:28s} {value}")
