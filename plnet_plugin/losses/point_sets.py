"""Shared machinery of the keyset losses: gather sampled point sets and average a residual."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from plnet_plugin.sampling import sample_point_sets
from plnet_plugin.validation import as_label_batch, check_finite, check_same_grid, check_tensor

Keysets = tuple[torch.Tensor, torch.Tensor]


def normalize_by_mean_depth(points: torch.Tensor) -> torch.Tensor:
    """Divide camera points (B, 3, H, W) by each image's mean depth (mean of z), not detached."""
    return points / points[:, 2:3].mean(dim=(2, 3), keepdim=True).clamp_min(1e-7)


def hold_depth_contrast(points: torch.Tensor) -> torch.Tensor:
    """Camera points (B, 3, H, W) of the same value whose gradient cannot change the image's depth contrast.

    With c = log z - mean(log z) per image and s = rms(c), the points are multiplied by
    exp(c (sg(s) / s - 1)), which is 1 (``sg``: detached). A loss of the result is unchanged, and
    so is its gradient in every direction but one: stretching or squeezing every log depth about
    the image's mean (c -> a c), along which the result stays constant, so the gradient there is 0.
    A consistency term is zero on any plane, the fronto-parallel one included, so without this its
    cheapest descent squeezes the image's depth towards one depth; with it, only the shape of the
    depth map can move (measured in docs/self_supervised.md, section 5).

    Example:
        >>> import torch
        >>> z = torch.tensor([1.0, 2.0, 4.0, 8.0]).view(1, 1, 2, 2)
        >>> a = torch.ones((), requires_grad=True)
        >>> squeezed = torch.cat([torch.zeros(1, 2, 2, 2), (z.log().mean() + a * (z.log() - z.log().mean())).exp()], 1)
        >>> held = hold_depth_contrast(squeezed)
        >>> bool(torch.allclose(held, squeezed)), float(torch.autograd.grad(held[:, 2].sum(), a)[0].abs()) < 1e-5
        (True, True)
    """
    log_z = points[:, 2:3].clamp_min(1e-7).log()
    centred = log_z - log_z.mean(dim=(2, 3), keepdim=True)
    spread = centred.square().mean(dim=(2, 3), keepdim=True).sqrt().clamp_min(1e-7)
    return points * torch.exp(centred * (spread.detach() / spread - 1.0))


def gather_sets(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Points (B, 3, H, W) at flat pixel indices (B, S, k) -> (B, S, k, 3)."""
    batch, sets, size = idx.shape
    flat = points.flatten(2)
    picked = flat.gather(2, idx.reshape(batch, 1, sets * size).expand(-1, 3, -1))
    return picked.view(batch, 3, sets, size).permute(0, 2, 3, 1)


def point_set_loss(
    points: torch.Tensor,
    labels: torch.Tensor | None,
    residual: Callable[[torch.Tensor], torch.Tensor],
    set_size: int,
    num_sets: int,
    normalize: bool,
    generator: torch.Generator | None,
    keysets: Keysets | None,
    hold_contrast: bool = False,
) -> torch.Tensor:
    """Mean residual over point sets sampled inside label instances.

    ``hold_contrast`` passes the points through :func:`hold_depth_contrast` first (before the
    mean-depth normalisation of ``normalize``).

    ``residual`` maps gathered sets (B, S, set_size, 3) to one value per set (B, S), computed in
    float32 at least (float16 and bfloat16 points, as under mixed precision, are upcast). The mean runs
    over the sets of images that have any instance; with none, the result is a zero that keeps
    the autograd graph of ``points``.
    """
    check_tensor(points, "points", 4, channels=3)
    check_finite(points, "points")
    points = points.to(torch.promote_types(points.dtype, torch.float32))  # triple products of float16 lose the sets
    if keysets is None:
        if labels is None:
            raise ValueError("give labels (B, H, W) or precomputed keysets=(idx, valid)")
        labels = as_label_batch(labels, points.shape[0], points.device)
        check_same_grid(points, "points", labels, "labels")
        if labels.device != points.device:
            raise ValueError(f"labels are on {labels.device}, points on {points.device}")
        idx, valid = sample_point_sets(labels, num_sets, set_size, generator=generator)
    else:
        idx, valid = keysets
        if idx.ndim != 3 or idx.shape[0] != points.shape[0] or idx.shape[2] != set_size:
            raise ValueError(
                f"keysets idx must have shape (B={points.shape[0]}, S, {set_size}), got {tuple(idx.shape)}"
            )
        if valid.shape != (points.shape[0],):
            raise ValueError(f"keysets valid must have shape ({points.shape[0]},), got {tuple(valid.shape)}")
    if hold_contrast:
        points = hold_depth_contrast(points)
    if normalize:
        points = normalize_by_mean_depth(points)
    values = residual(gather_sets(points, idx))
    weights = valid.to(values.dtype).unsqueeze(1)
    return (values * weights).sum() / (weights.sum() * values.shape[1]).clamp_min(1.0)


class PointSetLoss(nn.Module):
    """Base of the module forms of the keyset losses: stores ``num_sets``, ``normalize`` and
    ``hold_contrast``.

    Subclasses set ``function`` (the functional form) and ``default_num_sets``.
    """

    function: Callable[..., torch.Tensor]
    default_num_sets: int

    def __init__(self, num_sets: int | None = None, normalize: bool = True, hold_contrast: bool = False) -> None:
        super().__init__()
        self.num_sets = self.default_num_sets if num_sets is None else int(num_sets)
        self.normalize = normalize
        self.hold_contrast = hold_contrast

    def forward(
        self,
        points: torch.Tensor,
        labels: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        keysets: Keysets | None = None,
    ) -> torch.Tensor:
        return type(self).function(points, labels, self.num_sets, self.normalize, generator, keysets,
                                   hold_contrast=self.hold_contrast)

    def extra_repr(self) -> str:
        return f"num_sets={self.num_sets}, normalize={self.normalize}, hold_contrast={self.hold_contrast}"
