"""The wide view's perception pipeline: one RGB-D frame in, tracked objects and the robot out.

validate -> floor -> segment -> measure -> classify (one batch) -> detect robot
-> track. `WidePerception.perceive` is the per-frame part (no state but the
cached floor), `WidePerception.step` adds the tracker and gives what the wide
view publishes on P/wide/objects. A frame that cannot be used raises
`FrameRejected` with the reason and leaves every state untouched.

Frames wider than `work_width` are processed at an integer stride (depth and
colour subsampled, K scaled), which keeps the cost and the classifier's input
resolution the same for any camera; boxes are reported in the frame's pixels.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from agents.perception.classifier import (
    TOP_K,
    UNKNOWN,
    Classification,
    ObjectClassifier,
    make_crops,
    size_features,
)
from agents.perception.detector import RobotDetection, RobotDetector
from agents.perception.end_effector import ArmObservation, robot_arm
from agents.perception.floor import FloorModel, FloorNotFoundError, Plane
from agents.perception.geometry import FloatArray, backproject
from agents.perception.measure import ObjectGeometry, measure_object
from agents.perception.segmentation import (
    Segment,
    Segmentation,
    SegmentationParams,
    segment_objects,
)
from agents.perception.tracker import (
    ConstantVelocityFilter,
    Tracker,
    TrackerParams,
    TrackState,
)
from agents.perception.weights import DEFAULT_MODEL_DIR
from team.messages import NameProbability, RobotTrack, TrackedObject

log = logging.getLogger(__name__)


class FrameRejected(ValueError):  # noqa: N818 - the name the team uses
    """A frame the pipeline cannot use; the text is one log line saying why."""


class FrameLike(Protocol):
    @property
    def stamp(self) -> float: ...
    @property
    def K(self) -> NDArray[np.float64]: ...  # noqa: N802
    @property
    def world_T_camera(self) -> NDArray[np.float64]: ...  # noqa: N802
    @property
    def rgb(self) -> NDArray[np.uint8]: ...
    @property
    def depth(self) -> NDArray[np.float32]: ...


@dataclass(frozen=True, slots=True)
class PerceptionParams:
    work_width: int = 320  # px: wider frames are processed at an integer stride
    depth_range: tuple[float, float] = (0.2, 8.0)  # m; outside is no return
    min_valid_fraction: float = 0.05  # of pixels with depth; fewer and the frame is dropped
    min_object_pixels: int = 8  # at work resolution; fewer is noise
    depth_median: int = 5  # px median on depth against sensor noise (3 or 5; 0 = off)
    noise_sigmas: float = 3.5  # thresholds stay this many floor-noise std above the noise
    # ... and the colour-gated height threshold this many (chosen on 60 tune-range scenes)
    colour_noise_sigmas: float = 1.75
    robot_box_margin: float = 0.1  # of the box size: robot parts just outside still count
    robot_min_score: float = 0.2  # the site has one working robot: take its best box above this
    robot_max_height: float = 0.35  # m: points below this give the robot's floor centre
    # The cart's position (not the detection box's, which follows the arm): the robot's
    # points at deck height (the deck, the box at its back, the turret), thin parts (the arm
    # reaching through that band, 5-6 cm wide) opened away on a floor grid.
    robot_cart_band: tuple[float, float] = (0.15, 0.40)  # m above the floor
    robot_cart_cell: float = 0.02  # m, the floor grid
    robot_thin_part: float = 0.10  # m: narrower than this is not the cart
    name_smoothing: float = 0.35  # weight of the newest classification in a track's names
    publish_coast_s: float = 0.5  # s a missed track is still reported (predicted)
    # m: what lies this close to a teammate's reported position is that teammate (the local
    # monitoring robot: 0.18 m footprint, its camera mast, and its odometry's lag)
    teammate_radius_m: float = 0.35
    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    tracker: TrackerParams = field(default_factory=TrackerParams)


@dataclass(frozen=True, slots=True)
class DetectedObject:
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 in the frame's pixels
    geometry: ObjectGeometry
    classification: Classification
    pixels: int  # at work resolution
    on_floor: bool

    @property
    def position(self) -> tuple[float, float, float]:
        return self.geometry.position


def refine_robot_box(
    box: tuple[float, float, float, float],
    pieces: Pieces,
    classes: list[Classification],
    margin: float,
) -> tuple[float, float, float, float]:
    """The detector's box snapped to the robot's pieces (depth + classifier).

    The grid detector places the robot well but its edges only to a few pixels;
    the robot's own pieces give them to the pixel. The pieces taken are the robot
    pieces lying mostly inside the detector's box grown by `margin`, and every
    robot piece that touches them in the image (an arm reaching out of the box).
    Without any, the detector's box stands.
    """
    s = pieces.stride
    x0, y0, x1, y1 = (v / s for v in box)
    mx, my = margin * (x1 - x0), margin * (y1 - y0)
    gx0, gy0, gx1, gy1 = x0 - mx, y0 - my, x1 + mx, y1 + my
    robot = {seg.label: seg for seg, c in zip(pieces.segments, classes, strict=True) if c.is_robot}
    chosen: set[int] = set()
    for label, seg in robot.items():
        bx0, by0, bx1, by1 = seg.box
        ix = max(0.0, min(bx1, gx1) - max(bx0, gx0))
        iy = max(0.0, min(by1, gy1) - max(by0, gy0))
        if ix * iy >= 0.5 * (bx1 - bx0) * (by1 - by0):
            chosen.add(label)
    todo = list(chosen)
    neighbours = pieces.segmentation.neighbours
    while todo:
        for other in neighbours.get(todo.pop(), ()):
            if other in robot and other not in chosen:
                chosen.add(other)
                todo.append(other)
    if not chosen:
        return box
    boxes = [robot[label].box for label in chosen]
    return (
        float(min(b[0] for b in boxes) * s),
        float(min(b[1] for b in boxes) * s),
        float(max(b[2] for b in boxes) * s),
        float(max(b[3] for b in boxes) * s),
    )


@dataclass(frozen=True, slots=True)
class RobotObservation:
    box: tuple[float, float, float, float]  # frame pixels, refined by the robot's pieces
    score: float
    position: tuple[float, float, float] | None  # world, floor-projected centre; None: no depth
    detector_box: tuple[float, float, float, float]  # the detector's own box
    # the body and the gripper (agents.perception.end_effector), for the task mode
    arm: ArmObservation | None = None


@dataclass(frozen=True, slots=True)
class Perception:
    stamp: float
    objects: list[DetectedObject]
    robot: RobotObservation | None
    segmentation: Segmentation  # at work resolution
    stride: int
    timings_ms: dict[str, float]


@dataclass(frozen=True, slots=True)
class ValidFrame:
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    valid: NDArray[np.bool_]
    K: FloatArray
    world_T_camera: FloatArray
    stamp: float


def validate_frame(frame: FrameLike, params: PerceptionParams | None = None) -> ValidFrame:
    """Check shapes, camera model and depth; the frame's arrays, a validity mask."""
    p = params or PerceptionParams()
    rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise FrameRejected(f"rgb must be HxWx3 uint8, got {rgb.shape} {rgb.dtype}")
    if depth.ndim != 2 or depth.shape != rgb.shape[:2]:
        raise FrameRejected(f"depth must be HxW matching rgb {rgb.shape[:2]}, got {depth.shape}")
    if min(depth.shape) < 16:
        raise FrameRejected(f"image {depth.shape[1]}x{depth.shape[0]} too small")
    K = np.asarray(frame.K, dtype=np.float64)
    T = np.asarray(frame.world_T_camera, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise FrameRejected("K must be a finite 3x3 with positive focal lengths")
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise FrameRejected("world_T_camera must be a finite 4x4")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
        raise FrameRejected("world_T_camera's rotation is not a rotation")
    stamp = float(frame.stamp)
    if not math.isfinite(stamp):
        raise FrameRejected("stamp is not finite")
    depth = depth.astype(np.float32, copy=False)
    finite = np.isfinite(depth)
    if not finite.any():
        raise FrameRejected("depth is all NaN/inf")
    lo, hi = p.depth_range
    with np.errstate(invalid="ignore"):
        valid = finite & (depth > lo) & (depth < hi)
    frac = float(valid.mean())
    if frac == 0.0:
        raise FrameRejected("depth is empty (no return in range)")
    if frac < p.min_valid_fraction:
        raise FrameRejected(f"depth nearly empty: {frac:.1%} valid pixels")
    return ValidFrame(rgb, depth, valid, K, T, stamp)


@dataclass(frozen=True, slots=True)
class Pieces:
    """What the front end cuts out of one frame, at work resolution."""

    stride: int
    rgb: NDArray[np.uint8]
    K: FloatArray  # scaled to the work resolution
    world_T_camera: FloatArray
    points: FloatArray  # (H, W, 3) camera frame
    heights: FloatArray  # (H, W) above the floor, NaN where no depth
    plane: Plane
    segmentation: Segmentation
    segments: list[Segment]  # the pieces big enough to be objects
    geometry: list[ObjectGeometry]  # per piece, standing on the floor (see `lifted`)
    crops: NDArray[np.float32]  # classifier input per piece
    sizes: NDArray[np.float32]  # classifier size features per piece


def floor_noise(heights: FloatArray, band: float = 0.06) -> float:
    """Robust std (MAD) of the heights of floor pixels, from a subsample of the image."""
    sample = heights[::4, ::4].ravel()
    with np.errstate(invalid="ignore"):
        near = sample[np.abs(sample) < band]
    if len(near) < 50:
        return 0.0
    return float(1.4826 * np.median(np.abs(near - np.median(near))))


def cut_pieces(
    f: ValidFrame, floor: FloorModel, params: PerceptionParams | None = None
) -> tuple[Pieces, dict[str, float]]:
    """Floor, segmentation, measurement and classifier crops: the part training shares.

    Every piece is first measured as standing on the floor (its bottom the floor);
    from straight above, a lifted object and a standing one look alike, so the
    pipeline re-measures as lifted only what the gripper may hold (see `group_pieces`).
    """
    p = params or PerceptionParams()
    t0 = time.perf_counter()
    w = f.depth.shape[1]
    stride = max(1, math.ceil(w / p.work_width))
    if stride > 1:
        rgb = np.ascontiguousarray(f.rgb[::stride, ::stride])
        depth, valid = f.depth[::stride, ::stride], f.valid[::stride, ::stride]
        K = f.K.copy()
        K[:2] /= stride
    else:
        rgb, depth, valid, K = f.rgb, f.depth, f.valid, f.K
    if p.depth_median:
        # sensor noise (an Xtion's grows with z^2; 1.7 cm at 3.3 m) would lift floor
        # pixels and cut surfaces apart; a median keeps the edges that matter
        raw = np.where(valid, depth, 0.0).astype(np.float32)
        depth = np.asarray(cv2.medianBlur(raw, p.depth_median), dtype=np.float32)
        lo, hi = p.depth_range
        valid = valid & (depth > lo) & (depth < hi)
    points = backproject(np.where(valid, depth, 0.0), K)
    try:
        plane = floor.update(points, valid, f.world_T_camera)
    except FloorNotFoundError as exc:
        raise FrameRejected(f"no floor in view: {exc}") from exc
    heights = plane.height(points)
    heights[~valid] = np.nan
    noise = floor_noise(heights)
    sp = p.segmentation
    sp = replace(
        sp,
        min_height=max(sp.min_height, p.noise_sigmas * noise),
        colour_min_height=max(sp.colour_min_height, p.colour_noise_sigmas * noise)
        if sp.colour_min_height > 0
        else 0.0,
        depth_jump_abs=max(sp.depth_jump_abs, p.noise_sigmas * 1.5 * noise),
    )
    t1 = time.perf_counter()
    seg = segment_objects(rgb, depth, heights, valid, K, sp)
    segments = [s for s in seg.segments if len(s.pixels) >= p.min_object_pixels]
    t2 = time.perf_counter()
    flat = points.reshape(-1, 3)
    geoms = [
        measure_object(flat[s.pixels], plane, f.world_T_camera, on_floor=True) for s in segments
    ]
    t3 = time.perf_counter()
    crops = make_crops(rgb, heights, seg.labels, segments)
    sizes = np.zeros((len(geoms), 3), dtype=np.float32)
    for i, g in enumerate(geoms):
        sizes[i] = size_features(g.size)
    t4 = time.perf_counter()
    timings = {
        "floor": (t1 - t0) * 1e3,
        "segment": (t2 - t1) * 1e3,
        "measure": (t3 - t2) * 1e3,
        "crops": (t4 - t3) * 1e3,
    }
    pieces = Pieces(
        stride, rgb, K, f.world_T_camera, points, heights, plane, seg, segments, geoms, crops, sizes
    )
    return pieces, timings


@dataclass(frozen=True, slots=True)
class PieceGroup:
    """Touching pieces with one name: one object (or the robot, for robot parts)."""

    members: list[int]  # indices into Pieces.segments
    pixels: NDArray[np.int64]  # flat, work resolution
    box: tuple[int, int, int, int]  # work pixels, x1 and y1 exclusive
    classification: Classification
    on_floor: bool  # some piece meets the floor without a depth step
    touches_robot: bool  # some piece touches a robot piece in the image


def group_pieces(
    pieces: Pieces,
    classes: list[Classification],
    class_names: list[str],
    reject_threshold: float = 0.0,
    bridge_px: int = 8,
    join_gap_m: float = 0.10,
) -> list[PieceGroup]:
    """Join non-robot pieces whose best name agrees (`unknown` counts as a name) and that
    touch in the image or come within `join_gap_m` of each other on the floor.

    "Best" is the most probable learned class (or the explicit unknown output),
    before the open-set threshold: a piece just under it still joins its object.
    A group's probabilities and open-set score are the pixel-weighted means of its
    pieces'; the threshold then decides the group's names, and so does the biggest
    piece's familiarity (the classifier's LogitDensity).
    Robot parts are never joined to objects: what the gripper holds stays apart.
    The floor gap joins what the image shows apart but is one thing: the stones of a
    debris pile with floor between them (measured: 4-8 cm), a pipe end beyond the
    gripper's finger. Two things of one name closer than that read as one to a person too.
    """
    n = len(pieces.segments)
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    index = {s.label: i for i, s in enumerate(pieces.segments)}
    robot = {i for i, c in enumerate(classes) if c.is_robot}
    dropped = {i for i, c in enumerate(classes) if not c.is_object and not c.is_robot}
    neighbours = pieces.segmentation.neighbours
    touches_robot = [False] * n
    held_by: dict[int, list[int]] = {}  # robot piece -> object pieces touching it
    for i, s in enumerate(pieces.segments):
        if i in robot or i in dropped:
            continue
        for lab in neighbours.get(s.label, ()):
            j = index.get(lab)
            if j is None or j in dropped:
                continue
            if j in robot:
                touches_robot[i] = True
                held_by.setdefault(j, []).append(i)
            elif j > i and classes[i].best == classes[j].best:
                parent[find(i)] = find(j)
    # a finger or the forearm across a held object cuts it in two: pieces of one name
    # that both touch the robot and lie within `bridge_px` of each other are one object.
    # Lifted off the floor, they are one whatever their names: the gripper holds one
    # thing, and a pipe seen across its middle gives halves the classifier is unsure of.
    held = sorted({i for group in held_by.values() for i in group})
    segments = pieces.segments
    for k, a in enumerate(held):
        for b in held[k + 1 :]:
            lifted = not (segments[a].on_floor or segments[b].on_floor)
            if lifted or classes[a].best == classes[b].best:
                ba, bb = segments[a].box, segments[b].box
                gap_x = max(ba[0] - bb[2], bb[0] - ba[2], 0)
                gap_y = max(ba[1] - bb[3], bb[1] - ba[3], 0)
                if max(gap_x, gap_y) <= bridge_px:
                    parent[find(a)] = find(b)
    # pieces of one name close on the floor: a debris pile's stones, a pipe end past a finger
    if join_gap_m > 0:
        gaps = _FloorGaps(pieces)
        by_name: dict[str, list[int]] = {}
        for i, c in enumerate(classes):
            if c.is_object:
                by_name.setdefault(c.best, []).append(i)
        for idx in by_name.values():
            for a, b in gaps.candidates(idx, join_gap_m):
                if find(a) != find(b) and gaps.within(a, b, join_gap_m):
                    parent[find(a)] = find(b)
    members: dict[int, list[int]] = {}
    for i in range(n):
        if classes[i].is_object:
            members.setdefault(find(i), []).append(i)
    groups = []
    for idx in members.values():
        segs = [pieces.segments[i] for i in idx]
        weights = np.array([len(s.pixels) for s in segs], dtype=np.float64)
        lead = classes[idx[int(np.argmax(weights))]]  # the biggest piece names the object
        # Lifted by the gripper, an object's crops hold fingers and the forearm: logits
        # unlike any seen of it on the floor. There the density does not decide (it named
        # the carried pipe unknown in twice as many frames); the softmax still does.
        touches = any(touches_robot[i] for i in idx)
        on_floor = any(s.on_floor for s in segs)
        familiar = lead.familiar or (touches and not on_floor)
        if len(idx) == 1 and familiar == lead.familiar:
            cls = lead
        else:
            probs = np.average([classes[i].probabilities for i in idx], axis=0, weights=weights)
            score = float(np.average([classes[i].known_score for i in idx], weights=weights))
            # an unfamiliar lead piece makes the object unknown; a small odd piece does not
            if lead.best == UNKNOWN or score < reject_threshold or not familiar:
                names = [(UNKNOWN, 1.0)]
            else:
                order = np.argsort(-probs)[:TOP_K]
                names = [(class_names[int(k)], float(probs[k])) for k in order]
            cls = Classification(names, None, score, probs.astype(np.float32), lead.best, familiar)
        groups.append(
            PieceGroup(
                members=idx,
                pixels=np.concatenate([s.pixels for s in segs]),
                box=(
                    min(s.box[0] for s in segs),
                    min(s.box[1] for s in segs),
                    max(s.box[2] for s in segs),
                    max(s.box[3] for s in segs),
                ),
                classification=cls,
                on_floor=on_floor,
                touches_robot=touches,
            )
        )
    return groups


# Outline points per piece for the gap test: enough to find the near edges, cheap to compare.
_GAP_SAMPLE = 160


class _FloorGaps:
    """Planar gaps between pieces' floor footprints, from their outline points (cached)."""

    def __init__(self, pieces: Pieces) -> None:
        self.pieces = pieces
        self._edge: NDArray[np.bool_] | None = None  # made on the first outline asked for
        self._outline: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}

    def _edges(self) -> NDArray[np.bool_]:
        """Flat mask of pixels with a 4-neighbour of another label: the pieces' outlines,
        where the nearest points of two pieces lie."""
        if self._edge is None:
            labels = self.pieces.segmentation.labels
            edge = np.zeros(labels.shape, dtype=bool)
            edge[:-1] |= labels[:-1] != labels[1:]
            edge[1:] |= labels[1:] != labels[:-1]
            edge[:, :-1] |= labels[:, :-1] != labels[:, 1:]
            edge[:, 1:] |= labels[:, 1:] != labels[:, :-1]
            self._edge = edge.ravel()
        return self._edge

    def outline(self, i: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """World xy (N, 2) of piece i's outline projected onto the floor, and its bounds."""
        out = self._outline.get(i)
        if out is None:
            pcs = self.pieces
            pix = pcs.segments[i].pixels
            on_edge = self._edges()[pix]
            if on_edge.any():
                pix = pix[on_edge]
            if len(pix) > _GAP_SAMPLE:
                pix = pix[:: math.ceil(len(pix) / _GAP_SAMPLE)]
            pts = pcs.points.reshape(-1, 3)[pix]
            foot = pts - pcs.plane.height(pts)[:, None] * pcs.plane.normal
            T = pcs.world_T_camera
            xy = (foot @ T[:3, :3].T + T[:3, 3])[:, :2]
            out = (xy, xy.min(axis=0), xy.max(axis=0))
            self._outline[i] = out
        return out

    def candidates(self, pieces: list[int], gap_m: float) -> list[tuple[int, int]]:
        """The pairs (a < b in `pieces`' order) whose outlines' bounding boxes come within
        `gap_m`: the only ones `within` can accept, found for all pairs at once."""
        if len(pieces) < 2:
            return []
        bounds = [self.outline(i) for i in pieces]
        lo = np.array([b[1] for b in bounds])
        hi = np.array([b[2] for b in bounds])
        apart = (np.maximum(lo[:, None] - hi[None, :], lo[None, :] - hi[:, None]) > gap_m).any(
            axis=2
        )
        ka, kb = np.nonzero(np.triu(~apart, k=1))
        return [(pieces[i], pieces[j]) for i, j in zip(ka.tolist(), kb.tolist(), strict=True)]

    def within(self, a: int, b: int, gap_m: float) -> bool:
        pa, lo_a, hi_a = self.outline(a)
        pb, lo_b, hi_b = self.outline(b)
        # boxes farther apart than the gap cannot hold points nearer than it
        if (np.maximum(lo_a - hi_b, lo_b - hi_a) > gap_m).any():
            return False
        d = pa[:, None, :] - pb[None, :, :]
        return float(np.einsum("ijk,ijk->ij", d, d).min()) <= gap_m * gap_m


@dataclass(slots=True)
class _TrackInfo:
    probabilities: NDArray[np.float32]
    unknown: float
    size: NDArray[np.float64]
    box: tuple[float, float, float, float]


class WidePerception:
    """Per-frame perception and tracking for one fixed (or posed) RGB-D camera."""

    def __init__(
        self,
        classifier: ObjectClassifier,
        detector: RobotDetector,
        *,
        params: PerceptionParams | None = None,
        floor: FloorModel | None = None,
    ) -> None:
        self.classifier = classifier
        self.detector = detector
        self.params = params or PerceptionParams()
        self.floor = floor or FloorModel()
        self.tracker = Tracker(self.params.tracker)
        self.robot_filter: ConstantVelocityFilter | None = None
        self._robot_last: RobotObservation | None = None
        self._robot_seen = -math.inf
        self._info: dict[int, _TrackInfo] = {}

    @classmethod
    def from_model_dir(
        cls,
        model_dir: Path = DEFAULT_MODEL_DIR,
        *,
        params: PerceptionParams | None = None,
        floor: FloorModel | None = None,
        camera: str = "wide",
    ) -> WidePerception:
        """Load both networks (WeightsError names the path and `team train ...`).

        `camera` ("wide" or "local") picks the classifier's open-set threshold.
        """
        return cls(
            ObjectClassifier.load(model_dir, camera),
            RobotDetector.load(model_dir),
            params=params,
            floor=floor,
        )

    # --- per frame -------------------------------------------------------

    def perceive(self, frame: FrameLike) -> Perception:
        p = self.params
        t0 = time.perf_counter()
        f = validate_frame(frame, p)
        t1 = time.perf_counter()
        pieces, timings = cut_pieces(f, self.floor, p)
        t2 = time.perf_counter()
        classes = self.classifier.classify(pieces.crops, pieces.sizes)
        t3 = time.perf_counter()
        # one working robot: its best box, however modest the score, beats none
        dets = self.detector.detect(f.rgb, score_threshold=p.robot_min_score)[:1]
        t4 = time.perf_counter()
        stride = pieces.stride
        flat = pieces.points.reshape(-1, 3)
        objects: list[DetectedObject] = []
        clf = self.classifier
        for g in group_pieces(pieces, classes, clf.classes, clf.threshold):
            # a group that touches the robot and nowhere meets the floor may be in the
            # gripper: its own lowest point is its bottom
            lifted = g.touches_robot and not g.on_floor
            if len(g.members) == 1 and not lifted:
                geom = pieces.geometry[g.members[0]]
            else:
                geom = measure_object(
                    flat[g.pixels], pieces.plane, pieces.world_T_camera, on_floor=not lifted
                )
            x0, y0, x1, y1 = g.box
            box = (
                float(x0 * stride),
                float(y0 * stride),
                float(x1 * stride),
                float(y1 * stride),
            )
            objects.append(DetectedObject(box, geom, g.classification, len(g.pixels), g.on_floor))
        robot = None
        if dets:
            robot_pixels = [
                s.pixels for s, c in zip(pieces.segments, classes, strict=True) if c.is_robot
            ]
            pos = self._robot_position(dets[0], robot_pixels, pieces)
            box = refine_robot_box(dets[0].box, pieces, classes, self.params.robot_box_margin)
            arm = robot_arm(robot_pixels, pieces, box)
            robot = RobotObservation(box, dets[0].score, pos, dets[0].box, arm)
        t5 = time.perf_counter()
        timings = {
            "validate": (t1 - t0) * 1e3,
            **timings,
            "classify": (t3 - t2) * 1e3,
            "detect": (t4 - t3) * 1e3,
            "assemble": (t5 - t4) * 1e3,
        }
        return Perception(f.stamp, objects, robot, pieces.segmentation, stride, timings)

    def _robot_position(
        self, det: RobotDetection, robot_pixels: list[NDArray[np.int64]], pieces: Pieces
    ) -> tuple[float, float, float] | None:
        """The cart's floor centre: its deck-height footprint (`cart_centre`), or, with too
        few points there, the centre of the robot's low points inside the detector's box."""
        p = self.params
        seg, stride, plane = pieces.segmentation, pieces.stride, pieces.plane
        world_T_camera = pieces.world_T_camera
        flat_pts = pieces.points.reshape(-1, 3)
        w = seg.labels.shape[1]
        x0, y0, x1, y1 = (v / stride for v in det.box)
        mx, my = p.robot_box_margin * (x1 - x0), p.robot_box_margin * (y1 - y0)
        if robot_pixels:
            pix = np.concatenate(robot_pixels)
        else:  # no piece classified as robot: everything above the floor in the box
            pix = np.flatnonzero(seg.labels.ravel() >= 0)
        ys, xs = np.divmod(pix, w)
        inside = (xs >= x0 - mx) & (xs < x1 + mx) & (ys >= y0 - my) & (ys < y1 + my)
        pix = pix[inside]
        if len(pix) < 10:
            return None
        pts = flat_pts[pix]
        hts = plane.height(pts)
        foot = pts - hts[:, None] * plane.normal
        foot_w = foot @ world_T_camera[:3, :3].T + world_T_camera[:3, 3]
        lo_h, hi_h = p.robot_cart_band
        band = (hts >= lo_h) & (hts <= hi_h)
        centre = (
            cart_centre(foot_w[band, :2], p.robot_cart_cell, p.robot_thin_part)
            if band.sum() >= 10
            else None
        )
        low = hts < p.robot_max_height
        if low.sum() >= 10:
            foot_w = foot_w[low]
        if centre is None:
            lo = np.percentile(foot_w[:, :2], 2, axis=0)
            hi = np.percentile(foot_w[:, :2], 98, axis=0)
            centre = (lo + hi) / 2
        return (float(centre[0]), float(centre[1]), float(np.median(foot_w[:, 2])))

    # --- with tracking ------------------------------------------------------

    def step(
        self, frame: FrameLike, teammates: Sequence[tuple[float, float]] = ()
    ) -> tuple[list[TrackedObject], RobotTrack | None, Perception]:
        """Perceive and track: the objects and the robot as the wide view publishes them.

        `teammates`: world xy of the team's own robots (the local monitor's odometry): what
        lies within `teammate_radius_m` of one is that robot, not an object of the site.
        Seen moving and turning, the classifier does not always know it for what it is."""
        per = self.perceive(frame)
        if teammates:
            per.objects[:] = [o for o in per.objects if not self._is_teammate(o, teammates)]
        t0 = time.perf_counter()
        if self.tracker.clock_went_back(per.stamp):
            self.restart_tracking(per.stamp)
        tracked = self.track(per)
        robot = self._track_robot(per)
        per.timings_ms["track"] = (time.perf_counter() - t0) * 1e3
        return tracked, robot, per

    def _is_teammate(self, obj: DetectedObject, teammates: Sequence[tuple[float, float]]) -> bool:
        x, y = obj.position[0], obj.position[1]
        r = self.params.teammate_radius_m
        return any((x - tx) ** 2 + (y - ty) ** 2 <= r * r for tx, ty in teammates)

    def restart_tracking(self, stamp: float) -> None:
        """The camera's clock went back: tracks and the robot's filter start afresh. Kept,
        they would stand still in time until the clock caught up with their last frame
        (no ageing, no velocities): after every episode of a looping simulator."""
        log.info(
            "camera clock went back from %.2f s to %.2f s (a new episode or a restarted "
            "camera): tracking starts afresh, new ids",
            self.tracker.stamp,
            stamp,
        )
        self.tracker.restart()
        self._info.clear()
        self.robot_filter = None
        self._robot_last = None
        self._robot_seen = -math.inf

    def track(self, per: Perception) -> list[TrackedObject]:
        p = self.params
        positions = np.array([o.position for o in per.objects], dtype=np.float64).reshape(-1, 3)
        extra = None
        if self.tracker.tracks and per.objects:
            # appearance disagreement: up to 0.1 m-equivalent, helps through crossings
            probs = np.stack([o.classification.probabilities for o in per.objects])
            tp = np.stack(
                [
                    self._info[t.id].probabilities
                    if t.id in self._info
                    else np.full(probs.shape[1], 1.0 / probs.shape[1], dtype=np.float32)
                    for t in self.tracker.tracks
                ]
            )
            extra = 0.1 * (1.0 - np.clip(tp @ probs.T, 0.0, 1.0))
        ids = self.tracker.update(per.stamp, positions, extra)
        a = p.name_smoothing
        for tid, o in zip(ids, per.objects, strict=True):
            c = o.classification
            rejected = 1.0 if c.names[0][0] == UNKNOWN else 0.0
            info = self._info.get(tid)
            if info is None:
                self._info[tid] = _TrackInfo(
                    c.probabilities.copy(), rejected, np.array(o.geometry.size), o.box
                )
            else:
                info.probabilities = (1 - a) * info.probabilities + a * c.probabilities
                info.unknown = (1 - a) * info.unknown + a * rejected
                info.size = (1 - a) * info.size + a * np.array(o.geometry.size)
                info.box = o.box
        live = {t.id for t in self.tracker.tracks}
        for tid in list(self._info):
            if tid not in live:
                del self._info[tid]
        out: list[TrackedObject] = []
        for t in self.tracker.tracks:
            if t.state is TrackState.TENTATIVE:
                continue
            if per.stamp - t.last_seen > p.publish_coast_s:
                continue
            info = self._info[t.id]
            out.append(
                TrackedObject(
                    id=t.id,
                    names=self._names(info),
                    position=_vec3(t.position),
                    velocity=_vec3(t.velocity),
                    size=_vec3(info.size),
                    box=info.box,
                )
            )
        return out

    def _names(self, info: _TrackInfo) -> list[NameProbability]:
        if info.unknown > 0.5:
            return [NameProbability(UNKNOWN, 1.0)]
        probs = info.probabilities / max(float(info.probabilities.sum()), 1e-9)
        order = np.argsort(-probs)[:3]
        return [NameProbability(self.classifier.classes[i], float(probs[i])) for i in order]

    def _track_robot(self, per: Perception) -> RobotTrack | None:
        p = self.params
        obs = per.robot
        if obs is not None and obs.position is not None:
            pos = np.array(obs.position)
            f = self.robot_filter
            if f is None or per.stamp - self._robot_seen > p.tracker.max_coast_s:
                f = ConstantVelocityFilter.start(pos, per.stamp, p.tracker)
                self.robot_filter = f
            else:
                f.predict(per.stamp, p.tracker)
                f.correct(pos, p.tracker)
            self._robot_seen = per.stamp
            self._robot_last = obs
        f = self.robot_filter
        if f is None or self._robot_last is None:
            return None
        if per.stamp - self._robot_seen > p.publish_coast_s:
            return None
        pos, _ = f.predicted(per.stamp, p.tracker)
        last = self._robot_last
        return RobotTrack(
            position=_vec3(pos), velocity=_vec3(f.velocity), box=last.box, confidence=last.score
        )


def cart_centre(
    floor_xy: NDArray[np.floating], cell: float, thin: float
) -> NDArray[np.float64] | None:
    """Centre of the largest part of a footprint that is at least `thin` wide everywhere.

    The points (world xy, m) are the robot's at deck height. The arm reaching out or down
    crosses that band as strips a few centimetres wide; an opening of the floor grid with a
    disc `thin` across removes them and keeps the cart, whose centre is that of the part's
    least-area rectangle (what occludes the deck's inside, the turret and the arm from
    above, leaves its outline). None when nothing that wide remains."""
    xy = np.asarray(floor_xy, dtype=np.float64)
    if len(xy) == 0:
        return None
    origin = xy.min(axis=0) - 2 * cell
    ij = np.floor((xy - origin) / cell).astype(np.int64)
    nx, ny = (ij.max(axis=0) + 3).tolist()
    grid = np.zeros((ny, nx), np.uint8)
    grid[ij[:, 1], ij[:, 0]] = 1
    grid = cv2.morphologyEx(grid, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))  # sampling gaps
    size = max(3, round(thin / cell))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    opened = cv2.morphologyEx(grid, cv2.MORPH_OPEN, disc)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
    if count < 2:
        return None
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    rows, cols = np.nonzero(labels == largest)
    (cx, cy), _, _ = cv2.minAreaRect(np.stack([cols, rows], axis=1).astype(np.float32))
    return np.asarray(origin + (np.array([cx, cy]) + 0.5) * cell, dtype=np.float64)


def _vec3(v: NDArray[np.floating]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))
