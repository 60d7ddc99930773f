"""Synthetic multi-view bags: a person moving in front of N random cameras (`muc-ros sim`).

Per camera `camN`: /camN/image (sensor_msgs/Image rgb8, the body mesh rendered over a studio
background), /camN/camera_info and /camN/view_estimate (the simulated encoder's estimate); plus
/ground_truth (muc_msgs/BodyGroundTruth) per frame. Everything is a function of the arguments:
the same seed gives byte-identical messages.

The rig's cameras have real resolutions (640 x 480 to 1920 x 1080) and the simulated estimates are
those of an encoder looking at the full image. To keep bags small, images are published binned:
`binning` = the smallest integer that fits the image into `image_size`, stated in CameraInfo
(binning_x/binning_y) as ROS defines it; CameraInfo's width, height and K are the full camera's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Tuple

import numpy as np

from muc_ros.bag import convert as C
from muc_ros.bag.images import image_to_msg
from muc_ros.bag.io import BagWriter, make_qos
from muc_ros.geometry.types import NS_PER_S
from muc_ros.sim.render import face_colours, render_view

START_NS = 1_577_836_800 * NS_PER_S  # 2020-01-01T00:00:00Z: real-looking stamps, never in the future
GROUND_TRUTH_TOPIC = "/ground_truth"
SENSOR_QOS = make_qos(reliable=False, depth=5)


@dataclass
class SimBagSummary:
    path: Path
    cameras: int
    frames: int
    messages: int
    image_sizes: dict


def optical_frame(camera_id: str) -> str:
    return f"{camera_id}_optical_frame"


def binning_for(width: int, height: int, image_size: Tuple[int, int]) -> int:
    """Smallest integer b with width / b <= image_size[0] and height / b <= image_size[1]."""
    return max(1, math.ceil(width / image_size[0]), math.ceil(height / image_size[1]))


def write_sim_bag(out: Path | str, num_cameras: int = 4, seconds: float = 5.0, fps: float = 30.0, seed: int = 0,
                  image_size: Tuple[int, int] = (320, 240), images: bool = True, overwrite: bool = False,
                  body_model=None, progress: Optional[Callable[[int], None]] = None) -> SimBagSummary:
    """Write a synthetic bag to `out` (rosbag2 directory, or one file when it ends in .mcap).

    progress(n) is called after every frame with n = 1. images=False leaves out images and
    camera info (a ViewEstimate-only bag for fusion benchmarks).
    """
    from muc_ros.body import load_body_model
    from muc_ros.body.body_io import run_body
    from muc_ros.geometry.types import ImageFrame
    from muc_ros.sim.encoder import SimulatedEncoder
    from muc_ros.sim.scene import make_sequence

    if num_cameras < 1 or seconds <= 0 or fps <= 0 or min(image_size) < 8:
        raise ValueError(f"sim: need cameras >= 1, seconds > 0, fps > 0, image size >= 8x8; got cameras={num_cameras}, "
                         f"seconds={seconds}, fps={fps}, image size={image_size[0]}x{image_size[1]}")
    output = BagWriter(out, overwrite=overwrite)  # checks the output before the work starts
    body_model = body_model or load_body_model()
    sequence = make_sequence(body_model, num_cameras, seconds, fps, seed, start_ns=START_NS)
    cameras = sequence.cameras
    encoder = SimulatedEncoder(seed=seed, intrinsics={c.camera_id: c.intrinsics for c in cameras},
                               body_model=body_model)
    faces = body_model.faces.cpu().numpy()
    colours = face_colours(faces, body_model.vertex_region.cpu().numpy())
    binning = {c.camera_id: binning_for(c.width, c.height, image_size) for c in cameras}
    sizes = {c.camera_id: (c.width // binning[c.camera_id], c.height // binning[c.camera_id]) for c in cameras}
    with output as writer:
        for c in cameras:
            if images:
                writer.add_topic(f"/{c.camera_id}/image", "sensor_msgs/msg/Image", qos=[SENSOR_QOS])
                writer.add_topic(f"/{c.camera_id}/camera_info", "sensor_msgs/msg/CameraInfo", qos=[SENSOR_QOS])
            writer.add_topic(f"/{c.camera_id}/view_estimate", "muc_msgs/msg/ViewEstimate")
        writer.add_topic(GROUND_TRUTH_TOPIC, "muc_msgs/msg/BodyGroundTruth")
        for gt in sequence.frames:
            t = gt.stamp_ns
            writer.write_msg(GROUND_TRUTH_TOPIC, t, C.ground_truth_to_msg(gt))
            vertices = run_body(body_model, [gt.world_params]).vertices[0].double().numpy() if images else None
            frames = [ImageFrame(t, c.camera_id, optical_frame(c.camera_id),
                                 np.empty((c.height, c.width, 0), np.uint8), ground_truth=gt)  # size only
                      for c in cameras]
            views = encoder.estimate(frames)
            for c, frame, view in zip(cameras, frames, views):
                if images:
                    b = binning[c.camera_id]
                    k = np.array(c.K)
                    k[:2] /= b
                    pixels = render_view(c.to_camera(vertices), faces, k, sizes[c.camera_id], colours)
                    info = C.camera_info_to_msg(t, frame.frame_id, c.width, c.height, c.K)
                    info.binning_x = info.binning_y = b
                    writer.write_msg(f"/{c.camera_id}/image", t, image_to_msg(t, frame.frame_id, pixels))
                    writer.write_msg(f"/{c.camera_id}/camera_info", t, info)
                if view is not None:
                    writer.write_msg(f"/{c.camera_id}/view_estimate", t, C.view_to_msg(view))
            if progress is not None:
                progress(1)
        messages = sum(writer.counts.values())
    return SimBagSummary(path=Path(out), cameras=num_cameras, frames=len(sequence.frames), messages=messages,
                         image_sizes=sizes if images else {})
