"""The local view's loop without the bus: a proposal drives the base to a view that sees it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agents.local_view.config import LocalViewConfig
from agents.local_view.core import LocalViewCore
from agents.local_view.kinematics import body_to_world, body_twist, wrap_angle
from agents.local_view.safety import SafetyParams
from agents.local_view.viewpoint import (
    Scene,
    SceneObject,
    WorkingRobot,
    score_poses,
)
from team.config import ConfigError, load_dataclass
from team.messages import (
    LocalOdometry,
    LocalOverride,
    NameProbability,
    RelationEntry,
    RobotTrack,
    RoiMember,
    RoiProposal,
    TrackedObject,
    WideObjects,
)

CONFIG = LocalViewConfig(own_perception=False)
DT = 1.0 / CONFIG.rate_hz
ROBOT = RobotTrack((0.0, 0.6, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0, 1.0), 0.9)
VALVE = RoiMember(
    4,
    "valve",
    (0.4, 0.0, 0.08),
    (0.16, 0.16, 0.16),
    RelationEntry(4, "valve", False, 0.1, 0.0, 0.9, 0.7, 0.85),
)


def proposal(seq: int) -> RoiProposal:
    return RoiProposal(seq, 0.05 * seq, 0.5, [VALVE], [], robot=ROBOT)


def tracked(id_: int, xy: tuple[float, float], source: str = "wide") -> TrackedObject:
    return TrackedObject(
        id_,
        [NameProbability("debris", 1.0)],
        (xy[0], xy[1], 0.05),
        (0.0, 0.0, 0.0),
        (0.1, 0.1, 0.1),
        (0.0, 0.0, 1.0, 1.0),
        source,  # type: ignore[arg-type]
    )


class KinematicBase:
    """The local robot as an ideal omni base: wheels in, odometry out."""

    def __init__(self, pose: tuple[float, float, float]) -> None:
        self.pose = pose
        self.velocity = (0.0, 0.0, 0.0)
        self.stamp = 0.0

    def odometry(self) -> LocalOdometry:
        return LocalOdometry(self.stamp, self.pose, self.velocity)

    def drive(self, wheels: tuple[float, float, float]) -> None:
        twist = body_twist(wheels, CONFIG.base)
        vx, vy, wz = body_to_world(twist, self.pose[2])
        x, y, yaw = self.pose
        self.pose = (x + vx * DT, y + vy * DT, wrap_angle(yaw + wz * DT))
        self.velocity = (vx, vy, wz)
        self.stamp += DT


def run(
    core: LocalViewCore,
    base: KinematicBase,
    seconds: float,
    start: float = 1000.0,
    fresh_proposals: bool = True,
) -> float:
    now = start
    for i in range(int(seconds / DT)):
        if fresh_proposals:
            core.on_proposal(proposal(i + 1), now)
            core.on_wide_objects(
                WideObjects(base.stamp, i, [tracked(9, base.pose[:2])], ROBOT), now
            )
        core.on_odometry(base.odometry())
        out = core.tick(now)
        assert out.command is not None
        base.drive(out.command.wheels)
        now += DT
    return now


def test_a_proposal_drives_the_base_to_a_view_that_sees_it() -> None:
    core = LocalViewCore(CONFIG, None)
    base = KinematicBase((-1.0, -2.0, 0.0))
    now = run(core, base, 15.0)
    selection = core.last_selection
    assert selection is not None and selection.breakdown["all_visible"] == 1.0
    assert math.dist(base.pose[:2], selection.target[:2]) < 0.05
    # From where the base stands now the valve is in view and unoccluded.
    scene = Scene(
        members=[SceneObject(4, VALVE.position, VALVE.size)],
        robot=WorkingRobot(
            ROBOT.position[:2], radius=CONFIG.robot.radius_m, body_radius=CONFIG.robot.body_radius_m
        ),
    )
    scores = score_poses(
        np.array([base.pose]),
        scene,
        base.pose[:2],
        core.selector.camera,
        CONFIG.viewpoint,
        CONFIG.safety,
    )
    assert scores.all_visible[0]
    assert selection.switched is False and core.selector.switches <= 1
    # Proposals stop: after the 1 s timeout the ROI is the local view's own.
    assert core.tick(now + 1.5).roi.mode == "own_roi"


def test_merged_roi_and_viewpoint_messages() -> None:
    core = LocalViewCore(CONFIG, None)
    base = KinematicBase((-1.0, -2.0, 0.0))
    core.on_proposal(proposal(12), 10.0)
    core.on_odometry(base.odometry())
    out = core.tick(10.1)
    assert out.roi.mode == "merged" and out.roi.based_on == 12
    assert [(m.id, m.source) for m in out.roi.members] == [(4, "wide")]
    assert out.viewpoint is not None and out.viewpoint.mode == "auto"
    assert out.viewpoint.candidates and set(out.viewpoint.breakdown) >= {
        "visibility",
        "framing",
        "centring",
        "side",
        "travel",
        "anticipation",
    }
    assert out.command is not None and out.command.mode == "wheels"
    assert out.command.source == "local_view"
    # 1.2 s later without a new proposal: own ROI (empty: no own perception), idle.
    later = core.tick(11.3)
    assert later.roi.mode == "own_roi" and later.roi.based_on == -1 and not later.roi.members
    assert later.viewpoint is not None and later.viewpoint.mode == "idle"


def test_no_odometry_no_command() -> None:
    core = LocalViewCore(CONFIG, None)
    core.on_proposal(proposal(1), 0.0)
    out = core.tick(0.1)
    assert out.command is None and out.viewpoint is None and out.roi.mode == "merged"


def test_the_local_robot_seen_by_the_wide_view_is_not_an_obstacle() -> None:
    # The wide view reports the local robot as object 9 at its own position; the local
    # robot must not flee from itself. Object 100003, reported back by the wide view as
    # "local", is our own member and must not count as the wide view's.
    core = LocalViewCore(CONFIG, None)
    base = KinematicBase((-1.0, -2.0, 0.0))
    core.on_proposal(proposal(1), 0.0)
    core.on_wide_objects(
        WideObjects(
            0.0, 1, [tracked(9, (-1.0, -2.0)), tracked(100003, (1.0, 1.0), "local")], ROBOT
        ),
        0.0,
    )
    core.on_odometry(base.odometry())
    out = core.tick(0.05)
    assert out.motion is not None and out.motion.clearance_m > 1.0
    assert core.last_merge is not None and 100003 not in core.last_merge.pairs


def test_override_holds_the_base_and_autonomy_resumes() -> None:
    core = LocalViewCore(CONFIG, None)
    base = KinematicBase((-1.0, -2.0, 0.0))
    core.on_proposal(proposal(1), 0.0)
    core.on_odometry(base.odometry())
    core.on_override(LocalOverride(1, 0.0, 0.5, (0.2, 0.0, 0.0)), 0.0)
    held = core.tick(0.1)
    assert held.command is not None and held.command.source == "operator"
    assert held.command.twist == (0.2, 0.0, 0.0)
    assert held.viewpoint is not None and held.viewpoint.mode == "override"
    assert held.roi.mode == "override"
    core.on_proposal(proposal(2), 0.5)
    resumed = core.tick(0.6)
    assert resumed.command is not None and resumed.command.source == "local_view"
    assert resumed.viewpoint is not None and resumed.viewpoint.mode == "auto"


def test_override_keeps_the_safety_distance() -> None:
    # The operator drives straight at the working robot 1.6 m ahead: the filter stops the
    # approach at the safety distance (footprints 0.18 + 0.65, gap 0.3 → centres 1.13 m).
    core = LocalViewCore(CONFIG, None)
    base = KinematicBase((0.0, -1.0, math.pi / 2))
    core.on_proposal(proposal(1), 0.0)
    now = 0.0
    for i in range(60):
        core.on_override(LocalOverride(i, now, 0.5, (0.4, 0.0, 0.0)), now)
        core.on_wide_objects(WideObjects(0.0, i, [], ROBOT), now)
        core.on_odometry(base.odometry())
        out = core.tick(now)
        assert out.command is not None
        base.drive(out.command.wheels)
        now += DT
    assert math.dist(base.pose[:2], ROBOT.position[:2]) >= 0.18 + 0.65 + 0.3 - 0.01


def test_the_same_proposal_again_does_not_refresh_it() -> None:
    # A late-join answer repeating proposal 5 after it went stale must not revive it.
    core = LocalViewCore(CONFIG, None)
    core.on_proposal(proposal(5), 0.0)
    assert core.proposal_fresh(0.9)
    core.on_proposal(proposal(5), 1.5)
    assert not core.proposal_fresh(1.6)
    assert core.tick(1.6).roi.mode == "own_roi"
    core.on_proposal(proposal(6), 1.7)
    assert core.tick(1.8).roi.mode == "merged"


def test_the_viewpoint_is_chosen_a_few_times_a_second() -> None:
    # Ticks 0.05 s apart with a 0.2 s choice period: the selector scores at the first tick
    # and next at 0.2 s; in between the last choice only follows the ROI.
    from agents.local_view.viewpoint import Selection

    core = LocalViewCore(dataclasses.replace(CONFIG, viewpoint_period_s=0.2), None)
    chosen: list[float] = []
    select = core.selector.select

    def counting(
        scene: Scene, pose: tuple[float, float, float], stamp: float = 0.0
    ) -> Selection | None:
        chosen.append(stamp)
        return select(scene, pose, stamp)

    core.selector.select = counting  # type: ignore[method-assign]
    base = KinematicBase((1.5, -1.5, 0.0))
    targets = []
    for i in range(6):  # 0.0 .. 0.25 s
        now = 1000.0 + i * DT
        core.on_proposal(proposal(i + 1), now)
        core.on_odometry(base.odometry())
        out = core.tick(now)
        assert out.viewpoint is not None
        targets.append(out.viewpoint.target)
        base.stamp += DT
    assert chosen == [0.0, pytest.approx(0.2)]
    assert all(t == targets[0] for t in targets)  # the ROI stands still: so does the target


def test_the_viewpoint_looks_for_a_member_whole_as_the_wide_view_measures_it() -> None:
    # The local camera sees only the valve's near half (cut by its image border): 8 cm
    # nearer and half as wide. The published ROI keeps that closer measurement (source
    # "both"); the viewpoint looks for the whole valve the wide camera measured.
    from agents.local_view.merge import LocalObject

    core = LocalViewCore(CONFIG, None)
    base = KinematicBase((-1.0, -2.0, 0.0))
    core.on_proposal(proposal(3), 10.0)
    core.own_objects = [LocalObject(21, "valve", (0.32, 0.0, 0.08), (0.08, 0.16, 0.16), 0.8)]
    core.own_wall = 10.0
    core.on_odometry(base.odometry())
    out = core.tick(10.05)
    assert [(m.id, m.source, m.position) for m in out.roi.members] == [
        (4, "both", (0.32, 0.0, 0.08))
    ]
    assert [(m.id, m.position, m.size) for m in core.last_members] == [
        (4, VALVE.position, VALVE.size)
    ]


def test_objects_are_kept_clear_by_a_margin_for_what_perception_misses() -> None:
    def clearance(margin: float) -> float:
        core = LocalViewCore(
            dataclasses.replace(CONFIG, safety=SafetyParams(obstacle_margin_m=margin)), None
        )
        base = KinematicBase((-1.0, -2.0, 0.0))
        core.on_proposal(proposal(1), 0.0)
        core.on_wide_objects(WideObjects(0.0, 1, [tracked(5, (0.0, -2.0))], ROBOT), 0.0)
        core.on_odometry(base.odometry())
        out = core.tick(0.05)
        assert out.motion is not None
        return out.motion.clearance_m

    assert clearance(0.0) - clearance(0.05) == pytest.approx(0.05)
    with pytest.raises(ValueError, match="obstacle_margin_m"):
        SafetyParams(obstacle_margin_m=-0.1)


@pytest.mark.parametrize("bad", [-0.5, math.inf, math.nan, 9.0])
def test_a_bad_roi_keep_away_is_refused_naming_the_nested_key(bad: float) -> None:
    with pytest.raises(ConfigError, match=r"key 's\.motion': roi_keep_away_m must be"):
        load_dataclass(LocalViewConfig, {"motion": {"roi_keep_away_m": bad}}, source="t", where="s")


@pytest.mark.parametrize("bad", [-1.0, math.nan, 60.0])
def test_a_bad_robot_lookahead_is_refused_naming_the_nested_key(bad: float) -> None:
    with pytest.raises(ConfigError, match=r"key 's\.viewpoint': robot_lookahead_s must be"):
        load_dataclass(
            LocalViewConfig, {"viewpoint": {"robot_lookahead_s": bad}}, source="t", where="s"
        )


def test_each_section_takes_its_own_keys_and_not_another_sections() -> None:
    config = load_dataclass(
        LocalViewConfig,
        {"viewpoint": {"view_hold_s": 2.0}, "safety": {"distance_m": 0.4}},
        source="t",
        where="s",
    )
    assert config.viewpoint.view_hold_s == 2.0 and config.safety.distance_m == 0.4
    # The footprint belongs to the safety section only: the viewpoint has no copy of it.
    with pytest.raises(ConfigError, match="base_radius"):
        load_dataclass(LocalViewConfig, {"viewpoint": {"base_radius": 0.3}}, source="t", where="s")
    with pytest.raises(ConfigError, match="max_speed"):
        load_dataclass(LocalViewConfig, {"max_speed": 0.3}, source="t", where="s")


def test_the_viewpoint_and_the_motion_keep_the_one_safety_section() -> None:
    # One default per value: both parts read the footprint and distance handed to them, and
    # a view is chosen only where the motion's margin lets the base stand (0.3 + 0.05 m).
    core = LocalViewCore(
        dataclasses.replace(CONFIG, safety=SafetyParams(distance_m=0.4, footprint_radius_m=0.2)),
        None,
    )
    assert core.selector.safety is core.motion.safety is core.config.safety
    assert core.selector.safety.view_clearance_m == pytest.approx(0.45)
    assert SafetyParams().view_clearance_m == pytest.approx(0.35)


def test_a_rate_the_motion_gains_cannot_hold_is_refused() -> None:
    with pytest.raises(ValueError, match="approach_gain"):
        LocalViewConfig(rate_hz=2.0)


@pytest.mark.parametrize(
    ("name", "bad"),
    [("watch_horizon_s", -1.0), ("watch_horizon_s", math.nan), ("watch_horizon_s", 30.0)]
    + [("watch_gap_m", -0.1), ("watch_gap_m", math.inf), ("watch_gap_m", 5.0)],
)
def test_a_bad_watch_setting_is_refused_with_its_name(name: str, bad: float) -> None:
    with pytest.raises(ValueError, match=name):
        dataclasses.replace(CONFIG, **{name: bad})
