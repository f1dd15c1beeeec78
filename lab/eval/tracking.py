"""Tracking evaluation on simulated episodes: position error and the carried object's id.

Each episode is a random site from the simulator's dataset generator with an
object in the gripper; the robot drives (kinematic base, physics for the rest)
while the wide camera renders at `rate_hz` and `WidePerception.step` (the
agent's own code) tracks. Ground truth comes from the simulator and is used
here only for scoring:

- median_position_error_m: 3-D distance between a published track and the
  object it stands for (optimal assignment per frame, gated at 0.3 m), over all
  visible objects and frames.
- carried_id_kept: over the frames where the carried object is visible, the
  share whose track id is the id it had most of the time (a miss counts against).
- robot_position_error_m, robot_speed_error_mps: the robot track against the base.
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from agents.perception.pipeline import FrameRejected, WidePerception
from agents.perception.weights import DEFAULT_MODEL_DIR
from lab import seeds
from lab.match import DEFAULT_GATE_M as GATE_M
from lab.match import MIN_VISIBLE_PX, associate


def eval_tracking(
    model_dir: Path = DEFAULT_MODEL_DIR,
    *,
    n_episodes: int = 3,
    seed: int = 2_000_003,
    seconds: float = 8.0,
    rate_hz: float = 10.0,
    speed: float = 0.25,
    progress: bool = True,
) -> dict[str, Any]:
    from dataclasses import replace

    from agents.worker_sim import robots as rb
    from agents.worker_sim.camera import CameraModel
    from agents.worker_sim.site import WIDE, CameraConfig, Site, SiteConfig
    from lab.dataset import random_layout
    from team.messages import WorkerCommand

    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    errors: list[float] = []
    carried_ids: list[int | None] = []
    per_episode_kept: list[float] = []
    robot_err: list[float] = []
    speed_err: list[float] = []
    seen = 0
    visible = 0
    model = CameraModel(depth_noise=1.0)
    config = SiteConfig(cameras={WIDE: CameraConfig(model, rate_hz=rate_hz)})
    steps_per_frame = max(1, round(config.control_hz / rate_hz))
    n_frames = int(seconds * rate_hz)
    bar = tqdm(total=n_episodes * n_frames, desc="tracking", file=sys.stderr, disable=not progress)
    for episode in range(n_episodes):
        while True:
            layout = random_layout(rng, include_unlearned=True, index=episode)
            if layout.objects and layout.objects[-1].name == "carried":
                break
        # drive towards the site centre so the run stays in view
        x, y, _ = layout.robot_start
        layout = replace(layout, robot_start=(x, y, math.atan2(-y, -x)))
        perception = WidePerception.from_model_dir(model_dir)
        with Site(layout, config, noise_seed=int(rng.integers(2**31))) as site:
            arm = rb.arm_inverse(rb.CARRY_POINT, 0.0) or rb.stow_pose()
            site.set_worker(layout.robot_start, arm)
            carried = site.objects[-1]
            site.place_in_gripper(carried.id)
            episode_ids: list[int | None] = []
            seq = 0
            for k in range(n_frames):
                for _ in range(steps_per_frame):
                    seq += 1
                    turn = 0.25 * math.sin(0.4 * site.time)
                    cmd = WorkerCommand(seq, 0.0, speed, turn, list(arm), 1.0)
                    site.apply_worker_command(cmd)
                    site.step()
                image = site.render(WIDE)
                truth = site.truth()
                bar.update(1)
                try:
                    tracked, robot, _ = perception.step(image)
                except FrameRejected:
                    continue
                if k < 3:  # tracks confirm after a few frames
                    continue
                targets = [o for o in truth.objects if o.visible_px.get(WIDE, 0) >= MIN_VISIBLE_PX]
                visible += len(targets)
                match = _assign(
                    [t.position for t in tracked], [o.position for o in targets], GATE_M
                )
                carried_track: int | None = None
                for ti, oi in match:
                    errors.append(
                        float(
                            np.linalg.norm(np.subtract(tracked[ti].position, targets[oi].position))
                        )
                    )
                    seen += 1
                    if targets[oi].id == carried.id:
                        carried_track = tracked[ti].id
                if any(o.id == carried.id for o in targets):
                    episode_ids.append(carried_track)
                if robot is not None:
                    rx, ry, _ = truth.robot_pose
                    robot_err.append(math.hypot(robot.position[0] - rx, robot.position[1] - ry))
                    true_speed = math.hypot(*truth.robot_velocity[:2])
                    speed_err.append(abs(math.hypot(*robot.velocity[:2]) - true_speed))
            per_episode_kept.append(_kept(episode_ids))
            carried_ids.extend(episode_ids)
    bar.close()
    return {
        "median_position_error_m": float(np.median(errors)) if errors else None,
        "p90_position_error_m": float(np.percentile(errors, 90)) if errors else None,
        "objects_tracked": seen / visible if visible else None,
        "carried_id_kept": float(np.mean(per_episode_kept)) if per_episode_kept else None,
        "carried_id_kept_per_episode": per_episode_kept,
        "robot_position_error_m": float(np.median(robot_err)) if robot_err else None,
        "robot_speed_error_mps": float(np.median(speed_err)) if speed_err else None,
        "n_episodes": n_episodes,
        "frames_per_episode": n_frames,
        "seed": seed,
    }


def _assign(
    tracks: list[tuple[float, float, float]],
    truth: list[tuple[float, float, float]],
    gate: float,
) -> list[tuple[int, int]]:
    """(track index, object index) pairs by the one matcher of the lab (lab.match)."""
    pairs = associate(
        {i: (p[0], p[1]) for i, p in enumerate(tracks)},
        {j: (p[0], p[1]) for j, p in enumerate(truth)},
        gate,
    )
    return sorted(pairs.items())


def _kept(ids: list[int | None]) -> float:
    """Share of frames whose track id is the modal one (frames without a track count as lost)."""
    if not ids:
        return 0.0
    counts = Counter(i for i in ids if i is not None)
    if not counts:
        return 0.0
    return counts.most_common(1)[0][1] / len(ids)


def eval_transport(
    model_dir: Path = DEFAULT_MODEL_DIR,
    *,
    episodes: tuple[int, ...] = (seeds.EVAL.first,),
    scenario: str = "transportation",
    max_time_s: float | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """The transportation scenario with its scripted operator, as the agents would run it.

    Frames at the wide camera's rate (15 Hz, Xtion depth noise), perception and
    tracking by `WidePerception.step`. "Transportation frames" are the frames in
    which the target is held by the gripper and visible to the wide camera.
    """
    from agents.worker_sim.operator import ScriptedOperator
    from agents.worker_sim.scenario import load_scenario, resolve
    from agents.worker_sim.site import WIDE, Site
    from lab.episodes import TeamSetup

    torch.set_num_threads(1)
    spec = load_scenario(scenario)
    config = TeamSetup.load().site  # the team file's cameras, rates and depth noise
    errors: list[float] = []
    kept: list[float] = []
    carried_frames = 0
    robot_err: list[float] = []
    for episode in episodes:
        layout = resolve(spec, episode)
        target_id = layout.object_id(spec.task.target) if spec.task.target else -1
        perception = WidePerception.from_model_dir(model_dir)
        ids: list[int | None] = []
        with Site(layout, config, episode=episode) as site:
            operator = ScriptedOperator(spec, layout, site.config.control_hz)
            limit = max_time_s if max_time_s is not None else spec.task.time_limit_s
            bar = tqdm(
                total=int(limit * 15),
                desc=f"{scenario} {episode}",
                file=sys.stderr,
                disable=not progress,
                leave=False,
            )
            frame = 0
            while not site.judge.done and site.time < limit:
                site.apply_worker_command(operator.command(site.worker_state()))
                site.step()
                if WIDE not in site.due_cameras():
                    continue
                image = site.render(WIDE)
                truth = site.truth()
                bar.update(1)
                frame += 1
                try:
                    tracked, robot, _ = perception.step(image)
                except FrameRejected:
                    continue
                if frame <= 3:
                    continue
                targets = [o for o in truth.objects if o.visible_px.get(WIDE, 0) >= MIN_VISIBLE_PX]
                match = _assign(
                    [t.position for t in tracked], [o.position for o in targets], GATE_M
                )
                track_of = {targets[oi].id: tracked[ti].id for ti, oi in match}
                for ti, oi in match:
                    gap = np.subtract(tracked[ti].position, targets[oi].position)
                    errors.append(float(np.linalg.norm(gap)))
                if target_id in truth.grasped and any(o.id == target_id for o in targets):
                    ids.append(track_of.get(target_id))
                if robot is not None:
                    rx, ry, _ = truth.robot_pose
                    robot_err.append(math.hypot(robot.position[0] - rx, robot.position[1] - ry))
            bar.close()
        carried_frames += len(ids)
        kept.append(_kept(ids))
    return {
        "scenario": scenario,
        "episodes": list(episodes),
        "median_position_error_m": float(np.median(errors)) if errors else None,
        "p90_position_error_m": float(np.percentile(errors, 90)) if errors else None,
        "carried_id_kept": float(np.mean(kept)) if kept else None,
        "carried_id_kept_per_episode": kept,
        "transport_frames": carried_frames,
        "robot_position_error_m": float(np.median(robot_err)) if robot_err else None,
    }
