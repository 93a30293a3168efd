"""yolo-vs's detector: a compact single-stage, YOLO-style mushroom detector, trained from scratch.

The thesis's baseline uses YOLOv5 trained on 200 annotated images.  YOLOv5 (ultralytics)
is neither installed nor downloadable here, so this is the same recipe at the scale of a
56x84 image and one class: a small conv backbone down to a stride-4 grid (14x21 cells,
the receptive field widened by two dilated layers so that a cap filling half the image is
seen whole), and per cell

    objectness logit, (t_x, t_y) -> sigmoid: the box centre within the cell,
    (t_w, t_h) -> anchor * exp(t): the box size in pixels.

Training targets (YOLOv1/v2 assignment): a box belongs to the cell holding its centre
(the larger box wins a shared cell).  Loss = BCE(objectness) averaged over all cells +
`box_weight` x MSE of (sigmoid(t_xy), t_wh) against the assigned box, over positive cells.
Decoding: sigmoid(objectness) >= `conf_threshold`, then torchvision.ops.nms at `nms_iou`.

`average_precision` computes the single-class AP at an IoU threshold (all-point
interpolation, as Pascal VOC 2010+/COCO's AP@0.5), for the held-out report.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from reap.ch6.models.servo import frames_tensor


class GridDetector(nn.Module):
    def __init__(self, spec: dict):
        super().__init__()
        self.spec = spec
        self.name = spec["name"]
        d = spec["detector"]
        layers, c_in = [], 3
        for c, s, dil in zip(d["channels"], d["strides"], d["dilations"]):
            layers += [
                nn.Conv2d(c_in, int(c), 3, stride=int(s), padding=int(dil), dilation=int(dil)),
                nn.LeakyReLU(0.1),
            ]
            c_in = int(c)
        self.backbone = nn.Sequential(*layers)
        self.head = nn.Conv2d(c_in, 5, 1)
        self.stride = int(np.prod(d["strides"]))
        self.anchor = float(d["anchor"])
        self.conf_threshold = float(d["conf_threshold"])
        self.nms_iou = float(d["nms_iou"])
        self.box_weight = float(d["box_weight"])
        self.image_shape = tuple(spec["image_shape"])
        with torch.no_grad():  # start with a low objectness prior, as YOLOv5 does
            self.head.bias[0].fill_(-4.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) -> raw (B, 5, gh, gw)."""
        return self.head(self.backbone(x))

    def grid_shape(self) -> tuple[int, int]:
        return (math.ceil(self.image_shape[1] / self.stride), math.ceil(self.image_shape[2] / self.stride))

    # ------------------------------------------------------------------ training
    def targets(self, boxes_per_image) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(obj (B, gh, gw), box targets (B, 4, gh, gw) as (off_x, off_y, log w/a, log h/a), mask)."""
        gh, gw = self.grid_shape()
        b = len(boxes_per_image)
        obj = torch.zeros(b, gh, gw)
        tgt = torch.zeros(b, 4, gh, gw)
        area = torch.zeros(b, gh, gw)
        for i, boxes in enumerate(boxes_per_image):
            for x0, y0, x1, y1 in np.asarray(boxes, np.float64).reshape(-1, 4):
                cx, cy, w, h = (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0
                gx = min(int(cx // self.stride), gw - 1)
                gy = min(int(cy // self.stride), gh - 1)
                if w * h <= area[i, gy, gx]:
                    continue
                area[i, gy, gx] = w * h
                obj[i, gy, gx] = 1.0
                tgt[i, :, gy, gx] = torch.tensor(
                    [cx / self.stride - gx, cy / self.stride - gy, math.log(w / self.anchor), math.log(h / self.anchor)]
                )
        return obj, tgt, obj.bool()

    def loss(self, images: torch.Tensor, boxes_per_image) -> tuple[torch.Tensor, dict]:
        raw = self(images)
        obj, tgt, mask = self.targets(boxes_per_image)
        obj_loss = F.binary_cross_entropy_with_logits(raw[:, 0], obj)
        if mask.any():
            pred = torch.cat([torch.sigmoid(raw[:, 1:3]), raw[:, 3:5]], dim=1).permute(0, 2, 3, 1)[mask]
            box_loss = F.mse_loss(pred, tgt.permute(0, 2, 3, 1)[mask])
        else:
            box_loss = raw.new_zeros(())
        total = obj_loss + self.box_weight * box_loss
        return total, {"obj": float(obj_loss.detach()), "box": float(box_loss.detach()), "total": float(total.detach())}

    # ------------------------------------------------------------------ inference
    def decode(
        self, raw: torch.Tensor, conf_threshold: float | None = None, nms_iou: float | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per image: boxes (k, 4) x_min y_min x_max y_max in pixels and scores (k,), after NMS."""
        conf = self.conf_threshold if conf_threshold is None else float(conf_threshold)
        iou = self.nms_iou if nms_iou is None else float(nms_iou)
        b, _, gh, gw = raw.shape
        gy, gx = torch.meshgrid(torch.arange(gh), torch.arange(gw), indexing="ij")
        score = torch.sigmoid(raw[:, 0])
        cx = (gx + torch.sigmoid(raw[:, 1])) * self.stride
        cy = (gy + torch.sigmoid(raw[:, 2])) * self.stride
        w = self.anchor * torch.exp(raw[:, 3].clamp(max=6.0))
        h = self.anchor * torch.exp(raw[:, 4].clamp(max=6.0))
        boxes = torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], dim=-1)
        # Imported here, not with the module: torchvision's import (its ops load torch._dynamo)
        # takes seconds, and every config check and servo job imports this module.
        from torchvision.ops import nms

        out = []
        for i in range(b):
            keep = score[i] >= conf
            bx, sc = boxes[i][keep], score[i][keep]
            kept = nms(bx, sc, iou)
            out.append((bx[kept].numpy(), sc[kept].numpy()))
        return out

    @torch.no_grad()
    def detect(self, images, conf_threshold: float | None = None, batch_size: int = 128):
        """Detections for frames (N, H, W, 3) uint8 (or one frame (H, W, 3))."""
        images = np.asarray(images)
        single = images.ndim == 3
        images = images[None] if single else images
        was = self.training
        self.eval()
        out = []
        try:
            for i in range(0, len(images), batch_size):
                out += self.decode(self(frames_tensor(images[i : i + batch_size])), conf_threshold)
        finally:
            self.train(was)
        return out[0] if single else out


def average_precision(detections, ground_truth, iou_threshold: float = 0.5) -> dict:
    """Single-class AP over images: detections [(boxes, scores)], ground_truth [boxes].

    Returns ap, and precision / recall of all detections given (i.e. at the threshold
    they were decoded with), with the counts.
    """
    from torchvision.ops import box_iou  # imported here: see GridDetector.decode

    scored, n_gt = [], 0
    for (boxes, scores), gt in zip(detections, ground_truth):
        gt = torch.as_tensor(np.asarray(gt, np.float32).reshape(-1, 4))
        n_gt += len(gt)
        order = np.argsort(-np.asarray(scores), kind="stable")
        taken = np.zeros(len(gt), bool)
        ious = box_iou(torch.as_tensor(np.asarray(boxes, np.float32).reshape(-1, 4)), gt).numpy() if len(gt) else None
        for j in order:
            hit = False
            if ious is not None and len(boxes):
                cand = np.where(~taken, ious[j], -1.0)
                k = int(np.argmax(cand))
                if cand[k] >= iou_threshold:
                    taken[k], hit = True, True
            scored.append((float(scores[j]), hit))
    scored.sort(key=lambda s: -s[0])
    hits = np.array([h for _, h in scored], bool)
    tp, fp = np.cumsum(hits), np.cumsum(~hits)
    recall = tp / max(n_gt, 1)
    precision = tp / np.maximum(tp + fp, 1)
    # All-point interpolation: area under the monotone precision envelope.
    mrec = np.concatenate([[0.0], recall, [recall[-1] if len(recall) else 0.0]])
    mpre = np.concatenate([[1.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    ap = float(np.sum((mrec[1:] - mrec[:-1]) * mpre[1:]))
    n_tp = int(hits.sum())
    return {
        "ap": ap if n_gt else float("nan"),
        "precision": n_tp / len(hits) if len(hits) else float("nan"),
        "recall": n_tp / n_gt if n_gt else float("nan"),
        "detections": len(hits),
        "ground_truth": n_gt,
        "true_positives": n_tp,
    }
