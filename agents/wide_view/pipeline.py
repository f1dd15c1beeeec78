"""One wide-view frame in, everything the wide view publishes out (DESIGN §4–§6).

perceive (objects, robot, tracks) -> relate (gestalt factors, E) -> select the
ROI -> interpret (sentences, LDA θ) -> warn. Pure: no Zenoh, no clock read
(wall time comes in as `now`). The agent runs it per frame; the evaluations
run the very same object in-process, built by the same `build_pipeline`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from agents.model_files import SITUATION_DIR, resolve_model_dir
from agents.perception.end_effector import ArmObservation
from agents.relations import (
    FACTORS,
    CommonFateLatch,
    RelationParams,
    check_factors,
    expected_semantic_relation,
    relations_for_objects,
    select_roi,
)
from agents.relations.params import RelationModel
from agents.relations.team import (
    TEAM_FACTORS,
    Motion,
    MotionEstimate,
    check_team_factors,
    parse_partners,
    partner_names,
    select_with_hysteresis,
    team_relations,
)
from agents.situation import (
    FrameAssessment,
    GestaltSample,
    ObjectDocument,
    SituationConfig,
    SituationModel,
    SituationTracker,
    assess_frame,
)
from agents.wide_view.config import WideViewConfig
from agents.wide_view.task_mode import TaskModeEstimator, TaskModeParams
from team.messages import (
    DangerWarning,
    LocalOdometry,
    MergedRoi,
    NameProbability,
    RelationEntry,
    Relations,
    RgbdFrame,
    RobotTrack,
    RoiMember,
    RoiOther,
    RoiProposal,
    SituationReport,
    TaskEstimate,
    TrackedObject,
    WideObjects,
)

#: The team model's ROI takes objects in at E >= 1/2, every factor's margin.
TEAM_ENTER = 0.5
#: s of sim time between the teammate's odometry and a frame beyond which it is not used
TEAMMATE_MAX_AGE_S = 0.5


class PerceptionStep(Protocol):
    """What the wide view needs of perception: a frame in, tracks and the robot out."""

    def step(
        self, frame: Any, teammates: Sequence[tuple[float, float]] = ()
    ) -> tuple[list[TrackedObject], RobotTrack | None, Any]: ...


@dataclass(frozen=True, slots=True)
class WideViewOutput:
    objects: WideObjects
    relations: Relations | None  # None when the robot is not in view: nothing to relate to
    roi: RoiProposal | None
    situation: SituationReport | None
    warning: DangerWarning | None
    timings_ms: dict[str, float] = field(default_factory=dict)
    task: TaskEstimate | None = None  # None when the robot is not in view


class WideViewPipeline:
    """The wide view's per-frame state: tracks (in perception), latch, situations, roi_seq.

    Without a situation model (`situation_model=None`, `team train situation` making one)
    the pipeline still builds every object's sentences and documents with
    `situation_config`, and gives no situation report and no warning.
    """

    def __init__(
        self,
        perception: PerceptionStep,
        situation_model: SituationModel | None,
        *,
        params: RelationParams | None = None,
        factors: Iterable[str] | None = None,
        warning_valid_s: float = 0.5,
        situation_config: SituationConfig | None = None,
        task: TaskModeParams | None = None,
    ) -> None:
        self.perception = perception
        self.task = TaskModeEstimator(task)
        self.situation_model = situation_model
        self.params = params or RelationParams()
        # The relation model's factors (all of them unless an ablation says otherwise).
        self.factors = self.check(factors if factors is not None else self.model_factors())
        self.motion = MotionEstimate(
            self.params.v_min,
            self.params.yaw_rate_tau_s,
            reverse_within_s=self.params.reverse_within_s,
        )
        self._motion = Motion(0.0, 0.0, 0.0)
        self._partners = parse_partners(self.params.partners)
        # The team model's last members, per factor set (hysteresis; ablations keep their own).
        self._members: dict[frozenset[str], frozenset[int]] = {}
        self.warning_valid_s = warning_valid_s
        self.latch: CommonFateLatch[int] = CommonFateLatch.from_params(self.params)
        if situation_model is not None:
            situation_config = situation_model.config
        self.situations = SituationTracker(situation_config or SituationConfig())
        self.roi_seq = 0
        self.merged: MergedRoi | None = None
        # The latest odometry of each local monitor, by its name (DESIGN §2, `P/<m>/base/odom`).
        self.teammates: dict[str, LocalOdometry] = {}
        # The documents of the last frame's objects (tokens the model read), for training.
        self.last_documents: dict[int, ObjectDocument] = {}
        # The last frame's assessment (θ per object and of the frame), for the evaluations.
        self.last_assessment: FrameAssessment | None = None
        # The common fate the last frame latched, per track id: `relate` reuses it.
        self._common_fate: dict[int, bool] = {}
        self._semantic_cache: dict[
            tuple[tuple[tuple[str, float], ...], tuple[str, ...]], float
        ] = {}

    def model_factors(self, model: RelationModel | None = None) -> tuple[str, ...]:
        """The factors of a relation model (default: this pipeline's), for the ablation."""
        return TEAM_FACTORS if (model or self.params.model) == "team" else FACTORS

    def check(self, factors: Iterable[str], model: RelationModel | None = None) -> frozenset[str]:
        """A valid non-empty subset of a model's factors, or ValueError."""
        if (model or self.params.model) == "team":
            return frozenset(check_team_factors(factors))
        return frozenset(check_factors(factors))

    def on_teammate(self, odometry: LocalOdometry, monitor: str = "local") -> None:
        """A local monitoring robot's odometry: where it stands is no object of the site,
        whichever of the team's monitors it is."""
        self.teammates[monitor] = odometry

    def _teammates(self, stamp: float) -> list[tuple[float, float]]:
        return [
            (odometry.pose[0], odometry.pose[1])
            for _, odometry in sorted(self.teammates.items())
            if abs(odometry.stamp - stamp) <= TEAMMATE_MAX_AGE_S
        ]

    def semantic(self, obj: TrackedObject, tools: Sequence[str] | None = None) -> float:
        """E_s of an object's top-k names against `tools` (default: the tool names)."""
        return self._semantic_of(_candidates(obj), tools)

    def _semantic_of(
        self, candidates: tuple[tuple[str, float], ...], tools: Sequence[str] | None = None
    ) -> float:
        """E_s of top-k candidates (cached: names change slowly)."""
        tools = tuple(tools) if tools is not None else self.params.tool_names
        key = (candidates, tools)
        value = self._semantic_cache.get(key)
        if value is None:
            if len(self._semantic_cache) > 4096:
                self._semantic_cache.clear()
            value = expected_semantic_relation(list(candidates), tools)
            self._semantic_cache[key] = value
        return value

    def process(self, frame: RgbdFrame, now: float) -> WideViewOutput:
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        objects, robot, perceived = self.perception.step(frame, self._teammates(frame.stamp))
        t1 = time.perf_counter()
        timings["perceive"] = (t1 - t0) * 1e3
        task = self._task(frame, objects, robot, perceived)
        reported = WideObjects(
            stamp=frame.stamp,
            frame_seq=frame.seq,
            objects=[*objects, *self._local_only(objects)],
            robot=robot,
            frame_sent_wall=frame.sent_wall,
        )
        if robot is None:
            # Nothing to relate to: no ROI and no fresh warning, so receivers go stale.
            self.latch.retain({o.id for o in objects})
            self._common_fate = {}
            self._members = {}  # no ROI was published: nothing to hold on to
            self.last_documents = {}
            self.last_assessment = None
            return WideViewOutput(reported, None, None, None, None, timings, task)
        relations, roi = self._relate(frame, objects, robot)
        t2 = time.perf_counter()
        timings["relate"] = (t2 - t1) * 1e3
        situation, warning = self._interpret(frame, objects, robot, relations, now)
        timings["interpret"] = (time.perf_counter() - t2) * 1e3
        return WideViewOutput(reported, relations, roi, situation, warning, timings, task)

    def _task(
        self,
        frame: RgbdFrame,
        objects: Sequence[TrackedObject],
        robot: RobotTrack | None,
        perceived: Any,
    ) -> TaskEstimate | None:
        """The task mode of this frame (agents.wide_view.task_mode), from the robot's body
        and gripper as perception saw them (a perception without them: the robot's track)."""
        observation = getattr(perceived, "robot", None)
        arm = getattr(observation, "arm", None)
        estimate = self.task.update(
            frame.stamp, robot, arm if isinstance(arm, ArmObservation) else None, objects
        )
        if estimate is None:
            return None
        return dataclasses.replace(estimate, frame_seq=frame.seq, sent_wall=frame.sent_wall)

    def relate(
        self,
        frame: RgbdFrame,
        objects: Sequence[TrackedObject],
        robot: RobotTrack,
        factors: Iterable[str],
        model: RelationModel | None = None,
    ) -> tuple[Relations, RoiProposal]:
        """This frame's relations and ROI of `model` (default: the pipeline's) with only
        `factors` kept (the ablation of §9; `paper` beside the team's model).

        Call it after `process` on the same frame's objects: it takes the common fate and
        the robot's motion that frame estimated and steps no shared state (latch, motion,
        roi_seq, situations; each factor set keeps its own hysteresis), so any number of
        factor subsets can be scored on one perception result.
        """
        model = model or self.params.model
        cf = np.array([self._common_fate.get(o.id, False) for o in objects], dtype=np.bool_)
        return self._relations(frame, objects, robot, cf, self.check(factors, model), model)

    def relate_given(
        self, frame: RgbdFrame, objects: Sequence[TrackedObject], robot: RobotTrack
    ) -> tuple[Relations, RoiProposal]:
        """Relations and ROI of objects from elsewhere, stepping the common-fate latch as
        `process` does. For the evaluation that feeds ground truth to the relations alone
        (use a pipeline of its own: this one's latch then follows those objects)."""
        return self._relate(frame, objects, robot)

    def _relate(
        self, frame: RgbdFrame, objects: Sequence[TrackedObject], robot: RobotTrack
    ) -> tuple[Relations, RoiProposal]:
        robot_xy = np.array(robot.position[:2])
        robot_v = np.array(robot.velocity[:2])
        ids = [o.id for o in objects]
        xy = np.array([o.position[:2] for o in objects], dtype=np.float64).reshape(-1, 2)
        v = np.array([o.velocity[:2] for o in objects], dtype=np.float64).reshape(-1, 2)
        self.latch.retain(set(ids))
        cf = self.latch.update_many(ids, robot_xy, robot_v, xy, v) if ids else np.zeros(0, bool)
        self._common_fate = {i: bool(c) for i, c in zip(ids, cf, strict=True)}
        self._motion = self.motion.update(frame.stamp, robot.velocity[:2])
        self.roi_seq += 1
        return self._relations(frame, objects, robot, cf, self.factors, self.params.model)

    def _relations(
        self,
        frame: RgbdFrame,
        objects: Sequence[TrackedObject],
        robot: RobotTrack,
        cf: np.ndarray,
        factors: frozenset[str],
        model: RelationModel,
    ) -> tuple[Relations, RoiProposal]:
        """The published relations are always the paper's factors (the situation model reads
        them); the ROI, its threshold and its members' E are the model's."""
        p = self.params
        robot_xy = np.array(robot.position[:2])
        robot_v = np.array(robot.velocity[:2])
        xy = np.array([o.position[:2] for o in objects], dtype=np.float64).reshape(-1, 2)
        v = np.array([o.velocity[:2] for o in objects], dtype=np.float64).reshape(-1, 2)
        candidates = [_candidates(o) for o in objects]
        e_s = np.array([self._semantic_of(c) for c in candidates], dtype=np.float64)
        paper_factors = check_factors(factors) if model == "paper" else frozenset(FACTORS)
        table = relations_for_objects(robot_xy, robot_v, xy, v, cf, e_s, p, kept=paper_factors)
        entries = [
            RelationEntry(
                id=o.id,
                name=o.name,
                common_fate=bool(table.cf[i]),
                proximity=float(table.D[i]),
                continuity=float(table.phi[i]),
                geometric=float(table.e_g[i]),
                semantic=float(table.e_s[i]),
                value=float(table.e[i]),
            )
            for i, o in enumerate(objects)
        ]
        published = entries
        if model == "paper":
            members, threshold = select_roi({e.id: e.value for e in entries})
        else:
            team_e = self._team_values(objects, candidates, robot, cf, factors)
            previous = self._members.get(factors, frozenset())
            members = select_with_hysteresis(
                team_e, previous, enter=TEAM_ENTER, stay=p.stay_threshold
            )
            self._members[factors] = members
            threshold = TEAM_ENTER
            # the paper's factors as published, the value the team model's
            entries = [dataclasses.replace(e, value=team_e[e.id]) for e in entries]
        by_id = {o.id: o for o in objects}
        roi = RoiProposal(
            roi_seq=self.roi_seq,
            stamp=frame.stamp,
            threshold=threshold,
            members=[
                RoiMember(e.id, e.name, by_id[e.id].position, by_id[e.id].size, e)
                for e in entries
                if e.id in members
            ],
            others=[RoiOther(e.id, e.value) for e in entries if e.id not in members],
            robot=robot,
            sent_wall=frame.sent_wall,
        )
        relations = Relations(frame.stamp, frame.seq, threshold, published)
        return relations, roi

    def _team_values(
        self,
        objects: Sequence[TrackedObject],
        candidates: Sequence[tuple[tuple[str, float], ...]],
        robot: RobotTrack,
        cf: np.ndarray,
        factors: frozenset[str],
    ) -> dict[int, float]:
        """E of the team model (agents.relations.team) per object id."""
        p = self.params
        if not objects:
            return {}
        xy = np.array([o.position[:2] for o in objects], dtype=np.float64).reshape(-1, 2)
        radius = np.array([planar_radius(o.size) for o in objects], dtype=np.float64)
        carried = [o.name for o, c in zip(objects, cf, strict=True) if c]
        # What the gripper handles (the tools, and the carried side of each partner pair):
        # the goal factor's names; where each goes: the destination factor's.
        handled = (*p.tool_names, *self._partners)
        destinations = partner_names(carried, handled, self._partners)
        similarity = np.array([self._semantic_of(c, handled) for c in candidates])
        to_destination = np.array([self._semantic_of(c, destinations) for c in candidates])
        table = team_relations(
            robot.position[:2],
            self._motion,
            xy,
            radius,
            cf,
            similarity,
            p,
            kept=factors,
            object_length=[max(o.size[0], o.size[1]) for o in objects],
            destination_similarity=to_destination if destinations else None,
        )
        return {o.id: float(e) for o, e in zip(objects, table.e, strict=True)}

    def _interpret(
        self,
        frame: RgbdFrame,
        objects: Sequence[TrackedObject],
        robot: RobotTrack,
        relations: Relations,
        now: float,
    ) -> tuple[SituationReport | None, DangerWarning | None]:
        samples = gestalt_samples(frame.stamp, objects, robot, relations)
        names = {o.id: o.name for o in objects}
        documents = self.situations.update(frame.stamp, samples, names)
        self.last_documents = documents
        if self.situation_model is None:
            return None, None
        assessment = self.last_assessment = assess_frame(
            self.situation_model,
            documents,
            stamp=frame.stamp,
            now=now,
            valid_for_s=self.warning_valid_s,
            frame_sent_wall=frame.sent_wall,
        )
        report = SituationReport(frame.stamp, frame.seq, assessment.entries())
        return report, assessment.warning

    def _local_only(self, objects: Sequence[TrackedObject]) -> list[TrackedObject]:
        """Objects only the local view sees (DESIGN §7.3), from its latest merged ROI."""
        if self.merged is None:
            return []
        return [
            TrackedObject(
                id=m.id,
                names=[NameProbability(m.name, 1.0)],
                position=m.position,
                velocity=(0.0, 0.0, 0.0),
                size=m.size,
                box=(0.0, 0.0, 0.0, 0.0),
                source="local",
            )
            for m in self.merged.members
            if m.source == "local"
        ]


def gestalt_samples(
    stamp: float, objects: Sequence[TrackedObject], robot: RobotTrack, relations: Relations
) -> dict[int, GestaltSample]:
    """What the situation tracker reads of one frame: each object's gestalt values (DESIGN §6).

    Pure, from what the wide view publishes (its objects, robot and relations), so that an
    evaluation can rebuild the documents of a recorded episode exactly as the pipeline built
    them. Objects without a relation entry (the local view's own) are left out.
    """
    speed = math.hypot(robot.velocity[0], robot.velocity[1])
    by_id = {entry.id: entry for entry in relations.entries}
    samples = {}
    for obj in objects:
        rel = by_id.get(obj.id)
        if rel is None:
            continue
        dx, dy = obj.position[0] - robot.position[0], obj.position[1] - robot.position[1]
        distance = math.hypot(dx, dy)
        # -d|O - W|/dt = (v_r - v_o) · (O - W) / |O - W|
        closing = (
            (
                (robot.velocity[0] - obj.velocity[0]) * dx
                + (robot.velocity[1] - obj.velocity[1]) * dy
            )
            / distance
            if distance > 1e-6
            else None
        )
        samples[obj.id] = GestaltSample(
            stamp=stamp,
            robot_speed=speed,
            distance=distance,
            closing_speed=closing,
            common_fate=rel.common_fate,
            continuity=min(max(rel.continuity, 0.0), 4.0),
            relation_value=min(max(rel.value, 0.0), 1.0),
            object_radius=planar_radius(obj.size),
            object_height=obj.position[2],  # world z: above the floor
        )
    return samples


def _candidates(obj: TrackedObject) -> tuple[tuple[str, float], ...]:
    """An object's top-k names as E_s's cache key (probabilities to two decimals)."""
    return tuple((n.name, round(n.probability, 2)) for n in obj.names)


def planar_radius(size: Sequence[float]) -> float:
    """Half the object's mean planar extent (m): how far its faces stand from its centre."""
    return max(0.0, (float(size[0]) + float(size[1])) / 4.0)


def build_pipeline(
    config: WideViewConfig, *, situation: SituationModel | SituationConfig | None = None
) -> WideViewPipeline:
    """The wide view's pipeline as its agent runs it: the networks and the situation model
    from `config.model_dir`, the relation parameters from `config`.

    The agent and the in-process evaluations both build it here, so what is scored is what
    runs. Loads torch (and sets its threads for this process) and WordNet (once per
    process). Raises WeightsError (networks) or SituationModelError
    (`<model_dir>/situation`) naming the file and the command that makes it.

    `situation`: None loads `<model_dir>/situation`; a SituationModel is used as given (an
    evaluation of a model written elsewhere); a SituationConfig builds the pipeline without
    a model, for `team train situation`, which makes one from the documents it writes.
    """
    import torch

    from agents.perception.pipeline import WidePerception
    from agents.relations.path_table import warm_path_lengths

    torch.set_num_threads(config.torch_threads)
    model_dir = resolve_model_dir(config.model_dir)
    perception = WidePerception.from_model_dir(model_dir)
    if situation is None:
        situation = SituationModel.load(model_dir / SITUATION_DIR)
    # Once, here, not in the loop: the classes' similarities to the tools, from the table on
    # disk when it has them (WordNet itself takes seconds to load, tens on a busy machine).
    warm_path_lengths(perception.classifier.classes, config.relations.semantic_targets)
    return WideViewPipeline(
        perception,
        situation if isinstance(situation, SituationModel) else None,
        params=config.relations,
        warning_valid_s=config.warning_valid_s,
        situation_config=situation if isinstance(situation, SituationConfig) else None,
        task=config.task,
    )
