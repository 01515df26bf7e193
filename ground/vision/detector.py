"""The mark detector at run time (5.5.1): one pass of a small single-shot network, then NMS.

The network (trained by tools/vision_train.py, shipped as ``models/marks.onnx``) works as
YOLO does: one forward pass over the whole frame predicts, on a grid of cells ``stride``
pixels apart, for each class c a score map (the probability that an object's centre is in
the cell, already reduced to its local maxima), the centre's offset in the cell and the
box's width and height.  Classes: 0 ``region`` (the marked region around a cross), 1
``cross``.  The shipped model's grid is 4 px; it predicts the region on an 8-px grid of its
own and writes it into the 4-px grid's even cells (tools/vision_model.py), so one decoder
reads every class.  The frame is converted to grey and letterboxed to the network's input size
(:func:`preprocess`, the same function the training uses); boxes come back in the frame's
pixels (distorted: the detector sees what the lens gives).

Model facts travel in the ONNX file's metadata (``arcflight.*``: classes, input size,
stride, score threshold, NMS IoU), so the file alone is the model.  A missing, unreadable
or mis-shaped model raises :class:`DetectorError` with the reason, at construction.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

#: the shipped model (package data)
DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "marks.onnx"
#: per class: score, offset x, offset y, width, height (cells)
CHANNELS_PER_CLASS = 5


class DetectorError(RuntimeError):
    """The model cannot be used; the message says why."""


@dataclass(frozen=True)
class Detection:
    """A box [x0, y0, x1, y1] in frame pixels, its class and score."""
    cls: int
    score: float
    box: tuple[float, float, float, float]

    @property
    def centre(self) -> tuple[float, float]:
        return (self.box[0] + self.box[2]) / 2.0, (self.box[1] + self.box[3]) / 2.0


def letterbox_geometry(width: int, height: int, in_w: int, in_h: int) -> tuple[float, int, int, int, int]:
    """(scale, resized w, resized h, pad_x, pad_y): network pixel = frame pixel * scale + pad."""
    scale = min(in_w / width, in_h / height)
    rw, rh = min(in_w, round(width * scale)), min(in_h, round(height * scale))
    return scale, rw, rh, (in_w - rw) // 2, (in_h - rh) // 2


def preprocess(image: np.ndarray, in_w: int, in_h: int) -> tuple[np.ndarray, float, float, float]:
    """A frame (grey or BGR uint8) -> (1 x 1 x in_h x in_w float32 in [0, 1], scale, pad_x, pad_y)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    h, w = grey.shape
    scale, rw, rh, px, py = letterbox_geometry(w, h, in_w, in_h)
    small = cv2.resize(grey, (rw, rh), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    if (rw, rh) != (in_w, in_h):
        small = cv2.copyMakeBorder(small, py, in_h - rh - py, px, in_w - rw - px, cv2.BORDER_CONSTANT, value=114)
    return small[None, None].astype(np.float32) / np.float32(255.0), scale, float(px), float(py)


def decode(out: np.ndarray, stride: int, threshold: float, nms_iou: float, scale: float = 1.0,
           pad_x: float = 0.0, pad_y: float = 0.0) -> list[Detection]:
    """Network output (n_classes * 5, rows, cols) -> detections in frame pixels, after NMS per class."""
    n_cls = out.shape[0] // CHANNELS_PER_CLASS
    found: list[Detection] = []
    for c in range(n_cls):
        score, ox, oy, bw, bh = out[c * CHANNELS_PER_CLASS:(c + 1) * CHANNELS_PER_CLASS]
        rows, cols = np.nonzero(score > threshold)
        if rows.size == 0:
            continue
        cx = (cols + ox[rows, cols]) * stride
        cy = (rows + oy[rows, cols]) * stride
        w, h = bw[rows, cols] * stride, bh[rows, cols] * stride
        x0, y0 = (cx - w / 2 - pad_x) / scale, (cy - h / 2 - pad_y) / scale
        x1, y1 = (cx + w / 2 - pad_x) / scale, (cy + h / 2 - pad_y) / scale
        s = score[rows, cols]
        boxes = np.stack([x0, y0, x1 - x0, y1 - y0], axis=1)
        keep = cv2.dnn.NMSBoxes(boxes.tolist(), s.tolist(), threshold, nms_iou)
        for k in np.asarray(keep, dtype=int).reshape(-1):
            found.append(Detection(c, float(s[k]), (float(x0[k]), float(y0[k]), float(x1[k]), float(y1[k]))))
    found.sort(key=lambda d: -d.score)
    return found


class Detector:
    """The ONNX model run by onnxruntime on the CPU (``threads`` intra-op threads)."""

    def __init__(self, model_path: str | Path = DEFAULT_MODEL, threads: int = 1):
        import onnxruntime as ort   # the runtime is only needed where a detector is built

        path = Path(model_path)
        if not path.is_file():
            raise DetectorError(f"detector model {path} does not exist (retrain: tools/vision_train.py)")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:   # onnxruntime raises its own types for unreadable files
            raise DetectorError(f"detector model {path} cannot be loaded: {str(exc).splitlines()[0]}") from None
        meta = self._session.get_modelmeta().custom_metadata_map
        try:
            self.classes = tuple(meta["arcflight.classes"].split(","))
            self.in_w, self.in_h = (int(x) for x in meta["arcflight.input"].split("x"))
            self.stride = int(meta["arcflight.stride"])
            self.score_threshold = float(meta["arcflight.score_threshold"])
            self.nms_iou = float(meta["arcflight.nms_iou"])
        except (KeyError, ValueError) as exc:
            raise DetectorError(f"detector model {path} lacks its arcflight metadata ({exc})") from None
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        want_out = [1, len(self.classes) * CHANNELS_PER_CLASS, self.in_h // self.stride, self.in_w // self.stride]
        if (len(inputs) != 1 or list(inputs[0].shape) != [1, 1, self.in_h, self.in_w]
                or len(outputs) != 1 or list(outputs[0].shape) != want_out):
            raise DetectorError(f"detector model {path}: input {[i.shape for i in inputs]} / output "
                                f"{[o.shape for o in outputs]}, expected [1, 1, {self.in_h}, {self.in_w}] / {want_out}")
        self._input = inputs[0].name

    def raw(self, blob: np.ndarray) -> np.ndarray:
        """The network's output for a preprocessed blob: (n_classes * 5, rows, cols)."""
        return self._session.run(None, {self._input: blob})[0][0]

    def detect(self, image: np.ndarray, threshold: float | None = None) -> list[Detection]:
        """Detections in a frame (grey or BGR uint8), best first."""
        blob, scale, px, py = preprocess(image, self.in_w, self.in_h)
        thr = self.score_threshold if threshold is None else threshold
        return decode(self.raw(blob), self.stride, thr, self.nms_iou, scale, px, py)
