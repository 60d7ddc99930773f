"""Rendered views: every camera's image goes to the encoder at the scaled size, pairs keep the views
found, each sequence is cached on its own and read back."""

import numpy as np

from muc_ros.body import load_body_model
from muc_ros.geometry.types import SmplxParams, ViewEstimate
from muc_ros.sim.rendered_views import rendered_tensors, scaled_camera, sequence_pairs

SHAPES = {"task_tokens": (31, 16), "hand_tokens": (2, 16)}


class _FakeEncoder:
    """Stands in for MediaPipe: checks the images it gets; 'finds' the person in cam0 and cam2 only."""

    def __init__(self, body, intrinsics, seen):
        self.intrinsics, self.seen = intrinsics, seen

    def estimate(self, frames):
        out = []
        for f in frames:
            fx, fy, cx, cy = self.intrinsics[f.camera_id]
            h, w = f.pixels.shape[:2]
            assert f.pixels.dtype == np.uint8 and max(h, w) <= 96 and abs(cx - w / 2) < 1 and abs(cy - h / 2) < 1
            self.seen.append((f.camera_id, f.stamp_ns, float(f.pixels.std())))
            if f.camera_id in ("cam0", "cam2"):
                out.append(ViewEstimate(stamp_ns=f.stamp_ns, camera_id=f.camera_id, frame_id=f.frame_id,
                                        params=SmplxParams(), camera_estimate=np.array([0.0, 0.0, 5.0], np.float32),
                                        task_tokens=np.zeros(SHAPES["task_tokens"], np.float32),
                                        hand_tokens=np.zeros(SHAPES["hand_tokens"], np.float32),
                                        image_width=w, image_height=h))
            else:
                out.append(None)
        return out

    def close(self):
        pass


def test_pairs_keep_the_views_found_and_sequences_are_cached(tmp_path):
    body = load_body_model()
    seen = []
    factory = lambda b, intr: _FakeEncoder(b, intr, seen)  # noqa: E731
    pairs = list(sequence_pairs(body, 0, 3, 0.2, 10, seed=4, max_side=96, encoder_factory=factory))
    assert len(pairs) == 2 and all([v.camera_id for v in views] == ["cam0", "cam2"] for views, _ in pairs)
    assert len(seen) == 6 and all(std > 5 for _, _, std in seen)  # a body was drawn, not a blank background
    assert pairs[0][1].stamp_ns < pairs[1][1].stamp_ns
    data = rendered_tensors(body, 1, 3, 0.2, 10, 4, SHAPES, cache=str(tmp_path), max_side=96, encoder_factory=factory)
    assert len(data) == 2 and data["mask"].sum(1).tolist() == [2, 2] and len(list(tmp_path.glob("*.pt"))) == 1
    seen.clear()
    again = rendered_tensors(body, 1, 3, 0.2, 10, 4, SHAPES, cache=str(tmp_path), max_side=96, encoder_factory=factory)
    assert not seen and np.array_equal(again["gt_pose"].numpy(), data["gt_pose"].numpy())  # read from the cache


def test_scaled_camera_keeps_the_field_of_view():
    from muc_ros.geometry.cameras import Camera

    cam = Camera("c", 1920, 1080, 1000.0, 1000.0, 960.0, 540.0, np.eye(4))
    small = scaled_camera(cam, 640)
    assert (small.width, small.height) == (640, 360)
    assert np.isclose(small.fx / small.width, cam.fx / cam.width) and np.isclose(small.cx, 320.0)
