"""The simulator's reference ROI dressed as a monitor's input: a proposal, a scene.

Only for `--roi reference` (asked for by name, reported as `roi_source`): it measures the
local view alone, as if the wide view were perfect. No evaluation falls back to it silently.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from team.messages import (
    NameProbability,
    RelationEntry,
    RobotTrack,
    RoiMember,
    RoiProposal,
    SimTruth,
    TrackedObject,
    WideObjects,
)

if TYPE_CHECKING:
    from agents.local_view.config import LocalViewConfig
    from agents.local_view.viewpoint import Scene


def reference_proposal(truth: SimTruth, seq: int) -> tuple[RoiProposal, WideObjects]:
    """What a perfect wide view would publish: the reference ROI and every object."""
    x, y, _ = truth.robot_pose
    vx, vy, _ = truth.robot_velocity
    robot = RobotTrack((x, y, 0.0), (vx, vy, 0.0), (0.0, 0.0, 0.0, 0.0), 1.0)
    members = []
    tracked = []
    roi = set(truth.reference_roi)
    for o in truth.objects:
        tracked.append(
            TrackedObject(
                o.id,
                [NameProbability(o.cls, 1.0)],
                o.position,
                o.velocity,
                o.size,
                (0.0, 0.0, 0.0, 0.0),
            )
        )
        if o.id in roi:
            carried = o.id in truth.grasped  # common fate, as a perfect wide view has it
            entry = RelationEntry(o.id, o.cls, carried, 0.0, 0.0, 1.0, 1.0, 1.0)
            members.append(RoiMember(o.id, o.cls, o.position, o.size, entry))
    proposal = RoiProposal(seq, truth.stamp, 0.5, members, [], robot)
    return proposal, WideObjects(truth.stamp, seq, tracked, robot)


def truth_scene(truth: SimTruth, config: LocalViewConfig) -> Scene | None:
    """The scene as a perfect local view would have it: the reference ROI, every other
    object and the working robot, all true; None without a reference ROI."""
    from agents.local_view.viewpoint import Scene, SceneObject, WorkingRobot

    roi = set(truth.reference_roi)
    objects = [
        SceneObject(o.id, o.position, o.size, (o.velocity[0], o.velocity[1])) for o in truth.objects
    ]
    members = [o for o in objects if o.id in roi]
    if not members:
        return None
    robot = WorkingRobot(
        (truth.robot_pose[0], truth.robot_pose[1]),
        (truth.robot_velocity[0], truth.robot_velocity[1]),
        radius=config.robot.radius_m,
        height=config.robot.height_m,
        body_radius=config.robot.body_radius_m,
    )
    return Scene(members, [o for o in objects if o.id not in roi], robot)
