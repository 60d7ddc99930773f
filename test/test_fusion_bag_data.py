"""Training / evaluation data from a recorded bag (ViewEstimate topics + ground_truth topic)."""

import numpy as np

from muc_ros.body import load_body_model
from muc_ros.fusion.data import tensors_from_pairs
from muc_ros.sim.sim_bag import write_sim_bag
from muc_ros.sim.tokens import token_shapes
from muc_ros.train.bag_data import pairs_from_bag


def test_bag_pairs_become_fusion_tensors(tmp_path):
    body = load_body_model()
    path = tmp_path / "rec.mcap"
    write_sim_bag(path, num_cameras=2, seconds=0.3, fps=10.0, seed=2, images=False, body_model=body)
    pairs = list(pairs_from_bag(str(path)))
    assert len(pairs) == 3
    views, gt = pairs[0]
    assert [v.camera_id for v in views] == ["cam0", "cam1"] and all(v.stamp_ns == gt.stamp_ns for v in views)
    data = tensors_from_pairs(pairs, body, 2, token_shapes())
    assert len(data) == 3 and bool(data["mask"].all()) and not data.has_oracle
    assert np.allclose(data["gt_pose"][0, :21].numpy().reshape(-1), gt.world_params.body_pose)
    assert np.allclose(data["pose"][0, 1, :21].numpy().reshape(-1), views[1].params.body_pose)
