"""Training of the fusion model in two stages.

Stage "jrn": the JRN learns per-view, per-joint weights with L_smplx (L1 of the fused pose) +
L_joint2D (reprojection of the joints posed with the fused articulation) + L_JRN (KL to the depth
target). Each batch keeps a random subset of 1..V views per sample, so one model serves any
number of cameras. The body layer stays out of this loop (joints come from forward_kinematics).

Stage "srn": the JRN is frozen; its fused pose with each view's betas / expression gives the UV
normal maps (precomputed once per sample), and the SRN learns the betas / expression weights with
L_smplx (L1 of the fused betas and expression) + L_surface (L1 between the fused body's normal maps
and the true body's, through the body layer).

Checkpoints (model.py format) go to <output>/last.pt after every epoch (with optimizer state for
--resume) and <output>/fusion.pt at the end (weights, configs and metrics only).
"""

from __future__ import annotations

import hashlib
import json
import os
import random
from typing import Dict, Optional, Tuple

import numpy as np
import torch
from tqdm import tqdm

from muc_ros.fusion.data import FusionTensors, tensors_from_pairs, tensors_from_samples
from muc_ros.fusion.model import MucFusion, read_checkpoint, save_checkpoint
from muc_ros.fusion.pipeline import fuse_batch
from muc_ros.fusion.surface import SurfaceMaps
from muc_ros.sim.noise import NoiseModel
from muc_ros.sim.tokens import token_shapes as sim_token_shapes
from muc_ros.train.config import TrainConfig
from muc_ros.train.kinematics import forward_kinematics
from muc_ros.train.losses import full_pose, joint2d_loss, jrn_loss, smplx_loss, surface_loss

STAGES = ("jrn", "srn")


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def random_view_subsets(mask: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """(B, V) mask keeping a uniformly random number 1..n_b of each sample's n_b valid views."""
    b, v = mask.shape
    n = mask.sum(1)
    keep_n = (torch.rand(b, generator=generator) * n).floor().long() + 1
    score = torch.rand(b, v, generator=generator).masked_fill(~mask, 2.0)
    rank = score.argsort(1).argsort(1)
    return mask & (rank < keep_n[:, None])


def pose_error_mm(pose: torch.Tensor, data: Dict[str, torch.Tensor]) -> torch.Tensor:
    """(B,) mean joint error (mm) of the fused articulation posed with the true root and shape, view 0."""
    rest = data["rest_joints"]
    pred = forward_kinematics(rest, full_pose(data["gt_global_orient"][:, 0], pose), data["gt_transl"][:, 0])
    return (pred - data["gt_joints"][:, 0]).norm(dim=-1)[:, :22].mean(1) * 1000.0


def _batches(n: int, batch_size: int, generator: torch.Generator, shuffle: bool = True):
    order = torch.randperm(n, generator=generator) if shuffle else torch.arange(n)
    for start in range(0, n, batch_size):
        yield order[start:start + batch_size]


class Trainer:
    """Runs both stages for one TrainConfig (see the module docstring)."""

    def __init__(self, config: TrainConfig, body_model=None, progress: bool = True):
        from muc_ros.body import load_body_model

        self.config = config
        self.progress = progress
        torch.set_num_threads(config.threads)
        seed_everything(config.seed)
        self.body = body_model or load_body_model(config.body_model_path)
        self.model = MucFusion(config.model)
        self.generator = torch.Generator().manual_seed(config.seed)
        self.last_path = os.path.join(config.output, "last.pt")
        self.final_path = os.path.join(config.output, "fusion.pt")
        self.history: Dict[str, Dict[str, float]] = {}

    # ----------------------------------------------------------------------------------- data
    def _simulated(self, num: int, seed: int, name: str) -> FusionTensors:
        from muc_ros.sim.dataset import generate_samples

        d = self.config.data
        if d.view_model != "simulated":
            name = f"{name}_{d.view_model}"
        cache = os.path.join(d.cache, f"{name}_seed{seed}_n{num}_v{d.num_cameras}_{self._data_key()}.pt") \
            if d.cache else None
        if cache and os.path.isfile(cache):
            return FusionTensors.load(cache)
        if d.view_model == "landmarks":
            from muc_ros.sim.landmark_views import LandmarkNoise, LandmarkViewModel

            samples = generate_samples(self.body, num, d.num_cameras, seed, progress=self.progress,
                                       view_model=LandmarkViewModel(self.body, LandmarkNoise.from_dict(d.noise)))
        else:
            samples = generate_samples(self.body, num, d.num_cameras, seed, NoiseModel.from_dict(d.noise),
                                       progress=self.progress)
        out = tensors_from_samples(samples, self.body, d.num_cameras, self.model.token_shapes)
        if cache:
            os.makedirs(d.cache, exist_ok=True)
            out.save(cache)
        return out

    def _data_key(self) -> str:
        """What simulated training data depend on beyond seed and counts (the view model and its
        version, the noise overrides, the token shapes, the body model file): a cache made with any
        of them different is another file, never reused silently."""
        d = self.config.data
        if d.view_model == "landmarks":
            from muc_ros.encoder.landmarks.estimator import ENCODER_VERSION
        else:
            from muc_ros.sim.views import ENCODER_VERSION
        what = {"view_model": d.view_model, "version": ENCODER_VERSION, "noise": d.noise,
                "tokens": {k: list(v) for k, v in self.model.token_shapes.items()},
                "body_model": self.config.body_model_path}
        return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:12]

    def _from_bags(self, paths) -> FusionTensors:
        from muc_ros.train.bag_data import pairs_from_bag

        pairs = [p for path in paths for p in pairs_from_bag(path)]
        max_views = max(len(views) for views, _ in pairs) if pairs else 1
        return tensors_from_pairs(pairs, self.body, max_views, self.model.token_shapes)

    def datasets(self) -> Tuple[FusionTensors, FusionTensors]:
        d = self.config.data
        if d.source == "bags":
            train = self._from_bags(d.train_bags)
            if d.val_bags:
                return train, self._from_bags(d.val_bags)
            held_out = max(1, len(train) // 10)  # no val_bags: hold out the last 10 % of the frames
            return train.subset(slice(0, len(train) - held_out)), train.subset(slice(len(train) - held_out, None))
        if d.view_model == "landmarks":
            from muc_ros.encoder.landmarks.tokens import token_shapes as view_token_shapes
        else:
            view_token_shapes = sim_token_shapes
        want = view_token_shapes()
        if tuple(self.model.token_shapes["task_tokens"]) != tuple(want["task_tokens"]) or \
                tuple(self.model.token_shapes["hand_tokens"]) != tuple(want["hand_tokens"]):
            raise ValueError(f"model token shapes {self.model.token_shapes} differ from the {d.view_model} view model's {want}")
        train, val = self._simulated(d.train_samples, d.seed, "train"), self._simulated(d.val_samples, d.seed + 1000, "val")
        if d.rendered_sequences:
            train = FusionTensors.concat([train, self._rendered(d.rendered_sequences, d.seed)])
        if d.rendered_val_sequences:
            val = FusionTensors.concat([val, self._rendered(d.rendered_val_sequences, d.seed + 1000)])
        return train, val

    def _rendered(self, sequences: int, seed: int) -> FusionTensors:
        """Rendered sequences through the landmark encoder (sim/rendered_views.py), cached per sequence."""
        from muc_ros.sim.rendered_views import rendered_tensors

        d = self.config.data
        return rendered_tensors(self.body, sequences, d.num_cameras, d.rendered_seconds, d.rendered_fps, seed,
                                self.model.token_shapes, cache=d.cache, max_side=d.rendered_max_side,
                                progress=self.progress)

    # ----------------------------------------------------------------------------------- stages
    def _jrn_losses(self, data: Dict[str, torch.Tensor], mask: torch.Tensor) -> Dict[str, torch.Tensor]:
        out = self.model.jrn(data["task_tokens"], data["hand_tokens"], data["camera"], data["pose"], mask)
        w = self.config.jrn.loss_weights
        losses = {
            "smplx": smplx_loss(out.pose, data["gt_pose"]),
            "joint2d": joint2d_loss(out.pose, {**data, "mask": mask}),
            "jrn": jrn_loss(out.weights, data["gt_joints"], mask),
        }
        losses["total"] = sum(w.get(k, 0.0) * v for k, v in losses.items())
        return losses

    def _validate_jrn(self, val: FusionTensors) -> Dict[str, float]:
        self.model.eval()
        with torch.no_grad():
            data = val.data
            fused = self.model.jrn(data["task_tokens"], data["hand_tokens"], data["camera"], data["pose"], data["mask"]).pose
            return {"val_joint_mm": float(pose_error_mm(fused, data).mean()),
                    "val_joint_mm_average": float(pose_error_mm(fuse_batch(None, None, data, "average", "axis_angle").pose,
                                                                data).mean())}

    def _srn_inputs(self, data: FusionTensors, maps: SurfaceMaps) -> Dict[str, torch.Tensor]:
        """The frozen JRN's fused pose and the per-view UV maps of a dataset, batched."""
        poses, view_maps, true_maps = [], [], []
        self.model.eval()
        with torch.no_grad():
            for idx in _batches(len(data), 128, self.generator, shuffle=False):
                d = data.subset(idx).data
                pose = self.model.jrn(d["task_tokens"], d["hand_tokens"], d["camera"], d["pose"], d["mask"]).pose
                poses.append(pose)
                view_maps.append(maps.views(pose, d["betas"], d["expression"]).half())
                true_maps.append(maps(d["gt_pose"], d["gt_betas"], d["gt_expression"]).half())
        return {"fused_pose": torch.cat(poses), "maps": torch.cat(view_maps), "true_maps": torch.cat(true_maps)}

    def _srn_losses(self, data: Dict[str, torch.Tensor], extra: Dict[str, torch.Tensor], mask: torch.Tensor,
                    maps: SurfaceMaps, with_surface: bool) -> Dict[str, torch.Tensor]:
        out = self.model.srn(extra["maps"].float(), data["task_tokens"], data["camera"], data["betas"], data["expression"], mask)
        w = self.config.srn.loss_weights
        losses = {"smplx": smplx_loss(out.betas, data["gt_betas"]) + smplx_loss(out.expression, data["gt_expression"])}
        if with_surface:
            fused_maps = maps(extra["fused_pose"], out.betas, out.expression)
            losses["surface"] = surface_loss(fused_maps, extra["true_maps"].float())
        losses["total"] = sum(w.get(k, 0.0) * v for k, v in losses.items())
        return losses

    def _validate_srn(self, val: FusionTensors, extra: Dict[str, torch.Tensor]) -> Dict[str, float]:
        self.model.eval()
        with torch.no_grad():
            d = val.data
            out = self.model.srn(extra["maps"].float(), d["task_tokens"], d["camera"], d["betas"], d["expression"], d["mask"])
            avg = (d["mask"].float() / d["mask"].sum(1, keepdim=True))[..., None]
            return {"val_betas_l1": float((out.betas - d["gt_betas"]).abs().mean()),
                    "val_betas_l1_average": float(((avg * d["betas"]).sum(1) - d["gt_betas"]).abs().mean()),
                    "val_expression_l1": float((out.expression - d["gt_expression"]).abs().mean()),
                    "val_expression_l1_average": float(((avg * d["expression"]).sum(1) - d["gt_expression"]).abs().mean())}

    def _run_stage(self, stage: str, train: FusionTensors, val: FusionTensors, start_epoch: int,
                   optimizer_state: Optional[dict], maps: Optional[SurfaceMaps] = None) -> None:
        cfg = getattr(self.config, stage)
        module = getattr(self.model, stage)
        for p in self.model.parameters():
            p.requires_grad_(False)
        for p in module.parameters():
            p.requires_grad_(True)
        opt = torch.optim.Adam(module.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        if optimizer_state:
            opt.load_state_dict(optimizer_state)
        extra_train = extra_val = None
        if stage == "srn":
            if cfg.samples is not None:
                train = train.subset(slice(0, min(cfg.samples, len(train))))
            extra_train, extra_val = self._srn_inputs(train, maps), self._srn_inputs(val, maps)
        use_surface = cfg.loss_weights.get("surface", 0.0) > 0
        for epoch in range(start_epoch, cfg.epochs):
            module.train()
            bar = tqdm(list(_batches(len(train), cfg.batch_size, self.generator)), desc=f"{stage} epoch {epoch + 1}/{cfg.epochs}",
                       disable=not self.progress, leave=False)
            sums: Dict[str, float] = {}
            for idx in bar:
                data = train.subset(idx).data
                mask = random_view_subsets(data["mask"], self.generator)
                if stage == "jrn":
                    losses = self._jrn_losses(data, mask)
                else:
                    extra = {k: v[idx] for k, v in extra_train.items()}
                    losses = self._srn_losses(data, extra, mask, maps, use_surface)
                opt.zero_grad()
                losses["total"].backward()
                opt.step()
                values = {k: v.item() for k, v in losses.items()}
                for k, v in values.items():
                    sums[k] = sums.get(k, 0.0) + v
                bar.set_postfix({k: f"{v:.4f}" for k, v in values.items()})
            metrics = {f"train_{k}": v / max(1, len(bar)) for k, v in sums.items()}
            metrics.update(self._validate_jrn(val) if stage == "jrn" else self._validate_srn(val, extra_val))
            self.history[f"{stage}_{epoch + 1}"] = metrics
            if self.progress:
                print(f"{stage} epoch {epoch + 1}/{cfg.epochs}: " + ", ".join(f"{k} {v:.4f}" for k, v in metrics.items()))
            save_checkpoint(self.last_path, self.model, self.config.to_dict(), stage, epoch + 1, metrics,
                            {"optimizer": opt.state_dict(), "history": self.history,
                             "rng": self.generator.get_state()})

    def run(self, resume: bool = False) -> str:
        """Train (or resume from <output>/last.pt); returns the final checkpoint's path."""
        start_stage, start_epoch, opt_state = 0, 0, None
        if resume:
            blob = read_checkpoint(self.last_path)
            self.model.load_state_dict(blob["state_dict"])
            self.history = dict(blob.get("history", {}))
            self.generator.set_state(blob["rng"])
            start_stage, start_epoch = STAGES.index(blob["stage"]), int(blob["epoch"])
            opt_state = blob.get("optimizer")
            if start_epoch >= getattr(self.config, blob["stage"]).epochs:
                start_stage, start_epoch, opt_state = start_stage + 1, 0, None
        train, val = self.datasets()
        maps = SurfaceMaps(self.body, self.config.model.srn_map_size)
        for i, stage in enumerate(STAGES):
            if i < start_stage:
                continue
            self._run_stage(stage, train, val, start_epoch if i == start_stage else 0,
                            opt_state if i == start_stage else None, maps)
        final_metrics = {}
        for metrics in self.history.values():
            final_metrics.update(metrics)
        save_checkpoint(self.final_path, self.model, self.config.to_dict(), "done", 0, final_metrics,
                        {"history": self.history})
        return self.final_path
