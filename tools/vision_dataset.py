"""Synthetic training data for the mark detector: ``python -m tools.vision_dataset OUT [--frames N] [--seed S]``.

Writes the labelled renders of :func:`sitl.vision_data.views` (the SITL camera: distortion,
exposure, noise; labels from the scene's geometry) in YOLO's format, so that a lab's own
labelled photos drop in beside them:

    OUT/images/<split>/<n>.png    OUT/labels/<split>/<n>.txt   (class cx cy w h, normalised)
    OUT/meta/<split>.json         per frame: camera pose, marks (pixel and {e}), ignored boxes
    OUT/data.yaml                 names and splits (Ultralytics layout)

Classes 0 ``region`` (the marked region around a cross), 1 ``cross``.  ``--lighting heldout``
(or ``glossy``) draws light from outside the training ranges (sitl.vision_data.LIGHTINGS);
``--hard-negatives`` adds strokes one short of a cross, and others, to every board.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2

from params.camera_schema import load_camera
from sitl.vision_data import CLASSES, DISTANCE_SPANS, LIGHTINGS, views


def yolo_line(cls: int, box, width: int, height: int) -> str:
    x0, y0, x1, y1 = box
    return (f"{cls} {(x0 + x1) / 2 / width:.6f} {(y0 + y1) / 2 / height:.6f} "
            f"{(x1 - x0) / width:.6f} {(y1 - y0) / height:.6f}")


def generate(out: Path, split: str, frames: int, seed: int, lighting: str = "train",
             camera_file: str = "camera", progress: bool = True, hard_negatives: bool = False,
             distance_spans: tuple[float, float] = DISTANCE_SPANS) -> Path:
    """Render ``frames`` labelled frames into ``out`` (split ``split``); returns the meta file."""
    cfg = load_camera(camera_file)
    for sub in ("images", "labels"):
        (out / sub / split).mkdir(parents=True, exist_ok=True)
    (out / "meta").mkdir(parents=True, exist_ok=True)
    meta = []
    for done, view in enumerate(views(cfg, frames, seed, lighting, hard_negatives=hard_negatives,
                                         distance_spans=distance_spans)):
        name = f"{done:05d}"
        h, w = view["image"].shape[:2]
        cv2.imwrite(str(out / "images" / split / f"{name}.png"), view["image"])
        (out / "labels" / split / f"{name}.txt").write_text(
            "".join(yolo_line(c, b, w, h) + "\n" for c, b in view["labels"]))
        meta.append({"name": name, **{k: view[k] for k in ("ignored", "marks", "pose", "exposure_s", "lighting")}})
        if progress and (done + 1) % 8 == 0:
            print(f"\r{split}: {done + 1}/{frames}", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    path = out / "meta" / f"{split}.json"
    path.write_text(json.dumps({"seed": seed, "lighting": lighting, "hard_negatives": hard_negatives,
                                "distance_spans": list(distance_spans), "frames": meta}, indent=1))
    (out / "data.yaml").write_text(
        f"path: {out.resolve()}\ntrain: images/train\nval: images/val\n"
        f"names:\n" + "".join(f"  {i}: {n}\n" for i, n in enumerate(CLASSES)))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.vision_dataset", description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--split", default="train")
    ap.add_argument("--frames", type=int, default=700)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--lighting", choices=LIGHTINGS, default="train")
    ap.add_argument("--camera", default="camera", help="camera file (default params/sensors/camera.yaml)")
    ap.add_argument("--hard-negatives", action="store_true",
                    help="6-14 more strokes a board that are not crosses (lines, L-, T-, V-shapes, broken lines, bars, dots)")
    ap.add_argument("--distance", type=float, nargs=2, default=DISTANCE_SPANS, metavar=("NEAR", "FAR"),
                    help=f"camera distances in cross sizes (log-uniform; default {DISTANCE_SPANS[0]:g} {DISTANCE_SPANS[1]:g}: "
                         "0.15-0.6 m for 30 mm crosses); e.g. 11 20 for far views, where small crosses are missed")
    a = ap.parse_args(argv)
    generate(a.out, a.split, a.frames, a.seed, a.lighting, a.camera, hard_negatives=a.hard_negatives,
             distance_spans=tuple(a.distance))
    return 0


if __name__ == "__main__":
    sys.exit(main())
