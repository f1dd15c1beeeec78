"""The console's panels and overlays from hand-made messages (no bus, no recording)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import rerun as rr

from agents.console import paths, scene, text
from team.messages import AgentStatus, DangerWarning, WarningLevel
from tests.console import synthetic


def test_a_warning_past_its_expiry_or_none_at_all_shows_as_stale() -> None:
    now = time.time()
    fresh = synthetic.warning(1.0, WarningLevel.GREEN)
    assert text.effective_level(fresh, now) is WarningLevel.GREEN
    expired = dataclasses.replace(fresh, expires_wall=now - 0.1)
    assert text.effective_level(expired, now) is WarningLevel.STALE
    assert text.effective_level(None, now) is WarningLevel.STALE
    assert "STALE" in text.warning_markdown(expired, now)
    assert "last: green" in text.warning_markdown(expired, now)
    assert "No warning received yet" in text.warning_markdown(None, now)


def test_the_warning_panel_names_the_level_the_sentence_and_the_objects() -> None:
    body = text.warning_markdown(synthetic.warning(1.0, WarningLevel.RED), time.time())
    assert body.startswith("# 🔴 RED")
    assert "**robot approaches valve**" in body
    # the object, its θ of collision and the wide view's time to contact
    assert "| #1 valve | 0.81 | 1.6 s |" in body


def test_table_cells_cannot_be_split_by_names() -> None:
    warning: DangerWarning = synthetic.warning(1.0)
    odd = dataclasses.replace(
        warning,
        dangerous=[
            dataclasses.replace(
                warning.dangerous[0], name="a|b", sentence="x\ny", time_to_contact=None
            )
        ],
    )
    # no time to contact (the robot is not closing in): a dash
    assert "| #1 a\\|b | 0.81 | - | x y |" in text.warning_markdown(odd, time.time())


def test_status_table_sums_rates_and_shows_drops() -> None:
    rates = {"out:wide/roi": 10.0, "out:warning": 10.0, "in:cam/wide/rgbd": 30.0}
    status = AgentStatus(
        name="wide_view", kind="wide_view", host="h", pid=7, version="0", state="running",
        uptime_s=12.0, rates_hz=rates, counters={"dropped": 3}, sections_ms={},
        info={"roi": "valve"},
    )  # fmt: skip
    body = text.status_markdown({"wide_view": status})
    assert (
        "| wide_view | wide_view | running | h / 7 | 12 s | 20.0 | 30.0 | 3 | roi=valve |" in body
    )
    assert "No agent answered" in text.status_markdown({})


def test_roi_members_are_orange_on_the_wide_image_and_the_chart() -> None:
    objects = synthetic.objects(1.0, 1)
    roi_ids = {m.id for m in synthetic.roi(1.0, 1).members}
    assert roi_ids == {1, 2}
    logs = dict(scene.wide_overlays(objects, roi_ids))
    boxes = logs[paths.WIDE_OBJECT_BOXES]
    orange = rr.components.ColorBatch([scene.ROI_RGB]).as_arrow_array().to_pylist()[0]
    grey = rr.components.ColorBatch([scene.OTHER_RGB]).as_arrow_array().to_pylist()[0]
    assert boxes.colors.as_arrow_array().to_pylist() == [orange, orange, grey]
    chart = dict(scene.relation_chart(synthetic.relations(1.0, 1), roi_ids))
    labels = chart[paths.E_BARS].labels.as_arrow_array().to_pylist()
    assert labels == ["#1 valve\nE=0.82", "#2 pipe\nE=0.74", "#3 debris\nE=0.21"]
    assert chart[paths.E_THRESHOLD].labels.as_arrow_array().to_pylist() == ["T = 0.500"]


def test_the_roi_overlay_only_draws_members_the_wide_view_tracks() -> None:
    proposal = synthetic.roi(1.0, 1)
    ((path, boxes),) = scene.roi_overlay(proposal, synthetic.objects(1.0, 1))
    assert path == paths.WIDE_ROI_BOXES
    assert boxes.labels.as_arrow_array().to_pylist() == ["ROI valve E=0.82", "ROI pipe E=0.74"]
    ((_, empty),) = scene.roi_overlay(proposal, None)
    assert empty.labels.as_arrow_array().to_pylist() == []


def test_the_merged_roi_projects_into_the_local_camera() -> None:
    frame = synthetic.frame("local", 1.0, 1)
    ((_, boxes),) = scene.merged_overlay(synthetic.merged(1.0, 1), frame)
    labels = boxes.labels.as_arrow_array().to_pylist()
    assert labels == ["#1 valve (both)", "#2 pipe (wide)", "#100007 unknown (local)"]
    centres = np.array(boxes.centers.as_arrow_array().to_pylist())
    assert np.all((centres >= 0) & (centres <= [synthetic.WIDTH, synthetic.HEIGHT]))
    ((_, none_yet),) = scene.merged_overlay(synthetic.merged(1.0, 1), None)
    assert none_yet.labels.as_arrow_array().to_pylist() == []


def test_the_colour_signal_follows_the_level() -> None:
    now = time.time()
    for level in (WarningLevel.GREEN, WarningLevel.YELLOW, WarningLevel.RED):
        ((_, strip),) = scene.warning_signal(synthetic.warning(1.0, level), now, 64, 48)
        colour = rr.components.ColorBatch([scene.LEVEL_RGB[level]]).as_arrow_array().to_pylist()
        assert strip.colors.as_arrow_array().to_pylist() == colour
        assert strip.labels.as_arrow_array().to_pylist()[0].startswith(level.value.upper())
    ((_, stale),) = scene.warning_signal(None, now, 64, 48)
    assert stale.labels.as_arrow_array().to_pylist() == ["STALE"]


def test_the_map_has_every_layer_on_its_own_key() -> None:
    s = synthetic
    logs = [
        *scene.map_objects(s.objects(1.0, 1), {1}),
        *scene.map_roi(s.roi(1.0, 1)),
        *scene.map_merged_roi(s.merged(1.0, 1)),
        *scene.map_worker(s.worker(1.0), (0.6, 0.4, 0.5)),
        *scene.map_local_robot(s.odometry(1.0).pose, (0.3, 0.3), [s.odometry(0.0).pose] * 2),
        *scene.map_viewpoint(s.viewpoint(1.0), max_candidates=5),
        *scene.map_truth(s.truth(1.0), (0.6, 0.4, 0.5)),
    ]
    found = {p for p, _ in logs}
    assert all(p.startswith("map/") for p in found)
    assert {
        "map/wide/objects", "map/wide/objects/robot", "map/wide/roi", "map/local/roi",
        "map/worker/state", "map/local/base/odom", "map/local/base/odom/trail",
        "map/local/viewpoint/target", "map/local/viewpoint/candidates",
        "map/sim/truth/objects", "map/sim/truth/robot", "map/sim/truth/reference_roi",
    } <= found  # fmt: skip
    candidates = dict(logs)["map/local/viewpoint/candidates"]
    assert len(candidates.positions.as_arrow_array()) == 5  # the best five only
    truth_labels = dict(logs)["map/sim/truth/objects"].labels.as_arrow_array().to_pylist()
    assert all(label.startswith("truth ") for label in truth_labels)
