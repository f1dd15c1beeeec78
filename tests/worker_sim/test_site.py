"""The site's physics contract: determinism, grasping, deadman, bad input, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.worker_sim import robots as rb
from agents.worker_sim.operator import run_episode
from agents.worker_sim.scenario import load_scenario, resolve
from agents.worker_sim.site import WIDE, Site
from team import codec
from team.messages import LocalBaseCommand, WorkerCommand
from tests.worker_sim.conftest import crate, make_layout, pipe


def worker_cmd(
    linear: float = 0.0, angular: float = 0.0, arm=(), gripper: float = 0.0
) -> WorkerCommand:
    return WorkerCommand(
        seq=1, sent_wall=0.0, linear=linear, angular=angular, arm=list(arm), gripper=gripper
    )


def local_twist(vx: float = 0.0, vy: float = 0.0, wz: float = 0.0) -> LocalBaseCommand:
    return LocalBaseCommand(seq=1, sent_wall=0.0, mode="twist", twist=(vx, vy, wz))


def _truth_bytes(seed_episode: int) -> list[bytes]:
    spec = load_scenario("transportation")
    layout = resolve(spec, seed_episode)
    out = []
    with Site(layout, episode=seed_episode) as site:
        for k in range(60):
            site.apply_worker_command(worker_cmd(0.3, 0.2 if k > 30 else 0.0))
            site.step()
            if k % 20 == 0:
                site.render(WIDE)
                out.append(codec.encode(site.truth()))
    return out


def test_one_seed_gives_the_same_truth_twice() -> None:
    a, b = _truth_bytes(0), _truth_bytes(0)
    assert a == b
    assert _truth_bytes(1) != a  # another episode draws another layout


def test_two_sites_coexist_in_one_process() -> None:
    with Site(make_layout(crate())) as s1, Site(make_layout(crate(xy=(-0.2, 0.9)))) as s2:
        assert s1.client != s2.client
        for _ in range(30):
            s1.apply_worker_command(worker_cmd(0.4))  # fed, so the deadman keeps still
            s1.step()
            s2.step()
        assert s1.worker_state().pose[0] > -0.6
        assert s2.worker_state().pose[0] == pytest.approx(-0.8)
    s1.close()  # closing twice is harmless


def _reach_down(site: Site, target_xy: tuple[float, float], height: float, gripper: float) -> None:
    x, y, yaw = site.worker_state().pose
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = target_xy[0] - x, target_xy[1] - y
    q = rb.arm_inverse((c * dx + s * dy, -s * dx + c * dy, height))
    assert q is not None
    for _ in range(90):
        site.apply_worker_command(worker_cmd(arm=q, gripper=gripper))
        site.step()


def test_grasp_carry_release() -> None:
    # a pipe lying across the cart's way, 0.62 m ahead of the cart centre
    with Site(make_layout(pipe(xy=(-0.18, 0.0)), robot=(-0.8, 0.0, 0.0))) as site:
        held = site.objects[0]
        grip = held.grip_height
        _reach_down(site, (-0.18, 0.0), grip + 0.1, 0.0)
        _reach_down(site, (-0.18, 0.0), grip, 0.0)
        assert not site.worker_state().holding
        _reach_down(site, (-0.18, 0.0), grip, 1.0)  # close the fingers on it
        state = site.worker_state()
        assert state.holding and site.truth().grasped == [held.id]
        # carry: lift and drive; the pipe keeps its place in the gripper
        _reach_down(site, (-0.18, 0.0), 0.4, 1.0)
        rel0 = np.linalg.inv(site.palm_pose()) @ site.object_pose(held)
        for _ in range(60):
            site.apply_worker_command(worker_cmd(0.3, 0.3, gripper=1.0))
            site.step()
            rel = np.linalg.inv(site.palm_pose()) @ site.object_pose(held)
            assert np.allclose(rel, rel0, atol=1e-3)
        moved = site.object_pose(held)[:3, 3]
        assert math.hypot(moved[0] + 0.18, moved[1]) > 0.3
        truth = site.truth()
        carried = next(o for o in truth.objects if o.id == held.id)
        assert math.hypot(*carried.velocity[:2]) > 0.1  # it moves with the robot
        # release: open the fingers; the pipe falls to the floor and stays behind
        for _ in range(45):
            site.apply_worker_command(worker_cmd(gripper=0.0))
            site.step()
        assert not site.worker_state().holding and site.truth().grasped == []
        rest = site.object_pose(held)[:3, 3]
        assert rest[2] < 0.08  # on the floor
        for _ in range(60):
            site.apply_worker_command(worker_cmd(-0.3))
            site.step()
        assert np.allclose(site.object_pose(held)[:3, 3], rest, atol=0.01)  # free, left behind


def test_gripper_closing_on_nothing_grasps_nothing() -> None:
    with Site(make_layout(pipe(xy=(0.6, 0.0)))) as site:
        _reach_down(site, (-0.18, 0.0), 0.05, 1.0)
        assert not site.worker_state().holding


def test_deadman_stops_both_bases() -> None:
    with Site(make_layout()) as site:
        for _ in range(30):
            site.apply_worker_command(worker_cmd(0.4, 0.5))
            site.apply_local_command(local_twist(0.3, -0.2, 0.4))
            site.step()
        assert abs(site.worker_state().velocity[0]) > 0.1
        assert not site.worker_state().deadman_stopped
        # commands stop; before the deadman timeout the bases keep going
        site.run(0.3)
        assert math.hypot(*site.local_odometry().velocity[:2]) > 0.1
        assert math.hypot(*site.worker_state().velocity[:2]) > 0.1
        # after it (0.4 s) they brake at the acceleration limit and stand
        site.run(0.8)
        w, loc = site.worker_state(), site.local_odometry()
        assert w.deadman_stopped and loc.deadman_stopped
        assert w.velocity == (0.0, 0.0, 0.0) and loc.velocity == (0.0, 0.0, 0.0)
        pose = w.pose
        site.run(0.5)
        assert site.worker_state().pose == pose


def test_limits_clamp_speed_and_acceleration() -> None:
    lim = rb.WorkerLimits()
    with Site(make_layout()) as site:
        site.apply_worker_command(worker_cmd(2.0, -5.0))  # beyond the limits, not absurd
        site.step()
        v = site.worker.velocity
        dt = 1 / site.config.control_hz
        assert v[0] == pytest.approx(lim.max_linear_accel * dt, rel=1e-6)  # accelerating
        for _ in range(30):
            site.apply_worker_command(worker_cmd(2.0, -5.0))
            site.step()
        assert site.worker.velocity[0] == pytest.approx(lim.max_linear)
        assert site.worker.velocity[2] == pytest.approx(-lim.max_angular)
        assert site.rejected_commands == 0


@pytest.mark.parametrize(
    "bad",
    [
        worker_cmd(float("nan")),
        worker_cmd(0.0, float("inf")),
        worker_cmd(50.0),
        worker_cmd(0.0, 0.0, arm=[0.0, 0.0]),
        worker_cmd(0.0, 0.0, arm=[100.0, 0, 0, 0, 0]),
        worker_cmd(gripper=1e6),
    ],
)
def test_bad_worker_commands_are_rejected_and_stop_the_robot(bad: WorkerCommand) -> None:
    with Site(make_layout()) as site:
        for _ in range(20):
            site.apply_worker_command(worker_cmd(0.4))
            site.step()
        assert site.apply_worker_command(bad) is False
        assert site.rejected_commands == 1 and site.last_rejection.startswith("worker:")
        site.run(1.0)
        assert site.worker_state().velocity == (0.0, 0.0, 0.0)
        assert site.worker_state().rejected_commands == 1


def test_bad_local_commands_are_rejected() -> None:
    with Site(make_layout()) as site:
        assert not site.apply_local_command(local_twist(float("nan")))
        assert not site.apply_local_command(local_twist(0.0, 0.0, 100.0))
        wheels = LocalBaseCommand(seq=1, sent_wall=0.0, mode="wheels", wheels=(1e4, 0.0, 0.0))
        assert not site.apply_local_command(wheels)
        assert site.rejected_commands == 3


def test_local_wheel_speeds_drive_the_omni_base() -> None:
    twist = (0.2, -0.1, 0.3)
    wheels = rb.twist_to_wheels(twist)
    with Site(make_layout(), noise_seed=0) as site:
        cmd = LocalBaseCommand(seq=1, sent_wall=0.0, mode="wheels", wheels=wheels)
        for _ in range(45):
            site.apply_local_command(cmd)
            site.step()
        yaw = site.local.pose[2]
        vx, vy, wz = site.local_odometry().velocity
        c, s = math.cos(yaw), math.sin(yaw)
        # the odometry is in world; back in the body frame it is the commanded twist
        assert (c * vx + s * vy, -s * vx + c * vy, wz) == pytest.approx(twist, abs=1e-6)


def test_collision_episode_reports_contact() -> None:
    truth, _ = run_episode(load_scenario("collision"))
    assert truth.episode_done and truth.episode_success
