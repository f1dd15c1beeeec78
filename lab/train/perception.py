"""Training and evaluation of the classifier and the robot detector on simulator renders.

Data comes from `lab.dataset.render_dataset` (labels from the
simulator's segmentation, which the monitors never see at run time). The
classifier learns from the pieces *our own* segmentation cuts out (so training
sees what run time sees), each labelled by the ground-truth instance that
covers most of it: a learned class, `robot_part`, or unlearned (held out of
training entirely; evaluation uses them as the unknowns). The detector learns
the robot's box from the segmentation's robot pixels.

`train_*` seed everything, show a tqdm bar on stderr, write `<name>.pt` and the
model card `<name>.json`, and return the card. `eval_*` render a fresh set
with a new seed and return the scores as one dict (the CLI prints it as JSON).
"""

from __future__ import annotations

import importlib
import math
import random
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch.nn import functional as nnf
from tqdm import tqdm

from agents.perception.classifier import (
    BACKGROUND,
    CHANNELS,
    CROP,
    INTERNAL_CLASSES,
    LOCAL_NAME,
    MONITOR_ROBOT,
    ROBOT_PART,
    UNKNOWN,
    Classification,
    LogitDensity,
    ObjectClassifier,
    ObjectClassifierNet,
    crop_window,
    make_crop,
)
from agents.perception.detector import (
    ANCHOR,
    GRID_H,
    GRID_W,
    INPUT_H,
    INPUT_W,
    STRIDE,
    RobotDetection,
    RobotDetector,
    RobotDetectorNet,
    box_iou,
    decode_boxes,
)
from agents.perception.floor import FloorModel
from agents.perception.pipeline import (
    FrameRejected,
    PerceptionParams,
    Pieces,
    WidePerception,
    cut_pieces,
    group_pieces,
    validate_frame,
)
from agents.perception.weights import WeightsError, load_card, save_model
from lab import seeds

# A training's own check (`eval_scenes` > 0 in train_*) renders a seed of the tune range and
# records it in the model card; `team eval` renders the eval range (lab.seeds).
#: Every n-th detector evaluation image has no robot in it (DESIGN §9).
ROBOT_FREE_EVERY = 5
TRAIN_THREADS = 1  # the machine is shared: two threads beside another busy process run slower


class LabelledInstance(Protocol):
    @property
    def instance_id(self) -> int: ...
    @property
    def cls(self) -> str: ...
    @property
    def learned(self) -> bool: ...


class LabelledScene(Protocol):
    @property
    def rgb(self) -> NDArray[np.uint8]: ...
    @property
    def depth(self) -> NDArray[np.float32]: ...
    @property
    def K(self) -> NDArray[np.float64]: ...  # noqa: N802
    @property
    def world_T_camera(self) -> NDArray[np.float64]: ...  # noqa: N802
    @property
    def seg(self) -> NDArray[np.int32]: ...
    @property
    def instances(self) -> Sequence[LabelledInstance]: ...
    @property
    def robot_box(self) -> tuple[float, float, float, float] | None: ...
    @property
    def robot_instance_ids(self) -> Sequence[int]: ...


def render_scenes(
    n_scenes: int,
    seed: int,
    *,
    include_unlearned: bool = True,
    width: int = 320,
    height: int = 240,
    cameras: tuple[str, ...] = ("wide",),
    robot_free_every: int = 0,
) -> Iterator[LabelledScene]:
    """Labelled renders from the simulator (lab.dataset), as the team file's wide camera
    takes them (its depth noise)."""
    dataset = importlib.import_module("lab.dataset")
    from lab.episodes import TeamSetup

    noise = TeamSetup.load().site.cameras["wide"].model.depth_noise
    yield from dataset.render_dataset(
        n_scenes,
        seed,
        include_unlearned=include_unlearned,
        width=width,
        height=height,
        cameras=cameras,
        depth_noise=noise,
        robot_free_every=robot_free_every,
    )


def training_scenes(n_wide: int, n_local: int, seed: int) -> Iterator[LabelledScene]:
    """Wide-camera renders, then local-camera ones (the local view runs the same classifier)."""
    yield from render_scenes(n_wide, seed)
    if n_local:
        yield from render_scenes(n_local, seed + 1, cameras=("local",))


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _progress(it: Iterable[Any], total: int | None, desc: str, enabled: bool) -> Iterable[Any]:
    return tqdm(it, total=total, desc=desc, file=sys.stderr, disable=not enabled, leave=False)


# --- classifier data ------------------------------------------------------------


@dataclass(slots=True)
class CropSet:
    crops: NDArray[np.float16]  # (N, CHANNELS, CROP, CROP)
    sizes: NDArray[np.float32]  # (N, 3) size features
    names: list[str]  # per crop: a class name, ROBOT_PART, or "unlearned:<cls>"
    scene: NDArray[np.int64]  # which scene each crop came from
    cameras: list[str] | None = None  # per crop: "wide" or "local" (None: all wide)

    def camera(self, i: int) -> str:
        return "wide" if self.cameras is None else self.cameras[i]

    def __len__(self) -> int:
        return len(self.names)


MIN_PURITY = 0.7  # of a segment's pixels from one ground-truth instance, or it is mixed
UNLEARNED = "unlearned:"


def segment_crops(
    scenes: Iterable[LabelledScene],
    *,
    params: PerceptionParams | None = None,
    jitter: int = 0,
    rng: np.random.Generator | None = None,
    progress: bool = True,
    total: int | None = None,
) -> CropSet:
    """Crops of every piece our segmentation finds, labelled by the ground truth under it.

    `jitter` > 0 adds that many extra crops per piece with a randomly shifted and
    scaled window (augmentation).
    """
    p = params or PerceptionParams()
    rng = rng or np.random.default_rng(0)
    crops: list[NDArray[np.float16]] = []
    sizes: list[NDArray[np.float32]] = []
    names: list[str] = []
    scene_ids: list[int] = []
    cameras: list[str] = []
    for k, sc in enumerate(_progress(scenes, total, "segmenting scenes", progress)):
        for crop, size, name in _scene_crops(sc, p, jitter, rng):
            crops.append(crop.astype(np.float16))
            sizes.append(size)
            names.append(name)
            scene_ids.append(k)
            cameras.append(str(getattr(sc, "camera", "wide")))
    return CropSet(
        crops=np.stack(crops) if crops else np.zeros((0, CHANNELS, CROP, CROP), np.float16),
        sizes=np.stack(sizes) if sizes else np.zeros((0, 3), np.float32),
        names=names,
        scene=np.asarray(scene_ids, dtype=np.int64),
        cameras=cameras,
    )


@dataclass(frozen=True, slots=True)
class _SceneFrame:
    stamp: float
    K: NDArray[np.float64]
    world_T_camera: NDArray[np.float64]
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]


def scene_pieces(sc: LabelledScene, p: PerceptionParams) -> tuple[Pieces, NDArray[np.int32]] | None:
    """The run-time front end on one scene, and the truth segmentation at work resolution."""
    frame = _SceneFrame(0.0, sc.K, sc.world_T_camera, sc.rgb, sc.depth)
    # the local view moves: it takes the floor from its pose, as it does at run time
    floor = FloorModel(mode="known_pose" if getattr(sc, "camera", "wide") == "local" else "ransac")
    try:
        pieces, _ = cut_pieces(validate_frame(frame, p), floor, p)
    except FrameRejected:
        return None
    truth = np.asarray(sc.seg)[:: pieces.stride, :: pieces.stride]
    return pieces, truth


def piece_labels(sc: LabelledScene, pieces: Pieces, truth: NDArray[np.int32]) -> list[str | None]:
    """Per piece: a learned class, an internal class, "unlearned:<cls>", or None (mixed)."""
    flat = truth.ravel()
    robot_ids = {int(i) for i in sc.robot_instance_ids}
    monitor_ids = {int(i) for i in getattr(sc, "local_robot_instance_ids", ())}
    by_id = {int(inst.instance_id): inst for inst in sc.instances}
    out: list[str | None] = []
    for s in pieces.segments:
        ids, counts = np.unique(flat[s.pixels], return_counts=True)
        j = int(np.argmax(counts))
        tid = int(ids[j])
        if counts[j] < MIN_PURITY * len(s.pixels):
            out.append(None)
        elif tid in robot_ids:
            out.append(ROBOT_PART)
        elif tid in monitor_ids:
            out.append(MONITOR_ROBOT)
        elif tid < 0:
            out.append(BACKGROUND)
        elif tid in by_id:
            inst = by_id[tid]
            out.append(inst.cls if inst.learned else UNLEARNED + inst.cls)
        else:
            out.append(None)  # something unlabelled
    return out


def _scene_crops(
    sc: LabelledScene, p: PerceptionParams, jitter: int, rng: np.random.Generator
) -> Iterator[tuple[NDArray[np.float32], NDArray[np.float32], str]]:
    got = scene_pieces(sc, p)
    if got is None:
        return
    pieces, truth = got
    for i, (s, name) in enumerate(
        zip(pieces.segments, piece_labels(sc, pieces, truth), strict=True)
    ):
        if name is None:
            continue
        size = pieces.sizes[i]
        yield pieces.crops[i], size, name
        for _ in range(jitter):
            x0, y0, side = crop_window(s.box, scale=float(rng.uniform(0.85, 1.2)))
            dx, dy = rng.integers(-side // 10, side // 10 + 1, size=2)
            win = (int(x0 + dx), int(y0 + dy), side)
            yield (
                make_crop(pieces.rgb, pieces.heights, pieces.segmentation.labels, s.label, win),
                size,
                name,
            )


# --- classifier training -------------------------------------------------------


def _augment_crops(x: torch.Tensor, sizes: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Random horizontal flips and per-crop brightness / colour gain inside the mask."""
    n = x.shape[0]
    flip = torch.rand(n, generator=gen) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(-1), x)
    gain = 1.0 + 0.15 * (torch.rand(n, 3, 1, 1, generator=gen) - 0.5)
    gain = gain * (1.0 + 0.3 * (torch.rand(n, 1, 1, 1, generator=gen) - 0.5))
    mask = x[:, 4:5]
    context = ((x[:, 5:8] + 0.5) * gain).clamp(0.0, 1.0) - 0.5
    return torch.cat([context * mask, x[:, 3:5], context], dim=1)


def _training_card(
    epochs: int, batch_size: int, lr: float, t_data: float, t_train: float
) -> dict[str, Any]:
    return {
        "epochs": epochs,
        "batch_size": batch_size,
        "lr": lr,
        "optimizer": "AdamW + OneCycle",
        "seconds_data": round(t_data, 1),
        "seconds_train": round(t_train, 1),
        "threads": TRAIN_THREADS,
    }


def _descend(loss: torch.Tensor, opt: torch.optim.Optimizer, sched: Any, bar: Any) -> None:
    """One optimiser step on a batch's loss, the schedule stepped, the bar told."""
    opt.zero_grad()
    loss.backward()
    opt.step()
    sched.step()
    bar.update(1)
    bar.set_postfix(loss=f"{loss.item():.3f}")


def _class_index(names: list[str], outputs: list[str]) -> NDArray[np.int64]:
    lookup = {n: i for i, n in enumerate(outputs)}
    return np.array([lookup.get(n, -1) for n in names], dtype=np.int64)


def train_classifier(
    out_dir: Path,
    *,
    n_scenes: int = 500,
    local_scenes: int = 0,
    name: str = "classifier",
    seed: int = 0,
    epochs: int = 10,
    batch_size: int = 128,
    lr: float = 3e-3,
    width: int = 24,
    jitter: int = 1,
    val_fraction: float = 0.15,
    target_learned_rejected: float = 0.08,
    outlier_classes: tuple[str, ...] = ("random_object",),
    eval_scenes: int = 150,
    eval_seed: int = seeds.TUNE.seed(),
    scenes: Iterable[LabelledScene] | None = None,
    crops: CropSet | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Render `n_scenes`, train, calibrate the open-set threshold, write `<name>.pt/.json`.

    The wide view's classifier (`classifier`) learns from wide renders only; the local
    view's (`name="classifier_local"`, `local_scenes=300`) from local renders as well.

    `outlier_classes`: unlearned classes used for outlier exposure (their pieces
    train an explicit `unknown` output); the other unlearned classes stay unseen,
    so evaluation on them is a fair open-set test.
    `crops` skips rendering (a CropSet made by `segment_crops` with the same seed).
    """
    torch.set_num_threads(TRAIN_THREADS)
    seed_everything(seed)
    t_start = time.time()
    if crops is None:
        source = training_scenes(n_scenes, local_scenes, seed) if scenes is None else scenes
        crops = segment_crops(
            source,
            jitter=jitter,
            rng=np.random.default_rng(seed),
            progress=progress,
            total=n_scenes + local_scenes,
        )
    data = crops
    t_data = time.time() - t_start
    classes = sorted(
        {n for n in data.names if n not in INTERNAL_CLASSES and not n.startswith(UNLEARNED)}
    )
    if not classes:
        raise RuntimeError("no learned objects in the rendered data")
    internal = list(INTERNAL_CLASSES)
    outputs = [*classes, *internal]
    outlier_names = {UNLEARNED + c for c in outlier_classes}
    outlier_classes = tuple(c for c in outlier_classes if UNLEARNED + c in set(data.names))
    if outlier_classes:
        # exposed outliers train an explicit `unknown` output; the other unlearned
        # classes stay unseen
        outputs.append(UNKNOWN)
    y_all, in_val, tr, va = _labels_and_split(data, outputs, outlier_names, val_fraction, seed)
    n_scenes_seen = int(data.scene.max()) + 1 if len(data) else 0
    is_outlier = np.array([n in outlier_names for n in data.names], dtype=bool)
    tr_out = np.flatnonzero(is_outlier & ~in_val)
    net = ObjectClassifierNet(len(outputs), width=width)
    counts = np.bincount(y_all[tr], minlength=len(outputs)).astype(np.float64)
    weights = torch.tensor(
        (counts.sum() / np.maximum(counts, 1.0) / len(outputs)) ** 0.5, dtype=torch.float32
    )
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * math.ceil(len(tr) / batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=max(1, steps))
    gen = torch.Generator().manual_seed(seed)
    X = torch.from_numpy(data.crops.astype(np.float32))
    S = torch.from_numpy(data.sizes)
    Y = torch.from_numpy(y_all)
    bar = tqdm(total=steps, desc="training classifier", file=sys.stderr, disable=not progress)
    for _epoch in range(epochs):
        net.train()
        perm = torch.from_numpy(tr)[torch.randperm(len(tr), generator=gen)]
        for i in range(0, len(perm), batch_size):
            idx = perm[i : i + batch_size]
            x = _augment_crops(X[idx], S[idx], gen)
            s = S[idx] + 0.03 * torch.randn(len(idx), 3, generator=gen)
            loss = nnf.cross_entropy(net(x, s), Y[idx], weight=weights, label_smoothing=0.05)
            _descend(loss, opt, sched, bar)
    bar.close()
    t_train = time.time() - t_start - t_data
    net.eval()
    card: dict[str, Any] = {
        "classes": classes,
        "internal_classes": internal,
        "explicit_unknown": bool(outlier_classes),
        "architecture": {
            "kind": "cnn",
            "crop": CROP,
            "channels": ["r", "g", "b", "height", "mask", "context r", "context g", "context b"],
            "width": width,
            "size_features": "log(length, width, height + 0.01 m)",
            "parameters": sum(p.numel() for p in net.parameters()),
        },
        "data": {
            "source": "lab.dataset.render_dataset",
            "n_scenes": n_scenes_seen,
            "wide_scenes": n_scenes if scenes is None else None,
            "local_scenes": local_scenes if scenes is None else None,
            "seed": seed,
            "seed_local": seed + 1,
            "crops_train": int(len(tr)),
            "crops_val": int(len(va)),
            "jitter_crops_per_piece": jitter,
            "per_class_train": {outputs[i]: int(c) for i, c in enumerate(counts)},
            "unlearned_used": (
                f"outlier exposure with {sorted(outlier_classes)} ({len(tr_out)} pieces); "
                "the other unlearned classes are never trained on"
                if outlier_classes
                else "none (unlearned pieces are never trained on)"
            ),
        },
        "training": _training_card(epochs, batch_size, lr, t_data, t_train),
    }
    # open-set threshold: a fraction `target_learned_rejected` of held-out learned object
    # pieces (never robot parts) fall below it
    clf = ObjectClassifier(net, {**card, "reject_threshold": 0.0})
    val_obj = va[y_all[va] < len(classes)]
    scores = _known_scores(clf, X[val_obj].numpy(), S[val_obj].numpy())
    by_camera: dict[str, float] = {}
    for cam in sorted({data.camera(int(i)) for i in val_obj}):
        mine = np.array([data.camera(int(i)) == cam for i in val_obj])
        by_camera[cam] = float(np.quantile(scores[mine], target_learned_rejected))
    card["reject_threshold"] = by_camera.get("wide", 0.0)
    card["reject_threshold_by_camera"] = by_camera
    card["open_set"] = {
        "score": OPEN_SET_SCORE,
        "outlier_classes": sorted(outlier_classes),
        "calibration": (
            f"{target_learned_rejected:.1%} quantile per camera on held-out learned pieces "
            "of the training seed"
        ),
    }
    obj_tr = tr[y_all[tr] < len(classes)]
    card["open_set"]["logit_density"] = fit_logit_density(
        ObjectClassifier(net, card), data, obj_tr, val_obj, y_all
    )
    _score_and_save(
        out_dir, name, ObjectClassifier(net, card), data, va, eval_scenes, eval_seed, progress
    )
    return card


def _score_and_save(
    out_dir: Path,
    name: str,
    clf: ObjectClassifier,
    data: CropSet,
    va: NDArray[np.int64],
    eval_scenes: int,
    eval_seed: int,
    progress: bool,
) -> None:
    """Score the classifier on the validation crops `va` and on a fresh render (if
    `eval_scenes`), writing weights and card (clf.card, updated) each time."""
    card = clf.card
    card["held_out"] = {
        "split": "scenes of the training seed held out from training",
        **_classifier_scores(clf, data.crops[va], data.sizes[va], [data.names[i] for i in va]),
    }
    save_model(out_dir, name, clf.net, card)
    if eval_scenes:
        cameras = ("local",) if name == LOCAL_NAME else ("wide",)
        fresh = eval_classifier(
            out_dir, n_scenes=eval_scenes, seed=eval_seed, cameras=cameras, progress=progress
        )
        card["held_out_eval"] = {"split": f"fresh render, seed {eval_seed}", **fresh}
        save_model(out_dir, name, clf.net, card)


def _labels_and_split(
    data: CropSet, outputs: list[str], outlier_names: set[str], val_fraction: float, seed: int
) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.int64], NDArray[np.int64]]:
    """Each crop's output index (exposed outliers are `unknown`; -1: not trained on), which
    crops validate, and the labelled training and validation crops. Validation takes whole
    scenes, so crops of one scene never sit on both sides."""
    y_all = _class_index([UNKNOWN if n in outlier_names else n for n in data.names], outputs)
    n_scenes = int(data.scene.max()) + 1 if len(data) else 0
    rng = np.random.default_rng(seed)
    val_scenes = set(
        rng.permutation(n_scenes)[: max(1, int(round(val_fraction * n_scenes)))].tolist()
    )
    in_val = np.array([s in val_scenes for s in data.scene], dtype=bool)
    learned = y_all >= 0
    return y_all, in_val, np.flatnonzero(learned & ~in_val), np.flatnonzero(learned & in_val)


DENSITY_SHRINKAGE = 0.3  # of each class's covariance towards the pooled one
DENSITY_QUANTILE = 0.97  # of held-out learned pieces within the threshold


def fit_logit_density(
    clf: ObjectClassifier,
    data: CropSet,
    fit: NDArray[np.int64],
    calibrate: NDArray[np.int64],
    labels: NDArray[np.int64],
) -> dict[str, Any]:
    """The card entry of the classifier's LogitDensity: Gaussians fitted on the logits of
    the learned-object crops `fit`, the threshold per camera at DENSITY_QUANTILE of the
    scores of the held-out learned-object crops `calibrate`."""

    density = LogitDensity.fit(
        _logits_batched(clf, data.crops, data.sizes, fit),
        labels[fit],
        len(clf.classes),
        shrinkage=DENSITY_SHRINKAGE,
    )
    scores = density.score(_logits_batched(clf, data.crops, data.sizes, calibrate))
    cameras = np.array([data.camera(int(i)) for i in calibrate])
    thresholds = {
        str(cam): float(np.quantile(scores[cameras == cam], DENSITY_QUANTILE))
        for cam in sorted(set(cameras.tolist()))
    }
    return {
        **density.to_card(),
        "threshold_by_camera": thresholds,
        "fitted_on": f"{len(fit)} learned-object crops of the training split",
        "calibration": (
            f"{DENSITY_QUANTILE:.0%} quantile per camera on {len(calibrate)} held-out "
            "learned-object crops of the training seed"
        ),
        "shrinkage": DENSITY_SHRINKAGE,
    }


def refit_logit_density(
    model_dir: Path,
    name: str = "classifier",
    *,
    val_fraction: float = 0.15,
    eval_scenes: int = 150,
    eval_seed: int = seeds.TUNE.seed(),
    progress: bool = True,
) -> dict[str, Any]:
    """Fit the LogitDensity of a trained classifier without training it again.

    Renders the card's training scenes once more (same seeds, jitter and scene split,
    checked against the card's scene count), fits as `train_classifier` does, and writes
    the card back with its held-out scores; the weights stay as they are.
    """
    torch.set_num_threads(TRAIN_THREADS)
    card = load_card(model_dir, name)
    info = card["data"]
    seed = int(info["seed"])
    wide = int(info.get("wide_scenes") or info["n_scenes"])
    local = int(info.get("local_scenes") or 0)
    data = segment_crops(
        training_scenes(wide, local, seed),
        jitter=int(info["jitter_crops_per_piece"]),
        rng=np.random.default_rng(seed),
        progress=progress,
        total=wide + local,
    )
    clf = ObjectClassifier.load(model_dir, "local" if name == LOCAL_NAME else "wide")
    outlier_names = {UNLEARNED + c for c in card["open_set"].get("outlier_classes", [])}
    y_all, _, tr, va = _labels_and_split(data, clf.outputs, outlier_names, val_fraction, seed)
    # The split is by scene, so the validation scenes are the training run's; the crops
    # may differ a little where the segmentation changed since (the card says by how much).
    scenes = int(data.scene.max()) + 1 if len(data) else 0
    if scenes != int(info["n_scenes"]):
        raise RuntimeError(
            f"{name}: the renders give {scenes} scenes, the card's training {info['n_scenes']}"
        )
    n_cls = len(clf.classes)
    card["open_set"]["logit_density"] = fit_logit_density(
        clf, data, tr[y_all[tr] < n_cls], va[y_all[va] < n_cls], y_all
    )
    card["open_set"]["score"] = OPEN_SET_SCORE
    # a rule `team tune classifier` chose went with the old density: it no longer holds
    for stale in ("tuned", "size_density"):
        card["open_set"].pop(stale, None)
    card["open_set"]["logit_density"]["refitted"] = (
        f"by `team train open-set` on the shipped weights, on today's crops of the training "
        f"scenes ({len(tr)} training / {len(va)} validation crops; the network was trained "
        f"on {info['crops_train']} / {info['crops_val']})"
    )
    clf = ObjectClassifier(clf.net, card, clf.camera)
    _score_and_save(model_dir, name, clf, data, va, eval_scenes, eval_seed, progress)
    return card


OPEN_SET_SCORE = (
    "unknown when the explicit unknown output wins (trained on the exposed outliers), when "
    "the max softmax over the learned classes is below the camera's threshold, or when the "
    "logits lie outside the learned classes' Gaussians (logit_density: the best class's "
    "-2 log density above the camera's threshold), or when the size is implausible for the "
    "best learned class (size_density, where the card has one: the squared Mahalanobis "
    "distance of the log size to that class's Gaussian above the class's threshold)"
)


def _known_scores(
    clf: ObjectClassifier, crops: NDArray[np.float32], sizes: NDArray[np.float32]
) -> NDArray[np.float64]:
    out = [c.known_score for c in _classify_batched(clf, crops, sizes)]
    return np.asarray(out, dtype=np.float64)


def _classify_batched(
    clf: ObjectClassifier, crops: NDArray[np.floating], sizes: NDArray[np.floating]
) -> list[Classification]:
    return clf.decide(_logits_batched(clf, crops, sizes), np.asarray(sizes, dtype=np.float32))


def _logits_batched(
    clf: ObjectClassifier,
    crops: NDArray[np.floating],
    sizes: NDArray[np.floating],
    idx: NDArray[np.int64] | None = None,
) -> NDArray[np.float32]:
    """The network's logits for the crops (those at `idx`), 512 at a time: the float32
    copy of a batch is made only for that batch."""
    rows = np.arange(len(crops)) if idx is None else idx
    parts = [
        clf.logits(
            np.ascontiguousarray(crops[rows[i : i + 512]], dtype=np.float32),
            np.ascontiguousarray(sizes[rows[i : i + 512]], dtype=np.float32),
        )
        for i in range(0, len(rows), 512)
    ]
    return np.concatenate(parts) if parts else np.zeros((0, len(clf.outputs)), np.float32)


def _classifier_scores(
    clf: ObjectClassifier,
    crops: NDArray[np.floating],
    sizes: NDArray[np.floating],
    names: list[str],
) -> dict[str, Any]:
    """DESIGN §9 classifier scores over labelled pieces.

    top-k over learned-object pieces: the true class among the k most probable
    learned classes (an object taken for an internal class is a miss; rejection
    as unknown is reported apart, in learned_rejected).
    unknown_rejected: unlearned pieces named `unknown` (taking one for the robot,
    the monitor robot or background is not a rejection); learned_rejected:
    learned pieces named `unknown`. internal_accuracy: robot parts handed to the
    robot, monitor-robot and background pieces recognised as such.
    """
    return _score(clf, _classify_batched(clf, crops, sizes), names)


def _score(
    clf: ObjectClassifier, results: list[Classification], names: list[str]
) -> dict[str, Any]:
    hits = np.zeros(3)
    n_learned = learned_rej = unk_rej = n_unk = 0
    internal_ok: dict[str, list[int]] = {c: [0, 0] for c in INTERNAL_CLASSES}
    per_class: dict[str, list[int]] = {c: [0, 0] for c in clf.classes}
    per_unknown: dict[str, list[int]] = {}
    for r, name in zip(results, names, strict=True):
        if name in internal_ok:
            internal_ok[name][0] += int(r.internal == name)
            internal_ok[name][1] += 1
            continue
        if name.startswith(UNLEARNED):
            n_unk += 1
            rejected = int(r.is_object and r.names[0][0] == UNKNOWN)
            unk_rej += rejected
            per_unknown.setdefault(name[len(UNLEARNED) :], [0, 0])
            per_unknown[name[len(UNLEARNED) :]][0] += rejected
            per_unknown[name[len(UNLEARNED) :]][1] += 1
            continue
        n_learned += 1
        # top-k ranks the learned classes whatever the open-set decision (which
        # learned_rejected reports); a piece taken for an internal class is a miss
        top = [clf.classes[k] for k in np.argsort(-r.probabilities)[:3]] if r.is_object else []
        learned_rej += int(r.is_object and r.names[0][0] == UNKNOWN)
        for k in range(3):
            hits[k] += int(name in top[: k + 1])
        # a class the network was not trained on (a smoke run's subset) scores as a miss
        counts = per_class.setdefault(name, [0, 0])
        counts[0] += int(bool(top) and top[0] == name)
        counts[1] += 1
    n = max(n_learned, 1)
    exposed = set(clf.card.get("open_set", {}).get("outlier_classes", []))
    held = [v for c, v in per_unknown.items() if c not in exposed]
    held_rej, held_n = sum(v[0] for v in held), sum(v[1] for v in held)
    return {
        "top1": float(hits[0] / n),
        "top2": float(hits[1] / n),
        "top3": float(hits[2] / n),
        "per_class": {c: (v[0] / v[1] if v[1] else None) for c, v in per_class.items()},
        # the headline counts only unlearned classes the classifier never saw, not even
        # as exposed outliers (the card's open_set.outlier_classes)
        "unknown_rejected": held_rej / held_n if held_n else None,
        "unknown_rejected_all": unk_rej / n_unk if n_unk else None,
        "unknown_rejected_per_class": {c: v[0] / v[1] for c, v in sorted(per_unknown.items())},
        "unknown_classes_held_out": sorted(c for c in per_unknown if c not in exposed),
        "learned_rejected": learned_rej / n,
        "internal_accuracy": {c: (v[0] / v[1] if v[1] else None) for c, v in internal_ok.items()},
        "n_learned": n_learned,
        "n_unknown": n_unk,
        "n_internal": {c: v[1] for c, v in internal_ok.items()},
    }


def eval_classifier(
    model_dir: Path,
    *,
    n_scenes: int = 150,
    seed: int = seeds.EVAL.seed(),
    scenes: Iterable[LabelledScene] | None = None,
    cameras: tuple[str, ...] = ("wide",),
    progress: bool = True,
) -> dict[str, Any]:
    """Scores of the shipped classifier on a fresh render (a seed training never used).

    The headline numbers are per object, as the wide view reports them: the
    pieces of each frame are classified in one batch and grouped
    (`group_pieces`); each ground-truth object is scored by the biggest group
    made mostly of it (purity >= MIN_PURITY). Objects with no such group (cut
    away as floor, taken for the robot) are counted in `objects_missed`, not in
    the top-k. `pieces` holds the same scores per piece, before grouping.
    """
    torch.set_num_threads(TRAIN_THREADS)
    clf = ObjectClassifier.load(model_dir, cameras[0])
    p = PerceptionParams()
    source = render_scenes(n_scenes, seed, cameras=cameras) if scenes is None else scenes
    group_cls: list[Classification] = []
    group_names: list[str] = []
    piece_cls: list[Classification] = []
    piece_names: list[str] = []
    missed = 0
    missed_learned = 0
    n_seen = 0
    for sc in _progress(source, n_scenes, "evaluating classifier", progress):
        n_seen += 1
        got = scene_pieces(sc, p)
        if got is None:
            continue
        pieces, truth = got
        classes = clf.classify(pieces.crops, pieces.sizes)
        for c, name in zip(classes, piece_labels(sc, pieces, truth), strict=True):
            if name is not None:
                piece_cls.append(c)
                piece_names.append(name)
        flat = truth.ravel()
        best: dict[int, tuple[int, Classification]] = {}
        for g in group_pieces(pieces, classes, clf.classes, clf.threshold):
            ids, counts = np.unique(flat[g.pixels], return_counts=True)
            j = int(np.argmax(counts))
            if (
                counts[j] >= MIN_PURITY * len(g.pixels)
                and len(g.pixels) > best.get(int(ids[j]), (0, g.classification))[0]
            ):
                best[int(ids[j])] = (len(g.pixels), g.classification)
        for inst in sc.instances:
            name = inst.cls if inst.learned else UNLEARNED + inst.cls
            if int(inst.instance_id) in best:
                group_cls.append(best[int(inst.instance_id)][1])
                group_names.append(name)
            elif inst.visible_px * (1.0 / pieces.stride**2) >= 4 * p.min_object_pixels:
                missed += 1
                missed_learned += int(inst.learned)
    out = _score(clf, group_cls, group_names)
    # DESIGN §9: a learned object the segmentation missed is a classifier error (the wide
    # view names nothing there); the share over segmented objects alone is kept beside.
    segmented = {k: out[k] for k in ("top1", "top2", "top3")}
    scale = out["n_learned"] / max(out["n_learned"] + missed_learned, 1)
    out.update({k: v * scale for k, v in segmented.items()})
    return {
        **out,
        "segmented_only": segmented,
        "objects_missed": missed,
        "learned_objects_missed": missed_learned,
        "pieces": _score(clf, piece_cls, piece_names),
        "n_scenes": n_seen,
        "cameras": list(cameras),
        "seed": seed,
    }


# --- detector data and training -----------------------------------------------------


@dataclass(slots=True)
class DetectorSet:
    images: NDArray[np.uint8]  # (N, INPUT_H, INPUT_W, 3)
    boxes: NDArray[np.float32]  # (N, 4) at input size, NaN where no robot is in view
    sizes: NDArray[np.int64]  # (N, 2) original width, height

    def __len__(self) -> int:
        return len(self.images)


def detector_samples(
    scenes: Iterable[LabelledScene], *, progress: bool = True, total: int | None = None
) -> DetectorSet:
    images, boxes, sizes = [], [], []
    for sc in _progress(scenes, total, "rendering detector set", progress):
        h, w = sc.rgb.shape[:2]
        interp = cv2.INTER_AREA if w > INPUT_W else cv2.INTER_LINEAR
        images.append(cv2.resize(sc.rgb, (INPUT_W, INPUT_H), interpolation=interp))
        b = sc.robot_box
        if b is None:
            boxes.append(np.full(4, np.nan, np.float32))
        else:
            sx, sy = INPUT_W / w, INPUT_H / h
            boxes.append(np.array([b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy], np.float32))
        sizes.append((w, h))
    return DetectorSet(
        np.stack(images), np.stack(boxes), np.asarray(sizes, dtype=np.int64).reshape(-1, 2)
    )


def _detector_targets(boxes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per image: the responsible cell's flat index (-1: none) and its box targets."""
    has = torch.isfinite(boxes).all(dim=1)
    cx = (boxes[:, 0] + boxes[:, 2]) / 2
    cy = (boxes[:, 1] + boxes[:, 3]) / 2
    gx = torch.nan_to_num(cx / STRIDE).floor().clamp(0, GRID_W - 1)
    gy = torch.nan_to_num(cy / STRIDE).floor().clamp(0, GRID_H - 1)
    cell = torch.where(has, (gy * GRID_W + gx).long(), torch.full_like(gx, -1).long())
    return cell, has, torch.nan_to_num(boxes)


def _giou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    x0 = torch.maximum(a[:, 0], b[:, 0])
    y0 = torch.maximum(a[:, 1], b[:, 1])
    x1 = torch.minimum(a[:, 2], b[:, 2])
    y1 = torch.minimum(a[:, 3], b[:, 3])
    inter = (x1 - x0).clamp(min=0) * (y1 - y0).clamp(min=0)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a + area_b - inter
    iou = inter / union.clamp(min=1e-6)
    cw = torch.maximum(a[:, 2], b[:, 2]) - torch.minimum(a[:, 0], b[:, 0])
    ch = torch.maximum(a[:, 3], b[:, 3]) - torch.minimum(a[:, 1], b[:, 1])
    hull = (cw * ch).clamp(min=1e-6)
    return iou - (hull - union) / hull


def detector_loss(raw: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Objectness BCE over all cells + (1 - GIoU) and L1 on the responsible cell's box."""
    b = raw.shape[0]
    cell, has, tgt = _detector_targets(boxes)
    obj = raw[:, 0].reshape(b, -1)
    target = torch.zeros_like(obj)
    rows = torch.nonzero(has).squeeze(1)
    target[rows, cell[rows]] = 1.0
    loss = nnf.binary_cross_entropy_with_logits(obj, target, reduction="sum") / b
    if len(rows):
        _, pred = decode_boxes(raw)
        pb = pred[rows, cell[rows]]
        tb = tgt[rows]
        loss = loss + 5.0 * (1.0 - _giou(pb, tb)).mean()
        flat = raw.reshape(b, 5, -1)[rows, :, cell[rows]]  # (R, 5)
        w = (tb[:, 2] - tb[:, 0]).clamp(min=1.0)
        h = (tb[:, 3] - tb[:, 1]).clamp(min=1.0)
        log_wh = torch.stack([torch.log(w / ANCHOR), torch.log(h / ANCHOR)], dim=1)
        loss = loss + nnf.smooth_l1_loss(flat[:, 3:5], log_wh)
    return loss


def _augment_images(
    x: torch.Tensor, boxes: torch.Tensor, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    n = x.shape[0]
    flip = torch.rand(n, generator=gen) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(-1), x)
    flipped = torch.stack(
        [INPUT_W - boxes[:, 2], boxes[:, 1], INPUT_W - boxes[:, 0], boxes[:, 3]], dim=1
    )
    boxes = torch.where(flip[:, None], flipped, boxes)
    gain = 1.0 + 0.3 * (torch.rand(n, 1, 1, 1, generator=gen) - 0.5)
    tint = 1.0 + 0.1 * (torch.rand(n, 3, 1, 1, generator=gen) - 0.5)
    return (x * gain * tint).clamp(0.0, 1.0), boxes


def train_detector(
    out_dir: Path,
    *,
    n_scenes: int = 1000,
    seed: int = 0,
    epochs: int = 30,
    batch_size: int = 32,
    lr: float = 3e-3,
    width: int = 16,
    val_fraction: float = 0.1,
    eval_scenes: int = 200,
    eval_seed: int = seeds.TUNE.seed(),
    scenes: Iterable[LabelledScene] | None = None,
    samples: DetectorSet | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Render `n_scenes`, train, write detector.pt/.json (`samples` skips rendering)."""
    torch.set_num_threads(TRAIN_THREADS)
    seed_everything(seed)
    t_start = time.time()
    if samples is None:
        source = render_scenes(n_scenes, seed) if scenes is None else scenes
        samples = detector_samples(source, progress=progress, total=n_scenes)
    data = samples
    t_data = time.time() - t_start
    n = len(data)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    n_val = max(1, int(round(val_fraction * n))) if n > 1 else 0
    va, tr = perm[:n_val], perm[n_val:]
    net = RobotDetectorNet(width=width)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * math.ceil(len(tr) / batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=max(1, steps))
    gen = torch.Generator().manual_seed(seed)
    X = torch.from_numpy(data.images)  # uint8 NHWC; converted per batch
    B = torch.from_numpy(data.boxes)
    bar = tqdm(total=steps, desc="training detector", file=sys.stderr, disable=not progress)
    for _epoch in range(epochs):
        net.train()
        order = torch.from_numpy(tr)[torch.randperm(len(tr), generator=gen)]
        for i in range(0, len(order), batch_size):
            idx = order[i : i + batch_size]
            x = X[idx].permute(0, 3, 1, 2).float() / 255.0
            x, bx = _augment_images(x, B[idx], gen)
            loss = detector_loss(net(x), bx)
            _descend(loss, opt, sched, bar)
    bar.close()
    t_train = time.time() - t_start - t_data
    net.eval()
    card: dict[str, Any] = {
        "classes": ["robot"],
        "architecture": {
            "kind": "yolo-style single-shot, one anchor per cell",
            "input_w": INPUT_W,
            "input_h": INPUT_H,
            "stride": STRIDE,
            "anchor_px": ANCHOR,
            "width": width,
            "parameters": sum(p.numel() for p in net.parameters()),
        },
        "score_threshold": 0.5,
        "nms_iou": 0.4,
        "data": {
            "source": "lab.dataset.render_dataset",
            "n_scenes": n,
            "seed": seed,
            "images_train": int(len(tr)),
            "images_val": int(len(va)),
            "with_robot": int(np.isfinite(data.boxes).all(axis=1).sum()),
        },
        "training": _training_card(epochs, batch_size, lr, t_data, t_train),
    }
    det = RobotDetector(net, card)
    card["held_out"] = {
        "split": "images of the training seed held out from training",
        **_detector_scores(det, data.images[va], data.boxes[va], data.sizes[va]),
    }
    save_model(out_dir, RobotDetector.NAME, net, card)
    if eval_scenes:
        fresh = eval_detector(out_dir, n_scenes=eval_scenes, seed=eval_seed, progress=progress)
        card["held_out_eval"] = {"split": f"fresh render, seed {eval_seed}", **fresh}
        save_model(out_dir, RobotDetector.NAME, net, card)
    return card


def _detector_scores(
    det: RobotDetector,
    images: NDArray[np.uint8],
    boxes: NDArray[np.float32],
    sizes: NDArray[np.int64],
) -> dict[str, Any]:
    """mean IoU of the best box with the true one (0 if none) and VOC all-point AP@0.5.

    `images` are at input size and `boxes` in input pixels; the detector's boxes come
    back in the pixels of what it was given, so the two compare directly.
    """
    del sizes  # boxes are compared at input size; IoU does not depend on the scale
    ious: list[float] = []
    scored: list[tuple[float, bool]] = []
    n_gt = 0
    for i in range(0, len(images), 64):
        batch = det.detect_batch(images[i : i + 64], score_threshold=0.05)
        for dets, gt in zip(batch, boxes[i : i + 64], strict=True):
            has = bool(np.isfinite(gt).all())
            n_gt += int(has)
            if has:
                best = [d for d in dets if d.score >= det.score_threshold][:1]
                ious.append(
                    float(box_iou(np.array([best[0].box]), gt[None])[0, 0]) if best else 0.0
                )
            matched = False
            for d in dets:
                tp = has and not matched and box_iou(np.array([d.box]), gt[None])[0, 0] >= 0.5
                matched = matched or tp
                scored.append((d.score, tp))
    scored.sort(key=lambda s: -s[0])
    tps = np.cumsum([s[1] for s in scored]) if scored else np.zeros(0)
    fps = np.cumsum([not s[1] for s in scored]) if scored else np.zeros(0)
    ap = 0.0
    if n_gt and len(scored):
        recall = tps / n_gt
        precision = tps / np.maximum(tps + fps, 1)
        mrec = np.concatenate([[0.0], recall, [1.0]])
        mpre = np.concatenate([[1.0], precision, [0.0]])
        mpre = np.maximum.accumulate(mpre[::-1])[::-1]
        ap = float(np.sum((mrec[1:] - mrec[:-1]) * mpre[1:]))
    return {
        "mean_iou": float(np.mean(ious)) if ious else None,
        "map50": ap,
        "n_images": int(len(images)),
        "n_with_robot": n_gt,
    }


def eval_detector(
    model_dir: Path,
    *,
    n_scenes: int = 200,
    seed: int = seeds.EVAL.seed(),
    scenes: Iterable[LabelledScene] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Robot boxes on a fresh render: as the wide view reports them, and the detector's own.

    `mean_iou` / `map50`: the box the pipeline publishes (the detector's box snapped
    to the robot's pieces, `refine_robot_box`; needs the classifier of `model_dir`).
    `detector_only`: the same scores of the network's boxes alone.
    """
    torch.set_num_threads(TRAIN_THREADS)
    det = RobotDetector.load(model_dir)
    try:
        perception: WidePerception | None = WidePerception(ObjectClassifier.load(model_dir), det)
    except WeightsError:  # a detector trained alone: only its own boxes can be scored
        perception = None
    source = (
        render_scenes(n_scenes, seed, robot_free_every=ROBOT_FREE_EVERY)
        if scenes is None
        else scenes
    )
    raw: list[tuple[list[RobotDetection], NDArray[np.float32]]] = []
    refined: list[tuple[list[RobotDetection], NDArray[np.float32]]] = []
    for k, sc in enumerate(_progress(source, n_scenes, "evaluating detector", progress)):
        box = sc.robot_box
        gt = np.full(4, np.nan, np.float32) if box is None else np.array(box, np.float32)
        dets = det.detect(sc.rgb, score_threshold=0.05)
        raw.append((dets, gt))
        if perception is None:
            continue
        frame = _SceneFrame(float(k), sc.K, sc.world_T_camera, sc.rgb, sc.depth)
        try:
            per = perception.perceive(frame)
        except FrameRejected:
            refined.append((dets, gt))
            continue
        # What the wide view publishes: its robot's box, or nothing when it has no robot.
        published = (
            [RobotDetection(per.robot.box, per.robot.score)] if per.robot is not None else []
        )
        refined.append((published, gt))
    min_score = PerceptionParams().robot_min_score  # the pipeline takes its best box above this
    alone = _box_scores(raw, min_score)
    out = _box_scores(refined, min_score) if perception is not None else alone
    return {
        **out,
        "raw_mean_iou": alone["mean_iou"],
        "raw_map50": alone["map50"],
        "robot_free_images": out["n_images"] - out["n_with_robot"],
        "refined_by_pieces": perception is not None,
        "detector_only": alone,
        "n_scenes": len(raw),
        "seed": seed,
    }


def _box_scores(
    frames: list[tuple[list[RobotDetection], NDArray[np.float32]]], threshold: float
) -> dict[str, Any]:
    """mean IoU of the best box (above `threshold`) with the true one (0 if none), AP@0.5."""
    ious: list[float] = []
    scored: list[tuple[float, bool]] = []
    n_gt = 0
    for dets, gt in frames:
        has = bool(np.isfinite(gt).all())
        n_gt += int(has)
        if has:
            best = [d for d in dets if d.score >= threshold][:1]
            iou = box_iou(np.array([best[0].box]), gt[None])[0, 0] if best else 0.0
            ious.append(float(iou))
        matched = False
        for d in dets:
            tp = has and not matched and box_iou(np.array([d.box]), gt[None])[0, 0] >= 0.5
            matched = matched or bool(tp)
            scored.append((d.score, bool(tp)))
    false_alarms = sum(
        1
        for dets, gt in frames
        if not np.isfinite(gt).all() and any(d.score >= threshold for d in dets)
    )
    n_free = len(frames) - n_gt
    return {
        "mean_iou": float(np.mean(ious)) if ious else None,
        "map50": _average_precision(scored, n_gt),
        "n_images": len(frames),
        "n_with_robot": n_gt,
        # a robot reported where there is none (its boxes count as false positives in map50)
        "robot_free_false_alarms": false_alarms / n_free if n_free else None,
    }


def _average_precision(scored: list[tuple[float, bool]], n_gt: int) -> float:
    """VOC all-point interpolated AP."""
    if not n_gt or not scored:
        return 0.0
    scored = sorted(scored, key=lambda x: -x[0])
    tps = np.cumsum([t for _, t in scored])
    fps = np.cumsum([not t for _, t in scored])
    recall = tps / n_gt
    precision = tps / np.maximum(tps + fps, 1)
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[1.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    return float(np.sum((mrec[1:] - mrec[:-1]) * mpre[1:]))
