"""View synthesis: back-project the target depth, move the points, project into a source frame,
and sample the source image there (bilinear ``grid_sample``, border padding).

Transforms are 4x4 homogeneous (B,4,4) with the convention T_{a->b}: X_b = T_{a->b} X_a.
Chained motion composes right to left: T_{a->c} = T_{b->c} T_{a->b} (:func:`compose`); the
reference PLNet code chains 5-frame poses in the reverse order.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from kornia.geometry.conversions import axis_angle_to_rotation_matrix

from plnet_plugin.geometry import backproject, pixel_rays


def transformation_from_parameters(
    axisangle: torch.Tensor, translation: torch.Tensor, invert: bool = False
) -> torch.Tensor:
    """4x4 rigid transform [R | t] from an axis-angle rotation and a translation.

    Args:
        axisangle: (B, 3) rotation vector (direction = axis, norm = angle in radians).
        translation: (B, 3).
        invert: return the exact inverse [R^T | -R^T t] instead.

    Returns:
        (B, 4, 4) with the dtype and device of ``axisangle``.

    Example:
        >>> T = transformation_from_parameters(torch.zeros(1, 3), torch.tensor([[1.0, 2.0, 3.0]]))
        >>> T[0, :3, 3]
        tensor([1., 2., 3.])
    """
    if axisangle.ndim != 2 or axisangle.shape[1] != 3:
        raise ValueError(f"axisangle must be (B, 3), got {tuple(axisangle.shape)}")
    if translation.shape != axisangle.shape:
        raise ValueError(f"translation must be (B, 3) like axisangle, got {tuple(translation.shape)}")
    R = axis_angle_to_rotation_matrix(axisangle)
    T = torch.zeros(axisangle.shape[0], 4, 4, dtype=axisangle.dtype, device=axisangle.device)
    T[:, 3, 3] = 1.0
    if invert:
        Rt = R.transpose(1, 2)
        T[:, :3, :3] = Rt
        T[:, :3, 3] = -(Rt @ translation.unsqueeze(-1)).squeeze(-1)
    else:
        T[:, :3, :3] = R
        T[:, :3, 3] = translation
    return T


def invert_transform(T: torch.Tensor) -> torch.Tensor:
    """Exact inverse of rigid transforms (..., 4, 4): [R^T | -R^T t]."""
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"T must be (..., 4, 4), got {tuple(T.shape)}")
    R, t = T[..., :3, :3], T[..., :3, 3:]
    Rt = R.transpose(-1, -2)
    bottom = T[..., 3:, :]
    return torch.cat([torch.cat([Rt, -Rt @ t], dim=-1), bottom], dim=-2)


def compose(T_ab: torch.Tensor, T_bc: torch.Tensor) -> torch.Tensor:
    """Chain two motions: T_{a->c} = T_{b->c} T_{a->b} (both (..., 4, 4)).

    Example:
        >>> Tx = transformation_from_parameters(torch.zeros(1, 3), torch.tensor([[1.0, 0, 0]]))
        >>> compose(Tx, Tx)[0, 0, 3].item()
        2.0
    """
    return T_bc @ T_ab


def relative_motion(cam_to_world: torch.Tensor) -> torch.Tensor:
    """Target-to-source transforms T_{0->f} = P_f^-1 P_0 of camera-to-world poses (B, F, 4, 4),
    frame 0 the target; returns (B, F-1, 4, 4), the layout :class:`SfMModel` predicts.

    Example:
        >>> P = torch.eye(4).repeat(1, 2, 1, 1)
        >>> P[0, 1, 0, 3] = 0.5  # the source camera sits 0.5 to the right of the target
        >>> relative_motion(P)[0, 0, 0, 3].item()  # so target points move 0.5 to the left in it
        -0.5
    """
    if cam_to_world.ndim != 4 or cam_to_world.shape[1] < 2 or cam_to_world.shape[2:] != (4, 4):
        raise ValueError(f"cam_to_world must be (B, F >= 2, 4, 4), got {tuple(cam_to_world.shape)}")
    return torch.linalg.inv(cam_to_world[:, 1:]) @ cam_to_world[:, :1]


def project(points: torch.Tensor, K: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Pinhole projection of camera points (B,3,H,W) with K (B,3,3) -> pixel coordinates (B,2,H,W)."""
    B, _, H, W = points.shape
    uvw = (K @ points.reshape(B, 3, H * W)).reshape(B, 3, H, W)
    return uvw[:, :2] / uvw[:, 2:3].clamp_min(eps)


def warp_source(
    source: torch.Tensor, depth: torch.Tensor, T_target_to_source: torch.Tensor, K: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Synthesise the target view from a source frame.

    Each target pixel u is back-projected with its depth, X_t = D(u) K^-1 u, moved into the
    source camera, X_s = T X_t, projected, u_s = pi(K X_s), and the source image is sampled
    bilinearly at u_s (``align_corners=True``, so integer pixel positions are pixel centres as in
    :func:`plnet_plugin.pixel_rays`; border padding).

    Args:
        source: (B, C, H, W) source image.
        depth: (B, 1, H, W) target depth.
        T_target_to_source: (B, 4, 4).
        K: (B, 3, 3) intrinsics in pixels at (H, W).

    Returns:
        ``(warped, pixels)``: warped (B, C, H, W) and the source pixel positions (B, 2, H, W).

    Example:
        >>> img = torch.rand(1, 3, 8, 8)
        >>> K = torch.tensor([[[8.0, 0, 3.5], [0, 8.0, 3.5], [0, 0, 1]]])
        >>> warped, _ = warp_source(img, torch.ones(1, 1, 8, 8), torch.eye(4)[None], K)
        >>> torch.allclose(warped, img, atol=1e-5)
        True
    """
    if source.ndim != 4 or depth.ndim != 4 or depth.shape[1] != 1 or source.shape[-2:] != depth.shape[-2:]:
        raise ValueError(
            f"source must be (B,C,H,W) and depth (B,1,H,W) on the same grid, got {tuple(source.shape)} "
            f"and {tuple(depth.shape)}"
        )
    B, _, H, W = depth.shape
    points = backproject(depth, pixel_rays(K, H, W))
    R, t = T_target_to_source[:, :3, :3], T_target_to_source[:, :3, 3:]
    moved = (R @ points.reshape(B, 3, H * W) + t).reshape(B, 3, H, W)
    pixels = project(moved, K)
    scale = torch.tensor([2.0 / max(W - 1, 1), 2.0 / max(H - 1, 1)], dtype=pixels.dtype, device=pixels.device)
    grid = (pixels.permute(0, 2, 3, 1) * scale - 1.0).to(source.dtype)
    warped = F.grid_sample(source, grid, mode="bilinear", padding_mode="border", align_corners=True)
    return warped, pixels
