"""`team eval task`'s judges on hand-made inputs (lab.eval.task)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from lab.eval.task import END_EFFECTOR_BODY, ModeJudge, end_effector_seg, seen_whole
from lab.judge import VisibilityParams
from team.messages import TaskEstimate, TaskMode


def _tick(t: float, phase: TaskMode, estimate: TaskMode | None) -> Any:
    """A tick as the judge reads it: its time, the operator's phase, a wide frame's task."""
    wide = None
    if estimate is not None:
        task = TaskEstimate(t, 0, estimate, t, None, [])
        wide = SimpleNamespace(output=SimpleNamespace(task=task))
    return SimpleNamespace(time=t, operator_phase=phase, wide=wide)


def test_a_transition_within_half_a_second_counts_as_right() -> None:
    # The operator manipulates from 1.0 s on; frames every 0.1 s from 0.0 to 2.0 s. The
    # estimate switches at 1.4 s: the frames at 1.0..1.3 s say navigation, and the phase
    # was navigation until 1.0 s, within 0.5 s of each of them: right with the tolerance,
    # wrong strictly (4 of 21 frames). At 1.8 s and later it says grasp, a phase never
    # seen within 0.5 s: wrong either way (3 frames). 14 right strictly, 18 tolerantly.
    judge = ModeJudge()
    for k in range(21):
        t = 0.1 * k
        phase = TaskMode.NAVIGATION if t < 1.0 - 1e-9 else TaskMode.MANIPULATION
        if t < 1.4 - 1e-9:
            estimate = TaskMode.NAVIGATION
        elif t < 1.8 - 1e-9:
            estimate = TaskMode.MANIPULATION
        else:
            estimate = TaskMode.GRASP
        judge.observe(_tick(t, phase, estimate))
    tolerant, strict, confusion = judge.result()
    assert (tolerant.frames, tolerant.right) == (21, 18)
    assert (strict.frames, strict.right) == (21, 14)
    assert confusion["manipulation->navigation"] == 4
    assert confusion["manipulation->grasp"] == 3


def test_no_estimate_counts_as_navigation() -> None:
    judge = ModeJudge()
    judge.observe(_tick(0.0, TaskMode.NAVIGATION, None))  # no wide frame: not judged
    empty = SimpleNamespace(output=SimpleNamespace(task=None))  # a frame without the robot
    judge.observe(SimpleNamespace(time=0.1, operator_phase=TaskMode.NAVIGATION, wide=empty))
    tolerant, strict, _ = judge.result()
    assert (tolerant.frames, tolerant.right, strict.right) == (1, 1, 1)


def test_the_end_effector_is_its_palm_and_fingers_and_all_three_must_be_seen_whole() -> None:
    # A 40 x 40 image at 2 m: the palm (value 11) and a finger (12) side by side make the
    # end effector; the held object (5) below them, the target (7) to the right. All apart
    # on the floor's background (-1): each seen whole.
    seg = np.full((40, 40), -1, dtype=np.int64)
    depth = np.full((40, 40), 2.0, dtype=np.float32)
    seg[5:10, 5:10] = 11
    seg[5:10, 10:14] = 12
    seg[10:18, 7:12] = 5
    seg[20:30, 25:35] = 7
    merged = end_effector_seg(seg, (11, 12))
    assert int((merged == END_EFFECTOR_BODY).sum()) == 25 + 20
    params = VisibilityParams()
    assert seen_whole(seg, depth, [5], 7, (11, 12), params)
    # the target cut by the image's border: not seen whole
    cut = seg.copy()
    cut[20:30, 25:40] = 7
    assert not seen_whole(cut, depth, [5], 7, (11, 12), params)
    # a nearer body (3) across the end effector hides it
    hidden = seg.copy()
    hidden[3:12, 2:16] = np.where(seg[3:12, 2:16] == 5, 5, 3)
    near = depth.copy()
    near[3:12, 2:16] = np.where(seg[3:12, 2:16] == 5, 2.0, 1.0)
    assert not seen_whole(hidden, near, [5], 7, (11, 12), params)
