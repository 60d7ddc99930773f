"""Body-layer benchmark: SMPL-X forward (vertices + joints) against the smplx library on the same
file, batch 1 / 4 / 16, with 1 and 2 torch threads; UV normal-map time per view; mesh render time.

Two files: the embedded model (no pose correctives: our layer skips them, smplx does not) and the
embedded model padded to the official array sizes (dense pose correctives, 300 + 100 shape space),
where both layers do all the work. The two layers are timed in alternating rounds in the same
process, so load from other processes hits both alike. smplx is a test-only dependency; without it
the rows carry no baseline. Each row names the kernels the layer's two constant products measured
fastest for that batch on this CPU (muc_ros.body.fixed_matmul) and the time of the first call, which
includes that measurement (and the packing of the matrix where oneDNN won).
"""

from __future__ import annotations

import os
import tempfile
import time
from typing import Callable, List, Optional

import numpy as np
import torch

from muc_ros.body import load_body_model
from muc_ros.body.embedded import embedded_model_path, write_full_size_model
from muc_ros.body.fixed_matmul import batch_bucket
from muc_ros.body.render import render_mesh
from muc_ros.body.uv import UVNormalMapper
from muc_ros.eval.timing import BenchRow, time_ms
from muc_ros.geometry.cameras import MODEL_UP, fov_intrinsics, inverse_pose, look_at


def _params(batch: int) -> dict:
    g = torch.Generator().manual_seed(batch)

    def r(n: int, scale: float) -> torch.Tensor:
        return (torch.rand(batch, n, generator=g) * 2 - 1) * scale

    return dict(global_orient=r(3, 1.0), body_pose=r(63, 0.5), left_hand_pose=r(45, 0.5),
                right_hand_pose=r(45, 0.5), jaw_pose=r(3, 0.2), leye_pose=r(3, 0.1), reye_pose=r(3, 0.1),
                betas=r(10, 1.0), expression=r(10, 1.0), transl=r(3, 0.5))


def _alternating(ours: Callable, ref: Optional[Callable], rounds: int, repeats: int) -> tuple:
    """Median of per-round medians, the two callables taking turns."""
    a, b = [], []
    for _ in range(rounds):
        a.append(time_ms(ours, repeats=repeats, warmup=1))
        if ref is not None:
            b.append(time_ms(ref, repeats=repeats, warmup=1))
    return float(np.median(a)), (float(np.median(b)) if b else None)


def _smplx():
    try:
        import smplx  # test-only oracle, research licence: never imported by the package proper
    except ImportError:
        return None
    return smplx


def _kernels(model, batch: int) -> str:
    """'kernels blend onednn, skin mkl': what the layer's two constant products measured fastest here."""
    kernels = model.product_kernels
    return (f"kernels blend {kernels['blend'].get(batch_bucket(batch), '?')}, "
            f"skin {kernels['skin'].get(batch_bucket(12 * batch), '?')}")


def _render_row(model, repeats: int) -> BenchRow:
    """Shaded mesh of the posed body, 640x480, filling about half the image height."""
    with torch.inference_mode():
        verts = model(**_params(1)).vertices[0].numpy()
    camera_T_model = inverse_pose(look_at(verts.mean(0) + np.array([0.0, 0.0, 3.5]), verts.mean(0), up=MODEL_UP))
    cam = verts @ camera_T_model[:3, :3].T + camera_T_model[:3, 3]
    faces = model.faces.numpy()
    K = fov_intrinsics(640, 480, 50)
    ms = time_ms(lambda: render_mesh(cam, faces, K, (480, 640)), repeats=repeats, warmup=1)
    return BenchRow(group="body", case=f"render_mesh {len(faces)} faces 640x480", value=ms, unit="ms",
                    target="< 50 ms", note="numpy + cv2, painter's algorithm, smoothed Lambert shading")


def run(quick: bool) -> List[BenchRow]:
    """Rows 'forward <file> batch <B>' (1 and 2 threads; quick: 2 threads at batch 1 only), 'uv map'
    and 'render'. quick: about 20 s."""
    smplx = _smplx()
    rounds, repeats = (3, 4) if quick else (7, 15)
    threads_list = (1,) if quick else (1, 2)
    batches = (1, 4, 16)
    old_threads = torch.get_num_threads()
    rows: List[BenchRow] = []
    tmp = tempfile.TemporaryDirectory()
    try:
        files = {"embedded": embedded_model_path(),
                 "full-size": write_full_size_model(os.path.join(tmp.name, "SMPLX_NEUTRAL.npz"))}
        for label, path in files.items():
            ours = load_body_model(path)
            for batch in batches:
                kw = _params(batch)
                ref = None
                if smplx is not None:
                    ref_model = smplx.SMPLX(path, batch_size=batch, use_pca=False, flat_hand_mean=True,
                                            num_betas=10, num_expression_coeffs=10)
                    ref = lambda m=ref_model: m(**kw)  # noqa: E731
                for threads in threads_list + ((2,) if quick and batch == 1 else ()):
                    torch.set_num_threads(threads)
                    with torch.inference_mode():
                        t0 = time.perf_counter()
                        ours(**kw)  # the first call at this batch size and thread count picks the kernels
                        first_ms = (time.perf_counter() - t0) * 1e3
                        mine, base = _alternating(lambda: ours(**kw), ref, rounds, repeats)
                    rows.append(BenchRow(
                        group="body", case=f"forward {label} batch {batch}", value=mine, unit="ms",
                        baseline=base, baseline_name="smplx 0.1.28" if base is not None else "",
                        target=">= 2x at batch 1 and 4" if batch in (1, 4) else "",
                        note=f"{threads} torch thread{'s' if threads > 1 else ''}; vertices + 127 joints; "
                             f"{_kernels(ours, batch)}; first call {first_ms:.0f} ms"
                             + ("" if smplx is not None else "; smplx not installed")))
        torch.set_num_threads(1)
        model = load_body_model()
        mapper = UVNormalMapper.from_model(model)
        for batch in (1, 4):
            with torch.inference_mode():
                verts = model(**_params(batch)).vertices
                ms = time_ms(lambda: mapper(verts), repeats=repeats * 2, warmup=2)
            rows.append(BenchRow(group="body", case=f"uv normal map 64x64 + face 32x32, batch {batch}",
                                 value=ms / batch, unit="ms/view", target="< 5 ms/view",
                                 note="1 torch thread; vertex normals + both maps"))
        rows.append(_render_row(model, repeats))
    finally:
        torch.set_num_threads(old_threads)
        tmp.cleanup()
    return rows
