"""How good the mark detector is on labelled frames: precision, recall and mAP@0.5 (PASCAL VOC's rules).

Used by the training tool (tools/vision_train.py) to choose the score threshold and to score
the held-out set, and by the tests on fresh renders.  Labelled frames are read from a
YOLO-format folder by :func:`load_split`.

A detection is a true positive when it overlaps a not-yet-matched labelled box of its class
with IoU >= 0.5 (detections taken best score first); otherwise, if it overlaps an *ignored*
box (an object too cut or too small to label, tools/vision_dataset.py) it is set aside,
else it is a false positive.  Unmatched labelled boxes are misses.  AP is the area under
the all-point interpolated precision-recall curve; mAP its mean over the classes.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

IOU = 0.5


def load_split(data: Path, split: str):
    """[(grey image, labels [(cls, box px)], ignored [(cls, box px)])] of a split."""
    meta_path = data / "meta" / f"{split}.json"
    ignored = {}
    if meta_path.exists():
        ignored = {f["name"]: [(c, b) for c, b in f["ignored"]] for f in json.loads(meta_path.read_text())["frames"]}
    out = []
    for img_path in sorted((data / "images" / split).glob("*")):
        if img_path.suffix.lower() not in (".png", ".jpg", ".jpeg"):
            continue
        grey = cv2.imread(str(img_path), cv2.IMREAD_GRAYSCALE)
        h, w = grey.shape
        labels = []
        lab = data / "labels" / split / f"{img_path.stem}.txt"
        for line in (lab.read_text().splitlines() if lab.exists() else []):
            if line.strip():
                c, cx, cy, bw, bh = line.split()
                cx, cy, bw, bh = float(cx) * w, float(cy) * h, float(bw) * w, float(bh) * h
                labels.append((int(c), [cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2]))
        out.append((grey, labels, ignored.get(img_path.stem, [])))
    return out


def iou(a, b) -> float:
    """IoU of two [x0, y0, x1, y1] boxes."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


@dataclass
class ClassScores:
    """Per class: every detection's (score, is_tp) and the number of labelled objects."""
    scored: list
    n_true: int


def match(frames, n_classes: int) -> list[ClassScores]:
    """``frames``: iterable of (detections [(cls, score, box)], labels [(cls, box)], ignored [(cls, box)])."""
    out = [ClassScores([], 0) for _ in range(n_classes)]
    for dets, labels, ignored in frames:
        for c in range(n_classes):
            truth = [b for k, b in labels if k == c]
            ign = [b for k, b in ignored if k == c]
            out[c].n_true += len(truth)
            used = [False] * len(truth)
            for _, score, box in sorted((d for d in dets if d[0] == c), key=lambda d: -d[1]):
                ious = [0.0 if used[i] else iou(box, t) for i, t in enumerate(truth)]
                best = int(np.argmax(ious)) if ious else -1
                if best >= 0 and ious[best] >= IOU:
                    used[best] = True
                    out[c].scored.append((score, True))
                elif any(iou(box, g) >= IOU for g in ign):
                    continue
                else:
                    out[c].scored.append((score, False))
    return out


def average_precision(cs: ClassScores) -> float:
    if cs.n_true == 0:
        return float("nan")
    s = sorted(cs.scored, key=lambda x: -x[0])
    tp = np.cumsum([t for _, t in s], dtype=float)
    fp = np.cumsum([not t for _, t in s], dtype=float)
    recall = np.concatenate([[0.0], tp / cs.n_true, [1.0]]) if s else np.array([0.0, 1.0])
    precision = np.concatenate([[1.0], tp / np.maximum(tp + fp, 1e-12), [0.0]]) if s else np.array([1.0, 0.0])
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    return float(np.sum(np.diff(recall) * precision[1:]))


def at_threshold(cs: ClassScores, threshold: float) -> tuple[float, float, int, int, int]:
    """(precision, recall, tp, fp, fn) counting the detections scoring >= threshold."""
    tp = sum(1 for s, t in cs.scored if s >= threshold and t)
    fp = sum(1 for s, t in cs.scored if s >= threshold and not t)
    fn = cs.n_true - tp
    precision = tp / (tp + fp) if tp + fp else 1.0
    recall = tp / cs.n_true if cs.n_true else 1.0
    return precision, recall, tp, fp, fn


def summary(per_class: list[ClassScores], names, threshold: float) -> dict:
    """The metrics JSON: per class and overall (all classes pooled) P, R at ``threshold``, AP, mAP@0.5."""
    out: dict = {"iou": IOU, "score_threshold": threshold, "classes": {}}
    aps = []
    for name, cs in zip(names, per_class):
        p, r, tp, fp, fn = at_threshold(cs, threshold)
        ap = average_precision(cs)
        aps.append(ap)
        out["classes"][name] = {"precision": p, "recall": r, "ap50": ap, "tp": tp, "fp": fp, "fn": fn,
                                "objects": cs.n_true}
    pooled = ClassScores([x for cs in per_class for x in cs.scored], sum(cs.n_true for cs in per_class))
    p, r, tp, fp, fn = at_threshold(pooled, threshold)
    out.update(precision=p, recall=r, map50=float(np.nanmean(aps)), tp=tp, fp=fp, fn=fn)
    return out


def best_threshold(per_class: list[ClassScores], min_precision: float = 0.98, min_recall: float = 0.98) -> float:
    """The lowest score threshold at which every class keeps ``min_precision`` and ``min_recall`` (issue 12's
    aim: recall >= 0.98 at precision >= 0.98); else the best F1.  (With a recall floor of 0.5 a model that
    reached precision 0.98 only at recall 0.7 was given that point, 0.25 short of the aim's recall, where
    its best F1 is 0.07 short of both: the pipeline confirms every candidate by the morphology, and a
    missed cross costs more than a false box.)"""
    candidates = np.round(np.arange(0.05, 0.951, 0.01), 2)
    ok = [t for t in candidates if all(at_threshold(cs, t)[0] >= min_precision and at_threshold(cs, t)[1] >= min_recall
                                       for cs in per_class)]
    if ok:
        return float(min(ok))
    pooled = ClassScores([x for cs in per_class for x in cs.scored], sum(cs.n_true for cs in per_class))

    def f1(t):
        p, r, *_ = at_threshold(pooled, t)
        return 2 * p * r / max(p + r, 1e-12)
    return float(max(candidates, key=f1))
