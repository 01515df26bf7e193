"""The mark detector's network, its ONNX export and its import (tools/vision_train.py trains it).

A single-shot detector in YOLO's manner (one pass over the whole frame: boxes, classes,
scores), anchor-free as YOLOX/CenterNet are: on a grid of cells per class (``STRIDES``: the
marked region's cells 8 px apart, the cross's 4 px) it predicts the score of an object's
centre being in the cell, the centre's offset in the cell and the box's width and height
(in cells).  The cross has its own finer grid because the far crosses are 10-12 px wide,
1.3-1.5 cells of the 8-px grid: there most misses and false crosses were.

Backbone: a stem to stride 4 kept thin (8 % of the work at full resolution: the crosses can
be 10 px wide, so the frame is not shrunk first), then strides 8, 16, 32, each a strided
convolution and a residual block; a feature pyramid folds strides 32 and 16 back into
stride 8 (receptive field ~500 px: the marked region around a 74 px cross is 220 px wide),
the region's 1 x 1 head there; the cross's head at stride 4 sees the stride-8 features
(upsampled) beside fine ones (the stem's, one 1 x 1 and one 3 x 3 convolution: a 15 px field
at 4 px a cell).  ~0.44 M parameters, ~0.4 GMAC a 640 x 480 frame.

The exported graph (:class:`Exported`) folds the batch norms, the sigmoid, the offsets'
range, the sizes' exp and the local-maximum step (3 x 3 max pool) into the model, and
writes every class on the finest grid (``OUT_STRIDE``): a coarser class's cell (i, j) goes
to the fine cell (k i, k j), its offsets and sizes times k, the other fine cells zero.  One
output, one grid: the runtime (ground/vision/detector.py) only thresholds, decodes and runs
NMS, the same for every class.  The model's facts (classes, input size, stride, score
threshold, NMS IoU) travel in its metadata.
"""
from __future__ import annotations

import math
from pathlib import Path

from ground.vision.detector import CHANNELS_PER_CLASS

IN_W, IN_H = 640, 480
CLASSES = ("region", "cross")
#: each class's grid, px from cell to cell: the region (25-400 px wide) 8, the cross (10-100 px) 4
STRIDES = (8, 4)
#: the exported output's grid: the finest
OUT_STRIDE = min(STRIDES)
NMS_IOU = 0.5
#: the score head's initial bias: sigmoid(-2.2) = 0.1, the focal loss's usual prior
SCORE_PRIOR_BIAS = -2.2
#: the cross head's fine features (stride 4)
FINE = 24


def offset(raw, torch):
    """The centre's offset in its cell, in [-0.5, 1.5] (a neighbour cell can reach the centre)."""
    return 2.0 * torch.sigmoid(raw) - 0.5


def build_model():
    """(the trainable network, the class that wraps it for export)."""
    import torch
    from torch import nn

    def cbr(i, o, s=1, k=3):
        return nn.Sequential(nn.Conv2d(i, o, k, s, k // 2, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True))

    class Residual(nn.Module):
        def __init__(self, c: int):
            super().__init__()
            self.a = cbr(c, c)
            self.b = nn.Sequential(nn.Conv2d(c, c, 3, 1, 1, bias=False), nn.BatchNorm2d(c))

        def forward(self, x):
            return torch.relu(x + self.b(self.a(x)))

    class MarkNet(nn.Module):
        """forward: one raw map per class (CHANNELS_PER_CLASS x rows x cols on its STRIDES grid)."""

        def __init__(self):
            super().__init__()
            self.stem = nn.Sequential(cbr(1, 12, 2), cbr(12, 24, 2))
            self.s8 = nn.Sequential(cbr(24, 48, 2), Residual(48))
            self.s16 = nn.Sequential(cbr(48, 64, 2), Residual(64))
            self.s32 = nn.Sequential(cbr(64, 96, 2), Residual(96))
            self.lat16 = cbr(64 + 96, 64, k=1)
            self.lat8 = cbr(48 + 64, 48, k=1)
            self.mix = nn.Sequential(cbr(48, 48), cbr(48, 48))
            self.head = nn.Conv2d(48, CHANNELS_PER_CLASS, 1)                 # the region, stride 8
            self.lat4 = cbr(24 + 48, FINE, k=1)
            self.mix4 = cbr(FINE, FINE)
            self.head4 = nn.Conv2d(FINE + 48, CHANNELS_PER_CLASS, 1)        # the cross, stride 4
            with torch.no_grad():
                for h in (self.head, self.head4):
                    h.bias.zero_()
                    h.bias[0] = SCORE_PRIOR_BIAS

        def forward(self, x):
            f4 = self.stem(x)
            f8 = self.s8(f4)
            f16 = self.s16(f8)
            f32 = self.s32(f16)
            up = nn.functional.interpolate(f32, size=f16.shape[-2:], mode="nearest")
            p16 = self.lat16(torch.cat([f16, up], 1))
            up = nn.functional.interpolate(p16, size=f8.shape[-2:], mode="nearest")
            p8 = self.mix(self.lat8(torch.cat([f8, up], 1)))
            region = self.head(p8)
            up = nn.functional.interpolate(p8, size=f4.shape[-2:], mode="nearest")
            fine = self.mix4(self.lat4(torch.cat([f4, up], 1)))
            return [region, self.head4(torch.cat([fine, up], 1))]

    def spread(cells, k: int):
        """(n, c, h, w) -> (n, c, k h, k w): cell (i, j) at (k i, k j), zeros elsewhere."""
        n, c, h, w = cells.shape
        rows = nn.functional.pad(cells.unsqueeze(-1), (0, k - 1)).view(n, c, h, w * k)
        return nn.functional.pad(rows.unsqueeze(3), (0, 0, 0, k - 1)).view(n, c, h * k, w * k)

    class Exported(nn.Module):
        """The graph shipped: per class the scores as local maxima, offsets in [-0.5, 1.5], sizes in cells,
        all on the OUT_STRIDE grid (a coarser class's offsets and sizes scaled to its cells)."""

        def __init__(self, net):
            super().__init__()
            self.net = net

        def forward(self, x):
            out = []
            for raw, stride in zip(self.net(x), STRIDES):
                score = torch.sigmoid(raw[:, 0:1])
                peak = score * (nn.functional.max_pool2d(score, 3, 1, 1) == score).float()
                k = stride // OUT_STRIDE
                cells = torch.cat([peak, k * offset(raw[:, 1:3], torch), k * torch.exp(raw[:, 3:5].clamp(-6, 6))], 1)
                out.append(spread(cells, k) if k > 1 else cells)
            return torch.cat(out, 1)

    return MarkNet(), Exported


def export(net, exported_cls, path: Path, threshold: float) -> None:
    """Write ``net`` as ONNX (opset 17, input 1 x 1 x IN_H x IN_W) with its arcflight metadata."""
    import onnx
    import torch

    was_training = net.training
    net.eval()
    torch.onnx.export(exported_cls(net), torch.zeros(1, 1, IN_H, IN_W), str(path), dynamo=False, opset_version=17,
                      input_names=["image"], output_names=["cells"])
    net.train(was_training)
    model = onnx.load(str(path))
    for k, v in {"arcflight.classes": ",".join(CLASSES), "arcflight.input": f"{IN_W}x{IN_H}",
                 "arcflight.stride": str(OUT_STRIDE), "arcflight.score_threshold": f"{threshold:.2f}",
                 "arcflight.nms_iou": str(NMS_IOU)}.items():
        model.metadata_props.add(key=k, value=v)
    onnx.save(model, str(path))


def set_threshold(path: Path, threshold: float) -> None:
    """Write the score threshold into a model's metadata."""
    import onnx

    model = onnx.load(str(path))
    for prop in model.metadata_props:
        if prop.key == "arcflight.score_threshold":
            prop.value = f"{threshold:.2f}"
    onnx.save(model, str(path))


def load_onnx_weights(net, path: Path) -> list:
    """Start from a shipped model: its convolutions (batch norms folded in by the export) into ``net``
    in graph order, each batch norm set to the identity; returns those batch norms (kept frozen while
    fine-tuning).  A model of the stride-8 layout (both classes on the 8-px grid, up to 2026-12-18) gives
    everything but the cross's fine branch: its head's region rows are the region head, its cross rows
    the cross head's weights on the upsampled stride-8 features (its sizes counted in
    cells of 4 px), the fine part starting at zero, so that the cross's scores start as that model's."""
    import onnx
    import torch
    from onnx import numpy_helper
    from torch import nn

    model = onnx.load(str(path))
    inits = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    weights = [(inits[n.input[1]], inits[n.input[2]] if len(n.input) > 2 else None)
               for n in model.graph.node if n.op_type == "Conv"]
    mods = list(net.modules())
    layers = []
    for k, m in enumerate(mods):
        if isinstance(m, nn.Conv2d):
            bn = mods[k + 1] if k + 1 < len(mods) and isinstance(mods[k + 1], nn.BatchNorm2d) else None
            layers.append((m, bn))
    if len(weights) == len(layers) - 3 and weights[-1][0].shape[0] == 2 * CHANNELS_PER_CLASS:
        weights = _from_stride8_layout(weights)
    if len(weights) != len(layers):
        raise SystemExit(f"{path}: {len(weights)} convolutions, this network has {len(layers)}")
    loaded = []
    with torch.no_grad():
        for (w, b), (conv, bn) in zip(weights, layers):
            if w is None:
                continue
            if tuple(w.shape) != tuple(conv.weight.shape):
                raise SystemExit(f"{path}: a convolution of shape {w.shape} where {tuple(conv.weight.shape)} belongs")
            conv.weight.copy_(torch.from_numpy(w.copy()))
            if bn is None:
                conv.bias.copy_(torch.from_numpy(b.copy()))
            else:
                bn.weight.fill_(1.0)
                bn.bias.copy_(torch.from_numpy(b.copy()) if b is not None else torch.zeros_like(bn.bias))
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
                loaded.append(bn)
    return loaded


def _from_stride8_layout(weights: list) -> list:
    """The stride-8 layout's convolutions as this network's (None: a layer it lacks, left as built)."""
    import numpy as np

    w, b = weights[-1]
    c = CHANNELS_PER_CLASS
    cross_w = np.zeros((c, FINE + w.shape[1], 1, 1), w.dtype)
    cross_w[:, FINE:] = w[c:]
    cross_b = b[c:] + np.array([0.0, 0.0, 0.0, math.log(2.0), math.log(2.0)], b.dtype)   # sizes: cells of 4 px
    return [*weights[:-1], (w[:c], b[:c]), (None, None), (None, None), (cross_w, cross_b)]
