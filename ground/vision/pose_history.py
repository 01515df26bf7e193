"""The body pose at a camera frame's exposure instant, from the mocap samples around it.

The back-projection (5.26) needs the camera's pose at the exposure, and the camera's pose comes
from mocap's body pose (params/camera_mount.camera_pose_from_body).  Mocap's samples are noisy
(OptiTrack: ~0.2 mm and ~0.05 deg, 1 sigma, params/sensors/default.yaml) and late (6 ms): when a
frame is processed the newest sample is often one period (8.3 ms at 120 Hz) *before* the exposure
-- always so in lockstep SITL, where the world waits for the frame's target before it publishes the
sample at that instant.  Carrying the newest sample on at the velocity of the last two multiplies
the position noise by sqrt(5) (2.2) and holds the attitude noise as it is; through the 0.45 m from
the body to where the camera's ray meets the board that put 0.6 mm (1 sigma per axis) on every
target in drill-vision, nearly all of its error (the estimates' error against the rendered truth
matched this pose error with a correlation of 0.99, docs/vision.md), and a mean of two or three
targets moved by 1.5 mm from one align to the next.

So the pose at the instant is a straight-line least-squares fit, in time, of the samples within
FIT_WINDOW_NS of it (position and the sign-aligned quaternion, normalised after): with 12 samples
before the instant it has 0.6 of one sample's noise at one period past the newest (0.2 of it
between samples); with two it is the old interpolation or extrapolation.  A line over 0.1 s is off
by about a W^2 / 12 for an acceleration a: 0.01 mm at the align's re-aims (0.012 m/s^2).
"""
from __future__ import annotations

import threading
from bisect import bisect_left
from collections import deque

import numpy as np

from firmware.frames import rot_from_quat

MAX_POSE_GAP_NS = 50_000_000    # a pose this far from the exposure (no sample around it) is not used
FIT_WINDOW_NS = 100_000_000     # samples this near the instant enter the fit (12 at 120 Hz on one side)


class PoseHistory:
    """The last two seconds of mocap poses, and the pose at an instant (module docstring)."""

    def __init__(self, keep: int = 240, window_ns: int = FIT_WINDOW_NS):
        self._t: deque[int] = deque(maxlen=keep)
        self._pose: deque[np.ndarray] = deque(maxlen=keep)    # [x, y, z, qw, qx, qy, qz]
        self.window_ns = int(window_ns)
        self._lock = threading.Lock()
        self._new = threading.Condition(self._lock)

    def add(self, pose: dict) -> None:
        """A checked mocap sample {t_ns, position, quat} (ground/mocap_input.PoseInput)."""
        row = np.concatenate([np.asarray(pose["position"], dtype=float), np.asarray(pose["quat"], dtype=float)])
        with self._new:
            self._t.append(int(pose["t_ns"]))
            self._pose.append(row)
            self._new.notify_all()

    def wait_past(self, t_ns: int, timeout: float) -> None:
        """Wait (wall clock, at most ``timeout`` s) for a sample at or after ``t_ns``."""
        with self._new:
            self._new.wait_for(lambda: bool(self._t) and self._t[-1] >= t_ns, timeout=timeout)

    def at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(R_b^e, p_b^e) at ``t_ns``, or None with no sample within MAX_POSE_GAP_NS of it."""
        with self._lock:
            ts, rows = np.array(self._t, dtype=np.int64), list(self._pose)
        if not len(ts):
            return None
        i = bisect_left(ts.tolist(), t_ns)
        near = min((j for j in (i - 1, i) if 0 <= j < len(ts)), key=lambda j: abs(int(ts[j]) - t_ns))
        if abs(int(ts[near]) - t_ns) > MAX_POSE_GAP_NS:
            return None
        sel = np.nonzero(np.abs(ts - t_ns) <= self.window_ns)[0]
        if len(sel) < 2:
            row = rows[near]
        else:
            y = np.array([rows[j] for j in sel])
            q_ref = rows[near][3:]
            y[:, 3:] *= np.where(y[:, 3:] @ q_ref >= 0.0, 1.0, -1.0)[:, None]   # one hemisphere
            tau = (ts[sel] - t_ns) * 1e-9
            row = np.polyfit(tau, y, 1)[1]                                    # the line's value at t_ns
        return rot_from_quat(row[3:] / np.linalg.norm(row[3:])), row[:3].copy()
