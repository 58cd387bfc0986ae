"""Geometry and loss helpers of the stand-in, with Monodepth2's names and call signatures."""

from __future__ import annotations

import kornia
import torch
import torch.nn.functional as F
from torch import nn


def disp_to_depth(disp, min_depth, max_depth):
    """Sigmoid output in [0, 1] -> (scaled inverse depth, depth), as in the Monodepth2 paper."""
    scaled = 1.0 / max_depth + (1.0 / min_depth - 1.0 / max_depth) * disp
    return scaled, 1.0 / scaled


def transformation_from_parameters(axisangle, translation, invert=False):
    """(B, 1, 3) axis-angle and translation -> (B, 4, 4) camera transform (inverted if asked)."""
    R = kornia.geometry.conversions.axis_angle_to_rotation_matrix(axisangle[:, 0])
    t = translation[:, 0]
    if invert:
        R = R.transpose(1, 2)
        t = -(R @ t.unsqueeze(-1)).squeeze(-1)
    M = torch.eye(4, dtype=R.dtype, device=R.device).repeat(R.shape[0], 1, 1)
    M[:, :3, :3] = R
    M[:, :3, 3] = t
    return M


class ConvBlock(nn.Module):
    """3x3 reflection-padded convolution followed by ELU."""

    def __init__(self, cin, cout):
        super().__init__()
        self.conv = Conv3x3(cin, cout)
        self.nonlin = nn.ELU(inplace=True)

    def forward(self, x):
        return self.nonlin(self.conv(x))


class Conv3x3(nn.Module):
    """Reflection padding and a 3x3 convolution."""

    def __init__(self, cin, cout):
        super().__init__()
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(int(cin), int(cout), 3)

    def forward(self, x):
        return self.conv(self.pad(x))


class BackprojectDepth(nn.Module):
    """depth (B, 1, H, W), inv_K (B, 4, 4) -> homogeneous camera points (B, 4, H*W); fixed batch size."""

    def __init__(self, batch_size, height, width):
        super().__init__()
        v, u = torch.meshgrid(torch.arange(height), torch.arange(width), indexing="ij")
        pix = torch.stack([u.flatten(), v.flatten(), torch.ones(height * width, dtype=torch.long)]).float()
        self.batch_size = batch_size
        self.register_buffer("pix", pix.expand(batch_size, 3, height * width).clone())

    def forward(self, depth, inv_K):
        points = (inv_K[:, :3, :3] @ self.pix) * depth.flatten(2)
        return torch.cat([points, torch.ones_like(points[:, :1])], 1)


class Project3D(nn.Module):
    """points (B, 4, H*W), K and T (B, 4, 4) -> grid_sample coordinates (B, H, W, 2) in [-1, 1]."""

    def __init__(self, batch_size, height, width, eps=1e-7):
        super().__init__()
        self.height, self.width, self.eps = height, width, eps

    def forward(self, points, K, T):
        cam = (K @ T)[:, :3, :] @ points
        pix = cam[:, :2] / (cam[:, 2:3] + self.eps)
        pix = pix.view(-1, 2, self.height, self.width).permute(0, 2, 3, 1)
        scale = torch.tensor([self.width - 1, self.height - 1], dtype=pix.dtype, device=pix.device)
        return pix / scale * 2 - 1


def upsample(x):
    """Nearest-neighbour x2 upsampling."""
    return F.interpolate(x, scale_factor=2, mode="nearest")


def get_smooth_loss(disp, img):
    """Edge-aware first-order smoothness of ``disp`` (B, 1, H, W) weighted by the gradients of ``img``."""
    dx = (disp[..., :, 1:] - disp[..., :, :-1]).abs()
    dy = (disp[..., 1:, :] - disp[..., :-1, :]).abs()
    wx = torch.exp(-(img[..., :, 1:] - img[..., :, :-1]).abs().mean(1, keepdim=True))
    wy = torch.exp(-(img[..., 1:, :] - img[..., :-1, :]).abs().mean(1, keepdim=True))
    return (dx * wx).mean() + (dy * wy).mean()


class SSIM(nn.Module):
    """Per-pixel (1 - SSIM) / 2 on 3x3 average-pooled windows with reflection padding."""

    def __init__(self):
        super().__init__()
        self.pool = nn.Sequential(nn.ReflectionPad2d(1), nn.AvgPool2d(3, 1))

    def forward(self, x, y):
        mx, my = self.pool(x), self.pool(y)
        sx = self.pool(x * x) - mx * mx
        sy = self.pool(y * y) - my * my
        sxy = self.pool(x * y) - mx * my
        c1, c2 = 0.01**2, 0.03**2
        num = (2 * mx * my + c1) * (2 * sxy + c2)
        den = (mx * mx + my * my + c1) * (sx + sy + c2)
        return ((1 - num / den) / 2).clamp(0, 1)
