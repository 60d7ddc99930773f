"""The embedded default body model: a procedural human in the SMPL-X file layout.

Generated deterministically by this package (build.py) on first use and cached as
`SMPLX_EMBEDDED_v<N>.npz` under $MUC_ROS_CACHE or ~/.cache/muc_ros (about a second; written to a
temporary file and renamed, so concurrent first uses are safe). The smplx library loads the file
too, which is how the layer's exactness is tested without the licensed model.

How it differs from the real SMPL-X (which users bring, see load_body_model(path=...)):
- Geometry: 10,475 vertices like SMPL-X, but a different topology (swept tubes for torso, head,
  limbs, palm, fingers, feet, plus eyeballs and ears, overlapping at the joints rather than one
  watertight surface). Only 21 vertex ids match SMPL-X semantically: the ones the smplx library
  reads joints from (nose tip 9120, pupils 9448/9929, ears, toes, heels, fingertips).
- Same 55 joints, names, kinematic tree and parameter layout; joint positions are close to the
  SMPL-X neutral ones but not equal. J_regressor = centroids of the rings at each joint.
- Shape: 10 betas from parametric deformations (0 height, 1 weight/girth, 2 shoulder width,
  3 hip width, 4 leg length, 5 belly, 6 arm length, 7 head size, 8 chest depth, 9 neck length),
  not a PCA of body scans; betas beyond 10 are not available.
- Expression: 10 hand-made face blendshapes (0 jaw drop, 1 smile, 2 brow raise, 3 frown,
  4 pucker, 5 cheek puff, 6 squint, 7 mouth stretch, 8 nose wrinkle, 9 left smirk), no PCA.
- No pose correctives (posedirs are zero). Hand PCA: 45 orthonormal components whose first five
  are synergies (fist, thumb opposition, spread, point, hook); a slightly curled mean hand.
- Landmarks: 51 face landmarks at the usual 68-point positions on this face; the 17-point
  contour table follows a simple yaw shift, not a fitted silhouette.
- UVs: an atlas of one rectangle per tube (head top-left, torso top-right, limbs, hands, feet,
  eyes, ears below); the face sits in the middle of the head rectangle.
"""

from __future__ import annotations

import logging
import os
import tempfile

import numpy as np

log = logging.getLogger(__name__)

GENERATOR_VERSION = 6  # bump on any change to the generated arrays (a stale cache fails the tests)
FILE_NAME = f"SMPLX_EMBEDDED_v{GENERATOR_VERSION}.npz"


def cache_dir() -> str:
    """$MUC_ROS_CACHE, else ~/.cache/muc_ros."""
    return os.environ.get("MUC_ROS_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "muc_ros")


def write_embedded_model(path: str) -> str:
    """Generate the embedded model and write it to `path` atomically (temp file + rename)."""
    from muc_ros.body.embedded.build import build_arrays

    arrays = build_arrays()
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".smplx_embedded_", suffix=".npz", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def embedded_model_path() -> str:
    """Path of the cached embedded model file, generating it first if needed (in the system temp
    folder when the cache folder cannot be written)."""
    primary = os.path.join(cache_dir(), FILE_NAME)
    fallback = os.path.join(tempfile.gettempdir(), f"muc_ros-{os.getuid()}", FILE_NAME)
    for path in (primary, fallback):
        if os.path.isfile(path):
            return path
    try:
        return write_embedded_model(primary)
    except OSError as exc:
        log.warning("cannot write the embedded body model to %s (%s); writing %s instead", primary, exc, fallback)
        return write_embedded_model(fallback)


def write_full_size_model(path: str, seed: int = 0) -> str:
    """The embedded model padded to the official file's array sizes: dense random pose correctives
    (V,3,486) and a 300 + 100 component shape space (random after the embedded 10 + 10), float32.
    For exactness tests and benchmarks that must exercise every term of the layer."""
    rng = np.random.default_rng(seed)
    data = dict(np.load(embedded_model_path()))
    nv = data["v_template"].shape[0]
    shapedirs = (rng.standard_normal((nv, 3, 400)) * 1e-3).astype(np.float32)
    shapedirs[:, :, :10] = data["shapedirs"][:, :, :10]
    shapedirs[:, :, 300:310] = data["shapedirs"][:, :, 10:20]
    data["shapedirs"] = shapedirs
    data["posedirs"] = (rng.standard_normal((nv, 3, 486)) * 1e-3).astype(np.float32)
    np.savez(path, **data)
    return path
