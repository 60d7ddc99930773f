"""Multi-view training / evaluation data as stacked tensors, built from (views, ground truth) pairs.

The one entry point for every data source is `tensors_from_pairs`: an iterable of
(list[ViewEstimate], BodyGroundTruth) -- from the simulator (`tensors_from_samples`) or from a
recorded bag holding ViewEstimate topics plus a `ground_truth` topic (the bag readers yield such
pairs). The first view of a pair is its reference view. Tensors (B samples, V view slots):

    inputs   task_tokens (B,V,T,D)  hand_tokens (B,V,H,Dh)  camera (B,V,3)  mask (B,V) bool
             pose (B,V,52,3) rad  global_orient (B,V,3) rad  transl (B,V,3) m
             betas (B,V,NB)  expression (B,V,NE)
             confidence (B,V,52) the encoder's per-joint confidence in [0, 1] (1 where it gives none)
    truth    gt_pose (B,52,3)  gt_betas (B,NB)  gt_expression (B,NE)  gt_global_orient (B,V,3)
             gt_transl (B,V,3)  gt_joints (B,V,55,3) m, each view's camera frame
             rest_joints (B,55,3) m, zero pose, true betas and expression
    oracle   sigma_pose (B,V,52) rad  sigma_betas (B,V,NB)  sigma_expression (B,V,NE)
             failure (B,V) int64 bit mask of the view's failures (sim.noise.FAILURE_*)  (simulator only)

Pose joints follow FusedBody.joint_weights (FUSED_JOINTS): 21 body, 15 left hand, 15 right hand, jaw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Iterable, List, Sequence, Tuple

import numpy as np
import torch

from muc_ros.body.body_io import run_body
from muc_ros.body.skeleton import JOINT_NAMES, LEFT_HAND_JOINTS, RIGHT_HAND_JOINTS
from muc_ros.geometry.types import BodyGroundTruth, InvalidInput, SmplxParams, ViewEstimate

# The fused joints (skeleton indices) in FusedBody.joint_weights order: 21 body, 15 + 15 hand, jaw.
FUSED_JOINTS = list(range(1, 22)) + LEFT_HAND_JOINTS + RIGHT_HAND_JOINTS + [JOINT_NAMES.index("jaw")]
NUM_FUSED_JOINTS = len(FUSED_JOINTS)  # 52
FORMAT = "muc_ros.fusion_tensors/2"
INPUT_KEYS = ("task_tokens", "hand_tokens", "camera", "mask", "pose", "global_orient", "transl", "betas",
              "expression", "confidence")
TRUTH_KEYS = ("gt_pose", "gt_betas", "gt_expression", "gt_global_orient", "gt_transl", "gt_joints", "rest_joints")
ORACLE_KEYS = ("sigma_pose", "sigma_betas", "sigma_expression", "failure")
_VIEW_KEYS = {"task_tokens", "hand_tokens", "camera", "mask", "pose", "global_orient", "transl", "betas",
              "expression", "confidence", "gt_global_orient", "gt_transl", "gt_joints", *ORACLE_KEYS}


def fused_pose_of(params: SmplxParams) -> np.ndarray:
    """(52, 3) body, left hand, right hand and jaw rotations of one SmplxParams, radians."""
    return np.concatenate([params.body_pose, params.left_hand_pose, params.right_hand_pose, params.jaw_pose]).reshape(52, 3)


def fused_confidence_of(view: ViewEstimate) -> np.ndarray:
    """(52,) float32 the view's joint_confidence at FUSED_JOINTS; all ones when the encoder publishes none."""
    conf = np.asarray(view.joint_confidence, np.float32)
    return conf[FUSED_JOINTS] if conf.size else np.ones(NUM_FUSED_JOINTS, np.float32)


@dataclass
class FusionTensors:
    """Stacked samples (see module docstring for the keys and shapes)."""

    data: Dict[str, torch.Tensor]

    def __len__(self) -> int:
        return int(self.data["mask"].shape[0])

    @property
    def num_views(self) -> int:
        return int(self.data["mask"].shape[1])

    @property
    def has_oracle(self) -> bool:
        return all(k in self.data for k in ORACLE_KEYS)

    def __getitem__(self, key: str) -> torch.Tensor:
        return self.data[key]

    def subset(self, index) -> "FusionTensors":
        """Samples `index` (slice, list or tensor of indices)."""
        return FusionTensors({k: v[index] for k, v in self.data.items()})

    def first_views(self, k: int) -> "FusionTensors":
        """Keep the first k view slots of every sample."""
        if not 1 <= k <= self.num_views:
            raise ValueError(f"first_views: k must be in 1..{self.num_views}, got {k}")
        return FusionTensors({n: (v[:, :k] if n in _VIEW_KEYS else v) for n, v in self.data.items()})

    def save(self, path: str) -> None:
        torch.save({"format": FORMAT, "data": self.data}, path)

    @classmethod
    def load(cls, path: str) -> "FusionTensors":
        blob = torch.load(path, map_location="cpu", weights_only=True)
        found = blob.get("format") if isinstance(blob, dict) else None
        if found != FORMAT:
            hint = "; it was made by an older muc_ros (another simulator): delete it to regenerate" if (
                isinstance(found, str) and found.startswith("muc_ros.fusion_tensors/")) else ""
            raise ValueError(f"{path}: not a muc_ros fusion dataset cache of format {FORMAT} (found {found!r}){hint}")
        return cls(blob["data"])

    @classmethod
    def concat(cls, parts: Sequence["FusionTensors"]) -> "FusionTensors":
        keys = parts[0].data.keys()
        return cls({k: torch.cat([p.data[k] for p in parts]) for k in keys})


def _pad(arrays: List[np.ndarray], num: int) -> np.ndarray:
    out = np.zeros((num,) + arrays[0].shape, np.float32)
    out[: len(arrays)] = arrays
    return out


def _chunk_tensors(pairs: List[Tuple[List[ViewEstimate], BodyGroundTruth]], sigmas, body_model, max_views: int,
                   shapes: Dict[str, tuple]) -> FusionTensors:
    cols: Dict[str, list] = {k: [] for k in INPUT_KEYS + TRUTH_KEYS}
    worlds = [gt.world_params for _, gt in pairs]
    joints_world = run_body(body_model, worlds).skinned_joints.double().numpy()
    rest = run_body(body_model, [SmplxParams(betas=w.betas, expression=w.expression) for w in worlds]).skinned_joints.float().numpy()
    for (views, gt), jw, rj in zip(pairs, joints_world, rest):
        where = f"sample at stamp {gt.stamp_ns}: "
        if not 1 <= len(views) <= max_views:
            raise InvalidInput(f"{where}{len(views)} views, expected 1..{max_views}", "wrong_length")
        for v in views:
            for name, shape in shapes.items():
                if tuple(getattr(v, name).shape) != tuple(shape):
                    raise InvalidInput(f"{where}camera '{v.camera_id}' {name} shape {tuple(getattr(v, name).shape)}, "
                                       f"expected {tuple(shape)}", "token_shape")
        truth = [gt.for_camera(v.camera_id) for v in views]
        poses = [np.asarray(gt.camera_poses[gt.camera_ids.index(v.camera_id)], np.float64) for v in views]
        cam_joints = [(jw - p[:3, 3]) @ p[:3, :3] for p in poses]  # world -> camera: R^T (x - t)
        n = max_views
        cols["task_tokens"].append(_pad([v.task_tokens for v in views], n))
        cols["hand_tokens"].append(_pad([v.hand_tokens for v in views], n))
        cols["camera"].append(_pad([v.camera_estimate for v in views], n))
        cols["mask"].append(np.arange(n) < len(views))
        cols["pose"].append(_pad([fused_pose_of(v.params) for v in views], n))
        cols["global_orient"].append(_pad([v.params.global_orient for v in views], n))
        cols["transl"].append(_pad([v.params.transl for v in views], n))
        cols["betas"].append(_pad([v.params.betas for v in views], n))
        cols["expression"].append(_pad([v.params.expression for v in views], n))
        cols["confidence"].append(_pad([fused_confidence_of(v) for v in views], n))
        cols["gt_pose"].append(fused_pose_of(gt.world_params))
        cols["gt_betas"].append(gt.world_params.betas)
        cols["gt_expression"].append(gt.world_params.expression)
        cols["gt_global_orient"].append(_pad([t.global_orient for t in truth], n))
        cols["gt_transl"].append(_pad([t.transl for t in truth], n))
        cols["gt_joints"].append(_pad([j.astype(np.float32) for j in cam_joints], n))
        cols["rest_joints"].append(rj)
    data = {k: torch.as_tensor(np.stack(v)) for k, v in cols.items()}
    data["mask"] = data["mask"].bool()
    if sigmas is not None:
        for key, attr in zip(ORACLE_KEYS, ("pose_sigma", "betas_sigma", "expression_sigma")):
            data[key] = torch.as_tensor(np.stack([_pad([getattr(s, attr).astype(np.float32) for s in ss], max_views)
                                                  for ss in sigmas]))
        data["failure"] = torch.as_tensor(np.stack([np.pad(np.array([s.failure for s in ss], np.int64),
                                                           (0, max_views - len(ss))) for ss in sigmas]))
    return FusionTensors(data)


def tensors_from_pairs(pairs: Iterable[tuple], body_model, max_views: int, token_shapes: Dict[str, tuple],
                       chunk: int = 256) -> FusionTensors:
    """Stack (views, ground truth) pairs into FusionTensors (views padded to `max_views` slots).

    Every view must carry tokens of `token_shapes` ({'task_tokens': (T, D), 'hand_tokens': (H, Dh)})
    and a camera id present in the ground truth. A pair may carry a third item, the list of its
    views' ViewNoise (simulator only); when all do, the oracle keys are added.
    """
    parts, buf = [], []

    def flush():
        sig = [item[2] for item in buf] if all(len(item) == 3 for item in buf) else None
        parts.append(_chunk_tensors([(item[0], item[1]) for item in buf], sig, body_model, max_views, token_shapes))
        buf.clear()

    for item in pairs:
        buf.append(item)
        if len(buf) == chunk:
            flush()
    if buf:
        flush()
    if not parts:
        raise InvalidInput("no samples: the data source yielded no (views, ground truth) pairs", "empty")
    return FusionTensors.concat(parts)


def tensors_from_samples(samples, body_model, max_views: int, token_shapes: Dict[str, tuple], chunk: int = 256) -> FusionTensors:
    """FusionTensors from simulator SimSamples (streamed); with oracle noise levels where they carry them."""
    return tensors_from_pairs(((s.views, s.ground_truth) if s.noise is None else (s.views, s.ground_truth, s.noise)
                               for s in samples), body_model, max_views, token_shapes, chunk=chunk)
