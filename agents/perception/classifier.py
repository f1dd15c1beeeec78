"""Object classifier: a small CNN over fixed-size object crops, top-3 with open-set rejection.

Input per piece: a square crop around its segment, resized to CROP x CROP,
with 8 channels (RGB and the height above the floor, both zeroed outside the
segment's mask; the mask itself; the unmasked RGB around it) plus the log of its
metric size (the crop is scale-free; the size is not). The segmentation cuts
multi-coloured objects into pieces (a valve's wheel and body); the unmasked
context lets the network name a piece by the object it belongs to, and the
pipeline groups touching pieces of one name into one object.

Output: the learned classes plus internal ones: `robot_part` (pieces of the
working robot, handed to the robot), `monitor_robot` (the local monitoring
robot) and `background` (floor lifted by depth noise); none is ever reported as
an object. A piece is `unknown` when the explicit unknown output wins, when its best
learned-class softmax falls below the calibrated threshold, or when its logits lie
where no learned piece's do (`LogitDensity`): a softmax can be sure of a shape it
never saw (a teddy is "debris" at 0.95), its logits are still unlike any debris'. Nor is
its size: a teddy is taller and shorter than any debris pile, so a piece whose metric size
is implausible for the class it would be named is unknown too (`SizeDensity`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from agents.perception.segmentation import Segment
from agents.perception.weights import (
    DEFAULT_MODEL_DIR,
    WeightsError,
    load_card,
    load_into,
    load_state,
    remedy,
)

CROP = 32
CHANNELS = 8
SIZE_FEATURES = 3
ROBOT_PART = "robot_part"  # a piece of the working robot: goes to the robot
MONITOR_ROBOT = "monitor_robot"  # the local monitoring robot: not an object of the site
BACKGROUND = "background"  # a piece of floor lifted by depth noise: nothing
INTERNAL_CLASSES = (ROBOT_PART, MONITOR_ROBOT, BACKGROUND)
UNKNOWN = "unknown"
TOP_K = 3
LOCAL_NAME = "classifier_local"  # the local view's variant, trained on its renders as well
HEIGHT_SCALE = 0.25  # m per unit of the height channel
CROP_MARGIN = 0.15  # of the segment box's longer side, on each side
UNSEEN_LOG_DET = 1e6  # LogitDensity's log-determinant for a class it has no pieces of
MIN_SIZE_PIECES = 10  # SizeDensity: fewer pieces of a class fit no Gaussian of its size
SIZE_RIDGE = 1e-3  # added to each size covariance's diagonal (log units squared)


class ObjectClassifierNet(nn.Module):
    def __init__(self, n_outputs: int, width: int = 24) -> None:
        super().__init__()
        w = width

        def block(cin: int, cout: int, stride: int) -> nn.Sequential:
            return nn.Sequential(
                nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
                nn.BatchNorm2d(cout),
                nn.ReLU(),
            )

        # strided convolutions, no pooling: max-pool is slow on one CPU thread
        self.features = nn.Sequential(
            block(CHANNELS, w, 2),  # 16x16
            block(w, 2 * w, 2),  # 8x8
            block(2 * w, 3 * w, 1),
            block(3 * w, 4 * w, 2),  # 4x4
            nn.AdaptiveAvgPool2d(1),
            nn.Flatten(),
        )
        self.size_embed = nn.Sequential(nn.Linear(SIZE_FEATURES, 16), nn.ReLU())
        self.head = nn.Sequential(
            nn.Linear(4 * w + 16, 64), nn.ReLU(), nn.Dropout(0.2), nn.Linear(64, n_outputs)
        )

    def forward(self, crops: torch.Tensor, sizes: torch.Tensor) -> torch.Tensor:
        f = self.features(crops)
        return self.head(torch.cat([f, self.size_embed(sizes)], dim=1))


def size_features(size: tuple[float, float, float]) -> NDArray[np.float32]:
    return np.log(np.asarray(size, dtype=np.float32) + 0.01)


def crop_window(box: tuple[int, int, int, int], scale: float = 1.0) -> tuple[int, int, int]:
    """Square window (x0, y0, side) around a segment box, with the margin."""
    x0, y0, x1, y1 = box
    side = max(x1 - x0, y1 - y0)
    side = max(4, int(round(side * (1 + 2 * CROP_MARGIN) * scale)))
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return int(round(cx - side / 2)), int(round(cy - side / 2)), side


def make_crop(
    rgb: NDArray[np.uint8],
    heights: NDArray[np.floating],
    labels: NDArray[np.int32],
    label: int,
    window: tuple[int, int, int],
) -> NDArray[np.float32]:
    """(CHANNELS, CROP, CROP) network input of segment `label` in a square window.

    The window may leave the image (zero padding); `heights` is metres above
    the floor, NaN allowed.
    """
    x0, y0, side = window
    h, w = labels.shape
    ax0, ay0 = max(0, x0), max(0, y0)
    ax1, ay1 = min(w, x0 + side), min(h, y0 + side)
    # two images: OpenCV resizes at most 4 channels with INTER_AREA
    win = np.zeros((side, side, 4), dtype=np.float32)  # r, g, b, mask
    win_h = np.zeros((side, side), dtype=np.float32)
    if ax1 > ax0 and ay1 > ay0:
        sy, sx = slice(ay0 - y0, ay1 - y0), slice(ax0 - x0, ax1 - x0)
        win[sy, sx, :3] = rgb[ay0:ay1, ax0:ax1] * (1.0 / 255.0)
        win[sy, sx, 3] = labels[ay0:ay1, ax0:ax1] == label
        hh = heights[ay0:ay1, ax0:ax1]
        # NaN (no depth) to 0, then clipped to [0, 8]: np.nan_to_num and np.clip do the
        # same, at several times the cost on windows this small
        hh = np.where(np.isnan(hh), 0.0, hh) / HEIGHT_SCALE
        win_h[sy, sx] = np.minimum(np.maximum(hh, 0.0), 8.0)
    interp = cv2.INTER_AREA if side > CROP else cv2.INTER_LINEAR
    small = cv2.resize(win, (CROP, CROP), interpolation=interp)
    small_h = cv2.resize(win_h, (CROP, CROP), interpolation=interp)
    out = np.empty((CHANNELS, CROP, CROP), dtype=np.float32)
    m = small[..., 3]
    context = (small[..., :3] - 0.5).transpose(2, 0, 1)
    out[:3] = context * m
    out[3] = small_h * m
    out[4] = m
    out[5:8] = context
    return out


def make_crops(
    rgb: NDArray[np.uint8],
    heights: NDArray[np.floating],
    labels: NDArray[np.int32],
    segments: list[Segment],
) -> NDArray[np.float32]:
    out = np.empty((len(segments), CHANNELS, CROP, CROP), dtype=np.float32)
    for i, seg in enumerate(segments):
        out[i] = make_crop(rgb, heights, labels, seg.label, crop_window(seg.box))
    return out


@dataclass(frozen=True, slots=True)
class LogitDensity:
    """Class-conditional Gaussians over the network's logits, fitted on learned pieces.

    A piece's score is the best class's -2 log density (up to a constant): the
    Mahalanobis distance to that class's mean plus the log-determinant of its
    covariance. Above the calibrated threshold the piece is unfamiliar, so unknown.
    """

    means: NDArray[np.float64]  # (C, D): one mean per learned class
    precisions: NDArray[np.float64]  # (C, D, D): inverse covariances
    log_dets: NDArray[np.float64]  # (C,): log-determinants of the covariances
    threshold: float
    _factors: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # precision = L L^T, so the Mahalanobis term is |diff @ L|^2: one batched matmul
        object.__setattr__(self, "_factors", np.linalg.cholesky(self.precisions))

    def score(self, logits: NDArray[np.floating]) -> NDArray[np.float64]:
        diff = logits[None, :, :].astype(np.float64) - self.means[:, None, :]  # (C, N, D)
        w = diff @ self._factors
        return np.asarray(((w * w).sum(axis=2) + self.log_dets[:, None]).min(axis=0))

    @classmethod
    def fit(
        cls,
        logits: NDArray[np.floating],
        labels: NDArray[np.int64],
        n_classes: int,
        shrinkage: float = 0.3,
    ) -> LogitDensity:
        """Gaussians of `logits` (N, D) per label 0..n_classes-1; each covariance is
        shrunk towards the pooled one (a rare class has few pieces to estimate D x D)."""
        x = np.asarray(logits, dtype=np.float64)
        dim = x.shape[1]
        counts = np.bincount(labels, minlength=n_classes)[:n_classes]
        overall = x.mean(axis=0)
        means = np.stack(
            [x[labels == c].mean(axis=0) if counts[c] else overall for c in range(n_classes)]
        )
        resid = x - means[labels]
        pooled = resid.T @ resid / len(x)
        ridge = 1e-3 * np.eye(dim)
        covs = []
        for c in range(n_classes):
            r = resid[labels == c]
            own = r.T @ r / len(r) if len(r) > 1 else pooled
            covs.append((1 - shrinkage) * own + shrinkage * pooled + ridge)
        cov = np.stack(covs)
        log_dets = np.linalg.slogdet(cov)[1]
        # a class with no pieces (a tiny smoke-test render) must never make a piece familiar
        log_dets[counts == 0] = UNSEEN_LOG_DET
        return cls(means, np.linalg.inv(cov), log_dets, float("inf"))

    def to_card(self) -> dict[str, Any]:
        return {
            "means": self.means.tolist(),
            "precisions": self.precisions.tolist(),
            "log_dets": self.log_dets.tolist(),
        }

    @classmethod
    def from_card(cls, entry: dict[str, Any], n_classes: int, threshold: float) -> LogitDensity:
        means = np.asarray(entry["means"], dtype=np.float64)
        precisions = np.asarray(entry["precisions"], dtype=np.float64)
        log_dets = np.asarray(entry["log_dets"], dtype=np.float64)
        dim = means.shape[1] if means.ndim == 2 else -1
        if (
            means.shape != (n_classes, dim)
            or precisions.shape != (n_classes, dim, dim)
            or log_dets.shape != (n_classes,)
            or not np.isfinite(threshold)
            or not all(np.isfinite(a).all() for a in (means, precisions, log_dets))
        ):
            raise ValueError(
                f"logit density of shapes {means.shape}, {precisions.shape}, {log_dets.shape} "
                f"and threshold {threshold} does not fit {n_classes} classes (or is not finite)"
            )
        return cls(means, precisions, log_dets, threshold)


@dataclass(frozen=True, slots=True)
class SizeDensity:
    """Per learned class, a Gaussian over the size features (log length, width, height).

    The network sees the size, but a softmax must still pick some class: a teddy of debris
    colours comes out "debris" though no debris pile is that tall for its length. A piece
    whose squared Mahalanobis distance to its best class's size Gaussian exceeds that
    class's threshold is implausible, so unknown. Thresholds are per class (a debris pile's
    size is tight, a valve's pieces range from a spoke to the whole wheel).
    """

    means: NDArray[np.float64]  # (C, 3)
    precisions: NDArray[np.float64]  # (C, 3, 3)
    thresholds: NDArray[np.float64]  # (C,): squared Mahalanobis distance

    def distance(
        self, sizes: NDArray[np.floating], classes: NDArray[np.int64]
    ) -> NDArray[np.float64]:
        """Squared Mahalanobis distance of each piece's size features to its class's mean."""
        diff = np.asarray(sizes, dtype=np.float64) - self.means[classes]
        return np.asarray(np.einsum("ni,nij,nj->n", diff, self.precisions[classes], diff))

    def plausible(
        self, sizes: NDArray[np.floating], classes: NDArray[np.int64]
    ) -> NDArray[np.bool_]:
        return np.asarray(self.distance(sizes, classes) <= self.thresholds[classes])

    @classmethod
    def fit(
        cls,
        sizes: NDArray[np.floating],
        labels: NDArray[np.int64],
        n_classes: int,
        quantile: float,
    ) -> SizeDensity:
        """Gaussians of `sizes` (N, 3) per label 0..n_classes-1, each class's threshold at
        `quantile` of its own pieces' distances (1.0: the farthest; a class with fewer than
        MIN_SIZE_PIECES pieces admits every size: too few to say what is implausible)."""
        if not 0.0 < quantile <= 1.0:
            raise ValueError(f"size quantile {quantile} is not in (0, 1]")
        x = np.asarray(sizes, dtype=np.float64)
        means = np.zeros((n_classes, SIZE_FEATURES))
        covs = np.tile(np.eye(SIZE_FEATURES), (n_classes, 1, 1))
        thresholds = np.full(n_classes, np.inf)
        for c in range(n_classes):
            own = x[labels == c]
            if len(own) < MIN_SIZE_PIECES:
                continue
            means[c] = own.mean(axis=0)
            covs[c] = np.cov(own.T) + SIZE_RIDGE * np.eye(SIZE_FEATURES)
        density = cls(means, np.asarray(np.linalg.inv(covs), dtype=np.float64), thresholds)
        for c in range(n_classes):
            own = x[labels == c]
            if len(own) >= MIN_SIZE_PIECES:
                d = density.distance(own, np.full(len(own), c))
                thresholds[c] = float(np.quantile(d, quantile))
        return density

    def to_card(self) -> dict[str, Any]:
        return {
            "means": self.means.tolist(),
            "precisions": self.precisions.tolist(),
            # JSON has no infinity: a class that admits every size is written as null
            "thresholds": [float(t) if np.isfinite(t) else None for t in self.thresholds],
        }

    @classmethod
    def from_card(cls, entry: dict[str, Any], n_classes: int) -> SizeDensity:
        means = np.asarray(entry["means"], dtype=np.float64)
        precisions = np.asarray(entry["precisions"], dtype=np.float64)
        raw = entry["thresholds"]
        thresholds = np.array(
            [np.inf if t is None else float(t) for t in raw] if isinstance(raw, list) else [],
            dtype=np.float64,
        )
        k = SIZE_FEATURES
        if (
            means.shape != (n_classes, k)
            or precisions.shape != (n_classes, k, k)
            or thresholds.shape != (n_classes,)
            or not (np.isfinite(means).all() and np.isfinite(precisions).all())
            or np.isnan(thresholds).any()
            or (thresholds < 0).any()
        ):
            raise ValueError(
                f"size density of shapes {means.shape}, {precisions.shape}, {thresholds.shape} "
                f"does not fit {n_classes} classes (or is not finite, or a threshold is < 0)"
            )
        return cls(means, precisions, thresholds)


@dataclass(frozen=True, slots=True)
class Classification:
    names: list[tuple[str, float]]  # top-3 learned names, or [("unknown", 1.0)]
    internal: str | None  # an internal class (robot part, monitor robot, background) or None
    known_score: float  # best learned-class softmax (the open-set score)
    probabilities: NDArray[np.float32]  # over the learned classes, sums to 1
    best: str = ""  # most probable learned class, or UNKNOWN if the explicit unknown wins
    familiar: bool = True  # its logits and size lie where learned pieces' do

    @property
    def is_robot(self) -> bool:
        return self.internal == ROBOT_PART

    @property
    def is_object(self) -> bool:
        return self.internal is None


class ObjectClassifier:
    """The trained classifier with its classes and open-set threshold (from the model card)."""

    NAME = "classifier"

    def __init__(
        self, net: ObjectClassifierNet, card: dict[str, Any], camera: str = "wide"
    ) -> None:
        self.net = net.eval()
        self.card = card
        self.camera = camera
        self.classes: list[str] = list(card["classes"])
        self.internal: list[str] = list(card.get("internal_classes", [ROBOT_PART]))
        # an explicit `unknown` output, trained on exposed outliers (see training)
        self.explicit_unknown = bool(card.get("explicit_unknown", False))
        extra = [UNKNOWN] if self.explicit_unknown else []
        self.outputs: list[str] = [*self.classes, *self.internal, *extra]
        # the open-set threshold is calibrated per camera: the local view sees objects
        # closer and from the side, less confidently than the wide view from above
        by_camera = card.get("reject_threshold_by_camera", {})
        self.threshold = float(by_camera.get(camera, card.get("reject_threshold", 0.0)))
        self.temperature = float(card.get("temperature", 1.0))
        self.density = _density_of(card, camera)
        self.size_density = _size_density_of(card, camera)

    @classmethod
    def load(cls, model_dir: Path = DEFAULT_MODEL_DIR, camera: str = "wide") -> ObjectClassifier:
        """The camera's classifier: `classifier_local` for the local view when it exists
        (trained on local renders too), else `classifier`."""
        name = cls.NAME
        if camera == "local" and (Path(model_dir) / f"{LOCAL_NAME}.json").is_file():
            name = LOCAL_NAME
        card = load_card(model_dir, name)
        path = Path(model_dir) / f"{name}.pt"
        try:
            classes = list(card["classes"])
            width = int(card["architecture"]["width"])
            assert card["architecture"]["crop"] == CROP
            assert all(isinstance(c, str) for c in classes) and classes
            _density_of(card, camera)
            _size_density_of(card, camera)
        except (KeyError, TypeError, ValueError, AssertionError) as exc:
            raise WeightsError(
                f"{Path(model_dir) / (name + '.json')}: card's classes, architecture or "
                f"open set unusable ({exc!r}); {remedy(cls.NAME)}"
            ) from exc
        internal = list(card.get("internal_classes", [ROBOT_PART]))
        extra = 1 if card.get("explicit_unknown", False) else 0
        net = ObjectClassifierNet(len(classes) + len(internal) + extra, width=width)
        load_into(net, load_state(model_dir, name), path, name)
        return cls(net, card, camera)

    def logits(self, crops: NDArray[np.float32], sizes: NDArray[np.float32]) -> NDArray[np.float32]:
        if len(crops) == 0:
            return np.zeros((0, len(self.outputs)), dtype=np.float32)
        with torch.inference_mode():
            out = self.net(torch.from_numpy(crops), torch.from_numpy(sizes))
        return out.numpy()

    def classify(
        self, crops: NDArray[np.float32], sizes: NDArray[np.float32]
    ) -> list[Classification]:
        """One forward pass over all crops (N, CHANNELS, CROP, CROP) and sizes (N, 3)."""
        return self.decide(self.logits(crops, sizes), sizes)

    def decide(
        self, logits: NDArray[np.float32], sizes: NDArray[np.floating] | None = None
    ) -> list[Classification]:
        """Names from logits; `sizes` (N, 3) lets the size density judge too (None: not)."""
        n_cls = len(self.classes)
        full = _softmax(logits)
        known = _softmax(logits[:, :n_cls] / self.temperature)
        familiar = (
            self.density.score(logits) <= self.density.threshold
            if self.density is not None and len(logits)
            else np.ones(len(logits), dtype=bool)
        )
        if self.size_density is not None and sizes is not None and len(logits):
            best_learned = np.argmax(known, axis=1)
            familiar = familiar & self.size_density.plausible(sizes, best_learned)
        out = []
        for i in range(len(logits)):
            best = int(np.argmax(full[i]))
            internal = self.outputs[best] if best >= n_cls else None
            explicit = internal == UNKNOWN
            if explicit:
                internal = None
            score = float(known[i].max())
            top = self.classes[int(np.argmax(known[i]))]
            if self.explicit_unknown and logits[i, -1] > logits[i, :n_cls].max():
                top = UNKNOWN
            if explicit or score < self.threshold or not familiar[i]:
                names = [(UNKNOWN, 1.0)]
            else:
                order = np.argsort(-known[i])[:TOP_K]
                names = [(self.classes[j], float(known[i, j])) for j in order]
            probs = known[i].astype(np.float32)
            out.append(Classification(names, internal, score, probs, top, bool(familiar[i])))
        return out


def _density_of(card: dict[str, Any], camera: str) -> LogitDensity | None:
    """The card's logit density with this camera's threshold; None on cards without one."""
    entry = card.get("open_set", {}).get("logit_density")
    if entry is None:
        return None
    thresholds = entry["threshold_by_camera"]
    threshold = float(thresholds.get(camera, thresholds["wide"]))
    return LogitDensity.from_card(entry, len(card["classes"]), threshold)


def _size_density_of(card: dict[str, Any], camera: str) -> SizeDensity | None:
    """The card's size density if it was chosen for this camera's pieces, else None."""
    entry = card.get("open_set", {}).get("size_density")
    if entry is None or camera not in entry.get("cameras", ["wide"]):
        return None
    return SizeDensity.from_card(entry, len(card["classes"]))


def _softmax(x: NDArray[np.float32]) -> NDArray[np.float32]:
    e = np.exp(x - x.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)
