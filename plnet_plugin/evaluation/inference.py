"""Run a depth network on images of any size (evaluation and ``plnet predict``)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from plnet_plugin.geometry import scale_intrinsics
from plnet_plugin.metrics import resize_depth


@torch.no_grad()
def predict_depth(model, image: torch.Tensor, K: torch.Tensor, size: tuple[int, int] | None = None) -> dict:
    """Run a ``DepthModel``-like network on images of any size.

    The image is resized to the network's resolution (bilinear, antialiased) with K scaled alike.

    Args:
        model: ``model(image, K) -> {0: {"depth", ...}}`` with attributes ``height``, ``width``
            (its input resolution).
        image: float (B, 3, H, W) in [0, 1].
        K: float (B, 3, 3) or (3, 3), intrinsics at (H, W).
        size: (H_out, W_out) of the returned depth (default (H, W)).

    Returns:
        The scale-0 head output at the network's resolution, plus ``"depth_full"`` (B, 1, H_out,
        W_out): depth resized by bilinear interpolation of inverse depth.
    """
    K = K.unsqueeze(0).expand(image.shape[0], 3, 3) if K.ndim == 2 else K
    height, width = image.shape[-2:]
    net_h, net_w = int(model.height), int(model.width)
    if (height, width) != (net_h, net_w):
        net_image = F.interpolate(image, size=(net_h, net_w), mode="bilinear", align_corners=False, antialias=True)
    else:
        net_image = image
    net_K = scale_intrinsics(K.to(image.dtype), net_w / width, net_h / height)
    output = dict(model(net_image, net_K)[0])
    out_h, out_w = size or (height, width)
    output["depth_full"] = resize_depth(output["depth"], out_h, out_w)
    return output
