"""The local view's loop without the bus: messages in, what it publishes out (DESIGN §7).

`LocalViewCore` holds the latest of each input (the caller says when each arrived, by the
wall clock) and, once per control tick, merges the ROI, picks the viewpoint and commands the
base. The agent feeds it from Zenoh inboxes; `team eval viewpoint` feeds it from an
in-process simulator, so both run the very same code.

What it must never do: read the simulator's ground truth, or move without fresh odometry
(no odometry, no command: the base's deadman stops it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from agents.local_view.close_view import CloseView
from agents.local_view.config import LocalViewConfig
from agents.local_view.coverage import (
    CoverageBook,
    CoverageParams,
    MemberSpot,
    MonitorState,
    assign_coverage,
)
from agents.local_view.kinematics import body_to_world, wheel_speeds, world_to_body
from agents.local_view.merge import LocalObject, MergeResult, local_member_id, merge_roi
from agents.local_view.motion import MotionCommand, MotionController, Obstacle, safety_filter
from agents.local_view.override import OverrideLease
from agents.local_view.own_view import OwnRelations, PerceptionGate, PerceptionStep
from agents.local_view.viewpoint import (
    CameraModel,
    KeepClear,
    Scene,
    SceneObject,
    Selection,
    SteadyMembers,
    ViewpointSelector,
    WorkingRobot,
    objects_ahead,
    roi_centroid,
)
from team.messages import (
    Coverage,
    LocalBaseCommand,
    LocalOdometry,
    LocalOverride,
    MergedRoi,
    RgbdFrame,
    RobotTrack,
    RoiProposal,
    TaskEstimate,
    TrackedObject,
    Viewpoint,
    WideObjects,
)

# Wide-view objects this close to the local robot's own centre (beyond its footprint) are the
# local robot itself, which the wide camera sees like any object.
SELF_MARGIN_M = 0.15

ViewpointMode = Literal["auto", "own_roi", "override", "idle"]

#: A teammate's base as an obstacle and occluder (m): the simulated local robot's footprint
#: (radius 0.18 m: a square of this side has it as its circumscribed circle) and its mast.
TEAMMATE_SIZE = (0.18 * math.sqrt(2.0), 0.18 * math.sqrt(2.0), 0.95)
#: A teammate's target spot: the base's footprint, so low it hides nothing.
SPOT_HEIGHT_M = 0.02
#: Scene ids of teammates' bases and of their target spots (no object's id comes near).
TEAMMATE_ID0 = -10_000
SPOT_ID0 = -20_000
#: A teammate's odometry older than this (s, its stamp against ours) is not where it stands.
TEAMMATE_ODOM_MAX_AGE_S = 1.0
#: A helper keeps this much (m) beyond the safety distance from the main monitor's base: it
#: gives way (its safety filter pushes it off first), so the main one's is never the filter
#: that holds back.
YIELD_MARGIN_M = 0.25
#: A helper's base stays this much (m) beyond its footprint and the member's half width off
#: the main monitor's line of sight to a member: its mast would hide it otherwise.
SIGHT_MARGIN_M = 0.1


@dataclass(slots=True)
class CoverageState:
    """This monitor's side of the coverage protocol (DESIGN §7, several local monitors)."""

    me: str
    main: bool
    params: CoverageParams
    book: CoverageBook
    # The teammates' latest odometry (their bases: obstacles and occluders), by name.
    odometry: dict[str, LocalOdometry] = dataclasses.field(default_factory=dict)
    published: Coverage | None = None  # what it undertook last
    next_publish: float = -math.inf
    assigned: frozenset[int] | None = None  # None: the whole ROI (alone, or no proposal)
    main_name: str = ""  # the team's main monitor (this one when `main`)


@dataclass(frozen=True, slots=True)
class TickOutput:
    roi: MergedRoi
    viewpoint: Viewpoint | None  # None without odometry
    command: LocalBaseCommand | None  # None without odometry
    selection: Selection | None = None
    motion: MotionCommand | None = None
    coverage: Coverage | None = None  # due to be published (several monitors only)


class LocalViewCore:
    def __init__(self, config: LocalViewConfig, perception: PerceptionStep | None) -> None:
        self.config = config
        self.perception = perception
        self.relations = OwnRelations(config.relations)
        self.merge_params = config.merge
        self.selector = ViewpointSelector(config.viewpoint, config.camera, config.safety)
        self.steady = SteadyMembers(config.member_join_s, config.member_leave_s)
        self.motion = MotionController(config.motion, config.base, config.safety, config.dt)
        self.lease = OverrideLease(config.override.max_lease_s)
        self.close_view = CloseView(config.close_view, config.viewpoint, config.safety)
        self._close_motion = self.close_view.motion_limits(config.motion)
        self.geometry = config.base
        self.proposal: RoiProposal | None = None
        self.proposal_wall: float | None = None
        self.wide: WideObjects | None = None
        self.wide_wall = -math.inf
        self.odom: LocalOdometry | None = None
        self.own_objects: list[LocalObject] = []
        self.own_tracks: list[TrackedObject] = []
        self.own_robot: RobotTrack | None = None
        self.own_wall = -math.inf
        self.own_stamp = 0.0
        self.mount_known = False
        self.seq = 0
        self.last_merge: MergeResult | None = None
        self.last_selection: Selection | None = None
        self.last_members: list[SceneObject] = []  # the ROI the viewpoint looked for
        self._selected_at = -math.inf  # odometry stamp of the last viewpoint choice
        self._selected_ids: frozenset[int] = frozenset()
        self.last_motion: MotionCommand | None = None
        self.frames_seen = 0
        self.coverage: CoverageState | None = None
        self.perception_gate = PerceptionGate(
            config.own_perception_standing_hz, config.own_perception_refresh_s
        )

    # --- several monitors (DESIGN §7) -----------------------------------------

    def enable_coverage(
        self, me: str, monitors: Sequence[str], main: str, params: CoverageParams
    ) -> None:
        """Share the ROI out with the team's other local monitors (`monitors`, this one
        included; `main` the operator's main view). Without it, this monitor shows it all."""
        book = CoverageBook(me, frozenset(monitors))
        self.coverage = CoverageState(me, me == main, params, book, main_name=main)

    def on_coverage(self, msg: Coverage, now_wall: float) -> bool:
        """A teammate's coverage message; False when it was ignored (counted in the book)."""
        if self.coverage is None:
            return False
        return self.coverage.book.on_message(msg, now_wall, self._known_ids(now_wall))

    def on_alive(self, monitors: Sequence[str]) -> None:
        """The monitors whose liveliness tokens are there (a killed one's goes at once)."""
        if self.coverage is not None:
            self.coverage.book.on_alive(monitors)

    def on_teammate_odometry(self, monitor: str, odom: LocalOdometry) -> None:
        if self.coverage is not None and monitor != self.coverage.me:
            self.coverage.odometry[monitor] = odom

    def _known_ids(self, now_wall: float) -> frozenset[int] | None:
        """The objects a teammate may name: the proposal's members and the wide view's tracks."""
        if self.proposal is None and self.wide is None:
            return None
        ids = {m.id for m in self.proposal.members} if self.proposal is not None else set()
        if self.wide is not None:
            ids |= {o.id for o in self.wide.objects}
        return frozenset(ids)

    def _teammates(self) -> list[tuple[str, LocalOdometry]]:
        """Where the teammates' bases stand now (their own odometry, recent enough), by name."""
        cov, odom = self.coverage, self.odom
        if cov is None or odom is None:
            return []
        return [
            (name, o)
            for name, o in sorted(cov.odometry.items())
            if abs(o.stamp - odom.stamp) <= TEAMMATE_ODOM_MAX_AGE_S
        ]

    def _main_keep_clear(
        self,
        live: Sequence[Coverage],
        teammates: Sequence[tuple[str, LocalOdometry]],
        boxes: dict[int, tuple[tuple[float, float, float], tuple[float, float, float]]],
    ) -> list[KeepClear]:
        """Where a helper must not stand: on the main monitor's way to its target, or on its
        lines of sight (from where it stands and from its target) to the members it shows.
        The main monitor sees no less for having helpers (DESIGN §7: it shows as much of the
        ROI as it can)."""
        cov = self.coverage
        if cov is None or cov.main:
            return []
        main = next((c for c in live if c.main), None)
        if main is None:
            return []
        at = dict(teammates)
        pose = at[main.monitor].pose if main.monitor in at else main.pose
        safety = self.config.safety
        radius = safety.footprint_radius_m
        here, there = (pose[0], pose[1]), (main.target[0], main.target[1])
        # Not nearer the main one's base than the helper's motion, giving way
        # (YIELD_MARGIN_M), lets it stand; not on its way to its target.
        give_way = 2.0 * radius + safety.distance_m + safety.obstacle_margin_m + YIELD_MARGIN_M
        strips = [
            KeepClear(here, here, give_way),
            KeepClear(here, there, 2.0 * radius + safety.distance_m),
        ]
        for eye in (here, there):
            for member in main.members:
                if member in boxes:
                    position, size = boxes[member]
                    width = radius + 0.5 * max(size[0], size[1]) + SIGHT_MARGIN_M
                    strips.append(KeepClear(eye, (position[0], position[1]), width))
        return strips

    def _share_out(
        self, proposal: RoiProposal | None, merge: MergeResult, odom: LocalOdometry, now: float
    ) -> tuple[frozenset[int] | None, list[Coverage]]:
        """The members this monitor undertakes (None: all of them) and the teammates'
        coverage that holds now, by the one rule every monitor computes alike."""
        cov = self.coverage
        if cov is None:
            return None, []
        live = cov.book.live(now)
        if proposal is None or merge.mode != "merged":
            cov.assigned = None  # no shared proposal to split: everyone shows what it can
            return None, live
        mine = cov.published
        me = MonitorState(
            cov.me,
            mine.pose if mine is not None else odom.pose,
            frozenset(mine.members) if mine is not None else frozenset(),
            cov.main,
        )
        states = [me] + [
            MonitorState(c.monitor, c.pose, frozenset(c.members), c.main) for c in live
        ]
        spots = [MemberSpot(m.id, (m.position[0], m.position[1])) for m in proposal.members]
        cov.assigned = assign_coverage(spots, states, cov.params)[cov.me]
        return cov.assigned, live

    # --- inputs -------------------------------------------------------------

    def on_proposal(self, proposal: RoiProposal, now_wall: float) -> None:
        # An older proposal is the late-join answer racing the live stream: drop it. A wide
        # view that restarted counts from 1 again: take it once the current one is stale.
        current_fresh = self.proposal_wall is not None and (
            now_wall - self.proposal_wall <= self.merge_params.proposal_timeout_s
        )
        if self.proposal is not None and proposal.roi_seq < self.proposal.roi_seq and current_fresh:
            return
        # The same proposal again (a late-join answer for what we already hold) is no news:
        # it must not make a stale proposal look fresh.
        if self.proposal is not None and proposal.roi_seq == self.proposal.roi_seq:
            return
        self.proposal = proposal
        self.proposal_wall = now_wall

    def proposal_fresh(self, now_wall: float) -> bool:
        return self.proposal_wall is not None and (
            now_wall - self.proposal_wall <= self.merge_params.proposal_timeout_s
        )

    def on_wide_objects(self, objects: WideObjects, now_wall: float) -> None:
        self.wide = objects
        self.wide_wall = now_wall

    def on_task(self, task: TaskEstimate, now_wall: float) -> None:
        self.close_view.on_task(task, now_wall)

    def on_odometry(self, odom: LocalOdometry) -> None:
        self.odom = odom

    def on_override(self, msg: LocalOverride, now_wall: float) -> None:
        self.lease.update(msg, now_wall)

    def on_frame(self, frame: RgbdFrame, now_wall: float) -> None:
        """Own perception and relations for one local frame (FrameRejected propagates)."""
        self._refresh_camera(frame)
        if self.perception is None:
            return
        if not self.perception_gate.can_skip(frame):
            self.own_tracks, self.own_robot, _ = self.perception.step(frame)
            self.perception_gate.perceived(frame)
        # Skipped, the tracks still hold; the relations follow the working robot anyway.
        robot_xy, robot_v = self._robot_for_relations(now_wall)
        self.own_objects = self.relations.evaluate(self.own_tracks, robot_xy, robot_v)
        self.own_wall = now_wall
        self.own_stamp = frame.stamp
        self.frames_seen += 1

    def _refresh_camera(self, frame: RgbdFrame) -> None:
        """The camera model from the frame itself: FOV from K, the mount from the pose."""
        hfov, vfov = CameraModel.fov_from_intrinsics(frame.K, frame.width, frame.height)
        camera = dataclasses.replace(
            self.selector.camera, hfov=hfov, vfov=vfov, depth_range=frame.depth_range
        )
        odom = self.odom
        # The mount is fixed: measure it once while the base stands still (the frame and the
        # odometry then agree whatever their small time offset).
        if not self.mount_known and odom is not None and math.hypot(*odom.velocity[:2]) < 0.02:
            height, pitch, forward = CameraModel.mount_from_pose(frame.world_T_camera, odom.pose)
            camera = dataclasses.replace(camera, height=height, pitch=pitch, forward=forward)
            self.mount_known = True
        self.selector.camera = camera

    # --- the tick -----------------------------------------------------------

    def _wide_fresh(self, now_wall: float) -> WideObjects | None:
        if (
            self.wide is None
            or now_wall - self.wide_wall > self.config.merge.wide_objects_timeout_s
        ):
            return None
        return self.wide

    def _robot_track(self, now_wall: float) -> RobotTrack | None:
        """The working robot: the local camera's own detection first (it is closer), then
        the wide view's latest track, then the proposal's."""
        if self.own_robot is not None and now_wall - self.own_wall <= (
            self.config.merge.local_objects_timeout_s
        ):
            return self.own_robot
        wide = self._wide_fresh(now_wall)
        if wide is not None and wide.robot is not None:
            return wide.robot
        if (
            self.proposal is not None
            and self.proposal_wall is not None
            and (now_wall - self.proposal_wall <= self.merge_params.proposal_timeout_s)
        ):
            return self.proposal.robot
        return None

    def _robot_for_relations(
        self, now_wall: float
    ) -> tuple[tuple[float, float] | None, tuple[float, float]]:
        track = self._robot_track(now_wall)
        if track is None:
            return None, (0.0, 0.0)
        return (track.position[0], track.position[1]), (track.velocity[0], track.velocity[1])

    def _is_self(self, xy: tuple[float, float]) -> bool:
        if self.odom is None:
            return False
        x, y, _ = self.odom.pose
        return (
            math.hypot(xy[0] - x, xy[1] - y)
            <= self.config.safety.footprint_radius_m + SELF_MARGIN_M
        )

    def tick(self, now_wall: float) -> TickOutput:
        c = self.config
        lease = self.lease.active(now_wall)
        wide = self._wide_fresh(now_wall)
        robot = self._robot_track(now_wall)
        own_fresh = now_wall - self.own_wall <= c.merge.local_objects_timeout_s
        local = self.own_objects if own_fresh else []

        proposal = self.proposal
        if proposal is not None:
            kept = [m for m in proposal.members if not self._is_self(m.position[:2])]
            if len(kept) != len(proposal.members):
                proposal = dataclasses.replace(proposal, members=kept)
        # The wide view reports our local-only members back as source "local" (DESIGN §7.3):
        # they are not things the wide view sees.
        wide_objects = [
            o
            for o in (wide.objects if wide is not None else [])
            if o.source != "local" and not self._is_self(o.position[:2])
        ]
        robot_xy = (robot.position[0], robot.position[1]) if robot is not None else None
        merge = merge_roi(
            proposal,
            self.proposal_wall,
            local,
            now_wall,
            wide_positions={o.id: o.position for o in wide_objects},
            robot_footprint=(robot_xy, c.robot.radius_m) if robot_xy is not None else None,
            params=self.merge_params,
        )
        self.last_merge = merge
        stamp = (
            proposal.stamp if merge.mode == "merged" and proposal is not None else self.own_stamp
        )
        # Published every tick, empty or not: the mode itself is news (DESIGN §7.4).
        roi_msg = merge.to_message(stamp, now_wall, override=lease is not None)

        odom = self.odom
        if odom is None:  # no odometry, no motion: the base's deadman holds it
            return TickOutput(roi_msg, None, None)

        # The scene: the merged members (steadied: a flickering member does not move the
        # base), every other object either view knows, the robot.
        # Velocities from the wide view's tracks (for the viewpoint's prediction).
        velocity_of = {o.id: (o.velocity[0], o.velocity[1]) for o in wide_objects}
        # Where the viewpoint must look, a member's whole box matters: the wide camera sees
        # it whole, the local one may see only the part inside its image (a crate cut by the
        # border measures smaller, so it would seem to fit). The published ROI keeps the
        # local measurement (DESIGN §7); the viewpoint takes the wide view's.
        wide_box = {
            m.id: (m.position, m.size) for m in (proposal.members if proposal is not None else [])
        }
        shared = proposal if merge.mode == "merged" else None  # the split's common input
        assigned, live = self._share_out(shared, merge, odom, now_wall)
        teammates = self._teammates()
        # The main monitor's objective is a lone monitor's (DESIGN §7): its teammates make
        # way for it, it keeps clear of their bases for safety alone.
        is_main = self.coverage is None or self.coverage.main
        # What stands where a teammate reports itself is that teammate, not an object.
        wide_objects = [
            o
            for o in wide_objects
            if not any(
                math.dist(o.position[:2], t.pose[:2]) <= c.safety.footprint_radius_m + SELF_MARGIN_M
                for _, t in teammates
            )
        ]
        # Several monitors: the viewpoint looks for what this one undertook (and for what
        # only it sees); the rest of the ROI is the teammates' to show, an object here.
        mine = [
            m for m in merge.members if assigned is None or m.id in assigned or m.source == "local"
        ]
        members = self.steady.update(
            [
                SceneObject(
                    m.id,
                    *wide_box.get(m.id, (m.position, m.size)),
                    velocity_of.get(m.id, (0.0, 0.0)),
                )
                for m in mine
            ],
            odom.stamp,
        )
        self.last_members = members
        member_ids = {m.id for m in members}
        others = [
            SceneObject(o.id, o.position, o.size) for o in wide_objects if o.id not in member_ids
        ]
        known = member_ids | {o.id for o in others}
        others += [
            SceneObject(m.id, *wide_box.get(m.id, (m.position, m.size)))
            for m in merge.members
            if m.id not in known
        ]
        # The teammates' bases: kept clear of as any object, and they hide what lies behind.
        bases = [
            SceneObject(
                TEAMMATE_ID0 - k,
                (t.pose[0], t.pose[1], 0.5 * TEAMMATE_SIZE[2]),
                TEAMMATE_SIZE,
                (t.velocity[0], t.velocity[1]),
            )
            for k, (_, t) in enumerate(teammates)
        ]
        # Of the local view's own objects only those the wide view does not have, and not the
        # pieces of the working robot its segmentation cuts out (inside the robot's circle).
        others += [
            SceneObject(local_member_id(o.id), o.position, o.size)
            for o in local
            if o.id in merge.hidden
            and local_member_id(o.id) not in member_ids
            and not (
                robot_xy is not None and math.dist(o.position[:2], robot_xy) <= c.robot.radius_m
            )
        ]
        working = (
            WorkingRobot(
                (robot.position[0], robot.position[1]),
                (robot.velocity[0], robot.velocity[1]),
                radius=c.robot.radius_m,
                height=c.robot.height_m,
                body_radius=c.robot.body_radius_m,
            )
            if robot is not None
            else None
        )
        watch = (
            objects_ahead(
                others,  # not the teammates' bases: a teammate never joins the ROI
                working,
                c.watch_horizon_s,
                c.watch_gap_m,
            )
            if working is not None and c.watch_horizon_s > 0.0
            else []
        )
        if is_main:
            # Its view as a lone monitor's: the helpers are out of its way and its sight
            # (they keep clear of both), their targets are not spots it must leave them.
            scene = Scene(members=members, others=others, robot=working, watch=watch)
        else:
            # The teammates' targets: spots a candidate keeps clear of, hiding nothing
            # (viewpoint only: the base may pass a spot on its way; the motion keeps clear of
            # bases). The main monitor's way and lines of sight are kept clear as well.
            spot = self.coverage.params.spot_radius_m * math.sqrt(2.0) if self.coverage else 0.0
            spots = [
                SceneObject(
                    SPOT_ID0 - k,
                    (t.target[0], t.target[1], 0.5 * SPOT_HEIGHT_M),
                    (spot, spot, SPOT_HEIGHT_M),
                )
                for k, t in enumerate(live)
            ]
            scene = Scene(
                members=members,
                others=[*others, *bases, *spots],
                robot=working,
                watch=watch,
                keep_clear=self._main_keep_clear(live, teammates, wide_box),
            )
        grow = self.config.safety.obstacle_margin_m
        obstacles = [
            Obstacle(o.position[0], o.position[1], o.footprint_radius + grow)
            for o in [*members, *others]
        ]
        main_name = self.coverage.main_name if self.coverage is not None else ""
        for (name, _), base in zip(teammates, bases, strict=True):
            # A helper gives way to the main monitor: it keeps further off than the main one.
            give_way = YIELD_MARGIN_M if not is_main and name == main_name else 0.0
            radius = base.footprint_radius + grow + give_way
            obstacles.append(Obstacle(base.position[0], base.position[1], radius))
        if working is not None:
            obstacles.append(Obstacle(*working.position, working.radius, *working.velocity))

        # DESIGN §7, task mode: while the robot works and this is the main monitor, its
        # target is the close view (agents.local_view.close_view), not the ROI view's.
        # The other monitors keep covering the ROI (their share of it).
        close = (
            self.close_view.target(scene, odom.pose, self.selector.camera, now_wall)
            if lease is None and is_main
            else None
        )
        selection = None
        if close is None and lease is None and members:
            # The viewpoint is chosen every viewpoint_period_s (scoring is the costly part;
            # the motion runs every tick) and at once when the ROI's membership changes.
            ids = frozenset(member_ids)
            due = (
                self.last_selection is None
                or ids != self._selected_ids
                or odom.stamp - self._selected_at >= c.viewpoint_period_s
                or odom.stamp < self._selected_at
            )
            if due:
                selection = self.selector.select(scene, odom.pose, odom.stamp)
                if selection is None and scene.keep_clear:
                    # No view off the main monitor's way and sight: one in it beats none
                    # (the safety distance still holds).
                    clear = dataclasses.replace(scene, keep_clear=())
                    selection = self.selector.select(clear, odom.pose, odom.stamp)
                self._selected_at = odom.stamp
                self._selected_ids = ids
            elif self.last_selection is not None:
                selection = self.selector.follow(self.last_selection, scene)
        self.last_selection = selection
        selection = close or selection

        mode: ViewpointMode
        if lease is not None:
            mode = "override"
        elif selection is None:
            mode = "idle"
        elif merge.mode == "own_roi":
            mode = "own_roi"
        else:
            mode = "auto"
        viewpoint = Viewpoint(
            stamp=odom.stamp,
            mode=mode,
            target=selection.target if selection is not None else odom.pose,
            score=selection.score if selection is not None else 0.0,
            breakdown=selection.breakdown if selection is not None else {},
            candidates=selection.candidates if selection is not None else [],
        )

        self.seq += 1
        if lease is not None:
            command = self._override_command(lease.twist, odom, obstacles, now_wall)
            self.motion.reset()  # autonomy resumes from wherever the operator left it
            self.last_motion = None
            coverage = self._coverage_due(shared, selection, odom, now_wall)
            return TickOutput(roi_msg, viewpoint, command, selection, None, coverage)
        aim = None
        go_around = []
        if members:
            centroid = roi_centroid(members)
            aim = (float(centroid[0]), float(centroid[1]))
            if c.motion.roi_keep_away_m > 0.0:
                # Nearer than the candidate rings the ROI does not fit the image: on the way
                # to a target the base goes round it (a detour, not a safety limit).
                safety = c.safety
                reach = c.motion.roi_keep_away_m - safety.footprint_radius_m - safety.distance_m
                go_around.append(Obstacle(*aim, max(reach - c.motion.detour_margin_m, 0.0)))
        if close is not None:
            aim, go_around = self.close_view.work_point(), []
        self.motion.params = self._close_motion if close is not None else c.motion
        motion = self.motion.step(
            odom.pose,
            odom.velocity,
            selection.target if selection is not None else None,
            aim,
            obstacles,
            go_around,
        )
        self.last_motion = motion
        command = LocalBaseCommand(
            seq=self.seq,
            sent_wall=now_wall,
            mode=c.command_mode,
            twist=motion.twist,
            wheels=motion.wheels,
            source="local_view",
        )
        coverage = self._coverage_due(shared, selection, odom, now_wall)
        return TickOutput(roi_msg, viewpoint, command, selection, motion, coverage)

    def _coverage_due(
        self,
        proposal: RoiProposal | None,
        selection: Selection | None,
        odom: LocalOdometry,
        now_wall: float,
    ) -> Coverage | None:
        """This monitor's coverage message when one is due (every publish_period_s)."""
        cov = self.coverage
        if cov is None or now_wall < cov.next_publish:
            return None
        cov.next_publish = now_wall + cov.params.publish_period_s
        shared = {m.id for m in proposal.members} if proposal is not None else set()
        assigned = cov.assigned if cov.assigned is not None else frozenset(shared)
        msg = Coverage(
            monitor=cov.me,
            stamp=odom.stamp,
            based_on=proposal.roi_seq if proposal is not None else -1,
            members=sorted(assigned & shared),
            target=selection.target if selection is not None else odom.pose,
            pose=odom.pose,
            expires_wall=now_wall + cov.params.expiry_s,
            main=cov.main,
            sent_wall=now_wall,
        )
        cov.published = msg
        return msg

    def _override_command(
        self,
        twist: tuple[float, float, float],
        odom: LocalOdometry,
        obstacles: list[Obstacle],
        now_wall: float,
    ) -> LocalBaseCommand:
        """The operator's twist, through the safety filter unless the config says not to."""
        if self.config.override.keeps_safety:
            yaw = odom.pose[2]
            world = body_to_world(twist, yaw)
            (vx, vy), _ = safety_filter(
                (odom.pose[0], odom.pose[1]),
                (world[0], world[1]),
                None,
                obstacles,
                self.motion.params,
                self.config.safety,
            )
            twist = world_to_body((vx, vy, world[2]), yaw)
        return LocalBaseCommand(
            seq=self.seq,
            sent_wall=now_wall,
            mode=self.config.command_mode,
            twist=twist,
            wheels=wheel_speeds(twist, self.geometry),
            source="operator",
        )
