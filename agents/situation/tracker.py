"""Per-object histories, documents and the frame's assessment (DESIGN §6).

The wide view's loop, per frame: `tracker.update(stamp, samples, names)` turns each object's
gestalt sample into a sentence and a document (the words of its recent sentences), then
`assess_frame(model, documents, ...)` gives θ and a level per object, the frame's θ and its
warning. Both are plain Python; no bus, no clock read here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

from agents.situation.config import SituationConfig
from agents.situation.danger import DEFAULT_VALID_FOR_S, danger_level, frame_warning
from agents.situation.labels import Level, Situation
from agents.situation.model import SituationModel
from agents.situation.scores import frame_theta
from agents.situation.sentence import Sentence, build_sentence, display_name
from agents.situation.series import GestaltSample, SeriesWindow, StampWindow
from team.messages import DangerousObject, DangerWarning, SituationEntry


@dataclass(frozen=True, slots=True)
class ObjectDocument:
    """One object in one frame: its newest sentence and its document."""

    object_id: int
    name: str
    sentence: Sentence
    tokens: tuple[str, ...]  # DESIGN §6: the words of the object's recent sentences
    relation_value: float  # E of the newest sample; weighs the object in the frame's θ


def document_tokens(sentences: list[Sentence], config: SituationConfig) -> tuple[str, ...]:
    """The document of an object: the tokens of its sentences (oldest first) within the
    document window of the newest one, at most document_max_sentences of them, and only
    those since the robot last set off or stopped; while it stands, after them, the words of
    its last motion if it stopped less than stop_memory_s ago (`_last_motion`).

    A document that straddles a set-off is mostly the standing robot's words, the same in
    every situation, so θ would follow what the robot does now only once the window has
    passed: most of a second in which a robot driving at an obstacle reads as standing.
    A stop is different: a standing robot's words are every standing robot's, and what it
    was doing before it stopped (driving round an obstacle, into one, up to a pick) is what
    it is doing still.
    """
    if not sentences:
        return ()
    newest = sentences[-1]
    kept: list[Sentence] = []
    for sentence in reversed(sentences):
        if (
            sentence.stamp < newest.stamp - config.document_window_s
            or sentence.robot_moving != newest.robot_moving
            or len(kept) >= config.document_max_sentences
        ):
            break
        kept.append(sentence)
    kept.reverse()
    if not newest.robot_moving:
        kept = _last_motion(sentences, newest.stamp, config) + kept
    return tuple(token for s in kept for token in s.tokens)


def _last_motion(sentences: list[Sentence], now: float, config: SituationConfig) -> list[Sentence]:
    """The sentences of the robot's last motion (its final document_window_s, at most
    stop_memory_sentences), if it ended within stop_memory_s of `now`; else none."""
    last = next((i for i in range(len(sentences) - 1, -1, -1) if sentences[i].robot_moving), None)
    if last is None or sentences[last].stamp < now - config.stop_memory_s:
        return []
    end = sentences[last].stamp
    out: list[Sentence] = []
    for sentence in reversed(sentences[: last + 1]):
        if (
            not sentence.robot_moving
            or sentence.stamp < end - config.document_window_s
            or len(out) >= config.stop_memory_sentences
        ):
            break
        out.append(sentence)
    out.reverse()
    return out


class _ObjectHistory:
    def __init__(self, config: SituationConfig):
        self.series = SeriesWindow(config.window_s)
        kept_s = config.document_window_s + config.stop_memory_s
        self.sentences: StampWindow[Sentence] = StampWindow(
            kept_s, clock_reset_s=max(5.0, 2 * kept_s)
        )
        self.last_seen = 0.0


class SituationTracker:
    """Sentences and documents for every tracked object, keyed by the tracker's object id."""

    def __init__(self, config: SituationConfig | None = None):
        self.config = config or SituationConfig()
        self._objects: dict[int, _ObjectHistory] = {}

    @property
    def object_ids(self) -> tuple[int, ...]:
        return tuple(self._objects)

    def update(
        self,
        stamp: float,
        samples: Mapping[int, GestaltSample],
        names: Mapping[int, str] | None = None,
    ) -> dict[int, ObjectDocument]:
        """Add one frame; returns the document of every object in it.

        Tracks inside the robot's footprint (robot_body_m) are left out: they are the robot.
        The frame sets `robot_carrying` on all its samples when the robot carries any object
        (common fate in the gripper; an object it pushes along the floor is not carried).
        Objects absent for forget_after_s (either way in time: a clock reset) are dropped.
        """
        names = names or {}
        samples = {i: s for i, s in samples.items() if s.distance >= self.config.robot_body_m}
        lifted = self.config.carried_min_height_m
        carrying = any(s.carried(lifted) or s.robot_carrying for s in samples.values())
        out: dict[int, ObjectDocument] = {}
        for object_id, sample in samples.items():
            if carrying and not sample.robot_carrying:
                sample = dataclasses.replace(sample, robot_carrying=True)
            history = self._objects.get(object_id)
            if history is None:
                history = self._objects[object_id] = _ObjectHistory(self.config)
            history.series.add(sample)
            history.last_seen = stamp
            name = display_name(names.get(object_id))
            sentence = build_sentence(history.series.items(), name, self.config)
            history.sentences.add(sentence)
            out[object_id] = ObjectDocument(
                object_id=object_id,
                name=name,
                sentence=sentence,
                tokens=document_tokens(list(history.sentences.items()), self.config),
                relation_value=sample.relation_value,
            )
        for object_id in [
            i
            for i, h in self._objects.items()
            if i not in samples and abs(stamp - h.last_seen) > self.config.forget_after_s
        ]:
            del self._objects[object_id]
        return out


@dataclass(frozen=True, slots=True)
class ObjectSituation:
    object_id: int
    name: str
    sentence: Sentence
    theta: dict[Situation, float]  # probability of each situation, sums to 1
    level: Level  # from θ of collision
    relation_value: float = 0.0  # E of its newest sample (DESIGN §5)


@dataclass(frozen=True, slots=True)
class FrameAssessment:
    stamp: float
    objects: dict[int, ObjectSituation]
    theta: dict[Situation, float] | None  # the frame's situation (E-weighted); None if empty
    warning: DangerWarning

    def entries(self) -> list[SituationEntry]:
        """The per-object entries of the `P/wide/situation` message."""
        return [
            SituationEntry(
                id=o.object_id,
                name=o.name,
                sentence=o.sentence.text,
                theta={s.value: p for s, p in o.theta.items()},
            )
            for o in self.objects.values()
        ]


def assess_frame(
    model: SituationModel,
    documents: Mapping[int, ObjectDocument],
    *,
    stamp: float,
    now: float,
    valid_for_s: float = DEFAULT_VALID_FOR_S,
    frame_sent_wall: float = 0.0,
    weights: Mapping[int, float] | None = None,
) -> FrameAssessment:
    """θ and level per object, the frame's θ, and its warning (DESIGN §6).

    `now` is the wall clock the warning's expiry counts from (time.time() in the agent).
    `weights` (object id → weight) say how much each object counts in the frame's θ; by
    default its relation value E. Pass 1 for ROI members and 0 for the rest to make the frame's
    situation that of its ROI. The warning does not use them: it takes the worst object.
    """
    ordered = list(documents.values())
    thetas = model.theta_many([d.tokens for d in ordered])
    objects = {
        d.object_id: ObjectSituation(
            object_id=d.object_id,
            name=d.name,
            sentence=d.sentence,
            theta=theta,
            level=danger_level(theta[Situation.COLLISION]),
            relation_value=d.relation_value,
        )
        for d, theta in zip(ordered, thetas, strict=True)
    }
    warning = frame_warning(
        stamp,
        (
            DangerousObject(
                id=o.object_id,
                name=o.name,
                theta_collision=o.theta[Situation.COLLISION],
                sentence=o.sentence.text,
                time_to_contact=o.sentence.time_to_contact,
            )
            for o in objects.values()
        ),
        now=now,
        valid_for_s=valid_for_s,
        frame_sent_wall=frame_sent_wall,
    )
    return FrameAssessment(
        stamp=stamp,
        objects=objects,
        theta=frame_theta(
            (theta, d.relation_value if weights is None else weights.get(d.object_id, 0.0))
            for d, theta in zip(ordered, thetas, strict=True)
        ),
        warning=warning,
    )
