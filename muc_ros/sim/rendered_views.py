"""Multi-view samples whose errors come from a real network: the landmark encoder on rendered images.

Each sequence is sim.scene.make_sequence (a random body shape moving smoothly, a random rig of
cameras); every frame is rendered per camera (sim/render.py, the embedded body over a studio
background) at most `max_side` pixels on its long side (intrinsics scaled with it) and fed to the
landmark encoder (MediaPipe Holistic in video mode, warm-started fits, the cameras' true
intrinsics), one encoder per sequence as one encoder node per camera would run. So the views'
errors are MediaPipe's own on these images: left/right confusions, depth of limbs pointing at the
camera, missed hands and faces.

Yields (views, ground truth) pairs (fusion.data.tensors_from_pairs); a frame where no camera found
the person is left out. Deterministic for the same arguments (MediaPipe on CPU is).
"""

from __future__ import annotations

from typing import Iterator, List, Optional, Tuple

import numpy as np
from tqdm import tqdm

from muc_ros.geometry.cameras import Camera
from muc_ros.geometry.types import BodyGroundTruth, ImageFrame, ViewEstimate

#: stamps of sequence k start at k * SEQUENCE_SPACING_NS (disjoint sequences, increasing stamps)
SEQUENCE_SPACING_NS = 10**12
#: defaults of the training recipe and the evaluation: 4 s sequences at 10 fps, images at most 480
#: pixels on their long side (MediaPipe's detector and landmark models run at 224-256 pixels)
DEFAULT_SECONDS = 4.0
DEFAULT_FPS = 10.0
DEFAULT_MAX_SIDE = 480


def scaled_camera(camera: Camera, max_side: int = DEFAULT_MAX_SIDE) -> Camera:
    """The camera with its image scaled down so that its long side is at most max_side pixels."""
    scale = min(1.0, max_side / max(camera.width, camera.height))
    if scale == 1.0:
        return camera
    return Camera(camera_id=camera.camera_id, width=int(round(camera.width * scale)),
                  height=int(round(camera.height * scale)), fx=camera.fx * scale, fy=camera.fy * scale,
                  cx=camera.cx * scale, cy=camera.cy * scale, world_T_camera=camera.world_T_camera)


def _default_encoder(body_model, intrinsics):
    from muc_ros.encoder.landmarks.backend import LandmarkEncoder

    return LandmarkEncoder(body_model=body_model, intrinsics=intrinsics)


def sequence_pairs(body_model, index: int, num_cameras: int, seconds: float, fps: float, seed: int,
                   max_side: int = DEFAULT_MAX_SIDE, encoder_factory=None, bar=None
                   ) -> Iterator[Tuple[List[ViewEstimate], BodyGroundTruth]]:
    """(views, ground truth) of every frame of rendered sequence `index` (module docstring), whose
    motion, shape and rig come from seed (seed, index). encoder_factory(body_model, intrinsics) -> an
    EncoderBackend (default: the MediaPipe landmark encoder in video mode); bar: a tqdm to advance."""
    from muc_ros.body.body_io import run_body
    from muc_ros.sim.render import face_colours, render_view
    from muc_ros.sim.scene import make_sequence

    faces = body_model.faces.cpu().numpy()
    colours = face_colours(faces, body_model.vertex_region.cpu().numpy())
    sequence_seed = int(np.random.SeedSequence([seed, index]).generate_state(1)[0])
    sequence = make_sequence(body_model, num_cameras, seconds, fps, seed=sequence_seed,
                             start_ns=index * SEQUENCE_SPACING_NS)
    cameras = [scaled_camera(c, max_side) for c in sequence.cameras]
    encoder = (encoder_factory or _default_encoder)(body_model, {c.camera_id: c.intrinsics for c in cameras})
    try:
        for gt in sequence.frames:
            vertices = run_body(body_model, [gt.world_params]).vertices[0].double().numpy()
            images = [ImageFrame(gt.stamp_ns, c.camera_id, f"{c.camera_id}_optical_frame",
                                 render_view(c.to_camera(vertices), faces, c.K, (c.width, c.height), colours))
                      for c in cameras]
            found = [v for v in encoder.estimate(images) if v is not None]
            if bar is not None:
                bar.update(1)
            if found:
                yield found, gt
    finally:
        encoder.close()


def rendered_tensors(body_model, sequences: int, num_cameras: int, seconds: float, fps: float, seed: int,
                     token_shapes, cache: Optional[str] = None, max_side: int = DEFAULT_MAX_SIDE, progress: bool = False,
                     encoder_factory=None):
    """FusionTensors of `sequences` rendered sequences (num_cameras view slots), each sequence cached
    in `cache` on its own (a long generation can stop and go on where it stopped)."""
    import os

    from muc_ros.fusion.data import FusionTensors, tensors_from_pairs

    parts = []
    bar = tqdm(total=sequences * max(1, int(round(seconds * fps))), desc=f"rendered views (seed {seed})",
               unit="frame", disable=not progress)
    for k in range(sequences):
        name = f"rendered_seed{seed}_seq{k}_v{num_cameras}_{seconds:g}s_{fps:g}fps_{max_side}px.pt"
        path = os.path.join(cache, name) if cache else None
        if path and os.path.isfile(path):
            parts.append(FusionTensors.load(path))
            bar.update(max(1, int(round(seconds * fps))))
            continue
        pairs = list(sequence_pairs(body_model, k, num_cameras, seconds, fps, seed, max_side, encoder_factory, bar))
        if not pairs:
            continue
        part = tensors_from_pairs(pairs, body_model, num_cameras, token_shapes)
        if path:
            os.makedirs(cache, exist_ok=True)
            part.save(path)
        parts.append(part)
    bar.close()
    if not parts:
        raise ValueError(f"rendered views: no frame of {sequences} sequences had a view with a person found")
    return FusionTensors.concat(parts)
