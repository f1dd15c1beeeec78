"""The main monitor among helpers (DESIGN §7, several local monitors): it chooses as a lone
monitor would, and the helpers keep off its way and its lines of sight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.local_view.core import SIGHT_MARGIN_M, LocalViewCore
from agents.local_view.coverage import CoverageParams
from agents.local_view.viewpoint import (
    KeepClear,
    Scene,
    SceneObject,
    distance_to_segments,
    score_poses,
)
from team.messages import Coverage, LocalOdometry, Pose2, WideObjects
from tests.local_view.test_core import CONFIG, ROBOT, VALVE, proposal

NOW = 1000.0
TEAM = ("local", "local2", "local3")


def core(me: str | None, team: tuple[str, ...] = TEAM) -> LocalViewCore:
    """A local view without its own perception; alone when `me` is None."""
    view = LocalViewCore(CONFIG, None)
    if me is not None:
        view.enable_coverage(me, list(team), "local", CoverageParams())
    return view


def feed(view: LocalViewCore, pose: Pose2) -> None:
    view.on_proposal(proposal(1), NOW)
    view.on_wide_objects(WideObjects(0.05, 1, [], ROBOT), NOW)
    view.on_odometry(LocalOdometry(0.05, pose, (0.0, 0.0, 0.0)))


def teammate(
    view: LocalViewCore,
    name: str,
    pose: Pose2,
    *,
    main: bool = False,
    at: tuple[float, int, float] = (0.05, 1, NOW),
) -> None:
    """A teammate standing at `pose`, bound there, showing the valve; `at`: its odometry's
    stamp, the proposal it answers, the wall clock now."""
    stamp, seq, now = at
    view.on_teammate_odometry(name, LocalOdometry(stamp, pose, (0.0, 0.0, 0.0)))
    msg = Coverage(name, stamp, seq, [VALVE.id], pose, pose, now + 1.0, main)
    assert view.on_coverage(msg, now)


def target(view: LocalViewCore) -> Pose2:
    out = view.tick(NOW)
    assert out.selection is not None
    return out.selection.target


def test_the_main_monitor_chooses_its_lone_pose_whatever_its_helpers_do() -> None:
    start = (-1.0, -2.0, 0.0)
    lone = core(None)
    feed(lone, start)
    alone = target(lone)
    # The helpers stand in its way: local2 on its lone target (and bound there), local3 on
    # its line of sight to the valve, halfway. A lone monitor's objective is the main's: it
    # still heads for the same pose (the helpers make way; its motion keeps the safety
    # distance from their bases meanwhile).
    main = core("local")
    feed(main, start)
    halfway = (0.5 * (alone[0] + VALVE.position[0]), 0.5 * (alone[1] + VALVE.position[1]), 0.0)
    teammate(main, "local2", alone)
    teammate(main, "local3", halfway)
    assert target(main) == pytest.approx(alone, abs=1e-9)


def test_a_helper_keeps_off_the_main_monitors_line_of_sight() -> None:
    # The main monitor stands at (-1.8, 0) and shows the valve at (0.4, 0); the helper at
    # (-1.1, -0.05) shows the valve too (two monitors, one member: it is the helper's group).
    main_pose = (-1.8, 0.0, 0.0)
    start = (-1.1, -0.05, 0.0)
    sight = KeepClear(main_pose[:2], VALVE.position[:2], 0.0)

    def off_sight(pose: Pose2) -> float:
        return float(distance_to_segments(np.array([pose[:2]]), [sight])[0, 0])

    # Without the main monitor's word it would stay where it is (1.5 m from the valve, the
    # view from here is good), 0.05 m off that line: in the way.
    unaware = core("local2", ("local", "local2"))
    feed(unaware, start)
    assert off_sight(target(unaware)) < 0.1
    # Told where the main one stands and what it shows, it keeps its base (0.18 m) and the
    # valve's half width (0.08 m) and a margin off that line.
    helper = core("local2", ("local", "local2"))
    feed(helper, start)
    teammate(helper, "local", main_pose, main=True)
    chosen = target(helper)
    need = CONFIG.safety.footprint_radius_m + 0.5 * VALVE.size[0] + SIGHT_MARGIN_M
    assert off_sight(chosen) >= need - 1e-9
    # and it stands off the main one's base by the safety distance (0.3 m), the obstacle
    # margin (0.05 m) and the 0.25 m it gives way by: its motion would hold it there.
    free = math.dist(chosen[:2], main_pose[:2]) - 2 * CONFIG.safety.footprint_radius_m
    assert free >= 0.3 + 0.05 + 0.25 - 1e-9


def test_floor_kept_clear_discards_the_candidates_on_it() -> None:
    # A strip from (-2, 0) to (0, 0), 0.5 m wide: (-1, 0.4) lies 0.4 m off it, (-1, 0.6)
    # 0.6 m, (-2.3, 0) 0.3 m beyond its end.
    strip = KeepClear((-2.0, 0.0), (0.0, 0.0), 0.5)
    poses = np.array([[-1.0, 0.4, 0.0], [-1.0, 0.6, 0.0], [-2.3, 0.0, 0.0]])
    assert distance_to_segments(poses[:, :2], [strip])[:, 0] == pytest.approx([0.4, 0.6, 0.3])
    scene = Scene(members=[SceneObject(1, (1.5, 0.0, 0.1), (0.2, 0.2, 0.2))])
    camera = LocalViewCore(CONFIG, None).selector.camera

    def valid(with_strip: bool) -> list[bool]:
        strips = [strip] if with_strip else []
        kept = Scene(members=scene.members, keep_clear=strips)
        scores = score_poses(poses, kept, (0.0, 0.0), camera, CONFIG.viewpoint, CONFIG.safety)
        return [bool(v) for v in scores.valid]

    assert valid(False) == [True, True, True]
    assert valid(True) == [False, True, False]


def test_a_helper_too_near_the_main_monitor_gives_way() -> None:
    from tests.local_view.test_core import DT, KinematicBase

    # The helper starts 0.7 m from the main monitor's centre (0.34 m free between their
    # footprints, beyond the safety distance but within the 0.6 m a helper keeps): within
    # 6 s it stands off by at least 0.6 m, off the main one's line of sight.
    main_pose = (-1.8, 0.0, 0.0)
    helper = core("local2", ("local", "local2"))
    base = KinematicBase((-1.1, -0.05, 0.0))
    now = NOW
    for i in range(int(6.0 / DT)):
        helper.on_proposal(proposal(i + 1), now)
        helper.on_wide_objects(WideObjects(base.stamp, i, [], ROBOT), now)
        helper.on_odometry(base.odometry())
        teammate(helper, "local", main_pose, main=True, at=(base.stamp, i + 1, now))
        out = helper.tick(now)
        assert out.command is not None
        base.drive(out.command.wheels)
        now += DT
    free = math.dist(base.pose[:2], main_pose[:2]) - 2 * CONFIG.safety.footprint_radius_m
    assert free >= 0.6 - 0.02
    sight = KeepClear(main_pose[:2], VALVE.position[:2], 0.0)
    off = float(distance_to_segments(np.array([base.pose[:2]]), [sight])[0, 0])
    assert off >= CONFIG.safety.footprint_radius_m + 0.5 * VALVE.size[0] + SIGHT_MARGIN_M - 0.02
