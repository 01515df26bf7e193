"""The eye-in-hand camera in the flying world: frames of the board from the vehicle's true camera pose.

Built by the world (``WorldConfig.camera``) for a scenario whose ground is guided by vision
(``make sitl SCENARIO=drill-vision``).  It renders in a PyBullet client of its own (DIRECT) that
holds the scene, not the vehicle: the camera is drawn seeing the work, not the drill bit that
points at the mark from 30 mm beside its optical axis and would cover the cross's outer arm
(a real mount keeps the bit out of view or masks it; params/sensors/camera.yaml's mount is
beside the tool).  At start it paints the scene's cross marks (their positions as the world
has them: :func:`moved_marks` may have moved them from the scene file's, which is all the ground
knows) on that board's face (sitl/board_texture.py).  At each
instant of its own rate (``rate_hz``, below the camera's 30 fps: TinyRenderer costs tens of
milliseconds a frame) it

1. takes the plant's true state: the body pose and the manipulator's actual angle, and the
   camera's pose from them (params/camera_mount.camera_pose_from_body, the geometry the
   ground back-projects with);
2. renders only when the optical axis meets the board's plane within ``max_range`` in front
   (the align and the work; a frame of the lab from the take-off costs the same and helps nobody);
3. publishes the frame on ``camera/frame`` v1 as GRAY8 (params/camera_wire.py: 307 200 bytes
   of pixels at 640 x 480; the pipeline works on grey, and BGR would triple the bus load),
   stamped with the middle of its exposure = the instant of the state it was rendered from;
4. in lockstep, waits (wall clock, at most ``answer_timeout_s``) for the ground vision
   process's ``vision/target`` of that frame, so that the sim does not run ahead of a
   pipeline that runs on the wall clock; once it has not answered in time it is not waited
   for again until it answers (a dead vision process slows nothing: the ground's staleness
   check sees it).  The answers are counted, not read: this is the test bench's hand-off,
   the ground decodes and checks the targets itself.
"""
from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pybullet as pb

from params import Tree, bus, camera_wire
from params.camera_mount import camera_pose_from_body
from params.scene_schema import face_axes, face_point, mark_design

from ..board_texture import board_texture, dress_board
from ..frames import rot_from_quat
from ..scene import build_scene
from .camera import Camera
from .timing import Schedule, to_ns

MAX_RANGE = 0.35         # m along the optical axis to the board's plane
ANSWER_TIMEOUT_S = 3.0   # wall s


def camera_feed(cfg, built_scene: bool, rng: np.random.Generator, session, closers: list) -> "CameraFeed | None":
    """The world's camera (a WorldConfig with ``camera``, a built scene with a board), its closer added; else None."""
    if cfg.camera is None or not built_scene or cfg.scene.get("board") is None:
        return None
    feed = CameraFeed(cfg.camera, cfg.vehicle, cfg.scene, rng, session, cfg.camera_rate, cfg.lockstep)
    closers.append(feed.close)
    return feed


def moved_marks(scene: Tree, rng: np.random.Generator, spread: float) -> Tree:
    """The scene with each board mark moved by a uniform draw in [-spread, spread] m along u and v."""
    board = scene.board
    marks = []
    for m in board.marks:
        pos = np.asarray(m.position, dtype=float) + rng.uniform(-spread, spread, 2)
        marks.append(Tree({**dict(m), "position": pos}, getattr(m, "_path", "")))
    return Tree({**dict(scene), "board": Tree({**dict(board), "marks": tuple(marks)}, "board")}, "")


class CameraFeed:
    """See the module docstring.  ``cfg``: the camera file; ``scene`` (with a board); ``session``: the
    world's bus session."""

    def __init__(self, cfg: Tree, vehicle: Tree, scene: Tree, rng: np.random.Generator,
                 session, rate_hz: float, lockstep: bool, max_range: float = MAX_RANGE,
                 answer_timeout_s: float = ANSWER_TIMEOUT_S):
        self.cfg, self.m, self.board = cfg, vehicle.manipulator, scene.board
        board = scene.board
        self._cid = client_id = pb.connect(pb.DIRECT)
        build_scene(client_id, scene)
        n, u, v = face_axes(board.normal)
        self.normal = n
        size = (float(board.width), float(board.height))
        marks = [tuple(float(x) for x in m.position) for m in board.marks]
        tex = board_texture(rng, size, marks, mark_design(board), cfg.render.texels_per_metre)
        self.face = face_point(board, (0.0, 0.0))
        dress_board(client_id, self.face, u, v, n, size, tex)
        self.camera = Camera(cfg, rng, client_id)
        self.schedule = Schedule(rate_hz)
        self.max_range = max_range
        self.lockstep, self.answer_timeout_s = lockstep, answer_timeout_s
        self._pub = bus.declare_publisher(session, vehicle.name, bus.CAMERA_FRAME)
        self._answered = threading.Condition()
        self._last_answer = -1
        self._sub = session.declare_subscriber(bus.key_expr(vehicle.name, bus.VISION_TARGET), self._on_target)
        self._waiting = True
        self.stats = {"frames": 0, "skipped_out_of_view": 0, "render_ms": [], "answer_timeouts": 0,
                      "answer_wait_ms": []}

    def _on_target(self, sample) -> None:
        payload = bytes(sample.payload)
        if len(payload) != camera_wire.TARGET_LAYOUT.size:
            return
        seq = camera_wire.TARGET_LAYOUT.unpack_from(payload)[4]
        with self._answered:
            self._last_answer = max(self._last_answer, seq)
            self._answered.notify_all()

    @property
    def next_ns(self) -> int:
        return self.schedule.next_ns

    def step(self, t_ns: int, state) -> None:
        """At a physics step with the plant's ``state``: a frame when due (module docstring)."""
        if not self.schedule.due(t_ns):
            return
        r_b = rot_from_quat(state.quat)
        r_c, p_c = camera_pose_from_body(self.cfg, self.m, float(state.manipulator_angle), r_b, state.position)
        along = float(self.normal @ r_c[:, 2])
        reach = float(self.normal @ (self.face - p_c)) / along if along < -1e-6 else -1.0
        if not 0.0 < reach <= self.max_range:
            self.stats["skipped_out_of_view"] += 1
            return
        w0 = time.perf_counter()
        exposure = self.camera.exposure_s
        frame = self.camera.capture(r_c, p_c, max(0, t_ns - to_ns(exposure / 2.0)))
        grey = cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY)
        self.stats["render_ms"].append((time.perf_counter() - w0) * 1e3)
        seq = self.stats["frames"]
        self._pub.put(camera_wire.encode_frame(seq, frame.t_exposure_ns, frame.exposure_s, grey))
        self.stats["frames"] += 1
        if self.lockstep:
            self._wait_answer(seq)

    def _wait_answer(self, seq: int) -> None:
        w0 = time.perf_counter()
        with self._answered:
            if not self._waiting and self._last_answer < seq - 1:
                return                       # not answering: the world does not wait (module docstring)
            ok = self._answered.wait_for(lambda: self._last_answer >= seq, timeout=self.answer_timeout_s)
        self._waiting = ok
        if ok:
            self.stats["answer_wait_ms"].append((time.perf_counter() - w0) * 1e3)
        else:
            self.stats["answer_timeouts"] += 1

    def summary(self) -> dict:
        """For sitl.json: the marks where the world drew them (the truth the run is scored on), the counts."""
        med = lambda x: float(np.median(x)) if x else None  # noqa: E731
        return {"marks": {m.name: [float(x) for x in m.position] for m in self.board.marks},
                "frames": self.stats["frames"], "skipped_out_of_view": self.stats["skipped_out_of_view"],
                "render_ms_median": med(self.stats["render_ms"]), "answer_timeouts": self.stats["answer_timeouts"],
                "answer_wait_ms_median": med(self.stats["answer_wait_ms"])}

    def close(self) -> None:
        self._sub.undeclare()
        pb.disconnect(self._cid)

