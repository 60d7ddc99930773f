"""Tensor helpers of the SMPLer-X heads: soft-argmax, feature sampling, boxes, RoIAlign (6D rotations:
muc_ros.geometry.rotations).

Pure torch (no mmcv, no torchvision). Coordinates are in the grid of the tensor they index:
x along width, y along height, z along depth, in cells (0 = centre of the first cell).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def soft_argmax_2d(heatmap: torch.Tensor) -> torch.Tensor:
    """(B, J, H, W) logits -> (B, J, 2) expected (x, y) under the spatial softmax, in cells."""
    b, j, h, w = heatmap.shape
    prob = F.softmax(heatmap.reshape(b, j, h * w), dim=2).reshape(b, j, h, w)
    xs = torch.arange(w, dtype=prob.dtype, device=prob.device)
    ys = torch.arange(h, dtype=prob.dtype, device=prob.device)
    x = (prob.sum(dim=2) * xs).sum(dim=2)
    y = (prob.sum(dim=3) * ys).sum(dim=2)
    return torch.stack((x, y), dim=2)


def soft_argmax_3d(heatmap: torch.Tensor) -> torch.Tensor:
    """(B, J, D, H, W) logits -> (B, J, 3) expected (x, y, z) under the volumetric softmax, in cells."""
    b, j, d, h, w = heatmap.shape
    prob = F.softmax(heatmap.reshape(b, j, d * h * w), dim=2).reshape(b, j, d, h, w)
    xs = torch.arange(w, dtype=prob.dtype, device=prob.device)
    ys = torch.arange(h, dtype=prob.dtype, device=prob.device)
    zs = torch.arange(d, dtype=prob.dtype, device=prob.device)
    x = (prob.sum(dim=(2, 3)) * xs).sum(dim=2)
    y = (prob.sum(dim=(2, 4)) * ys).sum(dim=2)
    z = (prob.sum(dim=(3, 4)) * zs).sum(dim=2)
    return torch.stack((x, y, z), dim=2)


def sample_joint_features(feat: torch.Tensor, joint_xy: torch.Tensor) -> torch.Tensor:
    """Bilinear features at points: feat (B, C, H, W), joint_xy (B, J, 2) in cells -> (B, J, C).

    Cell centres are at integer coordinates (align_corners=True); points outside read zeros.
    """
    h, w = feat.shape[2:]
    gx = joint_xy[..., 0] / (w - 1) * 2 - 1
    gy = joint_xy[..., 1] / (h - 1) * 2 - 1
    grid = torch.stack((gx, gy), dim=2)[:, :, None, :].to(feat.dtype)
    sampled = F.grid_sample(feat, grid, align_corners=True)[:, :, :, 0]  # (B, C, J)
    return sampled.permute(0, 2, 1).contiguous()


def restore_box(center: torch.Tensor, size: torch.Tensor, aspect_ratio: float, extension: float,
                grid_hw: tuple, image_hw: tuple) -> torch.Tensor:
    """Box-net output -> (B, 4) xyxy box in image pixels.

    center (B, 2) and size (B, 2) are (x, y) / (w, h) in a grid of `grid_hw` cells over an image of
    `image_hw` pixels. The box is first grown to `aspect_ratio` (w / h) on its short side, then
    scaled by `extension` about its centre (SMPLer-X's restore_bbox).
    """
    sx = image_hw[1] / grid_hw[1]
    sy = image_hw[0] / grid_hw[0]
    cx, cy = center[:, 0] * sx, center[:, 1] * sy
    w, h = size[:, 0] * sx, size[:, 1] * sy
    w_out = torch.where(w < aspect_ratio * h, h * aspect_ratio, w)
    h_out = torch.where(w > aspect_ratio * h, w / aspect_ratio, h)
    half_w, half_h = w_out * extension / 2, h_out * extension / 2
    return torch.stack((cx - half_w, cy - half_h, cx + half_w, cy + half_h), dim=1)


MAX_SAMPLES_PER_BIN = 8


def roi_align(feat: torch.Tensor, boxes: torch.Tensor, out_hw: tuple) -> torch.Tensor:
    """Average RoIAlign, one box per image: feat (B, C, H, W), boxes (B, 4) xyxy in cells -> (B, C, oh, ow).

    Same numbers as mmcv's roi_align(spatial_scale=1, sampling_ratio=0, pool_mode='avg',
    aligned=False): boxes at least 1 cell wide, ceil(box / bin) samples per bin and axis, samples
    outside [-1, size] read zero, samples in [-1, 0) are clamped to the border. The samples per bin
    are capped at MAX_SAMPLES_PER_BIN so that an absurd box (over 8x the output size) cannot
    exhaust memory; only such boxes differ from mmcv.
    """
    b, c, h, w = feat.shape
    oh, ow = out_hw
    x1, y1 = boxes[:, 0].float(), boxes[:, 1].float()
    roi_w = (boxes[:, 2].float() - x1).clamp_min(1.0)
    roi_h = (boxes[:, 3].float() - y1).clamp_min(1.0)
    bin_w, bin_h = roi_w / ow, roi_h / oh
    grid_w = torch.ceil(roi_w / ow).long().clamp(1, MAX_SAMPLES_PER_BIN)
    grid_h = torch.ceil(roi_h / oh).long().clamp(1, MAX_SAMPLES_PER_BIN)
    gmax_w, gmax_h = int(grid_w.max()), int(grid_h.max())

    def axis(start, bin_size, grid, n_out, gmax):
        # (B, n_out, gmax) sample positions and a validity mask for the per-box sample count
        i = torch.arange(n_out, device=feat.device, dtype=torch.float32)[None, :, None]
        k = torch.arange(gmax, device=feat.device, dtype=torch.float32)[None, None, :]
        pos = start[:, None, None] + i * bin_size[:, None, None] + (k + 0.5) * (bin_size / grid)[:, None, None]
        return pos, (k < grid[:, None, None].float())

    ys, ymask = axis(y1, bin_h, grid_h, oh, gmax_h)  # (B, oh, gh)
    xs, xmask = axis(x1, bin_w, grid_w, ow, gmax_w)  # (B, ow, gw)

    def corners(pos, size):
        inside = (pos >= -1.0) & (pos <= size)
        pos = pos.clamp_min(0.0)
        low = pos.floor().long()
        at_edge = low >= size - 1
        low = torch.where(at_edge, torch.full_like(low, size - 1), low)
        high = torch.where(at_edge, low, low + 1)
        frac = torch.where(at_edge, torch.zeros_like(pos), pos - low.float())
        return low, high, frac, inside

    yl, yh, ly, yin = corners(ys, h)
    xl, xh, lx, xin = corners(xs, w)
    flat = feat.reshape(b, c, h * w)

    def gather(yi, xi):
        # yi (B, oh, gh), xi (B, ow, gw) -> (B, C, oh, gh, ow, gw)
        idx = (yi[:, :, :, None, None] * w + xi[:, None, None, :, :]).reshape(b, 1, -1)
        return torch.gather(flat, 2, idx.expand(b, c, idx.shape[2])).reshape(b, c, oh, gmax_h, ow, gmax_w)

    wy_l, wy_h = (1 - ly)[:, None, :, :, None, None], ly[:, None, :, :, None, None]
    wx_l, wx_h = (1 - lx)[:, None, None, None, :, :], lx[:, None, None, None, :, :]
    val = (wy_l * wx_l * gather(yl, xl) + wy_l * wx_h * gather(yl, xh)
           + wy_h * wx_l * gather(yh, xl) + wy_h * wx_h * gather(yh, xh))
    keep = ((ymask & yin)[:, :, :, None, None] & (xmask & xin)[:, None, None, :, :])[:, None]
    val = val * keep.to(val.dtype)
    count = (grid_h * grid_w).to(val.dtype)[:, None, None, None]
    return val.sum(dim=(3, 5)) / count
