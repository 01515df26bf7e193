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

#: issue 12's aim: recall >= 0.98 at precision >= 0.98 for each class.  NOT met by the shipped model: on marks.json's
#: 300-frame held-out set it reaches precision 0.95 / 0.93, recall 0.94 / 0.94, AP@0.5 0.985 / 0.977 (region / cross;
#: the model before it 0.91 / 0.90, 0.92 / 0.92, 0.975 / 0.967, and before that 0.85 / 0.83, 0.90 / 0.92, 0.95 / 0.94,
#: on that same set).  On this test's glossy set it measured 0.951 / 0.952, 0.942 / 0.952, 0.974 / 0.980 (the model
#: before it 0.941 / 0.931, 0.932 / 0.904, 0.975 / 0.985).  The figures below are regression guards a little under
#: what it reaches (docs/vision.md: why, and what is left), not the aim.
HELDOUT_MIN = {"precision": 0.92, "recall": 0.93, "ap50": 0.97}
MIN_PRECISION, MIN_RECALL, MIN_AP = 0.94, 0.93, 0.97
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
