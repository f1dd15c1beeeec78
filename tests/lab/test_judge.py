"""Ground-truth visibility from masks and depth, on hand-made 40 x 30 frames."""

from __future__ import annotations

import math

import numpy as np

from lab.judge import all_visible, centred, jerk_rms, member_visible, why_not_visible


def frame() -> tuple[np.ndarray, np.ndarray]:
    seg = np.full((30, 40), -1, dtype=np.int32)
    depth = np.full((30, 40), 3.0, dtype=np.float32)
    seg[10:20, 15:25] = 7  # a 10 x 10 member at 2 m
    depth[10:20, 15:25] = 2.0
    return seg, depth


def test_a_free_member_is_visible() -> None:
    seg, depth = frame()
    assert member_visible(seg, depth, 7)
    assert all_visible(seg, depth, [7])


def test_a_nearer_body_beside_it_occludes_it() -> None:
    # A body at 1 m covering the member's right column and beyond: its outline there (10 of
    # 40 outline edges, 25 %) borders something nearer.
    seg, depth = frame()
    seg[8:22, 24:30] = 3
    depth[8:22, 24:30] = 1.0
    assert not member_visible(seg, depth, 7)
    # The same body 1 m behind the member hides nothing.
    depth[8:22, 24:30] = 3.0
    assert member_visible(seg, depth, 7)


def test_cut_by_the_border_or_too_small_or_out_of_range() -> None:
    seg, depth = frame()
    seg[:] = -1
    seg[10:20, 0:6] = 7  # on the left border: 10 of 32 outline edges are the border
    assert not member_visible(seg, depth, 7)
    seg[:] = -1
    seg[10:13, 15:18] = 7  # 9 pixels
    assert not member_visible(seg, depth, 7)
    seg, depth = frame()
    depth[10:20, 15:25] = 0.0  # no depth return: beyond range
    assert not member_visible(seg, depth, 7)
    assert not all_visible(seg, depth, [7, 8])


def test_centred_in_the_middle_third() -> None:
    K = np.array([[300.0, 0.0, 159.5], [0.0, 300.0, 119.5], [0.0, 0.0, 1.0]])
    T = np.eye(4)  # camera at the origin looking along world z
    assert centred(np.array([0.0, 0.0, 2.0]), K, T, 320, 240)
    # 0.4 m right at 2 m: u = 159.5 + 300·0.2 = 219.5 > 213.3, outside the middle third.
    assert not centred(np.array([0.4, 0.0, 2.0]), K, T, 320, 240)
    assert not centred(np.array([0.0, 0.0, -2.0]), K, T, 320, 240)


def test_jerk_rms() -> None:
    t = np.arange(0, 2, 0.1)
    # Constant acceleration: no jerk. v = t³: jerk d²v/dt² = 6t (the second central
    # difference of a cubic is exact).
    assert jerk_rms(np.stack([0.5 * t, t], axis=1), 0.1) < 1e-9
    v = np.stack([t**3, np.zeros_like(t)], axis=1)
    assert abs(jerk_rms(v, 0.1) - np.sqrt(np.mean((6 * t[1:-1]) ** 2))) < 1e-6


def test_a_pipe_held_behind_the_cart_is_not_seen_whole_and_in_the_open_it_is() -> None:
    """Link-level segmentation: only the fingers are spared as occluders of what they hold.

    The robot at the origin faces +x and holds the pipe at the carry point, 0.58 m ahead of
    the cart's centre. A camera 1.6 m behind it looks past the cart at the pipe; one 1.8 m in
    front looks at the pipe with nothing between. Sparing the whole robot (one multibody), as
    the judge once did, calls both seen whole.
    """
    from agents.worker_sim import robots as rb
    from agents.worker_sim.camera import segment_body
    from agents.worker_sim.scenario import load_scenario, resolve
    from agents.worker_sim.site import Site

    layout = resolve(load_scenario("transportation"), 0)
    with Site(layout) as site:
        site.set_worker((0.0, 0.0, 0.0), rb.arm_inverse(rb.CARRY_POINT, 0.0) or rb.stow_pose())
        pipe = site.objects[layout.object_id("pipe") - 1]
        site.place_in_gripper(pipe.id)
        fingers = site.finger_segments()
        behind = site.render_from((-1.6, 0.0, 0.0))
        in_front = site.render_from((1.8, 0.0, math.pi))
        assert (behind.seg == pipe.uid).sum() > 100  # it is in view, only not whole
        assert why_not_visible(behind.seg, behind.depth, pipe.uid, not_occluders=fingers) == (
            "occluded"
        )
        assert (
            why_not_visible(in_front.seg, in_front.depth, pipe.uid, not_occluders=fingers) is None
        )
        whole_robot_spared = why_not_visible(
            segment_body(behind.seg), behind.depth, pipe.uid, not_occluders=(site.robot_uid,)
        )
        assert whole_robot_spared is None  # what the old judge saw: the reason for this test
