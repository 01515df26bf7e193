"""Air: body drag and wind with gusts.

Drag on the body: F = -c1 v_rel - c2 |v_rel| v_rel at the CoM, v_rel the
velocity relative to the air.  Wind: a mean vector plus gusts, each axis an
Ornstein-Uhlenbeck process (std sigma, correlation time tau), drawn from the
generator handed in, so the same seed blows the same wind.
"""
from __future__ import annotations

import math

import numpy as np


def body_drag(v_rel, c_linear: float, c_quadratic: float) -> tuple[float, float, float]:
    """Drag force in {e} (N) for the air-relative velocity ``v_rel`` (m/s)."""
    x, y, z = v_rel
    k = -(c_linear + c_quadratic * math.sqrt(x * x + y * y + z * z))
    return k * x, k * y, k * z


class Wind:
    """Mean wind plus Ornstein-Uhlenbeck gusts, in {e}, m/s."""

    def __init__(self, mean=(0.0, 0.0, 0.0), gust_std: float = 0.0, gust_tau: float = 1.0,
                 rng: np.random.Generator | None = None):
        self.mean = np.asarray(mean, dtype=float)
        self.gust_std, self.gust_tau = gust_std, gust_tau
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.gust = [0.0, 0.0, 0.0]
        self._normals: list[float] = []
        self._mean = tuple(self.mean.tolist())
        self._decay: tuple[float, float, float] | None = None   # (dt, a, b) of the last dt

    def step(self, dt: float) -> tuple[float, float, float]:
        """Advance by dt (exact OU discretisation) and return the wind velocity."""
        g = self.gust
        if self.gust_std > 0.0:
            if len(self._normals) < 3:   # draw in blocks: the hot path stays free of numpy calls
                self._normals = self.rng.standard_normal(3 * 1024).tolist()[::-1]
            if self._decay is None or self._decay[0] != dt:
                a = math.exp(-dt / self.gust_tau)
                self._decay = (dt, a, self.gust_std * math.sqrt(1.0 - a * a))
            _, a, b = self._decay
            pop = self._normals.pop
            g[0] = a * g[0] + b * pop()
            g[1] = a * g[1] + b * pop()
            g[2] = a * g[2] + b * pop()
        m = self._mean
        return m[0] + g[0], m[1] + g[1], m[2] + g[2]
