"""The demo's contact sheet: every camera's image with its single-view mesh and JRN weights, and the
fused body over the reference camera's image (a figure in the style of the MUC paper's)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Sequence

import cv2
import numpy as np

from muc_ros.body.body_io import run_body
from muc_ros.body.render import project, render_mesh
from muc_ros.geometry.types import FusedBody, SmplxParams

BODY_JOINTS = slice(1, 22)  # the 21 body joints the JRN weighs (columns 0..20 of joint_weights)
VIEW_COLOUR = (120, 160, 235)   # RGB: single-view meshes, blue
FUSED_COLOUR = (235, 170, 90)   # RGB: fused mesh, orange
TRUTH_COLOUR = (120, 200, 120)  # RGB: ground truth, green


@dataclass
class CameraPanel:
    """One camera at the chosen frame: its image (H, W, 3) uint8 RGB, the image's intrinsics K (3, 3)
    in pixels, and the camera's own single-view estimate (in its optical frame)."""

    camera_id: str
    image: np.ndarray
    K: np.ndarray
    estimate: SmplxParams


def _overlay(panel: CameraPanel, params: SmplxParams, body_model, colour) -> tuple:
    """The mesh of `params` blended over the panel's image; returns (image, (21, 2) joint pixels)."""
    out = run_body(body_model, [params])
    faces = body_model.faces.cpu().numpy()
    h, w = panel.image.shape[:2]
    image = render_mesh(out.vertices[0].double().numpy(), faces, panel.K, (h, w), image=panel.image,
                        color=colour, alpha=0.75)
    return image, project(out.skinned_joints[0, BODY_JOINTS].double().numpy(), panel.K)


def _draw_weights(image: np.ndarray, pixels: np.ndarray, weights: np.ndarray, num_views: int) -> np.ndarray:
    """Filled circles at the joints, radius proportional to the view's JRN weight (1/num_views: medium)."""
    disks = image.copy()
    scale = max(image.shape[:2]) / 80.0
    for (u, v), w in zip(pixels, weights):
        centre, radius = (int(round(u)), int(round(v))), max(1, int(round(scale * w * num_views)))
        cv2.circle(disks, centre, radius, (230, 40, 40), -1, cv2.LINE_AA)
    out = cv2.addWeighted(disks, 0.55, image, 0.45, 0.0)
    for (u, v), w in zip(pixels, weights):
        centre, radius = (int(round(u)), int(round(v))), max(1, int(round(scale * w * num_views)))
        cv2.circle(out, centre, radius, (150, 0, 0), 1, cv2.LINE_AA)
    return out


def _plot_errors(ax, errors: Dict[str, Dict[str, float]]) -> None:
    """Bar chart of PA-MPJPE and PA-MPVPE per row of the demo's error table."""
    names = list(errors)
    x = np.arange(len(names))
    ax.bar(x - 0.2, [errors[n]["pa_mpjpe"] for n in names], 0.4, label="PA-MPJPE")
    ax.bar(x + 0.2, [errors[n]["pa_mpvpe"] for n in names], 0.4, label="PA-MPVPE")
    short = [n.replace("single view (mean over cameras)", "single view\n(mean)").replace("best single camera ", "best single\n")
             .replace(", ", "\n").replace("_", "\n").replace(" cameras", " cams") for n in names]
    ax.set_xticks(x, short, fontsize=6)
    ax.set_ylabel("mm", fontsize=8)
    ax.tick_params(axis="y", labelsize=7)
    ax.legend(fontsize=7)
    ax.set_title("error vs number of cameras", fontsize=9)


def write_contact_sheet(path: str, panels: Sequence[CameraPanel], fused: FusedBody, truth: SmplxParams,
                        body_model, errors: Dict[str, Dict[str, float]]) -> str:
    """Write the PNG at `path`: row 1 each camera with its own mesh (blue) and the JRN weight of each
    body joint for that view (red disks); row 2 the fused mesh (orange) and the truth (green) over
    the reference camera's image, and the error table as bars. `truth` is in the reference camera's
    frame; errors: {row name: {metric: mm}} (muc_ros.cli.demo.metrics_by_cameras). Returns path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    views = list(fused.camera_ids)
    cols = max(len(panels), 3)
    fig, axes = plt.subplots(2, cols, figsize=(3.2 * cols, 5.6), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for i, panel in enumerate(panels):
        image, joints = _overlay(panel, panel.estimate, body_model, VIEW_COLOUR)
        title = panel.camera_id
        if panel.camera_id in views:
            row = views.index(panel.camera_id)
            weights = np.asarray(fused.joint_weights)[row, : BODY_JOINTS.stop - 1]
            image = _draw_weights(image, joints, weights, len(views))
            title += f"  (mean JRN weight {weights.mean():.2f})"
        axes[0, i].imshow(image)
        axes[0, i].set_title(title, fontsize=9)
    reference = next(p for p in panels if p.camera_id == fused.reference_camera_id)
    fused_image, _ = _overlay(reference, fused.params, body_model, FUSED_COLOUR)
    truth_image, _ = _overlay(reference, truth, body_model, TRUTH_COLOUR)
    axes[1, 0].imshow(fused_image)
    axes[1, 0].set_title(f"fused ({fused.fusion_mode}, {len(views)} views) in {fused.reference_camera_id}", fontsize=9)
    axes[1, 1].imshow(truth_image)
    axes[1, 1].set_title("ground truth", fontsize=9)
    axes[1, 2].axis("on")
    _plot_errors(axes[1, 2], errors)
    fig.suptitle("muc_ros demo: single views (blue; red disks: JRN weight of each joint), fused body (orange)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

