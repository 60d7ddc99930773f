"""Independent multi-view samples for training and evaluating the fusion (one random body and rig each)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, List, Optional

import numpy as np
from tqdm import tqdm

from muc_ros.body.body_io import run_body
from muc_ros.geometry.cameras import Camera
from muc_ros.geometry.types import BodyGroundTruth, SmplxParams, ViewEstimate
from muc_ros.sim.noise import NoiseModel, ViewNoise
from muc_ros.sim.poses import sample_pose
from muc_ros.sim.rig import sample_rig
from muc_ros.sim.scene import PELVIS_HEIGHT_M, ground_truth, world_params
from muc_ros.sim.tokens import TokenCode
from muc_ros.sim.views import simulate_views, view_rng

SAMPLE_PERIOD_NS = 33_333_333


@dataclass
class SimSample:
    """One multi-view sample: the views (camera order), the truth, each view's noise levels (None for
    another view model's samples) and the rig (every camera, including any that gave no view)."""

    views: List[ViewEstimate]
    ground_truth: BodyGroundTruth
    noise: Optional[List[ViewNoise]]
    cameras: List[Camera]


def generate_samples(body_model, num_samples: int, num_cameras: int, seed: int,
                     noise_model: Optional[NoiseModel] = None, chunk: int = 128,
                     progress: bool = False, view_model=None) -> Iterator[SimSample]:
    """Yield `num_samples` samples, each a fresh random pose, shape, expression, placement and rig.

    Sample i has stamp i * SAMPLE_PERIOD_NS and cameras cam0..cam{num_cameras-1}; everything is
    a deterministic function of (seed, i), so the SimulatedEncoder with the same seed reproduces
    the views from the ground truth.

    view_model: None for the simulated encoder's views (views.py); or another encoder's view model
    with `simulate(joints_world (127, 3), skinned_world (55, 3), cameras, stamp_ns, rng)` returning
    one ViewEstimate or None per camera (e.g. landmark_views.LandmarkViewModel). Its samples keep
    only the views it gave and carry noise=None; a sample with no view at all is left out.
    """
    noise_model = noise_model or NoiseModel()
    code = TokenCode()
    bar = tqdm(total=num_samples, desc=f"simulating (seed {seed})", unit="sample", disable=not progress)
    for start in range(0, num_samples, chunk):
        ids = range(start, min(start + chunk, num_samples))
        rngs = [np.random.default_rng([seed, 2, i]) for i in ids]
        poses = [sample_pose(rng) for rng in rngs]
        rest = run_body(body_model, [SmplxParams(betas=p.betas) for p in poses]).skinned_joints[:, 0].double().numpy()
        worlds = []
        for rng, pose, pelvis in zip(rngs, poses, rest):
            worlds.append(world_params({**pose.__dict__, "yaw": rng.uniform(-np.pi, np.pi), "xy": rng.normal(0.0, 0.3, 2)},
                                       pelvis))
        posed = run_body(body_model, worlds)
        joints = posed.skinned_joints.double().numpy()
        for k, i in enumerate(ids):
            pelvis_world = np.array([*(worlds[k].transl[:2] + rest[k][:2]), PELVIS_HEIGHT_M])
            cameras = sample_rig(rngs[k], num_cameras, pelvis_world)
            stamp = i * SAMPLE_PERIOD_NS
            truth = ground_truth(stamp, worlds[k], rest[k], cameras)
            bar.update(1)
            if view_model is not None:
                views = view_model.simulate(posed.joints[k].double().numpy(), joints[k], cameras, stamp,
                                            view_rng(seed, stamp, "view_model"))
                if any(v is not None for v in views):
                    yield SimSample(views=[v for v in views if v is not None], ground_truth=truth, noise=None,
                                    cameras=cameras)
                continue
            simulated = simulate_views(worlds[k], joints[k], rest[k], cameras, stamp, seed, noise_model, code)
            yield SimSample(views=[v for v, _ in simulated], ground_truth=truth, noise=[n for _, n in simulated],
                            cameras=cameras)
    bar.close()
