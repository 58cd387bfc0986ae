"""P²Net's superpixel plane loss L_ssp (Yu et al., ECCV 2020), the comparison baseline of PLNet."""

from __future__ import annotations

import torch
from torch import nn

from plnet_plugin.validation import as_label_batch, check_finite, check_same_grid, check_tensor


def superpixel_plane_loss(
    depth: torch.Tensor,
    rays: torch.Tensor,
    labels: torch.Tensor,
    min_area: int = 1000,
    ridge: float = 0.01,
    depth_range: tuple[float, float] = (0.1, 10.0),
) -> torch.Tensor:
    """Distance of depth to the least-squares plane of its superpixel, as in P²Net.

    For each region j with more than ``min_area`` pixels, the plane A_j with A_j . X = 1 is
    fitted to the region's points X = depth * p by ridge-regularised least squares,
    A_j = (sum X X^T + ridge I)^-1 sum X; the planar depth of a pixel is
    1 / (A_j . p + 1e-6) clamped to ``depth_range``; the loss is the mean over all pixels of
    |depth - planar depth| on region pixels (0 elsewhere). Gradients flow through both sides.
    All regions of the batch are fitted at once (scatter-adds and one batched solve).

    Args:
        depth: float (B, 1, H, W), positive.
        rays: float (B, 3, H, W) (or (1, 3, H, W)) from :func:`~plnet_plugin.geometry.pixel_rays`.
        labels: integer (B, H, W) superpixel ids, 0 = none.
        min_area: regions with at most this many pixels are ignored (P²Net: 1000 at 288x384).
        ridge: Tikhonov term of the fit (P²Net: 0.01).
        depth_range: clamp of the planar depth (P²Net: 0.1 to 10 m).

    Returns:
        Scalar tensor; 0 that keeps the graph when no region is large enough.

    Example:
        >>> import plnet_plugin as pp
        >>> rays = pp.pixel_rays(torch.tensor([[40.0, 0, 16], [0, 40.0, 16], [0, 0, 1]]), 32, 32)
        >>> plane = 1.0 / (0.4 + 0.1 * rays[:, :1] - 0.05 * rays[:, 1:2])   # depth of a tilted plane
        >>> labels = torch.ones(1, 32, 32, dtype=torch.long)
        >>> float(superpixel_plane_loss(plane, rays, labels, min_area=100)) < 1e-3
        True
    """
    check_tensor(depth, "depth", 4, channels=1)
    check_tensor(rays, "rays", 4, channels=3)
    labels = as_label_batch(labels, depth.shape[0], depth.device)
    check_same_grid(depth, "depth", rays, "rays", broadcast_batch=True)
    check_same_grid(depth, "depth", labels, "labels")
    check_finite(depth, "depth")
    low, high = depth_range
    if not 0 < low < high:
        raise ValueError(f"depth_range must satisfy 0 < low < high, got {depth_range}")
    batch = depth.shape[0]
    rays = rays.expand(batch, -1, -1, -1).to(depth.dtype)
    points = (depth * rays).flatten(2).transpose(1, 2)  # (B, N, 3)
    ray_flat = rays.flatten(2).transpose(1, 2)
    flat = labels.reshape(batch, -1).long()
    num_ids = int(flat.max()) + 1 if flat.numel() else 1
    ids = (flat + torch.arange(batch, device=flat.device).unsqueeze(1) * num_ids).flatten()
    counts = torch.bincount(ids, minlength=batch * num_ids)
    keep = (counts > min_area).view(batch, num_ids)
    keep[:, 0] = False
    keep = keep.flatten()
    mask = keep[ids]
    pts = points.reshape(-1, 3)
    outer = (pts.unsqueeze(2) * pts.unsqueeze(1)).reshape(-1, 9)
    sum_outer = depth.new_zeros(batch * num_ids, 9).index_add_(0, ids, outer).view(-1, 3, 3)
    sum_points = depth.new_zeros(batch * num_ids, 3).index_add_(0, ids, pts)
    eye = torch.eye(3, dtype=depth.dtype, device=depth.device)
    # every id gets a well-posed system; only the kept ones are used
    coeff = torch.linalg.solve(sum_outer + ridge * eye, sum_points.unsqueeze(-1)).squeeze(-1)
    inverse = (coeff[ids] * ray_flat.reshape(-1, 3)).sum(-1)
    planar = (1.0 / (inverse + 1e-6)).clamp(low, high)
    residual = (depth.reshape(-1) - planar).abs() * mask.to(depth.dtype)
    return residual.mean()


class SuperpixelPlaneLoss(nn.Module):
    """Module form of :func:`superpixel_plane_loss` (P²Net's L_ssp, weight 0.05 in P²Net).

    Example:
        >>> import plnet_plugin as pp
        >>> rays = pp.pixel_rays(torch.tensor([[20.0, 0, 8], [0, 20.0, 8], [0, 0, 1]]), 16, 16)
        >>> bumpy = 2.0 + 0.3 * torch.rand(1, 1, 16, 16)
        >>> loss = SuperpixelPlaneLoss(min_area=10)
        >>> bool(loss(bumpy, rays, torch.ones(1, 16, 16, dtype=torch.long)) > 0.01)
        True
    """

    def __init__(
        self, min_area: int = 1000, ridge: float = 0.01, depth_range: tuple[float, float] = (0.1, 10.0)
    ) -> None:
        super().__init__()
        self.min_area = min_area
        self.ridge = ridge
        self.depth_range = tuple(depth_range)

    def forward(self, depth: torch.Tensor, rays: torch.Tensor, plane_labels: torch.Tensor) -> torch.Tensor:
        return superpixel_plane_loss(depth, rays, plane_labels, self.min_area, self.ridge, self.depth_range)
