"""The shipped detector (ground/vision/models/marks.onnx) on a fresh held-out render set: a seed and a
lighting it was neither trained, thresholded nor scored on, run by onnxruntime as the ground runs it."""
from __future__ import annotations

import json

import numpy as np
import pytest

from ground.vision.detector import DEFAULT_MODEL, Detector
from ground.vision.evaluation import match, summary
from params.camera_schema import load_camera
from sitl.vision_data import CLASSES, views

#: issue 12's aim: recall >= 0.98 at precision >= 0.98 for each class.  NOT met by the shipped model (the cross on a
#: 4-px grid of its own): on marks.json's 300-frame held-out set it reaches precision 0.937 / 0.930, recall 0.969 /
#: 0.960, AP@0.5 0.986 / 0.983 (region / cross; the stride-8 model before it 0.95 / 0.93, 0.94 / 0.94, 0.985 / 0.977,
#: before that 0.91 / 0.90, 0.92 / 0.92, 0.975 / 0.967, on that same set).  On this test's glossy set it measured
#: 0.970 / 0.953, 0.942 / 0.971, 0.982 / 0.984 (the model before it 0.951 / 0.952, 0.942 / 0.952, 0.974 / 0.980: it
#: fails both tests' recall or AP floors below).  The figures below are regression guards at or a little under what it
#: reaches (docs/vision.md: why, and what is left), not the aim.
HELDOUT_MIN = {"precision": 0.93, "recall": 0.95, "ap50": 0.98}
MIN_PRECISION, MIN_RECALL, MIN_AP = 0.95, 0.94, 0.98
#: the training set's lighting is "train", the threshold's "train" (another seed), marks.json's held-out
#: set's "heldout" (dim, bright, grazing light): this one is lit "glossy" (flat overhead light, varnish)
FRAMES, SEED, LIGHTING = 40, 90_001, "glossy"


def test_model_is_small_says_what_it_is_and_its_heldout_figures_hold():
    assert DEFAULT_MODEL.stat().st_size <= 10 * 1024 * 1024
    det = Detector()
    assert det.classes == CLASSES and (det.in_w, det.in_h) == (640, 480)
    report = json.loads((DEFAULT_MODEL.parent / "marks.json").read_text())
    assert report["heldout_frames"] >= 200 and report["train_frames"] >= 600
    assert report["data"]["heldout"]["lighting"] == "heldout" and report["data"]["train"]["lighting"] == "train"
    seeds = [set(np.atleast_1d(report["data"][s]["seed"]).tolist()) for s in ("train", "val", "heldout")]
    assert not (seeds[0] & seeds[1] or seeds[0] & seeds[2] or seeds[1] & seeds[2] or {SEED} & set().union(*seeds))
    held = report["heldout"]
    assert held["score_threshold"] == pytest.approx(det.score_threshold)
    for name in CLASSES:
        c = held["classes"][name]
        assert c["objects"] >= 200
        assert all(c[k] >= v for k, v in HELDOUT_MIN.items()), (name, c)


def test_precision_and_recall_on_fresh_heldout_renders():
    det = Detector()
    rows = []
    for view in views(load_camera(), FRAMES, SEED, lighting=LIGHTING):
        dets = det.detect(view["image"], threshold=0.05)
        rows.append(([(d.cls, d.score, d.box) for d in dets], view["labels"], view["ignored"]))
    m = summary(match(rows, len(CLASSES)), CLASSES, det.score_threshold)
    print(json.dumps({n: {k: round(m["classes"][n][k], 3) for k in ("precision", "recall", "ap50", "objects")}
                      for n in CLASSES}))
    for name in CLASSES:
        c = m["classes"][name]
        assert c["objects"] >= 40
        assert c["precision"] >= MIN_PRECISION and c["recall"] >= MIN_RECALL and c["ap50"] >= MIN_AP, (name, c)
    assert np.isfinite(m["map50"])
