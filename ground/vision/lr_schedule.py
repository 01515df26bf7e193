"""The learning rate the detector's training follows (tools/vision_train.py), as a pure function.

It lives here, beside ``evaluation.py`` (the metrics the tool and the tests share), and not in
tools/: a test can then check it without importing tools/ and without torch.

One cycle (Smith's "super-convergence" schedule, as torch's ``OneCycleLR`` shapes it with its
defaults and ``anneal_strategy="cos"``): from ``peak / div`` up to ``peak`` over the first
``warmup`` of the run, then down to ``peak / div / final_div``, each leg a half cosine
``end + (start - end) (1 + cos(pi t)) / 2`` in its own progress t in [0, 1].  The training's
``--minutes`` budget evaluates it at the elapsed fraction of the wall-clock budget, so the rate
has come down when the time is up however fast the shared machine runs the epochs.
"""
from __future__ import annotations

import math


def one_cycle_lr(frac: float, peak: float, warmup: float = 0.1, div: float = 25.0, final_div: float = 1e4) -> float:
    """The learning rate at ``frac`` (clamped to 0..1) of the run."""
    if not (peak > 0 and 0 < warmup < 1 and div > 0 and final_div > 0):
        raise ValueError(f"one_cycle_lr: peak {peak}, warmup {warmup}, div {div}, final_div {final_div}")
    frac = min(max(frac, 0.0), 1.0)
    lo, end = peak / div, peak / div / final_div
    if frac < warmup:
        return _cos(lo, peak, frac / warmup)
    return _cos(peak, end, (frac - warmup) / (1.0 - warmup))


def _cos(start: float, end: float, t: float) -> float:
    return end + (start - end) * (1.0 + math.cos(math.pi * t)) / 2.0
