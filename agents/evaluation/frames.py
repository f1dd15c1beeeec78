"""The wide camera's RgbdFrame as the simulator agent publishes it on P/cam/wide/rgbd.

Only what a real camera gives travels: stamp, seq, K, world_T_camera, colour and depth.
The segmentation image a render carries is ground truth and must never be put in a frame.

(Stand-in until agents/worker_sim exposes the function its agent builds frames with; the
evaluations must then call that one instead.)
"""

from __future__ import annotations

import numpy as np

from agents.worker_sim.camera import CameraImage, CameraModel
from team.messages import RgbdFrame


def rgbd_frame(
    image: CameraImage, seq: int, model: CameraModel, *, sent_wall: float = 0.0
) -> RgbdFrame:
    """One rendered image as the RgbdFrame a monitor receives (no segmentation)."""
    return RgbdFrame(
        camera=image.camera,
        stamp=float(image.stamp),
        seq=seq,
        K=np.asarray(image.K, dtype=np.float64),
        world_T_camera=np.asarray(image.world_T_camera, dtype=np.float64),
        rgb=np.ascontiguousarray(image.rgb, dtype=np.uint8),
        depth=np.ascontiguousarray(image.depth, dtype=np.float32),
        depth_range=(float(model.min_range), float(model.max_range)),
        sent_wall=sent_wall,
    )
