"""The ground vision process: camera frames in, the mark's target out (seed 5.5 on the bus).

    python -m ground.vision --vehicle hquad_drill --bus tcp/127.0.0.1:7447 [--scene board] [--out vision.json]

Inputs, each checked where it enters (a bad one refused and counted by reason, never a crash):

* ``camera/frame`` v1 (params/camera_wire.FrameReader: version, format, the camera file's size,
  length, timing); a queue of one frame: a newer frame replaces one not yet processed (counted
  ``dropped``), so a slow pipeline works on the newest view and the memory stays bounded;
* ``mocap/pose`` (ground/mocap_input.PoseInput, the flight loop's own checks): the body pose at
  the frame's exposure instant, a line fitted to the samples around it (ground/vision/pose_history.py:
  the newest sample is often one period before the exposure, and carrying it on at the last two
  samples' velocity more than doubled mocap's noise on every target);
* ``ground/work``: the manipulator angle the mission commands (its servo holds it; a
  non-finite or out-of-range angle is refused) -- with the body pose and the camera file's mount,
  the camera's pose at the exposure (params/camera_mount.camera_pose_from_body).

Per frame it runs :class:`~ground.vision.pipeline.VisionPipeline` (detect, track, gate,
morphology, back-projection on the registered board's plane; a new track starts on the cross
nearest where the tool's axis meets the board, :func:`tool_hint`: the mark the vehicle aligns
on, not a neighbour nearer the image's centre) and publishes ``vision/target`` v1
with the frame's seq and exposure instant; ``t_ns`` is the exposure instant plus the
processing time (frame received to target sent).  No frame for ``silence_s`` (wall): a
NO_FRAMES target every ``silence_s``, so that the ground tells a dead camera from a slow one
(the track is kept for the next frame, whose tracker checks and gate judge it).
Its liveliness token ``recorder/vision`` says it listens (SITL waits for it before its first step,
as for the logger's).  SIGTERM and Ctrl-C end it cleanly; ``--out`` then gets the run's record (counts; latency, frame
received to target sent, wall; compute, pose found to target sent, and the rate it allows,
``fps``; each frame's result: the summary's vision figures).
"""
from __future__ import annotations

import json
import queue
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from params import Tree, bus
from params import camera_wire as wire
from params.camera_mount import camera_pose_from_body
from params.schema import arm_axis, tool_tip
from params.scene_schema import face_axes, face_point, mark_design

from .. import topics
from ..mocap_input import PoseInput
from .backproject import BoardPlane
from .calibration import Calibration
from .pipeline import VisionPipeline, VisionResult
from .pose_history import PoseHistory

POSE_WAIT_S = 0.01              # wall s a frame waits for a mocap sample after its exposure (120 Hz: 8 ms)
SILENCE_S = 2.0
MAX_RECORDS = 20_000            # frames kept in the record (an hour at 5 Hz); the counts go on


def tool_hint(calib: Calibration, manipulator: Tree, angle: float, body, camera_pose, plane: BoardPlane):
    """Where the tool's axis meets the board, as a (distorted) pixel of the frame; None if it does not
    meet it in front of the tool or lands behind the camera."""
    r_b, p_b = body
    r_c, p_c = camera_pose
    tip, axis = p_b + r_b @ tool_tip(manipulator, angle), r_b @ arm_axis(angle)
    along = float(plane.normal @ axis)
    if along > -1e-6:
        return None
    x = tip + axis * float(plane.normal @ (plane.point - tip)) / along
    xc = r_c.T @ (x - p_c)
    if xc[2] <= 1e-3:
        return None
    u, v, _ = calib.K @ (xc / xc[2])
    return tuple(calib.distort_points(np.array([[u, v]]))[0])


class VisionService:
    """The process's state: subscriptions, the pipeline, the record (module docstring)."""

    def __init__(self, session, vehicle: Tree, camera: Tree, board: Tree, model_path=None):
        self.v, self.camera = vehicle, camera
        n, _, _ = face_axes(board.normal)
        self.plane = BoardPlane(face_point(board, (0.0, 0.0)), n)
        kw = {"model_path": model_path} if model_path else {}
        self.pipeline = VisionPipeline(camera, mark_design(board), **kw)
        self.frames = wire.FrameReader(int(camera.image.width), int(camera.image.height))
        self.poses, self.pose_input = PoseHistory(), PoseInput()
        self.manipulator: float | None = None
        self.refused_work = 0
        self.dropped = 0
        self._inbox: queue.Queue = queue.Queue(maxsize=1)
        name = vehicle.name
        self._pub = bus.declare_publisher(session, name, bus.VISION_TARGET)
        self._subs = [session.declare_subscriber(bus.key_expr(name, bus.CAMERA_FRAME), self._on_frame),
                      session.declare_subscriber(bus.key_expr(name, bus.MOCAP_POSE), self._on_pose),
                      session.declare_subscriber(bus.key_expr(name, topics.WORK.topic), self._on_work)]
        self.records: list[dict] = []
        self.latency_ms: list[float] = []
        self.compute_ms: list[float] = []

    # ------------------------------------------------------------------ inputs (Zenoh's threads)
    def _on_frame(self, sample) -> None:
        frame = self.frames.read(bytes(sample.payload))
        if frame is None:
            return
        item = (frame, time.perf_counter())
        try:
            self._inbox.put_nowait(item)
        except queue.Full:
            try:
                self._inbox.get_nowait()
                self.dropped += 1
            except queue.Empty:
                pass
            self._inbox.put_nowait(item)

    def _on_pose(self, sample) -> None:
        pose = self.pose_input.check(bytes(sample.payload), time.monotonic())
        if pose is not None:
            self.poses.add(pose)

    def _on_work(self, sample) -> None:
        try:
            q = float(topics.WORK.unpack(bytes(sample.payload))["manipulator"])
        except (ValueError, KeyError, TypeError):
            q = float("nan")
        if np.isfinite(q) and abs(q) <= np.pi:
            self.manipulator = q
        else:
            self.refused_work += 1

    # ------------------------------------------------------------------ the loop
    def run(self, stop: threading.Event, silence_s: float = SILENCE_S) -> None:
        last = time.monotonic()
        while not stop.is_set():
            try:
                frame, received = self._inbox.get(timeout=silence_s)
            except queue.Empty:
                if time.monotonic() - last >= silence_s:
                    # the track is kept: after a pause (a lockstep world's wall-clock gap between two frames)
                    # the tracker's own checks and the gate judge the next view; the ground, the staleness
                    res = VisionResult(wire.NO_FRAMES, 0, 0, message="no camera frame", track_id=self.pipeline.track_id)
                    self._pub.put(res.encode(0))
                    last = time.monotonic()
                continue
            last = time.monotonic()
            self.process(frame, received)

    def process(self, frame: wire.CameraFrame, received: float) -> None:
        self.poses.wait_past(frame.t_exposure_ns, POSE_WAIT_S)
        started = time.perf_counter()
        body = self.poses.at(frame.t_exposure_ns)
        if body is None or self.manipulator is None:
            why = "no mocap pose at the exposure" if body is None else "no manipulator angle (ground/work)"
            res = VisionResult(wire.BAD_FRAME, frame.seq, frame.t_exposure_ns, message=why)
        else:
            m, q = self.v.manipulator, self.manipulator
            r_c, p_c = camera_pose_from_body(self.camera, m, q, *body)
            hint = tool_hint(self.pipeline.calib, m, q, body, (r_c, p_c), self.plane)
            res = self.pipeline.process(frame.image, frame.seq, frame.t_exposure_ns, r_c, p_c, self.plane, hint=hint)
        latency = time.perf_counter() - received
        self._pub.put(res.encode(frame.t_exposure_ns + round(latency * 1e9)))
        self.latency_ms.append(latency * 1e3)
        self.compute_ms.append((time.perf_counter() - started) * 1e3)
        if len(self.records) < MAX_RECORDS:
            self.records.append({"seq": frame.seq, "t_exposure_ns": frame.t_exposure_ns, "status": res.status,
                                 "track_id": res.track_id, "detected": res.detected, "quality": res.quality,
                                 "target": None if res.target is None else [float(x) for x in res.target],
                                 "sigma_m": None if res.covariance is None
                                 else float(np.sqrt(np.trace(res.covariance))), "message": res.message})

    def summary(self) -> dict:
        c = self.pipeline.counts
        lat, compute = np.asarray(self.latency_ms), np.asarray(self.compute_ms)
        return {"frames": c["frames"], "detections": c["detections"], "track_losses": c["track_losses"],
                "bad_frames": c["bad_frames"], "dropped": self.dropped, "refused": dict(self.frames.refused),
                "refused_work": self.refused_work, "ok": sum(r["status"] == wire.OK for r in self.records),
                "latency_ms_median": float(np.median(lat)) if lat.size else None,
                "latency_ms_p95": float(np.percentile(lat, 95)) if lat.size else None,
                "compute_ms_median": float(np.median(compute)) if compute.size else None,
                "fps": 1e3 / float(np.median(compute)) if compute.size else None, "records": self.records}

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def main(argv: list[str] | None = None) -> int:
    import argparse

    from params import ParamError, load_scene, load_vehicle
    from params.camera_schema import load_camera

    ap = argparse.ArgumentParser(prog="python -m ground.vision", description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicle", default="hquad_drill")
    ap.add_argument("--bus", default=bus.DEFAULT_ENDPOINT)
    ap.add_argument("--scene", default="board", help="the scene whose registered board the marks are on")
    ap.add_argument("--camera", default="camera", help="camera file (params/sensors/)")
    ap.add_argument("--model", help="the detector's ONNX file (default: the shipped marks.onnx)")
    ap.add_argument("--out", type=Path, help="write the run's record (JSON) here on exit")
    args = ap.parse_args(argv)
    stop = threading.Event()        # from here on a SIGTERM or Ctrl-C ends the run with its record written
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        vehicle, camera, scene = load_vehicle(args.vehicle), load_camera(args.camera), load_scene(args.scene)
        if vehicle.get("manipulator") is None or scene.get("board") is None:
            raise ValueError(f"vision needs a vehicle with a manipulator and a scene with a board "
                             f"({vehicle.name}, {scene.name})")
        session = bus.open_session(connect=[args.bus])
    except (ParamError, ValueError, OSError, bus.BusError) as exc:
        print(f"ground.vision: error: {exc}", file=sys.stderr)
        return 2
    service = VisionService(session, vehicle, camera, scene.board, args.model)
    if service.pipeline.detector is None:
        print(f"ground.vision: {service.pipeline.model_error}: every target says no_model", flush=True)
    # "I listen" after the subscriptions: a world started with --recorders vision waits for it
    alive = session.liveliness().declare_token(bus.key_expr(vehicle.name, f"{bus.RECORDER_READY}/vision"))
    print(f"ground.vision: listening on {bus.key_expr(vehicle.name, bus.CAMERA_FRAME)}", flush=True)
    try:
        service.run(stop)
    finally:
        alive.undeclare()
        service.close()
        session.close()
        if args.out is not None:
            args.out.write_text(json.dumps(service.summary(), indent=1))
    return 0
