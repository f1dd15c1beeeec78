"""The local view as a process among others, over real Zenoh on loopback (`team up`).

The simulator's base and the wide view are stand-ins here (tests/local_view/fakes.py): the
point is the local view's side of DESIGN §7 — a proposal on P/wide/roi moves the robot to a
viewpoint that sees the ROI, and a late joiner fetches the latest proposal by query.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from agents.local_view.config import LocalViewConfig
from agents.local_view.kinematics import wrap_angle
from agents.local_view.viewpoint import Scene, SceneObject, WorkingRobot, score_poses
from team import codec, keys
from team.messages import LocalOdometry, MergedRoi, Viewpoint
from tests.local_view.fakes import FakeWideConfig
from tests.team.harness import TeamProcess, plain_session, start_team

CONFIG = Path(__file__).with_name("local_team.toml")
TEAM = "lvtest"


class Listener:
    """A plain session keeping the latest odometry, viewpoint and merged ROIs."""

    def __init__(self, endpoint: str, team: str = TEAM) -> None:
        self.session = plain_session(endpoint)
        self.lock = threading.Lock()
        self.odom: LocalOdometry | None = None
        self.viewpoint: Viewpoint | None = None
        self.rois: list[MergedRoi] = []
        self.subs = [
            self.session.declare_subscriber(keys.key(team, keys.LOCAL_ODOM), self._odom),
            self.session.declare_subscriber(keys.key(team, keys.LOCAL_VIEWPOINT), self._vp),
            self.session.declare_subscriber(keys.key(team, keys.LOCAL_ROI), self._roi),
        ]

    def _odom(self, sample: object) -> None:
        msg = codec.decode_as(LocalOdometry, sample.payload.to_bytes())  # type: ignore[attr-defined]
        with self.lock:
            self.odom = msg

    def _vp(self, sample: object) -> None:
        msg = codec.decode_as(Viewpoint, sample.payload.to_bytes())  # type: ignore[attr-defined]
        with self.lock:
            self.viewpoint = msg

    def _roi(self, sample: object) -> None:
        msg = codec.decode_as(MergedRoi, sample.payload.to_bytes())  # type: ignore[attr-defined]
        with self.lock:
            self.rois.append(msg)

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        self.session.close()


def start(tmp_path: Path, port: int, env: dict[str, str], *extra: str) -> TeamProcess:
    return start_team(CONFIG, tmp_path, port, env, *extra)


def test_the_wide_views_roi_moves_the_local_robot_to_a_view_that_sees_it(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    team = start(tmp_path, port, child_env)
    listener: Listener | None = None
    try:
        team.wait_for("all 3 agents announced themselves", timeout=60)
        listener = Listener(team.endpoint)  # type: ignore[attr-defined]
        wide = FakeWideConfig()
        # Arrived: the base stands (within 5 cm and 3°) on the viewpoint the local view chose.
        deadline = time.monotonic() + 40.0
        arrived = False
        while time.monotonic() < deadline and not arrived:
            time.sleep(0.2)
            with listener.lock:
                odom, vp = listener.odom, listener.viewpoint
            arrived = (
                odom is not None
                and vp is not None
                and vp.mode == "auto"
                and math.dist(odom.pose[:2], vp.target[:2]) < 0.05
                and abs(wrap_angle(odom.pose[2] - vp.target[2])) < 0.05
                and math.hypot(*odom.velocity[:2]) < 0.02
                and abs(odom.velocity[2]) < 0.05
            )
        assert arrived, f"never arrived: odom {odom}, viewpoint {vp}\n{team.output()[-3000:]}"
        assert odom is not None and vp is not None
        assert vp.breakdown["all_visible"] == 1.0
        # Judged independently from where the base really stands: the valve is in the
        # camera's view, in range and unoccluded (the robot is the only other thing there).
        config = LocalViewConfig()
        scene = Scene(
            members=[SceneObject(wide.member_id, wide.member_position, wide.member_size)],
            robot=WorkingRobot(
                wide.robot_position[:2],
                radius=config.robot.radius_m,
                body_radius=config.robot.body_radius_m,
            ),
        )
        scores = score_poses(
            np.array([odom.pose]),
            scene,
            odom.pose[:2],
            config.camera,
            config.viewpoint,
            config.safety,
        )
        assert scores.all_visible[0]
        with listener.lock:
            rois = list(listener.rois)
        merged = [r for r in rois if r.mode == "merged"]
        assert merged and merged[-1].based_on > wide.first_seq
        assert [(m.id, m.source) for m in merged[-1].members] == [(wide.member_id, "wide")]
    finally:
        if listener is not None:
            listener.close()
        code = team.stop()
    assert code == 0, team.output()[-3000:]


@pytest.mark.parametrize("first_seq", [41])
def test_a_late_joiner_fetches_the_latest_proposal(
    tmp_path: Path, port: int, child_env: dict[str, str], first_seq: int
) -> None:
    # The wide view answers queries but publishes nothing: the only way the local view can
    # know proposal 41 is to ask for it (at start, and again while it has nothing fresh,
    # since the team's agents start in any order). Then, 1 s on, it is stale: own ROI.
    team = start(
        tmp_path,
        port,
        child_env,
        "--set",
        "agents.wide.settings.publish=false",
        "--set",
        f"agents.wide.settings.first_seq={first_seq}",
    )
    listener: Listener | None = None
    try:
        listener = Listener(team.endpoint)  # type: ignore[attr-defined]
        team.wait_for("all 3 agents announced themselves", timeout=60)
        deadline = time.monotonic() + 20.0
        done = False
        while time.monotonic() < deadline and not done:
            time.sleep(0.2)
            with listener.lock:
                modes = [r.mode for r in listener.rois]
            # Seen merged, and own ROI after it.
            done = "merged" in modes and "own_roi" in modes[modes.index("merged") :]
        with listener.lock:
            rois = list(listener.rois)
    finally:
        if listener is not None:
            listener.close()
        code = team.stop()
    assert code == 0, team.output()[-3000:]
    merged = [r for r in rois if r.mode == "merged"]
    assert merged, f"the fetched proposal was never merged: {[r.mode for r in rois][:20]}"
    assert {r.based_on for r in merged} == {first_seq}
    # Whether the local view came up before the wide view (own ROI first, then the answer to
    # a repeated query) or after it, the fetched proposal goes stale and it says so.
    first = rois.index(merged[0])
    later_own = [r for r in rois[first:] if r.mode == "own_roi"]
    assert later_own and all(r.based_on == -1 for r in later_own)
    # Once stale, asking again brings the same proposal, which is no news: no second merge.
    last_merged = max(i for i, r in enumerate(rois) if r.mode == "merged")
    assert all(r.mode == "merged" for r in rois[first : last_merged + 1])


SIM_CONFIG = Path(__file__).with_name("sim_team.toml")


def test_in_the_simulator_the_roi_moves_the_local_robot_to_a_view_that_sees_it(
    tmp_path: Path, port: int, child_env: dict[str, str]
) -> None:
    # The simulator's own site, base and camera (tests/local_view/data/lookout.toml: the
    # local robot starts in the far corner, turned away from the valve); the wide view is a
    # stand-in proposing the valve as the ROI. Judged by the simulator's ground truth: the
    # valve's mask in the local camera, big enough and whole in the frame, once the base
    # has driven (not just turned) to the viewpoint it chose.
    pytest.importorskip("pybullet")
    from agents.worker_sim.scenario import load_scenario, resolve
    from team.messages import SimTruth

    scenario = Path(__file__).parent / "data" / "lookout.toml"
    layout = resolve(load_scenario(scenario), 0)
    valve_id = layout.object_id("valve")
    vx, vy = layout.object("valve").position
    crate_id = layout.object_id("crate")
    kx, ky = layout.object("crate").position
    rx, ry, _ = layout.robot_start
    start = layout.local_start
    endpoint = f"tcp/127.0.0.1:{port}"
    team = TeamProcess(
        [
            "--config",
            str(SIM_CONFIG),
            "--set",
            f'zenoh.listen=["{endpoint}"]',
            "--set",
            f'launcher.runs_dir="{tmp_path / "runs"}"',
            "--set",
            f'agents.worker_sim.settings.scenario="{scenario}"',
            "--set",
            f"agents.wide.settings.member_id={valve_id}",
            "--set",
            'agents.wide.settings.member_name="valve"',
            "--set",
            f"agents.wide.settings.member_position=[{vx}, {vy}, 0.12]",
            "--set",
            "agents.wide.settings.member_size=[0.3, 0.3, 0.25]",
            "--set",
            f"agents.wide.settings.robot_position=[{rx}, {ry}, 0.0]",
            "--set",
            # The crate as the wide view would track it: a 0.77 x 0.72 x 0.63 m box.
            f"agents.wide.settings.others=[[{crate_id}, {kx}, {ky}, 0.32, 0.77, 0.72, 0.63]]",
        ],
        child_env,
        cwd=tmp_path,
    )
    listener: Listener | None = None
    truths: list[SimTruth] = []
    try:
        listener = Listener(endpoint, "lvsim")
        truth_sub = listener.session.declare_subscriber(
            keys.key("lvsim", keys.SIM_TRUTH),
            lambda s: truths.append(codec.decode_as(SimTruth, s.payload.to_bytes())),
        )
        listener.subs.append(truth_sub)
        team.wait_for("all 3 agents announced themselves", timeout=90)
        deadline = time.monotonic() + 60.0
        seen = False
        odom = vp = None
        while time.monotonic() < deadline and not seen:
            time.sleep(0.3)
            with listener.lock:
                odom, vp = listener.odom, listener.viewpoint
            if not truths or odom is None or vp is None or vp.mode != "auto":
                continue
            valve = next(o for o in truths[-1].objects if o.id == valve_id)
            box = valve.visible_px.get("local", 0) >= 100 and valve.boxes.get("local")
            seen = (
                math.dist(odom.pose[:2], vp.target[:2]) < 0.05
                and abs(wrap_angle(odom.pose[2] - vp.target[2])) < 0.05
                and bool(box)
                # whole: not touching the border of the 320 x 240 image
                and box[0] > 0
                and box[1] > 0
                and box[2] < 320
                and box[3] < 240
            )
        assert seen, (
            f"the valve never came into view: odom {odom}, viewpoint {vp}, "
            f"truth {truths[-1] if truths else None}"
        )
        assert odom is not None and math.dist(odom.pose[:2], start[:2]) > 0.5
        # At the start, turned away, the camera did not have it whole.
        first = next(o for o in truths[0].objects if o.id == valve_id)
        assert first.visible_px.get("local", 0) < 100 or truths[0].local_pose != start
    finally:
        if listener is not None:
            listener.close()
        code = team.stop()
    assert code == 0, team.output()[-3000:]
