"""Marker fast path: the full-resolution mesh MarkerArray as numpy-built CDR vs the plain rclpy message.

Both start from the same vertices / faces / joints and end with bytes ready for publish() (the plain
path's cost is building the Point / ColorRGBA objects plus rclpy's serialize_message, which
publish() runs). Sizes are SMPL-X's: 10,475 vertices, 20,908 faces, 127 joints.
"""

from __future__ import annotations

from typing import List

import numpy as np

from muc_ros.eval.timing import BenchRow, time_ms
from muc_ros.viz.cdr import marker_array_cdr
from muc_ros.viz.markers import MeshLayout, body_markers

NUM_VERTICES, NUM_FACES, NUM_JOINTS = 10_475, 20_908, 127


def _body(seed: int = 0):
    rng = np.random.default_rng(seed)
    parents = np.concatenate([[-1], rng.integers(0, np.arange(1, 55))])
    return (rng.normal(size=(NUM_VERTICES, 3)).astype(np.float32), rng.integers(0, NUM_VERTICES, (NUM_FACES, 3)),
            rng.normal(size=(NUM_JOINTS, 3)).astype(np.float32), parents, rng.integers(0, 4, NUM_VERTICES))


def run(quick: bool) -> List[BenchRow]:
    from rclpy.serialization import serialize_message

    from muc_ros.ros.markers import plain_marker_array

    vertices, faces, joints, parents, region = _body()
    layout = MeshLayout.of(faces, len(vertices), region)  # made once per mesh, as the fusion node does

    def specs():
        return body_markers(vertices, layout, joints, "cam0_optical_frame", 1, parents=parents)

    fast = time_ms(lambda: marker_array_cdr(specs()), repeats=5 if quick else 30)
    plain = time_ms(lambda: serialize_message(plain_marker_array(specs())), repeats=2 if quick else 5, warmup=1)
    size_mb = len(marker_array_cdr(specs())) / 1e6
    return [BenchRow("markers", f"mesh MarkerArray, {NUM_FACES} faces: build + serialise", fast, "ms",
                     baseline=plain, baseline_name="plain rclpy message + serialize_message", target="<= 15 ms",
                     note=f"{size_mb:.2f} MB per message (mesh + joints + skeleton); one thread, no torch")]
