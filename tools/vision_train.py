"""Train the mark detector and export it: ``python -m tools.vision_train DATA [--out ground/vision/models]``.

Needs the optional ``train`` extra (``pip install -e '.[train]'``: torch, onnx); the ground
only needs onnxruntime to run the result.  The network and its export: tools/vision_model.py.

Data: a YOLO-format folder (``images/<split>/*.png|jpg``, ``labels/<split>/*.txt`` with
``class cx cy w h`` normalised, classes 0 region, 1 cross), e.g. from tools/vision_dataset.py.
``meta/<split>.json`` (written by that tool) adds ignored boxes; a lab's photos need none.
Frames of another size are letterboxed to the network's 640 x 480, as the runtime does.

Training: crops of 320 x 256 at a random scale (0.7-1.4) from the full-resolution frames
(mostly around a labelled object, some anywhere), flips, contrast, brightness, gamma, blur
and noise; an object cut by the crop to less than 60 % of its box is ignored, and a region
whose cross is not kept is ignored too (it is plain wood then).  Targets as CenterNet and
TTFNet set them: a Gaussian peak per object on its class's score map, on that class's grid (the
region's cells 8 px, the cross's 4 px: tools/vision_model.STRIDES; elliptical, sigma = 0.54 x the
box size / 6, zero loss weight over ignored boxes), the penalty-reduced focal loss
on the scores; the box learnt in the centre's cell and its two nearest neighbours (YOLOv5's
assignment, offsets in [-0.5, 1.5] of a cell) with a GIoU loss on the decoded box plus L1 on
the offsets and log sizes.  AdamW, one-cycle learning rate, one CPU thread by default
(``--threads``; on a shared machine one thread does the most work per CPU second).  ``--minutes M``
trains for M minutes of wall clock instead of a number of epochs (``--epochs`` is then the most):
the one-cycle schedule runs on the elapsed fraction of M (ground/vision/lr_schedule.py), so that the
learning rate has come down when the time is up however fast the shared machine lets it go.

Scoring: the threshold is the lowest at which each class keeps precision and recall >= 0.98 (issue 12's
aim) on ``val``, else the one with the best F1 there (ground.vision.evaluation.best_threshold);
``heldout`` is scored with it (precision, recall, mAP@0.5 per class), and all of it is written
to ``marks.json`` beside the model.

**Retraining on a lab's own photos**: label them in any YOLO tool (class 0 the marked
region, the square three cross sizes wide centred on the cross, clipped to the image; class 1
the cross), put them in ``images/train`` and ``labels/train`` (beside or instead of the
renders) with a few in ``images/val`` for the threshold, some in ``images/heldout`` for the
scores, then run ``nice -n 10 python -m tools.vision_train DATA`` (``--init
ground/vision/models/marks.onnx`` fine-tunes the shipped model instead of starting afresh).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from ground.vision.detector import CHANNELS_PER_CLASS, Detector, preprocess
from ground.vision.evaluation import best_threshold, load_split, match, summary
from ground.vision.lr_schedule import one_cycle_lr

from .vision_model import CLASSES, IN_H, IN_W, STRIDES, build_model, export, load_onnx_weights, offset, set_threshold

CROP_W, CROP_H = 320, 256
REGION, CROSS = 0, 1
MIN_KEPT = 0.6            # an object cut to less than this fraction of its box is ignored
GAUSS_ALPHA = 0.54        # TTFNet's Gaussian size factor
LAMBDA_GIOU, LAMBDA_L1 = 2.0, 1.0


def to_input(grey, labels, ignored):
    """A frame at the network's input size (uint8, letterboxed as the runtime does), boxes moved with it."""
    blob, scale, px, py = preprocess(grey, IN_W, IN_H)
    small = np.round(blob[0, 0] * 255.0).astype(np.uint8)

    def move(objs):
        return [(c, [b[0] * scale + px, b[1] * scale + py, b[2] * scale + px, b[3] * scale + py]) for c, b in objs]
    return small, move(labels), move(ignored)


def _inside(point, box) -> bool:
    return box[0] <= point[0] <= box[2] and box[1] <= point[1] <= box[3]


def _crop(grey, labels, ignored, rng):
    """A CROP_W x CROP_H crop at a random scale and place (mostly around a labelled object), flipped at random."""
    h, w = grey.shape
    z = float(np.exp(rng.uniform(np.log(0.7), np.log(1.4))))
    if labels and rng.random() < 0.7:
        _, b = labels[rng.integers(len(labels))]
        cx, cy = (b[0] + b[2]) / 2 * z + rng.normal(0, CROP_W / 5), (b[1] + b[3]) / 2 * z + rng.normal(0, CROP_H / 5)
        x0, y0 = cx - CROP_W / 2, cy - CROP_H / 2
    else:
        x0, y0 = rng.uniform(0, w * z - CROP_W), rng.uniform(0, h * z - CROP_H)
    scaled = cv2.resize(grey, None, fx=z, fy=z, interpolation=cv2.INTER_AREA if z < 1 else cv2.INTER_LINEAR)
    zy, zx = scaled.shape[0] / h, scaled.shape[1] / w
    x0 = int(np.clip(round(x0), 0, scaled.shape[1] - CROP_W))
    y0 = int(np.clip(round(y0), 0, scaled.shape[0] - CROP_H))
    img = scaled[y0:y0 + CROP_H, x0:x0 + CROP_W]
    fx, fy = rng.random() < 0.5, rng.random() < 0.5
    if fx:
        img = img[:, ::-1]
    if fy:
        img = img[::-1]

    def move(objs):
        out = []
        for c, b in objs:
            nb = [(b[0] + 0.5) * zx - 0.5 - x0, (b[1] + 0.5) * zy - 0.5 - y0,
                  (b[2] + 0.5) * zx - 0.5 - x0, (b[3] + 0.5) * zy - 0.5 - y0]
            cb = [max(nb[0], 0.0), max(nb[1], 0.0), min(nb[2], CROP_W - 1.0), min(nb[3], CROP_H - 1.0)]
            if cb[2] <= cb[0] or cb[3] <= cb[1]:
                continue
            frac = (cb[2] - cb[0]) * (cb[3] - cb[1]) / max((nb[2] - nb[0]) * (nb[3] - nb[1]), 1e-9)
            if fx:
                cb = [CROP_W - 1.0 - cb[2], cb[1], CROP_W - 1.0 - cb[0], cb[3]]
            if fy:
                cb = [cb[0], CROP_H - 1.0 - cb[3], cb[2], CROP_H - 1.0 - cb[1]]
            out.append((c, cb, frac))
        return out

    kept, cut = [], [(c, b) for c, b, _ in move(ignored)]
    moved = move(labels)
    crosses = [b for c, b, f in moved if c == CROSS and f >= MIN_KEPT]
    for c, b, f in moved:
        ok = f >= MIN_KEPT and (c != REGION or any(_inside(((x[0] + x[2]) / 2, (x[1] + x[3]) / 2), b) for x in crosses))
        (kept if ok else cut).append((c, b))
    return np.ascontiguousarray(img), kept, cut


def _photometric(img, rng):
    """Contrast, brightness, gamma, blur and noise (float32 in [0, 1])."""
    x = img.astype(np.float32)
    x = (x - 128.0) * rng.uniform(0.6, 1.4) + 128.0 + rng.uniform(-40, 40)
    x = 255.0 * (np.clip(x, 0, 255) / 255.0) ** rng.uniform(0.6, 1.6)
    if rng.random() < 0.3:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.4, 1.5))
    x += rng.normal(0, rng.uniform(0, 6), x.shape).astype(np.float32)
    return np.clip(x, 0, 255) / np.float32(255.0)


def targets(labels, ignored):
    """Per class, on its grid (STRIDES) over a CROP_W x CROP_H crop: (score targets (Gaussian peaks), loss
    weights (0 over its ignored boxes), box targets [cx, cy, w, h] in cells, their (row, col) cells): each
    object's box in its centre's cell and its two nearest."""
    return [_class_targets([b for k, b in labels if k == c], [b for k, b in ignored if k == c], stride)
            for c, stride in enumerate(STRIDES)]


def _class_targets(boxes, ignored, stride: int):
    rows, cols = CROP_H // stride, CROP_W // stride
    heat = np.zeros((rows, cols), np.float32)
    weight = np.ones_like(heat)
    box_t, box_idx = [], []
    gy, gx = np.mgrid[0:rows, 0:cols].astype(np.float32)
    for b in ignored:
        x0, y0, x1, y1 = [v / stride for v in b]
        weight[max(int(y0) - 1, 0):int(np.ceil(y1)) + 1, max(int(x0) - 1, 0):int(np.ceil(x1)) + 1] = 0.0
    for b in boxes:
        x0, y0, x1, y1 = [v / stride for v in b]
        cx, cy, bw, bh = (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, 0.25), max(y1 - y0, 0.25)
        i, j = min(int(cy), rows - 1), min(int(cx), cols - 1)
        sx, sy = max(0.5, GAUSS_ALPHA * bw / 6), max(0.5, GAUSS_ALPHA * bh / 6)
        heat = np.maximum(heat, np.exp(-(gx - j) ** 2 / (2 * sx ** 2) - (gy - i) ** 2 / (2 * sy ** 2)))
        heat[i, j] = 1.0
        weight[max(i - 1, 0):i + 2, max(j - 1, 0):j + 2] = 1.0   # an object's own peak is never ignored
        nj = j - 1 if cx - j < 0.5 else j + 1
        ni = i - 1 if cy - i < 0.5 else i + 1
        for ii, jj in ((i, j), (i, nj), (ni, j)):
            if 0 <= ii < rows and 0 <= jj < cols:
                box_t.append([cx - jj, cy - ii, bw, bh])
                box_idx.append([ii, jj])
    return heat, weight, np.array(box_t, np.float32).reshape(-1, 4), np.array(box_idx, np.int64).reshape(-1, 2)


def _giou(a, b, torch):
    """Generalised IoU of boxes [x0, y0, x1, y1] (N x 4 each)."""
    iw = (torch.minimum(a[:, 2], b[:, 2]) - torch.maximum(a[:, 0], b[:, 0])).clamp(min=0)
    ih = (torch.minimum(a[:, 3], b[:, 3]) - torch.maximum(a[:, 1], b[:, 1])).clamp(min=0)
    inter = iw * ih
    union = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]) + (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) - inter
    hull = (torch.maximum(a[:, 2], b[:, 2]) - torch.minimum(a[:, 0], b[:, 0])) * \
        (torch.maximum(a[:, 3], b[:, 3]) - torch.minimum(a[:, 1], b[:, 1]))
    return inter / union - (hull - union) / hull


def loss(raws, batch, torch) -> tuple:
    """(total, score part, box part) of a batch's network output (one raw map per class) against its targets
    (per sample, per class: :func:`targets`)."""
    focal, l_box, n_pos = raws[0].new_zeros(()), raws[0].new_zeros(()), 0.0
    for c, raw in enumerate(raws):
        pred = torch.sigmoid(raw[:, 0]).clamp(1e-4, 1 - 1e-4)
        heat = torch.from_numpy(np.stack([b[c][0] for b in batch]))
        weight = torch.from_numpy(np.stack([b[c][1] for b in batch]))
        pos = (heat == 1.0).float()
        neg = (1 - pos) * (1 - heat) ** 4
        focal = focal - ((pos * (1 - pred) ** 2 * torch.log(pred) + neg * pred ** 2 * torch.log(1 - pred)) * weight).sum()
        n_pos += float(pos.sum())
        cells = [(k, torch.from_numpy(b[c][3]), torch.from_numpy(b[c][2])) for k, b in enumerate(batch) if len(b[c][3])]
        if not cells:
            continue
        p = torch.cat([raw[k, 1:, idx[:, 0], idx[:, 1]].T for k, idx, _ in cells])
        t = torch.cat([bt for _, _, bt in cells])
        ii = torch.cat([idx[:, 0] for _, idx, _ in cells]).float()
        jj = torch.cat([idx[:, 1] for _, idx, _ in cells]).float()
        off = offset(p[:, :2], torch)
        size = torch.exp(p[:, 2:].clamp(-6, 6))
        cx, cy = jj + off[:, 0], ii + off[:, 1]
        box = torch.stack([cx - size[:, 0] / 2, cy - size[:, 1] / 2, cx + size[:, 0] / 2, cy + size[:, 1] / 2], 1)
        tcx, tcy = jj + t[:, 0], ii + t[:, 1]
        tbox = torch.stack([tcx - t[:, 2] / 2, tcy - t[:, 3] / 2, tcx + t[:, 2] / 2, tcy + t[:, 3] / 2], 1)
        l1 = torch.abs(off - t[:, :2]).sum() + torch.abs(p[:, 2:] - torch.log(t[:, 2:])).sum()
        l_box = l_box + LAMBDA_GIOU * (1.0 - _giou(box, tbox, torch)).sum() + LAMBDA_L1 * l1
    n_pos = max(n_pos, 1.0)
    l_score, l_box = focal / n_pos, l_box / n_pos
    return l_score + l_box, float(l_score.detach()), float(l_box.detach())


def evaluate(detector: Detector, frames, threshold: float | None = None):
    """Match the detector's boxes (at a low threshold) to the labels: per-class scores for metrics."""
    rows = []
    for grey, labels, ignored in frames:
        dets = detector.detect(grey, threshold=0.05 if threshold is None else threshold)
        rows.append(([(d.cls, d.score, d.box) for d in dets], labels, ignored))
    return match(rows, len(CLASSES))


def _val_line(net, exported_cls, val) -> str:
    """mAP@0.5 and P/R at the best threshold on ``val`` of the network as it is (exported, run by onnxruntime)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.onnx"
        export(net, exported_cls, path, 0.5)
        scores = evaluate(Detector(path), val)
    thr = best_threshold(scores)
    m = summary(scores, CLASSES, thr)
    per = "  ".join(f"{n} P {m['classes'][n]['precision']:.3f} R {m['classes'][n]['recall']:.3f} "
                    f"AP {m['classes'][n]['ap50']:.3f}" for n in CLASSES)
    return f"val mAP {m['map50']:.3f} at {thr:.2f}: {per}"


def train(data: Path, out: Path, epochs: int, batch_size: int, seed: int, init: Path | None = None,
          lr: float = 2e-3, eval_every: int = 10, threads: int = 1, minutes: float | None = None) -> dict:
    import torch

    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    rng = np.random.default_rng(seed)
    frames = [to_input(*f) for f in load_split(data, "train")]
    val = load_split(data, "val")
    print(f"train {len(frames)} frames, val {len(val)}", flush=True)
    net, exported_cls = build_model()
    frozen = load_onnx_weights(net, init) if init is not None else []
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=5e-4)
    steps = epochs * int(np.ceil(len(frames) / batch_size))
    sched = None if minutes else torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    t0, c0 = time.perf_counter(), time.process_time()
    budget_s = 60.0 * minutes if minutes else None
    history = []
    for epoch in range(epochs):
        if budget_s is not None and time.perf_counter() - t0 >= budget_s:
            break
        net.train()
        for bn in frozen:   # fine-tuning: the folded batch norms stay the identity
            bn.eval()
        order, sums = rng.permutation(len(frames)), np.zeros(3)
        seen = 0
        for s in range(0, len(order), batch_size):
            if budget_s is not None:
                frac = (time.perf_counter() - t0) / budget_s
                if frac >= 1.0:
                    break
                for g in opt.param_groups:
                    g["lr"] = one_cycle_lr(frac, lr)
            blobs, batch = [], []
            for k in order[s:s + batch_size]:
                img, labels, ignored = _crop(*frames[k], rng)
                blobs.append(_photometric(img, rng)[None])
                batch.append(targets(labels, ignored))
            total, l_score, l_box = loss(net(torch.from_numpy(np.stack(blobs))), batch, torch)
            opt.zero_grad()
            total.backward()
            opt.step()
            if sched is not None:
                sched.step()
            sums += np.array([float(total.detach()), l_score, l_box]) * len(blobs)
            seen += len(blobs)
        if not seen:
            break
        sums /= seen
        done = budget_s is not None and time.perf_counter() - t0 >= budget_s
        cut = f" (time up after {seen} frames)" if seen < len(frames) else ""
        line = (f"epoch {epoch + 1}/{epochs}{cut}  loss {sums[0]:.4f} (score {sums[1]:.4f}, box {sums[2]:.4f})  "
                f"{time.process_time() - c0:.0f} s CPU, {time.perf_counter() - t0:.0f} s")
        if val and ((epoch + 1) % eval_every == 0 or epoch + 1 == epochs or done):
            line += "\n  " + _val_line(net, exported_cls, val)
            out.mkdir(parents=True, exist_ok=True)
            torch.save(net.state_dict(), out / "marks.pt")   # the weights so far (not shipped)
        history.append(round(float(sums[0]), 4))
        print(line, flush=True)
        if done:
            break
    train_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    out.mkdir(parents=True, exist_ok=True)
    torch.save(net.state_dict(), out / "marks.pt")
    model_path = out / "marks.onnx"
    export(net, exported_cls, model_path, 0.5)
    report = {"init": init.name if init is not None else None,
              "parameters": int(sum(p.numel() for p in net.parameters())), "train_frames": len(frames),
              "epochs": len(history), "batch": batch_size, "lr": lr, "minutes": minutes, "crop": f"{CROP_W}x{CROP_H}",
              "train_s": round(train_s, 1), "train_cpu_s": round(cpu_s, 1), "threads": threads, "seed": seed,
              "loss": history}
    return score(data, model_path, report)


def score(data: Path, model_path: Path, report: dict) -> dict:
    """Choose the threshold on ``val``, score ``val`` and ``heldout``, write marks.json beside the model."""
    val, heldout = load_split(data, "val"), load_split(data, "heldout")
    threshold = best_threshold(evaluate(Detector(model_path), val)) if val else 0.5
    set_threshold(model_path, threshold)
    report = {"model": model_path.name, "model_bytes": model_path.stat().st_size, **report,
              "val_frames": len(val), "heldout_frames": len(heldout), "input": f"{IN_W}x{IN_H}",
              "classes": list(CLASSES)}
    for split, fr in (("val", val), ("heldout", heldout)):
        if fr:
            report[split] = summary(evaluate(Detector(model_path), fr), CLASSES, threshold)
    meta = data / "meta"
    report["data"] = {s: {k: v for k, v in json.loads((meta / f"{s}.json").read_text()).items() if k != "frames"}
                      if (meta / f"{s}.json").exists() else None for s in ("train", "val", "heldout")}
    (model_path.parent / "marks.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.vision_train", description=__doc__.split("\n\n")[0])
    ap.add_argument("data", type=Path, help="YOLO-format folder (images/, labels/, optional meta/)")
    ap.add_argument("--out", type=Path, default=Path("ground/vision/models"))
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--init", type=Path, help="fine-tune from this ONNX model (e.g. the shipped one)")
    ap.add_argument("--lr", type=float, default=2e-3, help="peak learning rate (one-cycle schedule)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch's CPU threads (default 1: on the loaded shared machine 2 threads spent over 3x the CPU "
                         "time of one on the same epoch, waiting for each other)")
    ap.add_argument("--eval-every", type=int, default=10, help="epochs between scores on val while training")
    ap.add_argument("--minutes", type=float,
                    help="train for this many minutes of wall clock (--epochs the most), the one-cycle schedule on the "
                         "elapsed time: on a shared machine the learning rate is down when the time is up")
    ap.add_argument("--score-only", action="store_true",
                    help="no training: choose the threshold of --out/marks.onnx on val and score it again")
    a = ap.parse_args(argv)
    if a.score_only:
        old = a.out / "marks.json"
        kept = {k: v for k, v in json.loads(old.read_text()).items()
                if k in ("init", "parameters", "train_frames", "epochs", "batch", "lr", "minutes", "crop", "train_s",
                         "train_cpu_s", "threads", "seed", "loss")} if old.exists() else {}
        report = score(a.data, a.out / "marks.onnx", kept)
    else:
        report = train(a.data, a.out, a.epochs, a.batch, a.seed, a.init, a.lr, a.eval_every, a.threads, a.minutes)
    print(json.dumps({k: report.get(k) for k in ("model_bytes", "train_s", "train_cpu_s")} | {
        s: {k: report[s][k] for k in ("precision", "recall", "map50")} for s in ("val", "heldout") if s in report}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
