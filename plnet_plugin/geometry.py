"""Camera geometry: pixel rays, back-projection and PLNet's planar-coefficient conversion.

Conventions: intrinsics K in pixels of the tensor they go with; rays
p = ((u - cx) / fx, (v - cy) / fy, 1) at integer pixel positions u = 0..W-1, v = 0..H-1; camera
x right, y down, z forward; depth is the z coordinate.
"""

from __future__ import annotations

import torch

from plnet_plugin.validation import check_finite, check_intrinsics, check_same_grid, check_tensor, skip_value_checks


def pixel_rays(K: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Normalised image coordinates p = K^-1 (u, v, 1) of every integer pixel (the paper's Eq. 4).

    Args:
        K: intrinsics, float (B, 3, 3) or (3, 3), in pixels of a ``height`` x ``width`` image.
        height: image height H in pixels.
        width: image width W in pixels.

    Returns:
        Rays (B, 3, H, W) with the dtype and device of ``K``; channel 2 is 1.

    Example:
        >>> K = torch.tensor([[[2.0, 0.0, 1.0], [0.0, 4.0, 0.0], [0.0, 0.0, 1.0]]])
        >>> pixel_rays(K, 1, 3)[0, :, 0]
        tensor([[-0.5000,  0.0000,  0.5000],
                [ 0.0000,  0.0000,  0.0000],
                [ 1.0000,  1.0000,  1.0000]])
    """
    K = check_intrinsics(K)
    if int(height) < 1 or int(width) < 1:
        raise ValueError(f"height and width must be positive, got {height} x {width}")
    fx, fy = K[:, 0, 0], K[:, 1, 1]
    cx, cy, skew = K[:, 0, 2], K[:, 1, 2], K[:, 0, 1]
    if not skip_value_checks() and ((fx == 0).any() or (fy == 0).any()):
        raise ValueError("K must have non-zero focal lengths K[0, 0] and K[1, 1]")
    v = torch.arange(height, dtype=K.dtype, device=K.device).view(1, height, 1)
    u = torch.arange(width, dtype=K.dtype, device=K.device).view(1, 1, width)
    y = (v - cy.view(-1, 1, 1)) / fy.view(-1, 1, 1)
    x = (u - cx.view(-1, 1, 1) - skew.view(-1, 1, 1) * y) / fx.view(-1, 1, 1)
    x, y = torch.broadcast_tensors(x, y)
    return torch.stack([x, y, torch.ones_like(x)], dim=1)


def scale_intrinsics(K: torch.Tensor, sx: float, sy: float) -> torch.Tensor:
    """Intrinsics of the same camera after resizing the image by (sx, sy).

    With pixel positions at integer indices (as in :func:`pixel_rays`), resizing a W-wide image to
    ``sx * W`` maps fx -> sx * fx and cx -> sx * cx (likewise fy, cy with ``sy``), the convention
    of Monodepth2 and PLNet.

    Args:
        K: float (..., 3, 3).
        sx: horizontal factor (new width / old width).
        sy: vertical factor (new height / old height).

    Returns:
        A new tensor (..., 3, 3).

    Example:
        >>> scale_intrinsics(torch.eye(3) * 2, 0.5, 0.25)[..., :2, :]
        tensor([[1.0000, 0.0000, 0.0000],
                [0.0000, 0.5000, 0.0000]])
    """
    if not isinstance(K, torch.Tensor) or K.shape[-2:] != (3, 3):
        raise ValueError(f"K must be a tensor of shape (..., 3, 3), got {getattr(K, 'shape', type(K))}")
    factors = torch.tensor([sx, sy, 1.0], dtype=K.dtype, device=K.device).view(3, 1)
    return K * factors


def backproject(depth: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
    """Camera points X = depth * p.

    Args:
        depth: float (B, 1, H, W), the z coordinate of each pixel.
        rays: float (B, 3, H, W) from :func:`pixel_rays`.

    Returns:
        Points (B, 3, H, W) in camera coordinates.

    Example:
        >>> rays = pixel_rays(torch.eye(3), 2, 2)
        >>> backproject(torch.full((1, 1, 2, 2), 2.0), rays)[0, :, 1, 1]
        tensor([2., 2., 2.])
    """
    check_tensor(depth, "depth", 4, channels=1)
    check_tensor(rays, "rays", 4, channels=3)
    check_same_grid(depth, "depth", rays, "rays", broadcast_batch=True)
    return depth * rays


def coefficients_to_disparity(
    raw: torch.Tensor, rays: torch.Tensor, modulation: bool = True
) -> tuple[torch.Tensor, torch.Tensor]:
    """Planar coefficients to inverse depth (Eq. 6), with the angle-halving modulation (Eq. 8).

    A plane c . X = 1 seen along X = Z p has 1 / Z = c . p (Eq. 5 and 6). The network's raw output
    c~ may point away from p, giving negative inverse depth; modulation (Eq. 8) uses
    c = c~ + (|c~| / |p|) p, so that c . p = |c~| |p| (1 + cos theta) >= 0. Without modulation
    (the paper's ablation) c = c~ and the inverse depth is ReLU(c . p).

    Args:
        raw: float (B, 3, H, W), the head's raw output c~.
        rays: float (B, 3, H, W) from :func:`pixel_rays`.
        modulation: apply Eq. 8 (default True, as in the paper).

    Returns:
        ``(coeff, disp)``: coefficients c (B, 3, H, W) and inverse depth (B, 1, H, W),
        ``disp = (coeff * rays).sum(1, keepdim=True)``, clamped at 0 (the clamp only removes
        rounding below zero when ``modulation`` is True).

    Example:
        >>> rays = pixel_rays(torch.eye(3), 1, 1)
        >>> coeff, disp = coefficients_to_disparity(torch.tensor([0.0, 0.0, -0.5]).view(1, 3, 1, 1), rays)
        >>> disp.item()  # c~ points straight away from p: modulation gives zero, not negative
        0.0
    """
    check_tensor(raw, "raw", 4, channels=3)
    check_tensor(rays, "rays", 4, channels=3)
    check_same_grid(raw, "raw", rays, "rays", broadcast_batch=True)
    if modulation:
        ratio = torch.linalg.vector_norm(raw, dim=1, keepdim=True) / torch.linalg.vector_norm(
            rays, dim=1, keepdim=True
        )
        coeff = raw + ratio * rays
    else:
        coeff = raw
    disp = (coeff * rays).sum(1, keepdim=True).clamp_min(0.0)
    return coeff, disp


def coefficients_to_normals(coeff: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Unit surface normals n = -c / |c| of the planes c . X = 1 (pointing towards the camera).

    Args:
        coeff: float (B, 3, H, W) planar coefficients (c = n' / d for a plane n' . X = d).
        eps: guards the division for c = 0.

    Returns:
        Unit normals (B, 3, H, W).

    Example:
        >>> coefficients_to_normals(torch.tensor([0.0, 0.0, 0.5]).view(1, 3, 1, 1)).flatten()
        tensor([-0., -0., -1.])
    """
    check_tensor(coeff, "coeff", 4, channels=3)
    check_finite(coeff, "coeff")
    return -coeff / torch.linalg.vector_norm(coeff, dim=1, keepdim=True).clamp_min(eps)
