"""Camera geometry: the wide view covers the site; frames, K, poses and masks agree."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from agents.worker_sim import robots as rb
from agents.worker_sim.camera import (
    SITE_HALF_X,
    SITE_HALF_Y,
    CameraModel,
    FloorTexture,
    Renderer,
    project,
    wide_camera_pose,
)
from agents.worker_sim.site import LOCAL, WIDE, Site
from team import codec
from team.messages import RgbdFrame
from tests.worker_sim.conftest import crate, make_layout


@pytest.mark.parametrize("size", [(320, 240), (640, 480)])
def test_wide_view_covers_the_site_within_range(size: tuple[int, int]) -> None:
    model = CameraModel(width=size[0], height=size[1])
    K, T = model.intrinsics(), wide_camera_pose()
    # the floor of the whole site, and 0.3 m tall objects placed 0.1 m inside its edge
    for margin, z in ((0.0, 0.0), (0.1, 0.3)):
        for sx in (-1, 1):
            for sy in (-1, 1):
                point = np.array([sx * (SITE_HALF_X - margin), sy * (SITE_HALF_Y - margin), z])
                u, v, d = project(K, T, point)
                assert 0 <= u <= size[0] - 1 and 0 <= v <= size[1] - 1, (point, u, v)
                assert model.min_range <= d <= model.max_range - 0.15
    # 58 degrees across: fx = (W / 2) / tan(29 deg)
    assert K[0, 0] == pytest.approx(size[0] / 2 / math.tan(math.radians(29)))


def test_world_frame_orientation_in_the_wide_image() -> None:
    """x forward is image up, y left is image left (DESIGN §3)."""
    K, T = CameraModel().intrinsics(), wide_camera_pose()
    u0, v0, _ = project(K, T, np.zeros(3))
    u1, v1, _ = project(K, T, np.array([1.0, 0.0, 0.0]))
    u2, v2, _ = project(K, T, np.array([0.0, 1.0, 0.0]))
    assert v1 < v0 and u1 == pytest.approx(u0)
    assert u2 < u0 and v2 == pytest.approx(v0)


def _check_projection(site: Site, camera: str) -> None:
    image = site.render(camera)
    obj = site.objects[0]
    T_obj = site.object_pose(obj)
    top = T_obj[:3, 3] + np.array([0.0, 0.0, obj.size[2] / 2])
    u, v, d = project(image.K, image.world_T_camera, top)
    ui, vi = int(round(u)), int(round(v))
    assert 0 <= ui < image.rgb.shape[1] and 0 <= vi < image.rgb.shape[0]
    # the ground-truth mask shows the crate where its top centre projects
    assert image.seg[vi, ui] == obj.uid
    truth = site.truth()
    assert truth.objects[0].mask_ids[camera] == obj.uid
    x0, y0, x1, y1 = truth.objects[0].boxes[camera]
    assert x0 <= u <= x1 and y0 <= v <= y1
    # the depth there is the distance along the optical axis (exact with noise off)
    assert image.depth[vi, ui] == pytest.approx(d, abs=0.02)


def test_known_point_projects_onto_its_mask_wide(crate_site: Site) -> None:
    _check_projection(crate_site, WIDE)


def test_known_point_projects_onto_its_mask_local() -> None:
    with Site(make_layout(crate(xy=(0.4, 0.2)), local=(-0.8, 0.2, 0.0))) as site:
        _check_projection(site, LOCAL)


def test_floor_depth_is_exact_and_limited(crate_site: Site) -> None:
    image = crate_site.render(WIDE)
    floor = image.seg < 0
    # the floor is 3.3 m below a camera that looks straight down
    assert np.allclose(image.depth[floor], 3.3, atol=1e-4)
    crate_site.set_local((-1.0, 0.0, 0.0))
    local = crate_site.render(LOCAL)
    valid = local.depth > 0
    assert local.depth[valid].min() >= 0.5 and local.depth[valid].max() <= 3.5
    # above the horizon there is no return
    assert (local.depth[0] == 0).all()


def test_depth_noise_is_seeded_and_bounded() -> None:
    from agents.worker_sim.site import CameraConfig, SiteConfig

    cfg = SiteConfig(cameras={WIDE: CameraConfig(CameraModel(depth_noise=1.0))})
    images = []
    for _ in range(2):
        with Site(make_layout(crate()), cfg, noise_seed=5) as site:
            images.append(site.render(WIDE).depth)
    assert np.array_equal(images[0], images[1])
    floor = images[0][images[0] > 3.2]
    assert 0.005 < float(np.std(floor)) < 0.03  # sigma(3.3 m) = 17 mm in the Kinect model


def test_frame_round_trip_keeps_intrinsics_and_pose(crate_site: Site) -> None:
    image = crate_site.render(WIDE)
    frame = RgbdFrame(
        camera=WIDE,
        stamp=image.stamp,
        seq=1,
        K=image.K,
        world_T_camera=image.world_T_camera,
        rgb=image.rgb,
        depth=image.depth,
    )
    for compress in (False, True):
        back = codec.decode_as(RgbdFrame, codec.encode(frame, compress=compress))
        assert np.array_equal(back.K, image.K)
        assert np.array_equal(back.world_T_camera, image.world_T_camera)
        assert back.rgb.shape == (240, 320, 3)
        assert np.allclose(back.depth, image.depth, atol=0.0006)


def test_local_camera_pose_follows_the_base() -> None:
    T = rb.local_camera_pose((1.0, 2.0, math.pi / 2))
    # facing +y, tilted down: the optical axis points along +y and down
    assert T[:3, 2] == pytest.approx(
        [0.0, math.cos(rb.LOCAL_CAMERA_TILT), -math.sin(rb.LOCAL_CAMERA_TILT)]
    )
    assert T[:3, 3] == pytest.approx([1.0, 2.0 + rb.LOCAL_CAMERA_XYZ[0], rb.LOCAL_CAMERA_XYZ[2]])
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def _direct_floor(model: CameraModel, floor: FloorTexture, world_T_camera: np.ndarray) -> tuple:
    """The floor a camera sees, ray-cast pixel by pixel with no cache (the reference)."""
    K = model.intrinsics()
    R, c = world_T_camera[:3, :3], world_T_camera[:3, 3]
    depth = np.zeros((model.height, model.width), dtype=np.float32)
    rgb = np.zeros((model.height, model.width, 3), dtype=np.uint8)
    for v in range(0, model.height, 7):
        for u in range(0, model.width, 7):
            ray = R @ np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
            if ray[2] < -1e-9:
                t = -c[2] / ray[2]
                depth[v, u] = t
                rgb[v, u] = floor.sample((c[:2] + t * ray[:2])[None, :])[0]
    return depth, rgb


def test_moving_camera_floor_matches_a_direct_ray_cast() -> None:
    """The local camera's floor is computed once per height and tilt and turned and moved
    with the base: at a new place and heading it is what casting each ray gives."""
    model = CameraModel()
    floor = FloorTexture(7, (120, 118, 110), half_extent=2.0)  # small: some rays land outside
    client = p.connect(p.DIRECT)
    renderer = Renderer(client, model, floor)
    try:
        for pose in ((0.0, 0.0, 0.0), (1.3, -0.7, 2.1), (-1.9, 1.1, -2.8)):
            world_T_camera = rb.local_camera_pose(pose)
            cached = renderer._floor(world_T_camera)
            depth, rgb = _direct_floor(model, floor, world_T_camera)
            rows, cols = np.nonzero(depth > 0)
            assert len(rows) > 100
            assert cached.hit[rows, cols].all()
            assert np.allclose(cached.depth[rows, cols], depth[rows, cols], atol=1e-5)
            same = (cached.rgb[rows, cols] == rgb[rows, cols]).all(axis=1)
            assert same.mean() > 0.99  # a texel boundary may round either way
    finally:
        p.disconnect(client)
    assert len(renderer._floor_geometry_cache) == 1  # one height and tilt for all three


def test_floor_texture_outside_its_square_is_the_base_colour() -> None:
    floor = FloorTexture(3, (100, 90, 80), half_extent=1.0)
    colours = floor.sample(np.array([[5.0, 0.0], [0.0, -1.5], [0.2, 0.3]]))
    assert colours.shape == (3, 3)
    assert (colours[:2] == (100, 90, 80)).all()
    ix, iy = np.floor((np.array([0.2, 0.3]) + 1.0) / floor.resolution).astype(int)
    assert (colours[2] == floor.texels[ix, iy]).all()
