"""Simplified SC-Depth losses with sc_depth_pl's signatures: photometric + geometry consistency.

Photometric error is plain L1 (no SSIM) on the normalised images, weighted like sc_depth_pl by
``1 - geometry inconsistency``; the per-pixel minimum over the two warping directions and sources
unless ``hparams.no_min_optimize``. Smoothness is edge-aware on mean-normalised depth.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from kornia.geometry.conversions import axis_angle_to_rotation_matrix


def _grid(height: int, width: int, like: torch.Tensor) -> torch.Tensor:
    v, u = torch.meshgrid(torch.arange(height, dtype=like.dtype), torch.arange(width, dtype=like.dtype), indexing="ij")
    return torch.stack([u, v, torch.ones_like(u)]).reshape(1, 3, -1).to(like.device)


def _sample(image: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    height, width = image.shape[-2:]
    grid = torch.stack([2 * uv[:, 0] / (width - 1) - 1, 2 * uv[:, 1] / (height - 1) - 1], -1)
    return F.grid_sample(image, grid.view(image.shape[0], height, width, 2), padding_mode="zeros", align_corners=True)


def inverse_warp(ref_img, tgt_depth, ref_depth, pose, K):
    """Warp ``ref_img`` to the target view: the warped image, the ref depth seen there, the tgt depth in ref."""
    b, _, h, w = ref_img.shape
    rays = torch.linalg.inv(K) @ _grid(h, w, tgt_depth)
    points = axis_angle_to_rotation_matrix(pose[:, 3:]) @ (rays * tgt_depth.view(b, 1, -1)) + pose[:, :3, None]
    uv = (K @ points)[:, :2] / points[:, 2:].clamp(min=1e-3)
    projected = _sample(ref_depth, uv)
    return _sample(ref_img, uv), projected, points[:, 2:].view(b, 1, h, w)


def inverse_rotation_warp(img, rot, K):
    """Warp ``img`` by a pure rotation (axis-angle ``rot``, (B, 3)) through the homography K R K^-1."""
    b, _, h, w = img.shape
    pixels = K @ axis_angle_to_rotation_matrix(rot) @ torch.linalg.inv(K) @ _grid(h, w, img)
    return _sample(img, pixels[:, :2] / pixels[:, 2:].clamp(min=1e-3))


def _pairwise(tgt_img, ref_img, tgt_depth, ref_depth, pose, K, hparams):
    warped, projected, computed = inverse_warp(ref_img, tgt_depth, ref_depth, pose, K)
    diff_depth = (computed - projected).abs() / (computed + projected).clamp(min=1e-6)
    valid = (warped.abs().mean(1, keepdim=True) > 1e-3).float()
    diff_color = (tgt_img - warped).abs().mean(1, keepdim=True)
    if not hparams.no_auto_mask:
        valid = valid * (diff_color < (tgt_img - ref_img).abs().mean(1, keepdim=True)).float()
    diff_img = (tgt_img - warped).abs().clamp(0, 1).mean(1, keepdim=True) * (1 - diff_depth).detach()
    return diff_img, diff_color, diff_depth, valid


def _mean_on(diff, valid):
    return (diff * valid).sum() / valid.sum().clamp(min=1.0)


def photo_and_geometry_loss(tgt_img, ref_imgs, tgt_depth, ref_depths, intrinsics, poses, poses_inv, hparams):
    pairs = []
    for ref_img, ref_depth, pose, pose_inv in zip(ref_imgs, ref_depths, poses, poses_inv):
        pairs.append(_pairwise(tgt_img, ref_img, tgt_depth, ref_depth, pose, intrinsics, hparams))
        pairs.append(_pairwise(ref_img, tgt_img, ref_depth, tgt_depth, pose_inv, intrinsics, hparams))
    diff_img, diff_color, diff_depth, valid = (torch.cat(parts, 1) for parts in zip(*pairs))
    if not hparams.no_min_optimize:
        best = diff_color.argmin(1, keepdim=True)
        diff_img, diff_depth, valid = (x.gather(1, best) for x in (diff_img, diff_depth, valid))
    photo, geometry = _mean_on(diff_img, valid), _mean_on(diff_depth, valid)
    if hparams.model_version == "v3":
        forward = [pairs[i][2] * pairs[i][3] for i in range(0, len(pairs), 2)]
        return photo, geometry, 1 - torch.cat(forward, 1).mean(1, keepdim=True)
    return photo, geometry


def compute_smooth_loss(tgt_depth, tgt_img):
    disp = tgt_depth / tgt_depth.mean((2, 3), keepdim=True)
    dx = (disp[..., :, 1:] - disp[..., :, :-1]).abs() * torch.exp(-(tgt_img[..., :, 1:] - tgt_img[..., :, :-1]).abs().mean(1, True))
    dy = (disp[..., 1:, :] - disp[..., :-1, :]).abs() * torch.exp(-(tgt_img[..., 1:, :] - tgt_img[..., :-1, :]).abs().mean(1, True))
    return dx.mean() + dy.mean()


@torch.no_grad()
def compute_errors(gt, pred, dataset):
    """abs_diff, abs_rel, sq_rel, log10, rmse, rmse_log, a1, a2, a3 (median-scaled), as floats."""
    pred = F.interpolate(pred, gt.shape[-2:], mode="bilinear", align_corners=False)[:, 0]
    totals = torch.zeros(9)
    for g, p in zip(gt, pred):
        valid = (g > 0.1) & (g < 10.0)
        g, p = g[valid], p[valid]
        p = (p * g.median() / p.median()).clamp(0.1, 10.0)
        ratio = torch.max(g / p, p / g)
        d = g - p
        totals += torch.stack([
            d.abs().mean(), (d.abs() / g).mean(), (d**2 / g).mean(), (g.log10() - p.log10()).abs().mean(),
            (d**2).mean().sqrt(), ((g.log() - p.log()) ** 2).mean().sqrt(),
            (ratio < 1.25).float().mean(), (ratio < 1.25**2).float().mean(), (ratio < 1.25**3).float().mean(),
        ])
    return (totals / gt.shape[0]).tolist()
