"""Labelled synthetic views of the drilling board for the mark detector, and the rendered truth.

SITL knows where every mark is, so its renders label themselves.  :func:`views` yields
frames of random worlds (:class:`World`: a board of random size with 1-4 cross marks of the
scene's design (params/scenes/board.yaml, ``board.marks``) scaled by 0.85-1.4, and 1-8
distractors -- circles, rings, dots, lines, L-shapes, squares, bars (on request 6-14 more hard
negatives: lines, L-, T- and V-shapes, broken lines, bars, dots) -- clutter boxes around
and in front of it, one light), each view varying distance (5-20 design spans: 0.15-0.6 m
for the 30 mm crosses), angle to the normal (up to 50 deg), roll, aim (on a mark, off it,
partial views at the border), exposure (auto-exposure not settled), motion smear, defocus
and noise; the held-out lightings (:data:`LIGHTINGS`) draw light from outside the training
ranges.

Labels, classes 0 ``region`` (the marked region: a square of ``REGION_SPANS`` cross sizes
around a cross, as the seed's YOLO boxes the workpiece to track) and 1 ``cross``, in frame
pixels.  A cross's box is the bounding box of its *visible* ink (board-plane samples of its
bars projected through the lens, kept where the segmentation shows the board face); a
region's box is the projected square clipped to the image (nothing in the image marks its
edge but the cross: occluders in front of it do not move it).  An object is labelled when at
least ``MIN_VISIBLE`` of its points are visible and its box is at least ``MIN_BOX_PX`` wide
and high, a region only when its cross is labelled too (a region whose cross is hidden is
plain wood); otherwise it is listed as ignored (neither a miss nor a false alarm).

:func:`board_world` is params/scenes/board.yaml with its marks on its face and the camera: the
truth the vision tests and bench score the ground's pipeline against.
tools/vision_dataset.py writes :func:`views` to disk in YOLO's format.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import cv2
import numpy as np
import pybullet as pb

from params import load_scene
from params.camera_schema import load_camera
from params.scene_schema import MarkDesign, face_axes, mark_design
from sitl.board_texture import DISTRACTORS, FACE_OFFSET, HARD_NEGATIVES, Shape, board_texture, dress_board
from sitl.scene import build_scene
from sitl.sensors.camera import Camera, Lighting

CLASSES = ("region", "cross")
MIN_VISIBLE = 0.6
MIN_BOX_PX = 8.0
VIEWS_PER_WORLD = 8
#: camera distance to the aimed point, in design spans (0.15-0.6 m for 30 mm crosses; 0.15 m: the camera
#: with the tool's tip on the face)
DISTANCE_SPANS = (5.0, 20.0)
#: the board's face: normal -Y^e, u = +X^e, v = +Z^e, centre at (0, 0, 1) m
FACE_N, FACE_U, FACE_V = np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
FACE_CENTRE = np.array([0.0, 0.0, 1.0])


def _rgba(rng) -> list[float]:
    return [*rng.uniform(0.05, 0.95, 3).tolist(), 1.0]


def _box(cid: int, half, pos, rgba) -> int:
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=list(half), rgbaColor=rgba, physicsClientId=cid)
    return pb.createMultiBody(0.0, -1, vis, basePosition=list(pos), physicsClientId=cid)


#: how a data set's light is drawn: ``train`` within the camera file's ranges; two held-out kinds
#: outside them: ``heldout`` dim or bright scenes and grazing light, ``glossy`` a varnished board
#: under flat light from overhead (strong ambient and specular)
LIGHTINGS = ("train", "heldout", "glossy")


def _lighting(rng, kind: str, cfg) -> Lighting:
    lt = cfg.lighting
    az = rng.uniform(0, 2 * np.pi)
    diffuse, specular = rng.uniform(*lt.diffuse), rng.uniform(*lt.specular)
    if kind == "heldout":
        el = rng.uniform(np.radians(5), lt.elevation[0])
        brightness = rng.choice([rng.uniform(0.3, lt.brightness[0]), rng.uniform(lt.brightness[1], 2.2)])
        ambient = rng.uniform(0.2, lt.ambient[0])
    elif kind == "glossy":
        el = rng.uniform(lt.elevation[1], np.radians(89))
        brightness, ambient = rng.uniform(*lt.brightness), rng.uniform(lt.ambient[1], 0.9)
        specular = rng.uniform(lt.specular[1], 0.4)
    elif kind == "train":
        el, brightness, ambient = rng.uniform(*lt.elevation), rng.uniform(*lt.brightness), rng.uniform(*lt.ambient)
    else:
        raise ValueError(f"lighting {kind!r} is not one of {LIGHTINGS}")
    d = (float(np.cos(el) * np.cos(az)), float(-abs(np.cos(el) * np.sin(az))), float(np.sin(el)))
    return Lighting(d, float(ambient), float(diffuse), float(specular), float(brightness))


def scene_design() -> MarkDesign:
    """The crosses' design: params/scenes/board.yaml's ``board.marks``."""
    return mark_design(load_scene("board").board)


class World:
    """One board, its marks (``design`` scaled per world) and clutter in a fresh PyBullet client."""

    def __init__(self, cfg, design: MarkDesign, rng: np.random.Generator, hard_negatives: bool = False):
        self.cid = pb.connect(pb.DIRECT)
        cid = self.cid
        self.base_span = design.span
        self.design = mk = design.scaled(float(rng.uniform(0.85, 1.4)), float(rng.uniform(0.75, 1.25)))
        self.size = (float(rng.uniform(0.35, 0.9)), float(rng.uniform(0.35, 0.9)))
        w, h = self.size
        ground = rng.uniform(0.2, 0.8)
        _box(cid, (10, 10, 0.001), (0, 0, -0.001), [ground, ground, ground * rng.uniform(0.8, 1.1), 1])
        _box(cid, (w / 2, 0.006, h / 2), FACE_CENTRE + [0, 0.006, 0], [0.76, 0.60, 0.42, 1])
        for _ in range(rng.integers(2, 9)):   # clutter: around, behind and sometimes in front of the board
            half = rng.uniform(0.02, 0.25, 3)
            pos = [rng.uniform(-1.2, 1.2), rng.uniform(-0.4, 1.5), half[2] + rng.uniform(0, 1.2)]
            if abs(pos[0]) < w / 2 and pos[1] - half[1] < 0.05 and pos[1] + half[1] > -0.05:
                pos[1] = 0.05 + half[1]   # nothing cuts the board
            _box(cid, half, pos, _rgba(rng))
        for _ in range(rng.integers(0, 3)):   # thin occluders in front (cables, posts, a hand)
            half = [rng.uniform(0.005, 0.03), 0.005, rng.uniform(0.05, 0.4)]
            _box(cid, half, [rng.uniform(-w / 2, w / 2), -rng.uniform(0.03, 0.12), 1.0 + rng.uniform(-0.3, 0.3)],
                 _rgba(rng))
        margin = 0.5 * mk.region + mk.stroke   # the whole marked region on the board
        n_marks = int(rng.integers(1, 5))
        self.marks: list[tuple[float, float]] = []
        for _ in range(200):
            if len(self.marks) == n_marks:
                break
            m = (rng.uniform(-w / 2 + margin, w / 2 - margin), rng.uniform(-h / 2 + margin, h / 2 - margin))
            if all(np.hypot(m[0] - a, m[1] - b) > 2.0 * mk.span for a, b in self.marks):
                self.marks.append((float(m[0]), float(m[1])))
        shapes = []
        for _ in range(rng.integers(1, 9)):
            s = Shape(str(rng.choice(DISTRACTORS)), float(rng.uniform(-w / 2, w / 2)), float(rng.uniform(-h / 2, h / 2)),
                      float(rng.uniform(0.6, 1.4) * mk.span), float(rng.uniform(0, np.pi)))
            if all(np.hypot(s.u - a, s.v - b) > 1.6 * mk.span for a, b in self.marks):
                shapes.append(s)
        for _ in range(rng.integers(6, 15) if hard_negatives else 0):
            s = Shape(str(rng.choice(HARD_NEGATIVES)), float(rng.uniform(-w / 2, w / 2)),
                      float(rng.uniform(-h / 2, h / 2)), float(rng.uniform(0.6, 1.4) * mk.span),
                      float(rng.uniform(0, 2 * np.pi)), float(np.radians(rng.uniform(25.0, 60.0))))
            if all(np.hypot(s.u - a, s.v - b) > 1.6 * mk.span for a, b in self.marks) and \
                    all(np.hypot(s.u - o.u, s.v - o.v) > 1.2 * mk.span for o in shapes):   # no two make a cross
                shapes.append(s)
        self.angle = float(rng.normal(0.0, np.radians(4.0)))   # crosses drawn by hand, not quite square
        tex = board_texture(rng, self.size, self.marks, mk, cfg.render.texels_per_metre, tuple(shapes), self.angle)
        self.face_body = dress_board(cid, FACE_CENTRE, FACE_U, FACE_V, FACE_N, self.size, tex)

    def point(self, u: float, v: float) -> np.ndarray:
        return FACE_CENTRE + u * FACE_U + v * FACE_V

    def close(self) -> None:
        pb.disconnect(self.cid)


def look_at(target: np.ndarray, distance: float, off_normal: float, azimuth: float, roll: float,
            normal=FACE_N, u_axis=FACE_U, v_axis=FACE_V) -> tuple[np.ndarray, np.ndarray]:
    """(R_c^e, p_c^e) of a camera ``distance`` in front of ``target`` on a face (normal, u, v axes),
    its optical axis ``off_normal`` from the face's inward normal toward ``azimuth`` (from u toward v),
    turned by ``roll`` about its axis (0: the image upright, u to the right)."""
    n, u, v = (np.asarray(a, dtype=float) for a in (normal, u_axis, v_axis))
    d = np.cos(off_normal) * -n + np.sin(off_normal) * (np.cos(azimuth) * u + np.sin(azimuth) * v)
    z = d / np.linalg.norm(d)                       # optical axis, into the board
    x0 = np.cross(-v, z)                            # image right with the image upright
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    x = np.cos(roll) * x0 + np.sin(roll) * y0
    return np.column_stack([x, np.cross(z, x), z]), np.asarray(target, dtype=float) - distance * z


def _samples(world: World, centre, size_u: float, size_v: float, angle: float, n: int) -> np.ndarray:
    """Board points in {e} on an n x n grid over a rectangle (in the face) centred at ``centre``."""
    a, b = np.meshgrid(np.linspace(-0.5, 0.5, n) * size_u, np.linspace(-0.5, 0.5, n) * size_v)
    c, s = np.cos(angle), np.sin(angle)
    pu, pv = centre[0] + c * a - s * b, centre[1] + s * a + c * b
    w, h = world.size
    on = (np.abs(pu) <= w / 2) & (np.abs(pv) <= h / 2)
    return np.array([world.point(u, v) for u, v in zip(pu[on], pv[on])])


def _cross_samples(world: World, m) -> np.ndarray:
    mk = world.design
    bars = [_samples(world, m, mk.span, mk.stroke, world.angle + k * np.pi / 2, 25) for k in (0, 1)]
    return np.concatenate(bars)


def _seen(cam: Camera, pose, pts: np.ndarray, seg: np.ndarray, face: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pixels N x 2, in front and in the image, visible: the segmentation shows the face there)."""
    px, front = cam.project(*pose, pts)
    hgt, wid = seg.shape
    inside = front & (px[:, 0] >= 0) & (px[:, 0] <= wid - 1) & (px[:, 1] >= 0) & (px[:, 1] <= hgt - 1)
    vis = np.zeros(len(pts), bool)
    iu, iv = np.round(px[inside, 0]).astype(int), np.round(px[inside, 1]).astype(int)
    vis[np.flatnonzero(inside)] = seg[iv, iu] == face
    return px, inside, vis


def _bbox(q: np.ndarray) -> list[float]:
    return [float(q[:, 0].min()), float(q[:, 1].min()), float(q[:, 0].max()), float(q[:, 1].max())]


def _cross_box(cam: Camera, pose, pts: np.ndarray, seg: np.ndarray, face: int):
    """(box of the visible ink, visible fraction), (None, 0) when none of it is seen."""
    px, _, vis = _seen(cam, pose, pts, seg, face)
    return (_bbox(px[vis]), float(vis.mean())) if vis.any() else (None, 0.0)


def _region_box(cam: Camera, pose, pts: np.ndarray, seg: np.ndarray, face: int):
    """(the projected square clipped to the image, visible fraction), (None, 0) when it is out of view."""
    px, inside, vis = _seen(cam, pose, pts, seg, face)
    if not inside.any():
        return None, 0.0
    hgt, wid = seg.shape
    x0, y0, x1, y1 = _bbox(px[inside])
    out = ~inside   # the square runs past a border: its box ends there (the sample grid stops short of it)
    if out.any():
        q = px[out]
        x0, y0 = (0.0 if (q[:, 0] < 0).any() else x0), (0.0 if (q[:, 1] < 0).any() else y0)
        x1, y1 = (wid - 1.0 if (q[:, 0] > wid - 1).any() else x1), (hgt - 1.0 if (q[:, 1] > hgt - 1).any() else y1)
    return [x0, y0, x1, y1], float(vis.mean())


def _degrade(img: np.ndarray, rng) -> np.ndarray:
    """Defocus and a little extra sensor noise on some frames."""
    if rng.random() < 0.3:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.5, 1.6))
    if rng.random() < 0.3:
        img = np.clip(img + rng.normal(0, rng.uniform(1, 6), img.shape), 0, 255).astype(np.uint8)
    return img


def render_view(cfg, world: World, cam: Camera, rng: np.random.Generator,
                distance_spans: tuple[float, float] = DISTANCE_SPANS) -> dict:
    """One frame and its labels: {image, labels [(cls, box)], ignored [(cls, box)], marks, pose}, the camera
    ``distance_spans`` (design spans, log-uniform) from the aimed point."""
    u, v = world.marks[rng.integers(len(world.marks))]
    lo, hi = np.log(distance_spans[0] * world.base_span), np.log(distance_spans[1] * world.base_span)
    distance = float(np.exp(rng.uniform(lo, hi)))
    view = distance * 1.6                                   # about the width the frame sees
    kind = rng.random()
    if kind < 0.55:     # on a mark, roughly centred
        aim = (u + rng.normal(0, 0.12 * view), v + rng.normal(0, 0.1 * view))
    elif kind < 0.8:    # partial view: the mark near or past the image border
        ang = rng.uniform(0, 2 * np.pi)
        aim = (u + np.cos(ang) * rng.uniform(0.3, 0.6) * view, v + np.sin(ang) * rng.uniform(0.25, 0.45) * view)
    else:               # anywhere on the board (often no mark in view, or distractors only)
        aim = (rng.uniform(-world.size[0] / 2, world.size[0] / 2), rng.uniform(-world.size[1] / 2, world.size[1] / 2))
    pose = look_at(world.point(*aim), distance, np.radians(rng.uniform(0, 50)) * rng.random() ** 0.5,
                   rng.uniform(0, 2 * np.pi), np.radians(rng.normal(0, 25)))
    cam.exposure_s = float(np.clip(cam.exposure_s * np.exp(rng.normal(0, 0.35)), cfg.exposure.time_min,
                                   cfg.exposure.time_max))
    smear = rng.normal(0, 2.5, 2) if rng.random() < 0.5 else (0.0, 0.0)
    frame = cam.capture(*pose, 0, smear_px=tuple(smear), segmentation=True)
    seg, face = frame.segmentation, world.face_body
    labels, ignored, marks = [], [], []

    def big(box) -> bool:
        return min(box[2] - box[0], box[3] - box[1]) >= MIN_BOX_PX

    for m in world.marks:
        cross, cross_frac = _cross_box(cam, pose, _cross_samples(world, m), seg, face)
        region, region_frac = _region_box(cam, pose, _samples(world, m, world.design.region, world.design.region,
                                                              0.0, 40), seg, face)
        cross_ok = cross is not None and cross_frac >= MIN_VISIBLE and big(cross)
        region_ok = cross_ok and region is not None and region_frac >= MIN_VISIBLE and big(region)
        for cls, box, ok in ((0, region, region_ok), (1, cross, cross_ok)):
            if box is not None:
                (labels if ok else ignored).append((cls, box))
        px, front = cam.project(*pose, world.point(*m)[None])
        marks.append({"uv_m": list(m), "e_m": world.point(*m).tolist(), "pixel": px[0].tolist(),
                      "in_front": bool(front[0])})
    return {"image": _degrade(frame.image, rng), "labels": labels, "ignored": ignored, "marks": marks,
            "pose": {"R_c_e": pose[0].tolist(), "p_c_e": pose[1].tolist()}, "exposure_s": frame.exposure_s}


def views(cfg, frames: int, seed: int, lighting: str = "train",
          design: MarkDesign | None = None, hard_negatives: bool = False,
          distance_spans: tuple[float, float] = DISTANCE_SPANS) -> Iterator[dict]:
    """``frames`` labelled views (:func:`render_view` dicts, plus ``lighting``), VIEWS_PER_WORLD per world,
    lit as ``lighting`` (one of :data:`LIGHTINGS`); crosses of ``design`` (default the scene's) scaled per world;
    ``hard_negatives``: each board also carries 6-14 of :data:`sitl.board_texture.HARD_NEGATIVES` (lines, L-,
    T- and V-shapes, broken lines, bars, dots: the detector's false alarms); without them a seed's views are
    those it gave before they existed; ``distance_spans`` (default :data:`DISTANCE_SPANS`) narrows the camera's
    distances, e.g. to the far views where small crosses are missed (the default's views are unchanged)."""
    if not 0 < distance_spans[0] <= distance_spans[1]:
        raise ValueError(f"distance_spans {distance_spans} must be 0 < near <= far")
    design = scene_design() if design is None else design
    rng = np.random.default_rng(seed)
    done = 0
    while done < frames:
        world = World(cfg, design, rng, hard_negatives)
        cam = Camera(cfg, np.random.default_rng(rng.integers(1 << 63)), world.cid)
        cam.lighting = _lighting(rng, lighting, cfg)
        try:
            for _ in range(min(VIEWS_PER_WORLD, frames - done)):
                view = render_view(cfg, world, cam, rng, distance_spans)
                view["lighting"] = cam.lighting.__dict__
                done += 1
                yield view
        finally:
            world.close()


@dataclass
class BoardWorld:
    cid: int
    cam: Camera
    cfg: object
    design: MarkDesign
    face: np.ndarray
    n: np.ndarray
    u: np.ndarray
    v: np.ndarray
    marks: tuple

    def truth(self, k: int) -> np.ndarray:
        """Mark k's centre in {e}, on the textured surface the camera sees."""
        mu, mv = self.marks[k]
        return self.face + FACE_OFFSET * self.n + mu * self.u + mv * self.v

    def plane(self) -> tuple[np.ndarray, np.ndarray]:
        """(point, outward normal) of the drilled face as a lab registers it (the face, not the paint on it)."""
        return self.face.copy(), self.n.copy()

    def view(self, k: int, distance: float, off_normal_deg=0.0, azimuth_deg=0.0, roll_deg=0.0, aim_offset=(0.0, 0.0)):
        """Camera pose ``distance`` from mark k (aimed ``aim_offset`` m beside it in the face)."""
        target = self.truth(k) + aim_offset[0] * self.u + aim_offset[1] * self.v
        return look_at(target, distance, np.radians(off_normal_deg), np.radians(azimuth_deg), np.radians(roll_deg),
                       self.n, self.u, self.v)

    def pixel(self, r, p, k: int) -> np.ndarray:
        """Where the lens puts mark k's centre (distorted pixel)."""
        return self.cam.project(r, p, self.truth(k)[None])[0][0]

    def close(self) -> None:
        pb.disconnect(self.cid)


def board_world(seed: int = 0, marks=None) -> BoardWorld:
    """params/scenes/board.yaml with its crosses on its face (at ``marks`` [(u, v)] m instead of the
    scene's positions when given), and a camera whose lighting comes from ``seed``."""
    cfg = load_camera()
    scene = load_scene("board")
    cid = pb.connect(pb.DIRECT)
    build_scene(cid, scene)
    b = scene.board
    design = mark_design(b)
    marks = tuple(tuple(float(x) for x in m.position) for m in b.marks) if marks is None else tuple(marks)
    n, u, v = face_axes(b.normal)
    face = np.asarray(b.centre) + n * b.thickness / 2.0
    rng = np.random.default_rng(seed)
    tex = board_texture(rng, (b.width, b.height), marks, design, cfg.render.texels_per_metre)
    dress_board(cid, face, u, v, n, (b.width, b.height), tex)
    cam = Camera(cfg, np.random.default_rng(seed + 1000), cid)
    return BoardWorld(cid, cam, cfg, design, face, n, u, v, marks)
