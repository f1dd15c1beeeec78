"""A site with several local monitors: one omni base and camera each, driven apart."""

from __future__ import annotations

import math
from pathlib import Path

from agents.worker_sim.agent import site_config, team_monitors
from agents.worker_sim.config import WorkerSimConfig
from agents.worker_sim.scenario import load_scenario, resolve
from agents.worker_sim.site import EXTRA_MONITOR_STARTS, Site, monitor_starts
from team.config import load_team_config
from team.messages import LocalBaseCommand

REPO = Path(__file__).parents[2]


def test_the_team_file_gives_the_site_one_base_and_camera_per_monitor() -> None:
    team = load_team_config(REPO / "config" / "teams" / "three_monitors.toml")
    monitors = team_monitors(team)
    assert monitors == ("local", "local2", "local3")
    config = site_config(team.agents["worker_sim"].settings, monitors)
    assert set(config.cameras) == {"wide", "local", "local2", "local3"}
    assert all(config.cameras[m].rate_hz == 5.0 for m in monitors)
    # a team without local monitors still has the first one's base (a stand-in may drive it)
    assert team_monitors(load_team_config(REPO / "tests" / "fixtures" / "test_team.toml")) == (
        "local",
    )


def test_extra_monitors_start_at_the_free_corners_farthest_from_the_others() -> None:
    # The avoidance scenario's local start (-1.05, 1.2): the far corner (1.9, -1.95) next,
    # then (-1.9, -1.95), 3.26 m from the first and 3.8 m from the second.
    starts = monitor_starts((-1.05, 1.2, -0.8), 3)
    assert [s[:2] for s in starts] == [(-1.05, 1.2), (1.9, -1.95), (-1.9, -1.95)]
    assert len(monitor_starts((0.0, 0.0, 0.0), 1 + len(EXTRA_MONITOR_STARTS))) == 5


def test_each_base_obeys_its_own_commands_and_shows_in_the_truth() -> None:
    spec = load_scenario("avoidance")
    config = site_config(WorkerSimConfig(), ("local", "local2", "local3"))
    with Site(resolve(spec, 0), config) as site:
        before = {m: tuple(site.bases[m].pose) for m in site.monitors}
        twist = LocalBaseCommand(seq=1, sent_wall=0.0, mode="twist", twist=(0.3, 0.0, 0.0))
        for _ in range(30):
            assert site.apply_local_command(twist, "local2")
            site.step()
        moved = {m: math.dist(before[m][:2], site.bases[m].pose[:2]) for m in site.monitors}
        assert moved["local2"] > 0.2 and moved["local"] < 1e-9 and moved["local3"] < 1e-9
        assert site.local_odometry("local2").pose[:2] == tuple(site.bases["local2"].pose[:2])
        images = {m: site.render(m, links=True) for m in site.monitors}
        # each camera stands on its own base: three different poses
        centres = [tuple(images[m].world_T_camera[:2, 3]) for m in site.monitors]
        assert len(set(centres)) == 3
        truth = site.truth()
        assert set(truth.monitor_poses) == {"local", "local2", "local3"}
        assert truth.local_pose == truth.monitor_poses["local"]
