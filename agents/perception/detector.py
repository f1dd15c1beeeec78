"""Working-robot detector: a YOLO-style single-shot CNN over the RGB image.

The image is resized to INPUT_W x INPUT_H; a strided conv backbone ends in a
grid of cells (stride STRIDE), each predicting objectness and one box: the
centre as a sigmoid offset inside the cell, width and height as exp() of an
anchor. One class, `robot`. Boxes above the score threshold go through NMS.
Boxes come back in the caller's image pixels (x0, y0, x1, y1).
"""

from __future__ import annotations

import copy
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from agents.perception.weights import (
    DEFAULT_MODEL_DIR,
    WeightsError,
    load_card,
    load_into,
    load_state,
    remedy,
)

log = logging.getLogger(__name__)

INPUT_W, INPUT_H = 256, 192
STRIDE = 16
GRID_W, GRID_H = INPUT_W // STRIDE, INPUT_H // STRIDE
ANCHOR = 64.0  # px at input size; boxes are exp(t) * ANCHOR
MAX_LOG_SCALE = 2.5


class RobotDetectorNet(nn.Module):
    def __init__(self, width: int = 16) -> None:
        super().__init__()
        w = width

        def conv(cin: int, cout: int, stride: int) -> nn.Sequential:
            return nn.Sequential(
                nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
                nn.BatchNorm2d(cout),
                nn.LeakyReLU(0.1),
            )

        self.backbone = nn.Sequential(
            conv(3, w, 2),  # /2
            conv(w, 2 * w, 2),  # /4
            conv(2 * w, 2 * w, 1),
            conv(2 * w, 4 * w, 2),  # /8
            conv(4 * w, 4 * w, 1),
            conv(4 * w, 6 * w, 2),  # /16
            conv(6 * w, 6 * w, 1),
            conv(6 * w, 6 * w, 1),
        )
        self.head = nn.Conv2d(6 * w, 5, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, INPUT_H, INPUT_W) in [0, 1] -> (B, 5, GRID_H, GRID_W) raw outputs."""
        return self.head(self.backbone(images - 0.5))


def preprocess(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """(3, INPUT_H, INPUT_W) float input of one image of any size."""
    interp = cv2.INTER_AREA if rgb.shape[1] > INPUT_W else cv2.INTER_LINEAR
    small = cv2.resize(rgb, (INPUT_W, INPUT_H), interpolation=interp)
    return np.ascontiguousarray(small.transpose(2, 0, 1), dtype=np.float32) * (1.0 / 255.0)


def decode_boxes(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw (B, 5, GH, GW) -> scores (B, GH*GW) and boxes (B, GH*GW, 4) in input pixels."""
    b = raw.shape[0]
    gy, gx = torch.meshgrid(
        torch.arange(raw.shape[2], dtype=raw.dtype),
        torch.arange(raw.shape[3], dtype=raw.dtype),
        indexing="ij",
    )
    score = torch.sigmoid(raw[:, 0])
    cx = (gx + torch.sigmoid(raw[:, 1])) * STRIDE
    cy = (gy + torch.sigmoid(raw[:, 2])) * STRIDE
    bw = ANCHOR * torch.exp(raw[:, 3].clamp(-MAX_LOG_SCALE, MAX_LOG_SCALE))
    bh = ANCHOR * torch.exp(raw[:, 4].clamp(-MAX_LOG_SCALE, MAX_LOG_SCALE))
    boxes = torch.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], dim=-1)
    return score.reshape(b, -1), boxes.reshape(b, -1, 4)


def box_iou(a: NDArray[np.floating], b: NDArray[np.floating]) -> NDArray[np.float64]:
    """IoU matrix between (N, 4) and (M, 4) boxes (x0, y0, x1, y1)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def nms(boxes: NDArray[np.floating], scores: NDArray[np.floating], iou: float) -> list[int]:
    order = list(np.argsort(-scores))
    keep: list[int] = []
    while order:
        i = int(order.pop(0))
        keep.append(i)
        if order:
            ious = box_iou(boxes[i : i + 1], boxes[order])[0]
            order = [j for j, v in zip(order, ious, strict=True) if v < iou]
    return keep


@dataclass(frozen=True, slots=True)
class RobotDetection:
    box: tuple[float, float, float, float]  # x0, y0, x1, y1, image pixels
    score: float


class RobotDetector:
    NAME = "detector"

    def __init__(self, net: RobotDetectorNet, card: dict[str, Any]) -> None:
        self.net = net.eval()
        self.card = card
        self.score_threshold = float(card.get("score_threshold", 0.5))
        self.nms_iou = float(card.get("nms_iou", 0.4))
        self._inference: nn.Module | torch.jit.ScriptModule | None = None

    def _inference_net(self) -> nn.Module | torch.jit.ScriptModule:
        """The net frozen for inference (TorchScript, batch norms folded into the convs):
        5.3 instead of 6.9 ms CPU a frame on one thread, outputs within 3e-5 of the eager
        net's. Made on the first detection; the eager net where TorchScript fails."""
        if self._inference is None:
            try:
                # torch 2.13 marks TorchScript deprecated; torch.compile would need a C++
                # toolchain at start-up. Until TorchScript goes, the fallback is the eager net.
                with torch.inference_mode(), warnings.catch_warnings():
                    warnings.simplefilter("ignore", DeprecationWarning)
                    self._inference = torch.jit.freeze(
                        torch.jit.script(copy.deepcopy(self.net).eval())
                    )
            except (RuntimeError, AttributeError, torch.jit.Error) as exc:
                log.warning("detector stays eager, TorchScript failed: %s", exc)
                self._inference = self.net
        return self._inference

    @classmethod
    def load(cls, model_dir: Path = DEFAULT_MODEL_DIR) -> RobotDetector:
        card = load_card(model_dir, cls.NAME)
        try:
            arch = card["architecture"]
            width = int(arch["width"])
            assert (arch["input_w"], arch["input_h"], arch["stride"]) == (INPUT_W, INPUT_H, STRIDE)
        except (KeyError, TypeError, ValueError, AssertionError) as exc:
            raise WeightsError(
                f"{Path(model_dir) / 'detector.json'}: card lacks a matching architecture "
                f"({exc!r}); {remedy(cls.NAME)}"
            ) from exc
        net = RobotDetectorNet(width=width)
        load_into(net, load_state(model_dir, cls.NAME), Path(model_dir) / "detector.pt", cls.NAME)
        return cls(net, card)

    def detect(
        self, rgb: NDArray[np.uint8], score_threshold: float | None = None
    ) -> list[RobotDetection]:
        """Robot boxes in `rgb`'s pixels, best first."""
        return self.detect_batch(rgb[None], score_threshold)[0]

    def detect_batch(
        self, images: NDArray[np.uint8], score_threshold: float | None = None
    ) -> list[list[RobotDetection]]:
        thr = self.score_threshold if score_threshold is None else score_threshold
        h, w = images.shape[1:3]
        x = torch.from_numpy(np.stack([preprocess(im) for im in images]))
        with torch.inference_mode():
            scores, boxes = decode_boxes(self._inference_net()(x))
        sx, sy = w / INPUT_W, h / INPUT_H
        scale = np.array([sx, sy, sx, sy])
        out: list[list[RobotDetection]] = []
        for s, b in zip(scores.numpy(), boxes.numpy(), strict=True):
            sel = np.flatnonzero(s >= thr)
            dets: list[RobotDetection] = []
            if len(sel):
                bb = b[sel] * scale
                for k in nms(bb, s[sel], self.nms_iou):
                    x0, y0, x1, y1 = (float(v) for v in bb[k])
                    box = (max(0.0, x0), max(0.0, y0), min(float(w), x1), min(float(h), y1))
                    dets.append(RobotDetection(box, float(s[sel][k])))
            out.append(dets)
        return out
