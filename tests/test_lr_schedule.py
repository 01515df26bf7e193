"""The detector training's learning-rate schedule (ground/vision/lr_schedule.py, used by tools/vision_train.py's
``--minutes`` budget): the one-cycle shape, its ends and legs, against the closed form and against torch's own
OneCycleLR where torch (the optional ``train`` extra) is installed."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ground.vision.lr_schedule import one_cycle_lr

PEAK = 1e-3


def test_ends_peak_and_legs_are_half_cosines():
    assert one_cycle_lr(0.0, PEAK) == pytest.approx(PEAK / 25)
    assert one_cycle_lr(0.1, PEAK) == pytest.approx(PEAK)
    assert one_cycle_lr(1.0, PEAK) == pytest.approx(PEAK / 25 / 1e4)
    assert one_cycle_lr(-3.0, PEAK) == one_cycle_lr(0.0, PEAK) and one_cycle_lr(7.0, PEAK) == one_cycle_lr(1.0, PEAK)
    # the middle of each leg is the mean of its ends (a half cosine, not a line: a quarter of the way it is not)
    assert one_cycle_lr(0.05, PEAK) == pytest.approx((PEAK / 25 + PEAK) / 2)
    assert one_cycle_lr(0.55, PEAK) == pytest.approx((PEAK + PEAK / 25 / 1e4) / 2)
    assert one_cycle_lr(0.025, PEAK) == pytest.approx(PEAK - (PEAK - PEAK / 25) * (1 + math.cos(math.pi / 4)) / 2)
    quarter = 0.1 + 0.9 / 4
    assert one_cycle_lr(quarter, PEAK) == pytest.approx(PEAK / 25 / 1e4 + (PEAK - PEAK / 25 / 1e4) * (1 + math.cos(math.pi / 4)) / 2)
    f = np.linspace(0, 1, 2001)
    lr = np.array([one_cycle_lr(x, PEAK) for x in f])
    up, down = lr[f <= 0.1], lr[f >= 0.1]
    assert np.all(np.diff(up) > 0) and np.all(np.diff(down) < 0)
    assert np.max(np.abs(np.diff(lr))) < 0.01 * PEAK          # continuous: no jump at the peak
    assert one_cycle_lr(0.2, PEAK, warmup=0.3) < PEAK and one_cycle_lr(0.3, PEAK, warmup=0.3) == pytest.approx(PEAK)


def test_refuses_meaningless_arguments():
    for kw in ({"peak": 0.0}, {"peak": -1e-3}, {"peak": PEAK, "warmup": 0.0}, {"peak": PEAK, "warmup": 1.0},
               {"peak": PEAK, "div": 0.0}, {"peak": float("nan")}):
        with pytest.raises(ValueError):
            one_cycle_lr(0.5, **kw)


def test_follows_torch_one_cycle_lr_step_by_step():
    torch = pytest.importorskip("torch")
    steps = 1000
    opt = torch.optim.SGD([torch.zeros(1, requires_grad=True)], lr=PEAK)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=PEAK, total_steps=steps, pct_start=0.1)
    worst = 0.0
    for k in range(steps):
        worst = max(worst, abs(opt.param_groups[0]["lr"] - one_cycle_lr(k / (steps - 1), PEAK)))
        opt.step()
        sched.step()
    # torch puts the peak at step 0.1 * steps - 1, this schedule at 0.1 of the run: about half a step apart, where
    # the warm-up's steepest step is pi / 2 * (1 - 1 / 25) / 99 = 1.5 % of the peak (a straight warm-up: 10 % off)
    assert worst < 0.01 * PEAK
