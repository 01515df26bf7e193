"""The chapter-5 mission's vision guidance (seed 5.5): the mark's target frame from ``vision/target``.

The ground vision process (``python -m ground.vision``, ground/vision/service.py) publishes, for
each camera frame, the mark's centre in {e} with its covariance, a quality, the exposure instant
and a status (params/camera_wire.py).  :class:`VisionGuide` subscribes to it; every payload is
decoded and checked (a bad one is refused and counted by reason, :attr:`refused`), and
:meth:`VisionGuide.target` answers the mission, for mark ``name`` at the mocap capture time
``t_ns`` (the camera's clock: one host's, or the world's in SITL), with the vision target only when
all of these hold, else None and the reason:

* the newest message says the track is good (status OK): a LOST, SEARCHING, NO_FRAMES, ...
  newest message is a lost track, whatever older ones said;
* it is fresh: exposed at most ``max_age_s`` before ``t_ns`` (a dead or hung vision process
  goes stale);
* it is this mark: within ``prior_radius`` of where the registered board says the mark
  roughly is (the scene file's position: the three identical crosses are 0.15 m apart, the
  marks' true places up to 17 mm off it in drill-vision);
* it is certain enough: the 1-sigma of the estimate (sqrt of its covariance's trace) at most
  ``max_sigma``.

The answer is the mean of the last ``window`` such messages of the newest one's track (the
pixel noise averaged; the mark does not move), with its sigma, on the registered board's plane
and axes (the impedance law's target frame, ground/control/target_frame.py).
"""
from __future__ import annotations

import threading
from collections import Counter, deque

import numpy as np

from params import Tree, bus
from params import camera_wire as wire

from ..control.target_frame import TargetFrame
from .target import RegisteredBoard, Target

MAX_AGE_S = 0.5
PRIOR_RADIUS = 0.04   # m
MAX_SIGMA = 2e-3      # m
WINDOW = 5


class VisionGuide:
    """See the module docstring; ``board`` the scene's board (its registered pose and rough marks)."""

    def __init__(self, session, vehicle: str, board: Tree, max_age_s: float = MAX_AGE_S,
                 prior_radius: float = PRIOR_RADIUS, max_sigma: float = MAX_SIGMA, window: int = WINDOW):
        self.board = RegisteredBoard(board)
        self.max_age_ns, self.prior_radius, self.max_sigma = round(max_age_s * 1e9), prior_radius, max_sigma
        self._recent: deque[wire.VisionTarget] = deque(maxlen=4 * window)
        self.window = window
        self._lock = threading.Lock()
        self.accepted = 0
        self.refused: Counter[str] = Counter()
        self._sub = session.declare_subscriber(bus.key_expr(vehicle, bus.VISION_TARGET),
                                               lambda s: self.receive(bytes(s.payload)))

    def receive(self, payload: bytes) -> None:
        """One ``vision/target`` payload (the subscriber's callback): checked, kept or refused."""
        try:
            msg = wire.decode_target(payload)
        except wire.WireError as exc:
            with self._lock:
                self.refused[exc.reason] += 1
            return
        with self._lock:
            if self._recent and msg.t_exposure_ns < self._recent[-1].t_exposure_ns:
                self.refused["order"] += 1
                return
            self._recent.append(msg)
            self.accepted += 1

    def target(self, name: str, t_ns: int) -> tuple[Target | None, str]:
        """(the vision target of mark ``name`` at capture time ``t_ns``, "") or (None, why not)."""
        prior = self.board.target(name, 0.0)
        if prior is None:
            return None, f"the board has no mark {name}"
        with self._lock:
            recent = list(self._recent)
        if not recent:
            return None, "no vision target received"
        last = recent[-1]
        age = t_ns - last.t_exposure_ns
        if age > self.max_age_ns:
            return None, f"the vision target is {age * 1e-9:.2f} s old"
        if not last.valid:
            return None, f"vision: {wire.STATUS_NAMES[last.status]}"
        same = [m for m in recent if m.valid and m.track_id == last.track_id
                and t_ns - m.t_exposure_ns <= self.max_age_ns][-self.window:]
        point = np.mean([m.target for m in same], axis=0)
        off = float(np.linalg.norm(point - prior.frame.origin))
        if off > self.prior_radius:
            return None, f"the tracked cross is {off * 1000:.0f} mm from {name}'s rough place"
        sigma = float(np.sqrt(np.trace(last.covariance)))
        if sigma > self.max_sigma:
            return None, f"the vision target's sigma {sigma * 1000:.1f} mm is above {self.max_sigma * 1000:.1f}"
        b = self.board
        frame = TargetFrame.on_board(b.origin, b.rot, _on_face(b.rot.T @ (point - b.origin)))
        return Target(frame, name, last.t_exposure_ns * 1e-9, "vision", sigma / np.sqrt(len(same))), ""

    def close(self) -> None:
        self._sub.undeclare()


def _on_face(point_w: np.ndarray) -> np.ndarray:
    """A point of the board frame projected onto the face (z^w = 0: the paint is on the face)."""
    return np.array([point_w[0], point_w[1], 0.0])
