"""Small, well-formed messages of every key the console reads, for its tests.

A site of three objects in front of the wide camera: a valve and a pipe close
to the robot (in the ROI) and a debris farther off; a local camera looking at
them from the side. The numbers are plausible, not computed by the monitors.
"""

from __future__ import annotations

import math
import time

import numpy as np

from team.messages import (
    DangerousObject,
    DangerWarning,
    LocalOdometry,
    MergedMember,
    MergedRoi,
    NameProbability,
    RelationEntry,
    Relations,
    RgbdFrame,
    RobotTrack,
    RoiMember,
    RoiOther,
    RoiProposal,
    SimTruth,
    Situation,
    SituationEntry,
    SituationReport,
    TrackedObject,
    TruthObject,
    ViewCandidate,
    Viewpoint,
    WarningLevel,
    WideObjects,
    WorkerState,
)

WIDTH, HEIGHT = 64, 48
K = np.array([[50.0, 0.0, WIDTH / 2], [0.0, 50.0, HEIGHT / 2], [0.0, 0.0, 1.0]])

OBJECTS = [  # id, name, position, size, box in the wide image, E
    (1, "valve", (2.0, 0.3, 0.1), (0.2, 0.2, 0.2), (30.0, 20.0, 38.0, 28.0), 0.82),
    (2, "pipe", (2.2, -0.2, 0.05), (0.8, 0.1, 0.1), (20.0, 25.0, 40.0, 30.0), 0.74),
    (3, "debris", (3.0, 1.0, 0.1), (0.3, 0.3, 0.2), (5.0, 10.0, 12.0, 16.0), 0.21),
]
THRESHOLD = 0.5


def look_at(eye: tuple[float, float, float], target: tuple[float, float, float]) -> np.ndarray:
    """world_T_camera of an OpenCV camera at `eye` looking at `target` (world z up)."""
    forward = np.subtract(target, eye).astype(float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, down, forward, eye
    return pose


def frame(camera: str, stamp: float, seq: int) -> RgbdFrame:
    rgb = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    rgb[:, :, 0] = np.linspace(0, 255, WIDTH, dtype=np.uint8)[None, :]
    rgb[:, :, 1] = (seq * 7) % 256
    depth = np.full((HEIGHT, WIDTH), 2.0, np.float32)
    if camera == "wide":
        pose = look_at((0.0, 0.0, 2.5), (2.0, 0.0, 0.0))
    else:
        pose = look_at((2.1, -1.2, 0.6), (2.1, 0.0, 0.1))
    return RgbdFrame(camera, stamp, seq, K, pose, rgb, depth, sent_wall=time.time())


def objects(stamp: float, seq: int) -> WideObjects:
    tracks = [
        TrackedObject(
            id=i,
            names=[NameProbability(name, 0.9), NameProbability("unknown", 0.1)],
            position=pos,
            velocity=(0.0, 0.0, 0.0),
            size=size,
            box=box,
        )
        for i, name, pos, size, box, _ in OBJECTS
    ]
    robot = RobotTrack((1.5, 0.0, 0.25), (0.2, 0.0, 0.0), (10.0, 20.0, 30.0, 40.0), 0.95)
    return WideObjects(stamp, seq, tracks, robot)


def relations(stamp: float, seq: int) -> Relations:
    entries = [
        RelationEntry(i, name, False, 0.1 * i, 0.2, e, e - 0.05, e)
        for i, name, _, _, _, e in OBJECTS
    ]
    return Relations(stamp, seq, THRESHOLD, entries)


def roi(stamp: float, seq: int) -> RoiProposal:
    rel = {e.id: e for e in relations(stamp, seq).entries}
    members = [
        RoiMember(i, name, pos, size, rel[i])
        for i, name, pos, size, _, e in OBJECTS
        if e > THRESHOLD
    ]
    others = [RoiOther(i, e) for i, _, _, _, _, e in OBJECTS if e <= THRESHOLD]
    return RoiProposal(seq, stamp, THRESHOLD, members, others, sent_wall=time.time())


def merged(stamp: float, based_on: int) -> MergedRoi:
    members = [
        MergedMember(1, "valve", OBJECTS[0][2], OBJECTS[0][3], 0.82, "both"),
        MergedMember(2, "pipe", OBJECTS[1][2], OBJECTS[1][3], 0.74, "wide"),
        MergedMember(100_007, "unknown", (2.4, 0.1, 0.05), (0.1, 0.1, 0.1), 0.6, "local"),
    ]
    return MergedRoi(based_on, stamp, THRESHOLD, members, "merged", sent_wall=time.time())


def situation(stamp: float, seq: int) -> SituationReport:
    theta = {s.value: 1.0 / 3.0 for s in Situation}
    entries = [SituationEntry(1, "valve", "robot approaches valve; robot is moving", theta)]
    return SituationReport(stamp, seq, entries)


def warning(
    stamp: float, level: WarningLevel = WarningLevel.RED, lease_s: float = 5.0
) -> DangerWarning:
    now = time.time()
    dangerous = [DangerousObject(1, "valve", 0.81, "robot approaches valve; robot is moving", 1.6)]
    return DangerWarning(
        stamp, level, 0.81, dangerous, "robot approaches valve", now + lease_s, sent_wall=now
    )


def viewpoint(stamp: float) -> Viewpoint:
    candidates = [
        ViewCandidate((2.1 + math.cos(a), math.sin(a), a + math.pi), 0.5 + 0.4 * math.cos(a), {})
        for a in np.linspace(-math.pi, math.pi, 12, endpoint=False)
    ]
    return Viewpoint(
        stamp,
        "auto",
        (2.1, -1.2, math.pi / 2),
        0.9,
        {"visibility": 1.0, "framing": 0.7},
        candidates,
    )


def odometry(stamp: float) -> LocalOdometry:
    return LocalOdometry(stamp, (2.1, -1.2 + 0.01 * stamp, math.pi / 2), (0.0, 0.01, 0.0))


def worker(stamp: float) -> WorkerState:
    return WorkerState(
        stamp, (1.5, 0.0, 0.0), (0.2, 0.0, 0.0), [0.0, 0.5, -0.5, 0.0], 0.0, False, False
    )


def truth(stamp: float) -> SimTruth:
    objs = [
        TruthObject(i, name, True, pos, 0.0, (0.0, 0.0, 0.0), size)
        for i, name, pos, size, _, _ in OBJECTS
    ]
    return SimTruth(
        stamp=stamp,
        scenario="test",
        episode=0,
        situation=Situation.TRANSPORTATION,
        objects=objs,
        robot_pose=(1.5, 0.0, 0.0),
        robot_velocity=(0.2, 0.0, 0.0),
        robot_boxes={},
        robot_mask_ids={},
        contacts=[],
        grasped=[],
        reference_roi=[1, 2],
        local_pose=(2.1, -1.2, math.pi / 2),
    )
