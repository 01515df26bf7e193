"""The drilling board's face as the camera sees it: procedural wood with black cross marks.

Seed 5.6 drills a 12 mm wood board on which "cross-shaped centre marks" are drawn.  The
texture is generated here, from a seed, with no image files: plank grain (growth rings
bent by low-frequency noise, fibres stretched along the grain), then the marks painted in
marker ink with exact sub-texel coverage.  A mark at board-plane position (u, v) (metres
from the face centre, u and v the face axes of :func:`params.scene_schema.face_axes`) is a
cross of two perpendicular strokes ``span`` long and ``stroke`` wide whose centre lines
meet at (u, v): that point is the truth the vision pipeline is scored against.

Texel (row i, column j) covers u = -w/2 + (j + 1/2)/tpm, v = h/2 - (i + 1/2)/tpm
(``tpm`` texels per metre): row 0 is the face's top edge.

:func:`dress_board` puts the texture on the board in a PyBullet world, as a visual-only
quad just in front of the drilled face (no collision shape: physics is unchanged).
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as pb

#: how far in front of the face the textured quad floats (m): no depth fight, no visible gap
FACE_OFFSET = 1e-4
_SHIFT = 4                      # cv2 fixed-point bits: polygons placed to 1/16 texel
_ALONG_GRAIN = 4                # wood: columns per computed column (the grain runs along them)


@dataclass(frozen=True)
class Shape:
    """A distractor drawn on the board: ``kind`` one of :data:`DISTRACTORS`, at (u, v) m,
    ``size`` m, ``angle`` rad (in the face, from u toward v); ``opening``: a vee's angle between its strokes."""
    kind: str
    u: float
    v: float
    size: float
    angle: float = 0.0
    opening: float = 0.7


DISTRACTORS = ("circle", "ring", "dot", "line", "ell", "square", "bars")
#: shapes one stroke short of a cross, or two strokes that meet without crossing square: the hard
#: negatives a training set adds on request (sitl.vision_data, ``hard_negatives``)
HARD_NEGATIVES = ("line", "ell", "tee", "vee", "dashes", "bars", "dot")


def _noise(rng: np.random.Generator, shape: tuple[int, int], cells: tuple[int, int]) -> np.ndarray:
    """Smooth value noise in [-1, 1] of ``shape``, ``cells`` (rows, cols) random knots."""
    knots = rng.uniform(-1.0, 1.0, size=(max(cells[0], 2), max(cells[1], 2))).astype(np.float32)
    return cv2.resize(knots, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def wood(rng: np.random.Generator, height_px: int, width_px: int, tpm: float) -> np.ndarray:
    """A plank of wood, grain along the rows (u), as float32 BGR in [0, 1].

    Every feature of the grain is stretched along u (rings bent by noise with knots 250-900
    texels apart, fibres 40 apart), so the pattern is computed on every ``_ALONG_GRAIN``-th column
    and stretched to the full width by linear interpolation (4x less work, the same texture).
    """
    h, w = height_px, max(width_px // _ALONG_GRAIN, 2)
    y = np.arange(h, dtype=np.float32)[:, None] / np.float32(tpm)
    bend = 0.012 * _noise(rng, (h, w), (h // 400 + 2, width_px // 900 + 2)) \
        + 0.002 * _noise(rng, (h, w), (h // 60 + 2, width_px // 250 + 2))
    period = rng.uniform(0.004, 0.010)
    rings = 0.5 + 0.5 * np.sin(2.0 * np.pi * (y + bend) / period + rng.uniform(0, 2 * np.pi))
    rings = rings ** rng.uniform(1.5, 4.0)
    fibres = _noise(rng, (h, w), (h // 3 + 2, width_px // 40 + 2))
    light = np.array(rng.uniform([0.55, 0.70, 0.80], [0.68, 0.80, 0.92]), np.float32)   # BGR
    dark = light * np.float32(rng.uniform(0.55, 0.75))
    mix = np.clip(0.65 * rings + 0.12 * fibres + 0.1, 0.0, 1.0)[..., None]
    img = light * (1.0 - mix) + dark * mix
    img *= (1.0 + 0.04 * _noise(rng, (h, w), (6, 6)))[..., None]
    img = cv2.resize(np.clip(img, 0.0, 1.0).astype(np.float32), (width_px, height_px), interpolation=cv2.INTER_LINEAR)
    return img


class _Ink:
    """Coverage of marker ink on a texture, painted in board-plane metres."""

    def __init__(self, height_px: int, width_px: int, board_size: tuple[float, float], tpm: float):
        self.mask = np.zeros((height_px, width_px), np.uint8)
        self._w, self._h = board_size
        self._tpm = tpm

    def _px(self, pts_uv: np.ndarray) -> np.ndarray:
        j = (pts_uv[:, 0] + self._w / 2.0) * self._tpm - 0.5
        i = (self._h / 2.0 - pts_uv[:, 1]) * self._tpm - 0.5
        return np.round(np.stack([j, i], axis=1) * (1 << _SHIFT)).astype(np.int32)

    def polygon(self, pts_uv: np.ndarray) -> None:
        cv2.fillPoly(self.mask, [self._px(pts_uv)], 255, lineType=cv2.LINE_AA, shift=_SHIFT)

    def bar(self, centre, length: float, width: float, angle: float) -> None:
        """A filled rectangle, its long axis at ``angle`` from u."""
        c, s = np.cos(angle), np.sin(angle)
        a, b = np.array([c, s]) * length / 2.0, np.array([-s, c]) * width / 2.0
        o = np.asarray(centre, dtype=float)
        self.polygon(np.array([o - a - b, o + a - b, o + a + b, o - a + b]))

    def disc(self, centre, radius: float, width: float | None = None) -> None:
        """A filled disc, or a ring of ``width`` when given."""
        t = np.linspace(0.0, 2 * np.pi, 96, endpoint=False)
        ring = np.stack([np.cos(t), np.sin(t)], axis=1)
        if width is None:
            self.polygon(np.asarray(centre) + radius * ring)
            return
        for k in range(96):   # a ring as quads: fillPoly has no holes
            q = np.array([ring[k], ring[(k + 1) % 96]])
            self.polygon(np.concatenate([centre + (radius + width / 2) * q,
                                         centre + (radius - width / 2) * q[::-1]]))


def _cross(ink: _Ink, centre, span: float, stroke: float, angle: float) -> None:
    ink.bar(centre, span, stroke, angle)
    ink.bar(centre, span, stroke, angle + np.pi / 2)


def _distractor(ink: _Ink, d: Shape, stroke: float) -> None:
    c = np.array([d.u, d.v])
    if d.kind == "circle":
        ink.disc(c, d.size / 2, stroke)
    elif d.kind == "ring":
        ink.disc(c, d.size / 2, stroke * 2.0)
    elif d.kind == "dot":
        ink.disc(c, d.size / 4)
    elif d.kind == "line":
        ink.bar(c, d.size, stroke, d.angle)
    elif d.kind == "ell":   # two strokes meeting at a corner: an arm of a cross without its twin
        e1 = np.array([np.cos(d.angle), np.sin(d.angle)])
        e2 = np.array([-e1[1], e1[0]])
        ink.bar(c + e1 * d.size / 2, d.size, stroke, d.angle)
        ink.bar(c + e2 * d.size / 2, d.size, stroke, d.angle + np.pi / 2)
    elif d.kind == "tee":   # a cross without one arm
        e1 = np.array([np.cos(d.angle), np.sin(d.angle)])
        ink.bar(c, d.size, stroke, d.angle)
        ink.bar(c + np.array([-e1[1], e1[0]]) * d.size / 4, d.size / 2, stroke, d.angle + np.pi / 2)
    elif d.kind == "vee":   # two strokes from one point, ``opening`` apart
        for a in (d.angle, d.angle + d.opening):
            ink.bar(c + np.array([np.cos(a), np.sin(a)]) * d.size / 2, d.size, stroke, a)
    elif d.kind == "dashes":   # a broken line: two bars on one line, a stroke's gap between them
        e1 = np.array([np.cos(d.angle), np.sin(d.angle)])
        for side in (-1.0, 1.0):
            ink.bar(c + side * e1 * (d.size + stroke) / 4, (d.size - stroke) / 2, stroke, d.angle)
    elif d.kind == "square":
        for k in range(4):
            a = d.angle + k * np.pi / 2
            n = np.array([np.cos(a), np.sin(a)])
            ink.bar(c + n * d.size / 2, d.size + stroke, stroke, a + np.pi / 2)
    elif d.kind == "bars":
        n = np.array([-np.sin(d.angle), np.cos(d.angle)])
        for off in (-0.6, 0.0, 0.6):
            ink.bar(c + n * off * d.size / 2, d.size, stroke, d.angle)
    else:
        raise ValueError(f"unknown distractor {d.kind!r} (one of {DISTRACTORS + HARD_NEGATIVES})")


def board_texture(rng: np.random.Generator, board_size: tuple[float, float], marks, design,
                  tpm: float, distractors: tuple[Shape, ...] = (), mark_angle: float = 0.0) -> np.ndarray:
    """The face texture (uint8 BGR, row 0 the top edge) of a board ``board_size`` = (w, h) m.

    ``marks``: board-plane centres (u, v) in m; ``design``: the crosses' span and stroke
    (:class:`params.scene_schema.MarkDesign`, the scene's ``board.marks``); distractors are drawn
    with the same stroke; ``mark_angle``: the crosses' rotation in the face (rad).
    """
    w, h = board_size
    cols, rows = max(int(round(w * tpm)), 8), max(int(round(h * tpm)), 8)
    tpm_u = cols / w                              # exact texels per metre of this texture
    img = wood(rng, rows, cols, tpm_u)
    ink = _Ink(rows, cols, (w, h), tpm_u)
    for u, v in marks:
        _cross(ink, (u, v), design.span, design.stroke, mark_angle)
    for d in distractors:
        _distractor(ink, d, design.stroke)
    opacity = np.float32(rng.uniform(0.90, 0.97))
    tone = np.float32(rng.uniform(0.06, 0.16))
    ink_colour = np.array([tone * 1.1, tone, tone], np.float32)
    out = np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)
    inked = np.nonzero(ink.mask)                   # blend only where there is ink (a small part)
    alpha = (ink.mask[inked].astype(np.float32) / 255.0 * opacity)[:, None]
    out[inked] = np.clip((img[inked] * (1.0 - alpha) + ink_colour * alpha) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return out


def dress_board(client_id: int, face_centre, u_axis, v_axis, normal, board_size: tuple[float, float],
                texture: np.ndarray) -> int:
    """Add the textured quad in front of a board face; returns its (visual-only) body id.

    ``face_centre``, ``u_axis``, ``v_axis``, ``normal`` in {e} (the drilled face's centre,
    its in-face axes and outward normal, :func:`params.scene_schema.face_axes`).
    """
    w, h = board_size
    u, v, n = (np.asarray(a, dtype=float) for a in (u_axis, v_axis, normal))
    corners = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
    verts = [(a * u + b * v).tolist() for a, b in corners]
    # texture coordinates: s along u from the left edge, t from the bottom edge (OpenGL's)
    uvs = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    vis = pb.createVisualShape(pb.GEOM_MESH, vertices=verts, indices=[0, 1, 2, 0, 2, 3, 0, 2, 1, 0, 3, 2],
                               uvs=uvs, normals=[n.tolist()] * 4, physicsClientId=client_id)
    body = pb.createMultiBody(0.0, -1, vis, basePosition=(np.asarray(face_centre) + n * FACE_OFFSET).tolist(),
                              physicsClientId=client_id)
    with tempfile.TemporaryDirectory(prefix="arcflight-board-") as tmp:
        path = os.path.join(tmp, "face.bmp")        # uncompressed: written and read 10x faster than PNG
        cv2.imwrite(path, texture)
        tex = pb.loadTexture(path, physicsClientId=client_id)
    pb.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=client_id)
    return body
