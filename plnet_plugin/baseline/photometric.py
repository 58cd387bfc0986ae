"""Photometric reconstruction loss: SSIM + L1 (Monodepth2, PLNet Eq. 1).

rho(I, I') = alpha * (1 - SSIM(I, I')) / 2 + (1 - alpha) * |I - I'|_1 with alpha = 0.85, SSIM on
3x3 average-pool windows of reflection-padded images, C1 = 0.01^2, C2 = 0.03^2, clamped to [0, 1];
the L1 and SSIM maps are averaged over colour channels. Two ways to reduce over source frames:

- ``"sum"`` (PLNet): the mean of rho over pixels per source frame, summed over source frames;
- ``"min"`` (Monodepth2): the per-pixel minimum over source frames, with auto-masking: the
  per-pixel minimum also runs over the *un-warped* sources, so pixels that a static camera
  explains better (no motion, textureless) carry no depth gradient; then the mean over pixels.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

PHOTOMETRIC_MODES = ("sum", "min")


def ssim_dissimilarity(x: torch.Tensor, y: torch.Tensor, c1: float = 0.01**2, c2: float = 0.03**2) -> torch.Tensor:
    """Per-pixel (1 - SSIM) / 2 on 3x3 reflection-padded windows, clamped to [0, 1].

    Args:
        x, y: (B, C, H, W) images in [0, 1].
        c1, c2: SSIM stabilisers (defaults 0.01^2, 0.03^2).

    Returns:
        (B, C, H, W).

    Example:
        >>> x = torch.rand(1, 3, 8, 8)
        >>> float(ssim_dissimilarity(x, x).max()) < 1e-6
        True
    """
    if x.shape != y.shape or x.ndim != 4:
        raise ValueError(f"x and y must be (B, C, H, W) of the same shape, got {tuple(x.shape)}, {tuple(y.shape)}")
    x = F.pad(x, (1, 1, 1, 1), mode="reflect")
    y = F.pad(y, (1, 1, 1, 1), mode="reflect")
    mu_x, mu_y = F.avg_pool2d(x, 3, 1), F.avg_pool2d(y, 3, 1)
    sigma_x = F.avg_pool2d(x * x, 3, 1) - mu_x**2
    sigma_y = F.avg_pool2d(y * y, 3, 1) - mu_y**2
    sigma_xy = F.avg_pool2d(x * y, 3, 1) - mu_x * mu_y
    num = (2 * mu_x * mu_y + c1) * (2 * sigma_xy + c2)
    den = (mu_x**2 + mu_y**2 + c1) * (sigma_x + sigma_y + c2)
    return ((1 - num / den) / 2).clamp(0.0, 1.0)


def photometric_error(pred: torch.Tensor, target: torch.Tensor, alpha: float = 0.85) -> torch.Tensor:
    """Per-pixel rho = alpha (1 - SSIM)/2 + (1 - alpha) L1, averaged over channels.

    Args:
        pred, target: (..., C, H, W) images in [0, 1] (leading dims are flattened).
        alpha: SSIM weight (default 0.85).

    Returns:
        (..., 1, H, W).

    Example:
        >>> a, b = torch.full((1, 3, 4, 4), 0.4), torch.full((1, 3, 4, 4), 0.5)
        >>> round(float(photometric_error(a, b).mean()), 4)  # flat: SSIM = (2ab + C1) / (a^2 + b^2 + C1)
        0.0254
    """
    if pred.shape != target.shape or pred.ndim < 4:
        raise ValueError(f"pred and target must have the same (..., C, H, W) shape, got {tuple(pred.shape)}, {tuple(target.shape)}")
    lead = pred.shape[:-3]
    p = pred.reshape(-1, *pred.shape[-3:])
    t = target.reshape(-1, *target.shape[-3:])
    l1 = (p - t).abs().mean(1, keepdim=True)
    ssim = ssim_dissimilarity(p, t).mean(1, keepdim=True)
    return (alpha * ssim + (1 - alpha) * l1).reshape(*lead, 1, *pred.shape[-2:])


def photometric_loss(
    target: torch.Tensor,
    warped: torch.Tensor,
    sources: torch.Tensor | None = None,
    mode: str = "sum",
    alpha: float = 0.85,
) -> torch.Tensor:
    """Photometric loss of S warped source frames against the target.

    Args:
        target: (B, 3, H, W) target frame.
        warped: (B, S, 3, H, W) source frames warped into the target view.
        sources: (B, S, 3, H, W) un-warped sources, needed for ``mode="min"`` (auto-masking).
        mode: ``"sum"`` (PLNet, default) or ``"min"`` (Monodepth2).
        alpha: SSIM weight (default 0.85).

    Returns:
        Scalar tensor.

    Example:
        >>> t = torch.rand(2, 3, 8, 8)
        >>> warped = torch.stack([t, torch.rand(2, 3, 8, 8)], 1)
        >>> float(photometric_loss(t, warped, warped, mode="min"))  # source 0 is perfect everywhere
        0.0
    """
    if mode not in PHOTOMETRIC_MODES:
        raise ValueError(f"mode must be one of {PHOTOMETRIC_MODES}, got {mode!r}")
    if warped.ndim != 5 or warped.shape[0] != target.shape[0] or warped.shape[2:] != target.shape[1:]:
        raise ValueError(f"warped must be (B, S, C, H, W) matching target {tuple(target.shape)}, got {tuple(warped.shape)}")
    errors = photometric_error(warped, target.unsqueeze(1).expand_as(warped), alpha)[:, :, 0]  # (B,S,H,W)
    if mode == "sum":
        return errors.mean(dim=(0, 2, 3)).sum()
    if sources is None or sources.shape != warped.shape:
        raise ValueError(f"mode='min' needs sources of shape {tuple(warped.shape)}, got {None if sources is None else tuple(sources.shape)}")
    identity = photometric_error(sources, target.unsqueeze(1).expand_as(sources), alpha)[:, :, 0]
    return torch.cat([identity, errors], dim=1).amin(dim=1).mean()


class PhotometricLoss(nn.Module):
    """Module form of :func:`photometric_loss`.

    Example:
        >>> t = torch.rand(1, 3, 8, 8)
        >>> float(PhotometricLoss("sum")(t, torch.stack([t, t], 1)))
        0.0
    """

    def __init__(self, mode: str = "sum", alpha: float = 0.85):
        super().__init__()
        if mode not in PHOTOMETRIC_MODES:
            raise ValueError(f"mode must be one of {PHOTOMETRIC_MODES}, got {mode!r}")
        self.mode, self.alpha = mode, alpha

    def forward(self, target: torch.Tensor, warped: torch.Tensor, sources: torch.Tensor | None = None) -> torch.Tensor:
        return photometric_loss(target, warped, sources, self.mode, self.alpha)
