"""The robot's reported position is its cart's, wherever the arm reaches (DESIGN §4.4).

The detector's box follows the arm; a standing cart whose arm reaches out to the floor must
not seem to move, or its relations read as an approach to what lies ahead of it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from agents.perception.pipeline import WidePerception, cart_centre
from agents.wide_view.pipeline import resolve_model_dir
from agents.worker_sim import robots as rb
from agents.worker_sim.site import WIDE, Site
from lab.synthetic import StampedFrame
from tests.worker_sim.conftest import crate, make_layout


def _rectangle(
    centre: tuple[float, float], size: tuple[float, float], yaw: float, step: float
) -> NDArray[np.float64]:
    xs = np.arange(-size[0] / 2, size[0] / 2, step)
    ys = np.arange(-size[1] / 2, size[1] / 2, step)
    gx, gy = np.meshgrid(xs, ys)
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1) @ np.array([[c, s], [-s, c]])
    return pts + np.array(centre)


def test_a_thin_arm_beside_the_cart_does_not_move_its_centre() -> None:
    cart = _rectangle((1.0, -0.5), (0.6, 0.4), 0.7, 0.012)
    # an arm 6 cm wide reaching 0.5 m out of the cart's front, as dense as the deck
    arm = _rectangle(
        (1.0 + 0.55 * math.cos(0.7), -0.5 + 0.55 * math.sin(0.7)), (0.5, 0.06), 0.7, 0.012
    )
    both = np.concatenate([cart, arm])
    centre = cart_centre(both, cell=0.02, thin=0.10)
    assert centre is not None
    assert math.dist(centre, (1.0, -0.5)) < 0.02
    # what the low points' extent gave: the arm pulls the centre out by a fifth of its reach
    extent_centre = (np.percentile(both, 2, axis=0) + np.percentile(both, 98, axis=0)) / 2
    assert math.dist(extent_centre, (1.0, -0.5)) > 0.08


def test_nothing_wide_enough_is_no_cart() -> None:
    assert cart_centre(_rectangle((0.0, 0.0), (0.5, 0.05), 0.0, 0.01), 0.02, 0.10) is None
    assert cart_centre(np.zeros((0, 2)), 0.02, 0.10) is None


ARM_POSES = {
    "stowed": rb.stow_pose(),
    "floor ahead": rb.arm_inverse((0.62, 0.0, 0.05)),
    "floor left": rb.arm_inverse((0.35, 0.45, 0.05)),
    "low ahead": rb.arm_inverse((0.7, 0.0, 0.2)),
}


def test_a_standing_cart_stays_where_it_is_while_the_arm_reaches_out() -> None:
    """Real simulator frames through the shipped networks: within 5 cm of the cart's centre
    for every arm pose (the detection box's low points were off by up to 0.2 m)."""
    perception = WidePerception.from_model_dir(resolve_model_dir("models"))
    errors = {}
    with Site(make_layout(crate(xy=(1.8, -1.2)))) as site:
        for cart in ((0.3, -0.6, 1.2), (-0.2, 0.7, -2.4)):
            for name, arm in ARM_POSES.items():
                assert arm is not None, name
                site.set_worker(cart, arm)
                image = site.render(WIDE)
                frame = StampedFrame(0.0, image.K, image.world_T_camera, image.rgb, image.depth)
                robot = perception.perceive(frame).robot
                assert robot is not None and robot.position is not None, (cart, name)
                errors[cart, name] = round(math.dist(robot.position[:2], cart[:2]), 3)
    assert max(errors.values()) < 0.05, errors
