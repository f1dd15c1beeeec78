"""Messages to rerun archetypes, as (entity path, archetype) pairs the console logs.

Pure: no recording stream, no bus, no clock (callers pass the wall time where the
warning's expiry matters). Colours carry meaning and are the same everywhere:
ROI orange, other objects grey-blue, the working robot cyan, the local robot blue,
ground truth grey, warning levels green / yellow / red / purple (stale).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import rerun as rr

from agents.console import geometry, paths, text
from team.messages import (
    Box2,
    Coverage,
    DangerWarning,
    MergedRoi,
    Pose2,
    Relations,
    RgbdFrame,
    RobotTrack,
    RoiProposal,
    SimTruth,
    TrackedObject,
    Viewpoint,
    WarningLevel,
    WideObjects,
    WorkerState,
)

Log = tuple[str, Any]  # an entity path and what to log there

ROI_RGB = (255, 140, 0)
OTHER_RGB = (150, 170, 190)
ROBOT_RGB = (0, 190, 230)
LOCAL_ROBOT_RGB = (60, 120, 255)
TRUTH_RGB = (128, 128, 128)
GRID_RGB = (90, 90, 90)
SOURCE_RGB = {"both": (255, 140, 0), "wide": (255, 200, 80), "local": (200, 80, 255)}
LEVEL_RGB = {
    WarningLevel.GREEN: (40, 180, 60),
    WarningLevel.YELLOW: (235, 190, 30),
    WarningLevel.RED: (220, 40, 40),
    WarningLevel.STALE: (170, 80, 200),
}
# rerun's text log colours lines by these level names.
LEVEL_LOG = {
    WarningLevel.GREEN: "INFO",
    WarningLevel.YELLOW: "WARN",
    WarningLevel.RED: "ERROR",
    WarningLevel.STALE: "DEBUG",
}


def _boxes2d(boxes: Sequence[Box2], **kwargs: Any) -> rr.Boxes2D:
    array = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
    return rr.Boxes2D(array=array, array_format=rr.Box2DFormat.XYXY, **kwargs)


def markdown(body: str) -> rr.TextDocument:
    return rr.TextDocument(body, media_type=rr.MediaType.MARKDOWN)


# --- camera images ----------------------------------------------------------------


def image(frame: RgbdFrame, jpeg_quality: int) -> Any:
    """The frame's colour image, JPEG-compressed unless quality is 0."""
    img = rr.Image(frame.rgb, color_model="RGB")
    return img.compress(jpeg_quality=jpeg_quality) if jpeg_quality > 0 else img


def depth(frame: RgbdFrame) -> rr.DepthImage:
    # Depth in metres; NaN (no return) shows as empty.
    return rr.DepthImage(frame.depth, meter=1.0)


def camera_on_map(path: str, frame: RgbdFrame) -> list[Log]:
    """The camera's pose and frustum on the site map (no image: the map stays light)."""
    pose = frame.world_T_camera
    return [
        (path, rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3])),
        (
            path,
            rr.Pinhole(
                image_from_camera=frame.K,
                resolution=[frame.width, frame.height],
                image_plane_distance=0.25,
            ),
        ),
    ]


# --- the wide view overlays ----------------------------------------------------------


def object_label(obj: TrackedObject) -> str:
    best = obj.names[0].probability if obj.names else 0.0
    return f"#{obj.id} {obj.name} {best:.2f}"


def wide_overlays(objects: WideObjects, roi_ids: set[int]) -> list[Log]:
    """Object boxes (ROI members orange) and the working robot's box on the wide image."""
    colours = [ROI_RGB if o.id in roi_ids else OTHER_RGB for o in objects.objects]
    logs: list[Log] = [
        (
            paths.WIDE_OBJECT_BOXES,
            _boxes2d(
                [o.box for o in objects.objects],
                labels=[object_label(o) for o in objects.objects],
                colors=colours,
            ),
        )
    ]
    logs.append((paths.WIDE_ROBOT_BOX, robot_box(objects.robot)))
    return logs


def robot_box(robot: RobotTrack | None) -> rr.Boxes2D:
    if robot is None:
        return _boxes2d([])
    return _boxes2d(
        [robot.box], labels=[f"robot {robot.confidence:.2f}"], colors=[ROBOT_RGB], radii=2.0
    )


def roi_overlay(proposal: RoiProposal, objects: WideObjects | None) -> list[Log]:
    """ROI members' boxes drawn again, thick, on the wide image (boxes come from the tracks)."""
    boxes: list[Box2] = []
    labels: list[str] = []
    by_id = {o.id: o for o in objects.objects} if objects is not None else {}
    for member in proposal.members:
        obj = by_id.get(member.id)
        if obj is None:
            continue
        boxes.append(obj.box)
        labels.append(f"ROI {member.name} E={member.relation.value:.2f}")
    return [(paths.WIDE_ROI_BOXES, _boxes2d(boxes, labels=labels, colors=ROI_RGB, radii=3.0))]


def warning_signal(
    warning: DangerWarning | None, now_wall: float, width: int, height: int
) -> list[Log]:
    """The colour signal: a thick frame around the wide image, labelled with the sentence."""
    level = text.effective_level(warning, now_wall)
    inset = 4.0
    strip = [
        (inset, inset),
        (width - inset, inset),
        (width - inset, height - inset),
        (inset, height - inset),
        (inset, inset),
    ]
    label = level.value.upper()
    if warning is not None and warning.sentence and level is not WarningLevel.STALE:
        label += f": {warning.sentence}"
    signal = rr.LineStrips2D(
        [strip], colors=[LEVEL_RGB[level]], radii=inset, labels=[label], draw_order=50.0
    )
    return [(paths.WIDE_SIGNAL, signal)]


# --- the E chart ------------------------------------------------------------------------


def relation_chart(relations: Relations, roi_ids: set[int]) -> list[Log]:
    """E per object as labelled bars (ROI members orange) with the threshold T across them."""
    entries = sorted(relations.entries, key=lambda e: e.id)
    layout = geometry.chart_layout([e.value for e in entries], relations.threshold)
    colours = [ROI_RGB if e.id in roi_ids else OTHER_RGB for e in entries]
    labels = [f"#{e.id} {e.name}\nE={e.value:.2f}" for e in entries]
    return [
        (paths.E_BARS, _boxes2d(layout.bars, labels=labels, colors=colours)),
        (
            paths.E_THRESHOLD,
            rr.LineStrips2D(
                [layout.threshold],
                colors=[LEVEL_RGB[WarningLevel.RED]],
                radii=0.6,
                labels=[f"T = {relations.threshold:.3f}"],
            ),
        ),
        (
            paths.E_GRID,
            rr.LineStrips2D(
                geometry.chart_grid(layout.width),
                colors=[GRID_RGB],
                radii=0.2,
                labels=["E = 0", "E = 0.5", "E = 1"],
            ),
        ),
    ]


def relation_series(relations: Relations) -> list[Log]:
    """T and each object's E as scalars over sim time."""
    logs: list[Log] = [(paths.T_SERIES, rr.Scalars([relations.threshold]))]
    for e in relations.entries:
        logs.append((f"{paths.E_SERIES}/{e.id}/E", rr.Scalars([e.value])))
    return logs


def series_styles(relations: Relations, known: set[int]) -> list[Log]:
    """Names for series seen for the first time (static: logged once per object)."""
    logs: list[Log] = []
    for e in relations.entries:
        if e.id not in known:
            name = f"#{e.id} {e.name}"
            logs.append((f"{paths.E_SERIES}/{e.id}/E", rr.SeriesLines(names=[name])))
    return logs


# --- the local view -------------------------------------------------------------------


def merged_overlay(merged: MergedRoi, frame: RgbdFrame | None) -> list[Log]:
    """The merged ROI's members as boxes in the local camera (projected from the world)."""
    boxes: list[Box2] = []
    labels: list[str] = []
    colours: list[tuple[int, int, int]] = []
    if frame is not None:
        for m in merged.members:
            box = geometry.box_in_image(
                frame.K, frame.world_T_camera, m.position, m.size, frame.width, frame.height
            )
            if box is None:
                continue
            boxes.append(box)
            labels.append(f"#{m.id} {m.name} ({m.source})")
            colours.append(SOURCE_RGB[m.source])
    return [(paths.LOCAL_ROI_BOXES, _boxes2d(boxes, labels=labels, colors=colours, radii=2.5))]


# --- the site map ----------------------------------------------------------------------


def _boxes3d(
    centres: Iterable[Sequence[float]],
    sizes: Iterable[Sequence[float]],
    *,
    grow: float = 0.0,
    **kwargs: Any,
) -> rr.Boxes3D:
    c = np.asarray(list(centres), dtype=np.float32).reshape(-1, 3)
    s = np.asarray(list(sizes), dtype=np.float32).reshape(-1, 3)
    return rr.Boxes3D(centers=c, half_sizes=s / 2.0 + grow, **kwargs)


def map_objects(objects: WideObjects, roi_ids: set[int]) -> list[Log]:
    colours = [ROI_RGB if o.id in roi_ids else OTHER_RGB for o in objects.objects]
    logs: list[Log] = [
        (
            paths.MAP_OBJECTS,
            _boxes3d(
                [o.position for o in objects.objects],
                [o.size for o in objects.objects],
                labels=[object_label(o) for o in objects.objects],
                colors=colours,
            ),
        )
    ]
    robot = objects.robot
    points = [robot.position] if robot is not None else []
    logs.append(
        (
            paths.MAP_WIDE_ROBOT,
            rr.Points3D(
                np.asarray(points, dtype=np.float32).reshape(-1, 3),
                colors=ROBOT_RGB,
                radii=0.05,
                labels=["robot (wide view)"] * len(points),
            ),
        )
    )
    return logs


def map_roi(proposal: RoiProposal) -> list[Log]:
    members = proposal.members
    return [
        (
            paths.MAP_ROI,
            _boxes3d(
                [m.position for m in members],
                [m.size for m in members],
                grow=0.04,
                labels=[f"ROI {m.name}" for m in members],
                colors=ROI_RGB,
                radii=0.012,
            ),
        )
    ]


def map_merged_roi(merged: MergedRoi) -> list[Log]:
    members = merged.members
    return [
        (
            paths.MAP_LOCAL_ROI,
            _boxes3d(
                [m.position for m in members],
                [m.size for m in members],
                grow=0.08,
                labels=[f"merged {m.name} ({m.source})" for m in members],
                colors=[SOURCE_RGB[m.source] for m in members],
                radii=0.008,
            ),
        )
    ]


def _footprint(
    pose: Pose2, size: Sequence[float], colour: tuple[int, int, int], label: str
) -> rr.Boxes3D:
    x, y, yaw = pose
    return rr.Boxes3D(
        centers=[[x, y, size[2] / 2.0]],
        half_sizes=[[size[0] / 2.0, size[1] / 2.0, size[2] / 2.0]],
        rotation_axis_angles=[rr.RotationAxisAngle(axis=[0.0, 0.0, 1.0], radians=yaw)],
        colors=[colour],
        labels=[label],
    )


def _arrow(pose: Pose2, length: float, colour: tuple[int, int, int]) -> rr.Arrows3D:
    origin, vector = geometry.heading(pose, length)
    return rr.Arrows3D(origins=[origin], vectors=[vector], colors=[colour], radii=0.015)


def map_worker(state: WorkerState, robot_size: Sequence[float]) -> list[Log]:
    label = "working robot" + (" (deadman stop)" if state.deadman_stopped else "")
    return [
        (paths.MAP_WORKER, _footprint(state.pose, robot_size, ROBOT_RGB, label)),
        (paths.MAP_WORKER_HEADING, _arrow(state.pose, robot_size[0] * 0.8, ROBOT_RGB)),
    ]


def map_local_robot(pose: Pose2, size: Sequence[float], trail: Sequence[Pose2]) -> list[Log]:
    diameter, height = size
    logs: list[Log] = [
        (
            paths.MAP_LOCAL_ROBOT,
            _footprint(pose, (diameter, diameter, height), LOCAL_ROBOT_RGB, "local robot"),
        ),
        (paths.MAP_LOCAL_HEADING, _arrow(pose, diameter, LOCAL_ROBOT_RGB)),
    ]
    if len(trail) >= 2:
        strip = np.full((len(trail), 3), 0.01, dtype=np.float32)
        strip[:, :2] = np.asarray(trail, dtype=np.float32)[:, :2]
        logs.append(
            (paths.MAP_LOCAL_TRAIL, rr.LineStrips3D([strip], colors=LOCAL_ROBOT_RGB, radii=0.006))
        )
    return logs


def _score_colour(score: float, lo: float, hi: float) -> tuple[int, int, int]:
    # Dark blue (worst) to yellow (best) among the candidates drawn.
    t = 0.0 if hi - lo < 1e-9 else (score - lo) / (hi - lo)
    return (int(40 + 215 * t), int(40 + 200 * t), int(160 - 120 * t))


def map_viewpoint(viewpoint: Viewpoint, max_candidates: int) -> list[Log]:
    target = rr.Arrows3D(
        origins=[geometry.heading(viewpoint.target, 0.3)[0]],
        vectors=[geometry.heading(viewpoint.target, 0.3)[1]],
        colors=[(255, 255, 255)],
        radii=0.02,
        labels=[f"viewpoint ({viewpoint.mode}) {viewpoint.score:.2f}"],
    )
    candidates = sorted(viewpoint.candidates, key=lambda c: -c.score)[:max_candidates]
    scores = [c.score for c in candidates]
    lo, hi = (min(scores), max(scores)) if scores else (0.0, 1.0)
    points = rr.Points3D(
        np.asarray([[c.pose[0], c.pose[1], 0.02] for c in candidates], dtype=np.float32).reshape(
            -1, 3
        ),
        colors=[_score_colour(c.score, lo, hi) for c in candidates],
        radii=0.03,
        labels=[f"{c.score:.2f}" for c in candidates],
        show_labels=False,
    )
    return [(paths.MAP_VIEWPOINT, target), (paths.MAP_CANDIDATES, points)]


def map_truth(truth: SimTruth, robot_size: Sequence[float]) -> list[Log]:
    """The simulator's ground truth, grey and labelled "truth" (the team never sees it)."""
    objs = truth.objects
    reference = set(truth.reference_roi)
    ref_objs = [o for o in objs if o.id in reference]
    return [
        (
            paths.MAP_TRUTH_OBJECTS,
            rr.Boxes3D(
                centers=np.asarray([o.position for o in objs], dtype=np.float32).reshape(-1, 3),
                half_sizes=np.asarray([o.size for o in objs], dtype=np.float32).reshape(-1, 3) / 2,
                rotation_axis_angles=[
                    rr.RotationAxisAngle(axis=[0.0, 0.0, 1.0], radians=o.yaw) for o in objs
                ],
                colors=TRUTH_RGB,
                labels=[f"truth {o.cls} #{o.id}" for o in objs],
                show_labels=False,
            ),
        ),
        (
            paths.MAP_TRUTH_ROBOT,
            _footprint(truth.robot_pose, robot_size, TRUTH_RGB, "truth robot"),
        ),
        (
            paths.MAP_TRUTH_REFERENCE_ROI,
            _boxes3d(
                [o.position for o in ref_objs],
                [o.size for o in ref_objs],
                grow=0.12,
                colors=TRUTH_RGB,
                radii=0.004,
                labels=[f"reference ROI {o.cls}" for o in ref_objs],
                show_labels=False,
            ),
        ),
    ]


# --- several local monitors (DESIGN §7) ------------------------------------------------

#: One colour per monitor on the map, in the team file's order (the first keeps the local blue).
MONITOR_RGB = (LOCAL_ROBOT_RGB, (0, 170, 120), (200, 60, 200), (230, 200, 40), (120, 120, 120))


def monitor_colour(index: int) -> tuple[int, int, int]:
    return MONITOR_RGB[index % len(MONITOR_RGB)]


def map_monitor(monitor: str, index: int, pose: Pose2, size: Sequence[float]) -> list[Log]:
    """Another local monitor's base on the map, at map/<m>/base/odom, in its colour."""
    diameter, height = size
    colour = monitor_colour(index)
    path = paths.on_map(f"{monitor}/base/odom")
    return [
        (path, _footprint(pose, (diameter, diameter, height), colour, monitor)),
        (f"{path}/heading", _arrow(pose, diameter, colour)),
    ]


def map_coverage(
    coverages: Sequence[tuple[int, Coverage]], positions: dict[int, Sequence[float]]
) -> list[Log]:
    """Who covers what (DESIGN §7): a line from each monitor to each member it undertook, in
    its colour, and its target spot; members the console does not know are left out."""
    strips: list[list[list[float]]] = []
    colours: list[tuple[int, int, int]] = []
    labels: list[str] = []
    targets: list[list[float]] = []
    target_colours: list[tuple[int, int, int]] = []
    for index, cov in coverages:
        colour = monitor_colour(index)
        x, y, _ = cov.pose
        for member in cov.members:
            where = positions.get(member)
            if where is None:
                continue
            strips.append([[x, y, 0.05], [float(where[0]), float(where[1]), 0.05]])
            colours.append(colour)
            labels.append(f"{cov.monitor}: #{member}")
        targets.append([cov.target[0], cov.target[1], 0.02])
        target_colours.append(colour)
    return [
        (
            paths.MAP_COVERAGE,
            rr.LineStrips3D(strips, colors=colours, labels=labels, radii=0.008),
        ),
        (
            f"{paths.MAP_COVERAGE}/targets",
            rr.Points3D(targets, colors=target_colours, radii=0.05),
        ),
    ]
