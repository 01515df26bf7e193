"""The morphology (ground/vision/morphology.py) confirms crosses and refuses the shapes a cross is not.

The pipeline takes a detector's box only once the morphology confirms a cross there, so the
morphology must refuse what the detector's false alarms are: single strokes, strokes that touch
without crossing (an L, a T, a V), a broken line, parallel bars, a dot.  Each is drawn on the board's
wood by the same texture code as the marks (sitl/board_texture.py) at ~40 px a span (a 30 mm cross
at ~0.2 m); the L and the T were confirmed as crosses before the strokes' meeting point was checked.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from ground.vision.morphology import find_cross
from params import load_scene
from params.scene_schema import mark_design
from sitl.board_texture import HARD_NEGATIVES, Shape, board_texture

DESIGN = mark_design(load_scene("board").board)
SPAN_PX = 40.0
TEXELS_PER_M = 3333.0


def _patch(kind: str, angle: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    marks = [(0.0, 0.0)] if kind == "cross" else []
    shapes = () if kind == "cross" else (Shape(kind, 0.0, 0.0, DESIGN.span, angle, np.radians(40.0)),)
    tex = board_texture(rng, (0.08, 0.08), marks, DESIGN, TEXELS_PER_M, shapes, angle)
    grey = cv2.cvtColor(tex, cv2.COLOR_BGR2GRAY)
    scale = SPAN_PX / (DESIGN.span * TEXELS_PER_M)
    return cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)


@pytest.mark.parametrize("angle", [0.0, 0.3, 1.1])
def test_a_cross_is_found_at_its_centre(angle):
    patch = _patch("cross", angle, 1)
    fit = find_cross(patch, SPAN_PX, DESIGN.stroke / DESIGN.span)
    assert not isinstance(fit, str), fit
    centre = (np.array(patch.shape[::-1]) - 1) / 2.0
    assert np.hypot(*(np.array(fit.centre) - centre)) < 0.5
    assert fit.symmetry < 0.2


@pytest.mark.parametrize("kind", HARD_NEGATIVES)
@pytest.mark.parametrize("angle", [0.0, 0.3, 1.1])
def test_strokes_that_do_not_cross_are_no_cross(kind, angle):
    fit = find_cross(_patch(kind, angle, 2), SPAN_PX, DESIGN.stroke / DESIGN.span)
    assert isinstance(fit, str), (kind, fit.centre, fit.symmetry)
