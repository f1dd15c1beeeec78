"""The team model's factors (agents.relations.team) on hand-made scenes, values by hand.

Common to the scenes: the default RelationParams (robot capsule radius r_c = 0.22 m, spine
from 0.1 m behind to 0.45 m ahead of the tracked position; m_n = 0.5 m, m_p = 0.3 m,
H = 2.5 s sampled every 0.1 s, R_g = 1.5 m, σ_0 = 0.8, c_g = 0.8). Objects are 0.2 m square,
so their disc radius is ρ = (0.2 + 0.2) / 4 = 0.1 m. The robot stands at the origin heading +x.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.relations import RelationParams
from agents.relations.team import (
    Motion,
    MotionEstimate,
    check_team_factors,
    parse_partners,
    partner_names,
    select_with_hysteresis,
    team_relations,
)
from team.config import ConfigError, load_dataclass

P = RelationParams()
STRAIGHT = Motion(heading=0.0, speed=0.5, yaw_rate=0.0)


def relate(  # type: ignore[no-untyped-def]
    motion: Motion,
    xy,
    *,
    cf=None,
    radius=None,
    goal=None,
    destination=None,
    kept=None,
    length=None,
    params: RelationParams = P,
):
    """The team table of a scene with the robot at the origin: objects 0.2 m square, none
    carried, none named like a goal or a destination unless said."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = len(xy)
    return team_relations(
        (0.0, 0.0),
        motion,
        xy,
        np.full(n, 0.1) if radius is None else np.asarray(radius),
        np.zeros(n, bool) if cf is None else np.asarray(cf),
        np.zeros(n) if goal is None else np.asarray(goal),
        params,
        **({} if kept is None else {"kept": kept}),
        object_length=length,
        destination_similarity=None if destination is None else np.asarray(destination),
    )


def test_the_sweep_follows_a_curving_path_where_the_straight_line_misses() -> None:
    # v = 0.5 m/s, ω = 0.5 rad/s: a left turn of radius 1 m about (0, 1). At t = 2.4 s
    # (a sample, within H) the robot stands at (sin 1.2, 1 − cos 1.2) = (0.9320, 0.6376):
    # an object placed there has gap max(0 − 0.22 − 0.1, 0) = 0, so S = 2^0 = 1.
    # Held straight, the path runs along y = 0 and passes it at a lateral 0.6376 m:
    # gap 0.6376 − 0.22 − 0.1 = 0.3176, S = 2^(−(0.3176/0.3)²) = 2^(−1.1211) = 0.4596 < 1/2.
    # (Its clearance now, from the spine's front (0.45, 0): √(0.4820² + 0.6376²) − 0.32 =
    # 0.4793, C = 2^(−(0.4793/0.5)²) = 0.5289: near enough to count either way.)
    on_arc = (math.sin(1.2), 1.0 - math.cos(1.2))
    curving = relate(Motion(0.0, 0.5, 0.5), [on_arc])
    straight = relate(STRAIGHT, [on_arc])
    assert curving.sweep[0] == pytest.approx(1.0)
    assert curving.e[0] >= 0.5
    assert curving.time_to_reach[0] <= 2.4 + 1e-9
    assert straight.sweep[0] == pytest.approx(0.4596, abs=1e-3)
    assert straight.clearance[0] == pytest.approx(0.5289, abs=1e-3)


def test_an_object_just_off_the_path_is_swept_one_a_little_further_is_not() -> None:
    # Straight ahead at 0.5 m/s; objects 1.5 m ahead, 0.55 m and 0.75 m to the left. The
    # spine's front reaches x = 1.5 at t = (1.5 − 0.45)/0.5 = 2.1 s ≤ H, so the least gap
    # is lateral: 0.55 − 0.32 = 0.23 → S = 2^(−(0.23/0.3)²) = 2^(−0.5878) = 0.6652 (in);
    # 0.75 − 0.32 = 0.43 → S = 2^(−(0.43/0.3)²) = 2^(−2.0544) = 0.2406 (out).
    # Clearance now, from the spine's front (0.45, 0): √(1.05² + 0.55²) − 0.32 = 0.8653,
    # C = 2^(−(0.8653/0.5)²) = 2^(−2.995) = 0.1256.
    table = relate(STRAIGHT, [(1.5, 0.55), (1.5, 0.75)])
    assert table.sweep == pytest.approx([0.6652, 0.2406], abs=1e-3)
    assert table.clearance[0] == pytest.approx(0.1256, abs=1e-3)
    assert table.e[0] >= 0.5 > table.e[1]


def test_objects_behind_and_far_off_stay_out_the_near_one_behind_is_in() -> None:
    # Behind at (−1.2, 0): the spine ends 0.1 m behind, gap 1.1 − 0.32 = 0.78,
    # C = 2^(−(0.78/0.5)²) = 2^(−2.4336) = 0.1853; the robot drives away, so the sweep is
    # smaller still. Far ahead at (3, 0): the front reaches 1.25 + 0.45 = 1.7 by H, gap
    # 3 − 1.7 − 0.32 = 0.98, S = 2^(−(0.98/0.3)²) ≈ 0.0006. Close behind at (−0.6, 0):
    # gap 0.5 − 0.32 = 0.18, C = 2^(−(0.18/0.5)²) = 2^(−0.1296) = 0.9142 (what it touches
    # now counts whichever side it is on).
    table = relate(STRAIGHT, [(-1.2, 0.0), (3.0, 0.0), (-0.6, 0.0)])
    assert table.clearance[0] == pytest.approx(0.1853, abs=1e-3)
    assert table.sweep[0] < table.clearance[0]
    assert table.sweep[1] == pytest.approx(0.0006, abs=2e-4)
    assert table.clearance[2] == pytest.approx(0.9142, abs=1e-3)
    assert list(table.e >= 0.5) == [False, False, True]


def test_a_carried_pipe_and_its_valve() -> None:
    # The pipe (0.8 × 0.1 m: ρ = 0.225) is carried at (0.5, 0): CF = 1, E = 1. Its valve
    # stands at (1.6, 0.9), named like the goal (σ = 1, ĝ = 1); cos β = 1.6/1.8358 = 0.8716
    # ≥ 0.8, so the robot heads for it. Gap now: to the carried disc
    # √(1.1² + 0.9²) − 0.225 − 0.1 = 1.0963 (the capsule's front is further, 1.1403), so
    # G = 2^(−(1.0963/1.5)²) = 2^(−0.5342) = 0.6905 (in), C = 2^(−(1.0963/0.5)²) = 0.0358.
    # The straight sweep passes it 0.9 − 0.225 − 0.1 = 0.575 off: S = 2^(−3.674) = 0.0783.
    # A bucket at the same spot (σ = sim(bucket, pipe) = 0.59 < σ_0: ĝ = 0) stays out.
    table = relate(
        STRAIGHT,
        [(0.5, 0.0), (1.6, 0.9), (1.6, 0.9)],
        cf=[True, False, False],
        radius=[0.225, 0.1, 0.1],
        goal=[1.0, 1.0, 0.59],
    )
    assert table.e[0] == 1.0
    assert table.goal[1] == pytest.approx(0.6905, abs=1e-3)
    assert table.clearance[1] == pytest.approx(0.0358, abs=1e-3)
    assert table.sweep[1] == pytest.approx(0.0783, abs=1e-3)
    assert table.goal[2] == 0.0
    assert list(table.e >= 0.5) == [True, True, False]
    # Without the goal factor (ablation) the valve drops out; without common fate the pipe
    # is still in: it sits inside the footprint (clearance 1).
    no_goal = relate(
        STRAIGHT,
        [(0.5, 0.0), (1.6, 0.9)],
        cf=[True, False],
        radius=[0.225, 0.1],
        goal=[1.0, 1.0],
        kept=["common_fate", "clearance", "sweep"],
    )
    assert no_goal.e[1] < 0.5
    # Driving away from the valve (heading −x: cos β = −0.87 < 0.8) it is no goal.
    away = relate(Motion(math.pi, 0.5, 0.0), [(1.6, 0.9)], goal=[1.0])
    assert away.goal[0] == 0.0


def test_a_carried_pipe_reaches_half_its_length_whichever_way_it_is_held() -> None:
    # A 0.6 × 0.1 m pipe carried at (0.7, 0) (ρ = 0.175; held at any angle its disc is
    # half its long side, 0.3) and debris at (0.7, 0.88) (ρ = 0.1), the robot standing.
    # To the load: 0.88 − 0.3 − 0.1 = 0.48, C = 2^(−0.96²) = 2^(−0.9216) = 0.5278 (in);
    # the capsule's front (0.45, 0) is √(0.25² + 0.88²) − 0.22 − 0.1 = 0.5948 off. With
    # the pipe's own ρ the load is 0.88 − 0.175 − 0.1 = 0.605 off, so the capsule's front
    # is nearest: C = 2^(−(0.5948/0.5)²) = 2^(−1.4152) = 0.3748 (out).
    standing = Motion(0.0, 0.0, 0.0)
    xy, cf, radius = [(0.7, 0.0), (0.7, 0.88)], [True, False], [0.175, 0.1]
    table = relate(standing, xy, cf=cf, radius=radius, length=[0.6, 0.2])
    assert table.clearance[1] == pytest.approx(0.5278, abs=1e-3)
    own = relate(standing, xy, cf=cf, radius=radius)
    assert own.clearance[1] == pytest.approx(0.3748, abs=1e-3)
    assert list(table.e >= 0.5) == [True, True] and list(own.e >= 0.5) == [True, False]


def test_a_robot_backing_up_keeps_its_heading_and_sweeps_what_is_behind() -> None:
    # Driving +x at 0.3 m/s, then the velocity turns to −x: a cart cannot turn about in one
    # frame, so it backs up: heading 0 kept, speed −0.3.
    motion = MotionEstimate(v_min=0.05)
    for k in range(5):
        motion.update(0.1 * k, (0.3, 0.0))
    back = motion.update(0.5, (-0.3, 0.0))
    assert back.heading == pytest.approx(0.0) and back.speed == pytest.approx(-0.3)
    # After standing 2 s (longer than reverse_within_s = 1 s) it may have turned on the
    # spot: the velocity gives the heading again, forward.
    for k in range(6, 26):
        motion.update(0.1 * k, (0.0, 0.0))
    turned = motion.update(2.6, (0.3, 0.0))
    assert turned.heading == pytest.approx(0.0) and turned.speed == pytest.approx(0.3)
    turned_about = MotionEstimate(v_min=0.05, reverse_within_s=1.0)
    turned_about.update(0.0, (0.3, 0.0))
    turned_about.update(0.1, (0.0, 0.0))
    after_stop = turned_about.update(2.1, (-0.3, 0.0))
    assert after_stop.heading == pytest.approx(math.pi) and after_stop.speed > 0
    # Backing at 0.5 m/s towards an object at (−1, 0): at t the spine's rear end is at
    # −0.1 − 0.5 t, gap 0.9 − 0.5 t − 0.22 − 0.1 = 0.58 − 0.5 t, 0 before H: S = 1, first
    # within m_p = 0.3 at t = 0.56 → the 0.6 s sample. Driving forward instead, the gap only
    # grows: its least, at 0.1 s, is 0.63, S = 2^(−(0.63/0.3)²) = 2^(−4.41) = 0.0471.
    backing = relate(Motion(0.0, -0.5, 0.0), [(-1.0, 0.0)])
    assert backing.sweep[0] == pytest.approx(1.0)
    assert backing.time_to_reach[0] == pytest.approx(0.6)
    forward = relate(STRAIGHT, [(-1.0, 0.0)])
    assert forward.sweep[0] == pytest.approx(0.0471, abs=1e-3)


def test_the_partner_of_the_carried_object_is_where_it_goes() -> None:
    partners = parse_partners(("pipe:valve", "pencil:holder"))
    assert partners == {"pipe": ("valve",), "pencil": ("holder",)}
    assert partner_names(["pipe"], ("pipe",), partners) == ("valve",)
    assert partner_names(["pencil"], (), partners) == ("holder",)
    assert partner_names(["debris"], (), partners) == ()
    with pytest.raises(ValueError, match="carried:destination"):
        parse_partners(("pipe-valve",))


def test_hysteresis_keeps_a_member_at_its_margin_and_lets_a_far_one_go() -> None:
    values = {1: 0.45, 2: 0.45, 3: 0.30, 4: 0.6}
    members = select_with_hysteresis(values, {1, 3}, enter=0.5, stay=0.35)
    # 1 was in and is above 0.35: stays; 2 was out and below 0.5: stays out; 3 fell
    # below 0.35: leaves; 4 is above 0.5: enters.
    assert members == frozenset({1, 4})


def test_the_yaw_rate_follows_a_steady_turn_and_decays_when_standing() -> None:
    motion = MotionEstimate(v_min=0.05, tau_s=0.4)
    dt, w = 1 / 15, 0.5
    for k in range(60):  # 4 s: ten time constants
        th = w * k * dt
        last = motion.update(k * dt, (0.3 * math.cos(th), 0.3 * math.sin(th)))
    assert last.yaw_rate == pytest.approx(w, abs=1e-3)
    assert last.speed == pytest.approx(0.3)
    for k in range(60, 120):
        last = motion.update(k * dt, (0.0, 0.0))
    assert abs(last.yaw_rate) < 0.01 and last.speed == 0.0
    assert last.heading == pytest.approx(w * 59 * dt)  # held while standing


def test_the_model_is_a_setting_and_paper_stays_selectable() -> None:
    from agents.wide_view.config import WideViewConfig

    assert RelationParams().model == "team"
    config = load_dataclass(
        WideViewConfig, {"relations": {"model": "paper"}}, source="t.toml", where="s"
    )
    assert config.relations.model == "paper"
    with pytest.raises(ConfigError, match="model"):
        load_dataclass(WideViewConfig, {"relations": {"model": "x"}}, source="t.toml", where="s")
    with pytest.raises(ValueError, match="unknown team factors"):
        check_team_factors(["proximity"])


def test_semantic_targets_are_the_tools_and_both_sides_of_each_partner_pair() -> None:
    # The monitors warm their WordNet path table with these before the loop starts: a name
    # missing here loads WordNet inside a step (seconds, and a stop waiting on it).
    params = RelationParams(tool_names=("pipe",), partners=("pipe:valve", "pencil:holder"))
    assert params.semantic_targets == ("pipe", "valve", "pencil", "holder")


def test_the_destination_counts_near_whichever_way_the_robot_heads() -> None:
    # Driving +x at 0.5 m/s with a pipe carried in the gripper at (0.7, 0) (ρ = 0.3); a
    # holder-like destination (σᵈ = 1, ĝᵈ = 1) at (0.8, 1.2), 56° off the heading
    # (cos β = 0.8/1.4422 = 0.5547 < c_g = 0.8, but c_d = −1: any bearing). Its gap to the
    # capsule alone, from the spine's front (0.45, 0): √(0.35² + 1.2²) − 0.22 − 0.1 = 0.93,
    # D = 2^(−(0.93/1.5)²) = 2^(−0.3844) = 0.7661 (in). (To the load it is
    # √(0.1² + 1.2²) − 0.3 − 0.1 = 0.8042 off, which would give 0.8190: the gripper's reach,
    # not the load's, decides.) Clearance from the load: 2^(−(0.8042/0.5)²) = 0.1663, the
    # sweep passes it 0.8 m off: both out, so E = D.
    # The same object named like a tool instead (σ = 1, σᵈ = 0) is outside the goal's cone:
    # G = 0. A destination further on at (2.45, 1.2): √(2² + 1.2²) − 0.32 = 2.0124,
    # D = 2^(−(2.0124/1.5)²) = 2^(−1.7999) = 0.2872 (out).
    xy = [(0.7, 0.0), (0.8, 1.2), (0.8, 1.2), (2.45, 1.2)]
    scene = {
        "cf": [True, False, False, False],
        "radius": [0.3, 0.1, 0.1, 0.1],
        "destination": [1.0, 1.0, 0.0, 1.0],
    }
    table = relate(STRAIGHT, xy, goal=[0.0, 0.0, 1.0, 0.0], **scene)
    assert table.destination[1] == pytest.approx(0.7661, abs=1e-3)
    assert table.clearance[1] == pytest.approx(0.1663, abs=1e-3)
    assert table.e[1] == pytest.approx(table.destination[1])
    assert table.goal[2] == 0.0 and table.destination[2] == 0.0 and table.e[2] < 0.5
    assert table.destination[3] == pytest.approx(0.2872, abs=1e-3)
    assert table.destination[0] == 0.0  # what it carries is no destination of its own
    assert list(table.e >= 0.5) == [True, True, False, False]
    # With the heading cone of the goal (c_d = 0.8) the destination 56° off drops out, and
    # without the factor (ablation) it is out too.
    coned = relate(STRAIGHT, xy, params=RelationParams(destination_heading_cos=0.8), **scene)
    assert coned.destination[1] == 0.0
    dropped = relate(STRAIGHT, xy, kept=["common_fate", "clearance", "sweep", "goal"], **scene)
    assert dropped.e[1] < 0.5
