"""Edge-aware first-order smoothness: on disparity (L_ds, Eq. 3) and on plane coefficients (L_cos, Eq. 7)."""

from __future__ import annotations

import torch
from torch import nn

from plnet_plugin.validation import check_same_grid, check_tensor, check_unit_range


def edge_aware_smoothness(field: torch.Tensor, image: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Mean of |d field*| exp(-mean_rgb |d I|) in x plus in y, channel by channel, averaged over channels.

    Each channel of ``field`` is first divided by its per-image mean absolute value (+ ``eps``),
    which keeps the term from rewarding a field that shrinks (Monodepth2's mean-normalised
    disparity, PLNet's |mean|-normalised coefficients).

    Args:
        field: float (B, C, H, W), H, W >= 2.
        image: float (B, 3, H, W) the target image (any value range; [0, 1] in this package).
        eps: guard of the normalisation.

    Returns:
        Scalar tensor.
    """
    check_tensor(field, "field", 4)
    check_tensor(image, "image", 4)
    check_same_grid(field, "field", image, "image")
    if field.shape[-1] < 2 or field.shape[-2] < 2:
        raise ValueError(f"field must be at least 2x2, got shape {tuple(field.shape)}")
    normed = field / (field.abs().mean(dim=(2, 3), keepdim=True) + eps)
    grad_x = (normed[..., :, :-1] - normed[..., :, 1:]).abs()
    grad_y = (normed[..., :-1, :] - normed[..., 1:, :]).abs()
    weight_x = torch.exp(-(image[..., :, :-1] - image[..., :, 1:]).abs().mean(1, keepdim=True))
    weight_y = torch.exp(-(image[..., :-1, :] - image[..., 1:, :]).abs().mean(1, keepdim=True))
    return (grad_x * weight_x).mean() + (grad_y * weight_y).mean()


def planar_smoothness(coeff: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """Planar smoothness L_cos on (modulated) plane coefficients (Eq. 7).

    The paper's Eq. 7 sums the x, y, z channel terms; like the reference code, this averages them
    (a factor 1/3), which is the form the paper's weight 0.2 was tuned with. Pass the modulated
    coefficients ``coeff`` of :class:`~plnet_plugin.head.PlanarHead`, as the reference does.

    Args:
        coeff: float (B, 3, H, W) plane coefficients.
        image: float (B, 3, H, W) target image in [0, 1] (the edge weight and the paper's weight 0.2
            assume that range; a normalised image raises ``ValueError``).

    Returns:
        Scalar tensor; 0 for coefficients constant over the image.

    Example:
        >>> coeff = torch.tensor([0.1, -0.2, 0.5]).view(1, 3, 1, 1).expand(1, 3, 6, 8)
        >>> float(planar_smoothness(coeff, torch.rand(1, 3, 6, 8)))
        0.0
    """
    check_tensor(coeff, "coeff", 4, channels=3)
    check_tensor(image, "image", 4, channels=3)
    check_unit_range(image, "image")
    return edge_aware_smoothness(coeff, image)


def disparity_smoothness(disp: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """Edge-aware disparity smoothness L_ds on mean-normalised disparity (Eq. 3, Monodepth2's form).

    Args:
        disp: float (B, 1, H, W) disparity or inverse depth (positive).
        image: float (B, 3, H, W) target image.

    Returns:
        Scalar tensor; 0 for constant disparity.

    Example:
        >>> disp = torch.linspace(0.1, 1.0, 8).view(1, 1, 1, 8).expand(1, 1, 6, 8)
        >>> float(disparity_smoothness(disp, torch.zeros(1, 3, 6, 8))) > 0   # a ramp is not constant
        True
    """
    check_tensor(disp, "disp", 4, channels=1)
    return edge_aware_smoothness(disp, image)


class PlanarSmoothness(nn.Module):
    """Module form of :func:`planar_smoothness` (L_cos, Eq. 7).

    Example:
        >>> PlanarSmoothness()(torch.rand(2, 3, 6, 8), torch.rand(2, 3, 6, 8)).shape
        torch.Size([])
    """

    def forward(self, coeff: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        return planar_smoothness(coeff, image)


class DisparitySmoothness(nn.Module):
    """Module form of :func:`disparity_smoothness` (L_ds, Eq. 3).

    Example:
        >>> DisparitySmoothness()(torch.rand(2, 1, 6, 8), torch.rand(2, 3, 6, 8)).shape
        torch.Size([])
    """

    def forward(self, disp: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        return disparity_smoothness(disp, image)
