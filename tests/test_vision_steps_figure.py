"""Figure 5.6 (ground/vision/steps_figure.py, written by make bench): the three vision steps on rendered frames."""
from __future__ import annotations

import numpy as np

from ground.vision.steps_figure import TRACK_FRAME, figure
from sitl.vision_data import board_world


def _render(world, n: int):
    """n frames at 30 fps of a slow approach to mark 0 from 0.34 m (tools/bench_vision.py's)."""
    frames = []
    for k in range(n):
        t = k / 30.0
        r, p = world.view(0, 0.34 - 0.02 * t, 10, 50, 12 * np.sin(t), (0.03 * np.cos(t), 0.02 * np.sin(2 * t)))
        frames.append((world.cam.capture(r, p, round(t * 1e9)), r, p))
    return frames


def test_the_figure_shows_a_detection_a_track_and_a_centre_on_the_mark(tmp_path):
    world = board_world(seed=5)
    try:
        frames = _render(world, TRACK_FRAME + 1)
    finally:
        world.close()
    out = figure(frames, world, tmp_path / "fig_5_6.png")
    assert (tmp_path / "fig_5_6.png").stat().st_size > 20_000
    assert out["fig_5_6_boxes"] >= 2                   # the three crosses' regions and crosses at 0.3 m
    assert out["fig_5_6_klt_points"] >= 8              # the tracker's own minimum
    assert out["fig_5_6_error_mm"] <= 1.0              # issue 12: the target centre to 1 mm at 0.3 m
