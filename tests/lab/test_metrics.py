"""Association, the ROI agreement P, labelling and the situation summary on hand-made input."""

from __future__ import annotations

import pytest

from agents.situation import Level, ObjectDocument, Situation, build_sentence
from agents.situation.series import GestaltSample
from lab.eval.roi import (
    FACTOR_SUBSETS,
    PanelAgreement,
    roi_agreement,
    roi_disagreements,
    subset_key,
)
from lab.eval.situation import (
    EpisodeDocuments,
    EpisodeSituation,
    FrameDocs,
    FrameSituation,
    ObjectDoc,
    balance_documents,
    hit_object,
    labelled_documents,
    summarise,
)
from lab.match import associate
from team.messages import SimTruth

T, A, C = Situation.TRANSPORTATION, Situation.AVOIDANCE, Situation.COLLISION


# --- association -------------------------------------------------------------------


def test_association_is_nearest_one_to_one_within_the_gate() -> None:
    tracks = {10: (0.0, 0.0), 11: (1.0, 0.0), 12: (3.0, 3.0)}
    objects = {1: (0.05, 0.0), 2: (1.1, 0.1), 3: (-2.0, 0.0)}
    # 10-1 is 0.05 m, 11-2 is 0.14 m; 12 is 3.6 m from anything (spurious), 3 is missed.
    assert associate(tracks, objects, gate_m=0.25) == {10: 1, 11: 2}


def test_association_prefers_the_least_total_distance() -> None:
    # Greedy would give track 10 to object 1 (0.10 m) and leave track 11 at 0.30 m beyond
    # the gate; the assignment pairs 10-2 (0.12 m) and 11-1 (0.20 m): 0.32 m in total.
    tracks = {10: (0.0, 0.0), 11: (-0.3, 0.0)}
    objects = {1: (-0.1, 0.0), 2: (0.12, 0.0)}
    assert associate(tracks, objects, gate_m=0.25) == {10: 2, 11: 1}


def test_association_gate_and_empty_inputs() -> None:
    assert associate({1: (0.0, 0.0)}, {5: (0.26, 0.0)}, gate_m=0.25) == {}
    assert associate({1: (0.0, 0.0)}, {5: (0.24, 0.0)}, gate_m=0.25) == {1: 5}
    assert associate({}, {5: (0.0, 0.0)}) == {}
    assert associate({1: (0.0, 0.0)}, {}) == {}
    with pytest.raises(ValueError):
        associate({1: (0.0, 0.0)}, {5: (0.0, 0.0)}, gate_m=0.0)


# --- ROI agreement P -------------------------------------------------------------------


def test_roi_agreement_on_a_hand_made_frame_with_a_false_track_and_a_missed_object() -> None:
    # Objects 1..5 are in view; the annotator's ROI is {1, 2, 3}. Tracks: 10->1, 11->2,
    # 12->4, 13 stands for nothing (a false track), object 3 has no track (missed), nor 5.
    # The wide view's ROI is {10, 12, 13}. Eq. 15 over the five true objects:
    #   object 1: both in                  -> agree
    #   object 2: annotator in, system out -> disagree
    #   object 3: annotator in, missed (out for the system) -> disagree
    #   object 4: annotator out, system in -> disagree
    #   object 5: both out                 -> agree
    # 2 agree of 5 seen; track 13 is no object of Eq. 15 but one false ROI member.
    agree, seen, false_members = roi_agreement(
        members=[10, 12, 13],
        association={10: 1, 11: 2, 12: 4},
        reference=[1, 2, 3],
        visible=[1, 2, 3, 4, 5],
    )
    assert (agree, seen, false_members) == (2, 5, 1)


def test_a_false_track_left_out_of_the_roi_is_neither_an_object_nor_a_false_member() -> None:
    # Objects 1, 2 in view; track 20 -> 1 in the ROI, track 21 stands for nothing, out.
    assert roi_agreement([20], {20: 1}, [1], [1, 2]) == (2, 2, 0)


def test_roi_agreement_without_a_roi_calls_everything_out() -> None:
    assert roi_agreement([], {}, [1], [1, 2, 3]) == (2, 3, 0)


def test_the_headline_is_the_panels_mean() -> None:
    # One frame, objects 1..4 in view, the system's ROI {1}. near {1}: 4/4; task {1, 2}:
    # 3/4; plan {1, 2, 3}: 2/4. P = (1 + 0.75 + 0.5) / 3 = 0.75.
    truth = SimTruth(
        stamp=0.0,
        scenario="scratch",
        episode=0,
        situation=Situation.TRANSPORTATION,
        objects=[],
        robot_pose=(0.0, 0.0, 0.0),
        robot_velocity=(0.0, 0.0, 0.0),
        robot_boxes={},
        robot_mask_ids={},
        contacts=[],
        grasped=[],
        reference_roi=[1, 2],
        reference_panel={"near": [1], "task": [1, 2], "plan": [1, 2, 3]},
    )
    panel = PanelAgreement()
    panel.add([10, 11], {10: 1}, truth, [1, 2, 3, 4])
    assert panel.P_by_annotator() == {"near": 1.0, "task": 0.75, "plan": 0.5}
    assert panel.P is not None and abs(panel.P - 0.75) < 1e-12
    assert panel.false_members == 1 and panel.frames == 1


def test_fifteen_factor_subsets_with_keys_in_factor_order() -> None:
    keys = [subset_key(s) for s in FACTOR_SUBSETS]
    assert len(keys) == len(set(keys)) == 15
    assert "proximity+continuity" in keys
    assert "common_fate+proximity+continuity+similarity" in keys
    assert subset_key(["continuity", "proximity"]) == "proximity+continuity"


# --- labelling -------------------------------------------------------------------------


def _doc(track_id: int, distance: float, speed: float = 0.3) -> ObjectDocument:
    # One sample: no trend yet, so the words are the robot's motion and the zone.
    sample = GestaltSample(
        stamp=1.0, robot_speed=speed, distance=distance, common_fate=False, continuity=0.0
    )
    sentence = build_sentence([sample], "crate")
    return ObjectDocument(track_id, "crate", sentence, sentence.tokens, 0.5)


def _episode(
    situation: Situation, contacts: dict[int, float], speed: float = 0.3
) -> EpisodeDocuments:
    objects = (
        ObjectDoc(10, 1, 0.6, _doc(10, 0.6, speed)),  # the target, near
        ObjectDoc(11, 2, 1.2, _doc(11, 1.2, speed)),  # another object
        ObjectDoc(12, None, 0.4, _doc(12, 0.4, speed)),  # a track of nothing
        ObjectDoc(13, 3, 2.5, _doc(13, 2.5, speed)),  # too far to describe
    )
    return EpisodeDocuments(
        "scratch",
        0,
        situation,
        target_id=1,
        first_contact=contacts,
        frames=[FrameDocs(0, 1.0, objects), FrameDocs(60, 5.0, objects)],
    )


def test_collision_labels_the_object_hit_and_after_contact_only_it() -> None:
    # Frame 0 (1.0 s) is before the contact at 3.9 s: the target is hit, the other passed;
    # nothing far, nothing for a track of nothing. Frame 60 (5.0 s) is after the contact:
    # the robot pushes what it hit (collision), the others are left out.
    labels = [label for _, label in labelled_documents(_episode(C, {1: 3.9}))]
    assert labels == [C, A, C]


def test_a_standing_robot_gives_no_collision_document() -> None:
    # robot_speed 0.01 < v_min: "robot_standing". The target's documents are left out before
    # and after the contact (a standing robot's words are every standing robot's); the other
    # object is passed (avoidance) before the contact.
    assert [label for _, label in labelled_documents(_episode(C, {1: 3.9}, 0.01))] == [A]


def test_balance_repeats_the_smaller_situations_to_the_largest_token_count() -> None:
    # transportation 3 docs x 4 tokens = 12, avoidance 1 x 6 = 6, collision 1 x 2 = 2:
    # repeats 1, 2, 6.
    docs = [(("a",) * 4, T)] * 3 + [(("b",) * 6, A), (("c", "c"), C)]
    balanced, repeats = balance_documents(docs)
    assert repeats == {"transportation": 1, "avoidance": 2, "collision": 6}
    assert [label for _, label in balanced].count(C) == 6
    assert len(balanced) == 3 + 2 + 6


def test_collision_without_contact_gives_no_documents() -> None:
    assert labelled_documents(_episode(C, {})) == []


def test_other_situations_label_every_near_object_in_every_frame() -> None:
    assert [label for _, label in labelled_documents(_episode(T, {}))] == [T, T] * 2
    assert [label for _, label in labelled_documents(_episode(A, {2: 5.0}))] == [A, A] * 2


def test_the_object_hit_is_the_target_if_touched_else_the_first_touched() -> None:
    assert hit_object({4: 1.0, 1: 2.0}, 1) == 1
    assert hit_object({4: 2.0, 5: 1.0}, 1) == 5
    assert hit_object({}, 1) is None


# --- the situation summary -------------------------------------------------------------


def _frame(
    stamp: float, top: Situation | None, level: Level, red: tuple[int, ...] = ()
) -> FrameSituation:
    # θ 0.7 on `top`, 0.15 on the others; None: the system gave nothing this frame
    theta = None if top is None else {s: 0.7 if s is top else 0.15 for s in (T, A, C)}
    return FrameSituation(stamp, theta, level, theta, red)


def test_frame_classes_standing_situation_and_after_contact() -> None:
    G, Y, R, S = Level.GREEN, Level.YELLOW, Level.RED, Level.STALE
    # Transport: the robot first moves at 1.0 s. 0.0 and 0.5 are standing frames (both green);
    # 1.0-2.5 are situation frames, the one at 2.5 without θ (a miss with θ 0).
    transport = EpisodeSituation("transportation", 0, T, None, {}, motion_started=1.0)
    transport.frames = [
        _frame(0.0, None, G),
        _frame(0.5, None, G),
        _frame(1.0, T, G),
        _frame(1.5, T, R),
        _frame(2.0, T, G),
        _frame(2.5, None, S),
    ]
    # Collision: moves at 0.5 s, touches object 1 at 2.0 s. The standing frame at 0.0 is
    # yellow (not green). The frame at 2.5 comes after the contact: still a collision frame.
    collision = EpisodeSituation("collision", 0, C, 1, {1: 2.0}, motion_started=0.5)
    collision.frames = [
        _frame(0.0, A, Y),
        _frame(0.5, A, G),
        _frame(1.0, C, R, (1,)),
        _frame(1.5, C, R, (1,)),
        _frame(2.0, C, R, (1,)),
        _frame(2.5, C, R, (1,)),
    ]
    out = summarise([transport, collision])
    # transport: 3 hits of 4 situation frames; AP (3 * 0.7 + 0) / 4
    assert out["transportation"] == {"CR": 0.75, "AP": pytest.approx(0.525)}
    # collision: 0.5-2.5 are 5 frames, 4 hits; AP (0.15 + 4 * 0.7) / 5
    assert out["collision"] == {"CR": pytest.approx(0.8), "AP": pytest.approx(0.59)}
    assert out["avoidance"] is None
    assert out["frames"] == {"transportation": 4, "avoidance": 0, "collision": 5}
    assert out["frames_without_theta"] == 1
    # standing: green, green (transport), yellow (collision)
    assert out["standing_green"] == pytest.approx(2 / 3) and out["standing_frames"] == 3
    # one red frame of the transport episode's six
    assert out["warning"]["red_frames_in_transport"] == pytest.approx(1 / 6)


def test_a_warning_counts_only_when_its_red_names_the_object_hit_until_contact() -> None:
    G, R = Level.GREEN, Level.RED
    contact = {1: 2.0}  # object 1 (the target) is hit at 2.0 s in every episode

    def episode(n: int, reds: list[tuple[int, ...]]) -> EpisodeSituation:
        e = EpisodeSituation("collision", n, C, 1, dict(contact), motion_started=0.5)
        e.object_names = {1: "crate", 2: "cone"}
        e.frames = [_frame(0.5 * i, C, R if red else G, red) for i, red in enumerate([(), *reds])]
        return e

    # red for the crate from 1.0 s to the contact at 2.0 s: lead 1.0 s
    held = episode(0, [(), (1,), (1,), (1,), (1,)])
    # red from 0.5 s, but for the cone until 1.5 s: the crate's red holds from 1.5 s (0.5 s)
    other_first = episode(1, [(2,), (2,), (1, 2), (1,)])
    # red for the crate from 0.5 s, green again in the last frame before the contact
    let_go = episode(2, [(1,), (1,), (1,), ()])
    # red only for the cone
    wrong_object = episode(3, [(2,), (2,), (2,), (2,)])
    warning = summarise([held, other_first, let_go, wrong_object])["warning"]
    assert warning["lead_times_s"] == [1.0, 0.5, None, None]
    assert warning["collision_episodes_warned_1s"] == pytest.approx(0.25)
    assert [(e["object_hit"], e["object_warned"], e["lead_s"]) for e in warning["episodes"]] == [
        ("crate", "crate", 1.0),
        ("crate", "crate", 0.5),
        ("crate", "crate", None),
        ("crate", "cone", None),
    ]
    # an unwarned collision counts 0 s in the median: leads 1.0, 0.5, 0, 0
    assert warning["lead_time_s_median"] == pytest.approx(0.25)


def test_a_collision_without_contact_is_left_out_of_the_warning() -> None:
    missed = EpisodeSituation("collision", 2, C, 1, {}, motion_started=0.0)
    missed.frames = [_frame(0.0, C, Level.RED, (1,))]
    warning = summarise([missed])["warning"]
    assert warning["collision_episodes_without_contact"] == 1
    assert warning["collision_episodes_warned_1s"] is None and warning["episodes"] == []


def test_roi_disagreements_say_why() -> None:
    # The frame of the hand-made agreement test, object 3 being the task target: 2 is
    # tracked but left out (missed_other), 3 has no track (untracked_target), 4 is an
    # extra, track 13 (nothing) is in the ROI.
    truth = SimTruth(
        stamp=0.0,
        scenario="scratch",
        episode=0,
        situation=Situation.TRANSPORTATION,
        objects=[],
        robot_pose=(0.0, 0.0, 0.0),
        robot_velocity=(0.0, 0.0, 0.0),
        robot_boxes={},
        robot_mask_ids={},
        contacts=[],
        grasped=[],
        reference_roi=[1, 2, 3],
        target_ids=[3],
    )
    association = {10: 1, 11: 2, 12: 4}
    why = roi_disagreements([10, 12, 13], association, truth, [1, 2, 3, 4, 5])
    assert why == {"missed_other": 1, "untracked_target": 1, "extra": 1, "spurious_in": 1}


def test_standing_frames_are_scored_apart_and_a_frame_without_theta_is_a_miss() -> None:
    # A collision episode whose robot first moves at 1.0 s: frames at 0, 0.5 (standing, one
    # green, one yellow) and 1.0, 1.5, 2.0, 2.5 (situation frames). Of those, 1.5 has no θ:
    # a miss with θ = 0. CR = 2 hits / 4, AP = (0.7 + 0 + 0.7 + 0.2) / 4 = 0.4.
    G, Y = Level.GREEN, Level.YELLOW
    hit = {T: 0.1, A: 0.2, C: 0.7}
    wrong = {T: 0.2, A: 0.6, C: 0.2}
    episode = EpisodeSituation("collision", 0, C, 1, {})
    episode.frames = [
        FrameSituation(0.0, dict(hit), G),
        FrameSituation(0.5, dict(hit), Y),
        FrameSituation(1.0, dict(hit), G),
        FrameSituation(1.5, None, G),
        FrameSituation(2.0, dict(hit), G),
        FrameSituation(2.5, dict(wrong), G),
    ]
    episode.motion_started = 1.0
    out = summarise([episode])
    assert out["collision"]["CR"] == pytest.approx(0.5)
    assert out["collision"]["AP"] == pytest.approx(0.4)
    assert out["standing_green"] == pytest.approx(0.5) and out["standing_frames"] == 2
    assert out["frames_without_theta"] == 1
    # A robot that never moves shows no situation: every frame is standing.
    episode.motion_started = None
    out = summarise([episode])
    assert out["collision"] is None and out["standing_frames"] == 6
