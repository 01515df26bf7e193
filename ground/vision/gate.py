"""The track's estimate of its mark in {e} and the innovation gate that keeps it on that mark.

The board's crosses are identical, 0.15 m apart: the KLT warp (5.24) fitted to the patterns of
a view that jumps far enough can settle on a neighbour, and the morphology and back-projection
then find a perfect cross there.  Nothing in the image tells the two apart; the world does: a
mark does not move in {e}.  So each track keeps a static-point Kalman estimate x_hat, P of its
mark (from the first accepted centre on), and a new centre z is accepted only when the
innovation nu = z - x_hat passes the chi-square test

    d^2 = nu^T S^-1 nu <= chi2_3(1 - alpha),   S = P + Q + R + sigma_pose^2 I,

R the back-projection's covariance (backproject.target_covariance: the pixel noise),
sigma_pose what the camera pose from mocap adds to each frame's centre and R does not model
(the pose's noise, its interpolation to the exposure instant, the manipulator angle: white from
frame to frame), Q = sigma_drift^2 I the process noise of one frame (a slow bias of that pose).
Accepted, the estimate is updated (K = (P + Q) S^-1); refused, the caller drops the track
(reported lost) and the next acquisition starts a new one with a new id.

With sigma_pose = 5 mm the neighbour 150 mm away gives d^2 ~ 450 against the 99.9 % gate 16.3,
while a true centre seen from a pose 5 mm off passes.
"""
from __future__ import annotations

import numpy as np

#: chi-square, 3 degrees of freedom, 99.9 %: a true centre is refused once in a thousand frames
GATE_CHI2 = 16.27
SIGMA_POSE = 5e-3       # m: the camera pose's error in one frame's centre (see the module docstring)
SIGMA_DRIFT = 1e-3      # m per frame: the random walk of that error's bias


class MarkGate:
    """The estimate (x_hat, P) of one track's mark and its innovation test."""

    def __init__(self, sigma_pose: float = SIGMA_POSE, sigma_drift: float = SIGMA_DRIFT, gate: float = GATE_CHI2):
        self.r_pose = sigma_pose ** 2 * np.eye(3)
        self.q = sigma_drift ** 2 * np.eye(3)
        self.gate = gate
        self.x: np.ndarray | None = None
        self.p: np.ndarray | None = None
        self.d2 = 0.0            # the last innovation's squared Mahalanobis distance

    def reset(self) -> None:
        """A new track: no estimate yet (its first centre is taken as it is)."""
        self.x = self.p = None
        self.d2 = 0.0

    def accept(self, z: np.ndarray, r: np.ndarray) -> bool:
        """Test centre ``z`` (covariance ``r``) against the estimate; if it passes, fuse it in."""
        z, r = np.asarray(z, dtype=float), np.asarray(r, dtype=float) + self.r_pose
        if self.x is None:
            self.x, self.p, self.d2 = z.copy(), r, 0.0
            return True
        prior = self.p + self.q
        s = prior + r
        nu = z - self.x
        self.d2 = float(nu @ np.linalg.solve(s, nu))
        if not self.d2 <= self.gate:
            return False
        k = prior @ np.linalg.inv(s)
        self.x = self.x + k @ nu
        self.p = (np.eye(3) - k) @ prior
        return True
