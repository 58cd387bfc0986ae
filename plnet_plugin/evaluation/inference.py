"""Run a depth network on images of any size (evaluation and ``plnet predict``)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from plnet_plugin.geometry import scale_intrinsics
from plnet_plugin.images import resize_lanczos
from plnet_plugin.metrics import resize_depth

#: how :func:`predict_depth` resizes the input to the network's resolution
RESIZE_METHODS = ("bilinear", "lanczos")


@torch.no_grad()
def predict_depth(
    model, image: torch.Tensor, K: torch.Tensor, size: tuple[int, int] | None = None, resize: str = "bilinear"
) -> dict:
    """Run a ``DepthModel``-like network on images of any size.

    The image is resized to the network's resolution with K scaled alike: ``resize="bilinear"``
    (antialiased, on the tensor) or ``"lanczos"`` (PIL's LANCZOS on the 8-bit image,
    :func:`~plnet_plugin.images.resize_lanczos`, as the official NYU and ScanNet evaluations).

    Args:
        model: ``model(image, K) -> {0: {"depth", ...}}`` with attributes ``height``, ``width``
            (its input resolution).
        image: float (B, 3, H, W) in [0, 1].
        K: float (B, 3, 3) or (3, 3), intrinsics at (H, W).
        size: (H_out, W_out) of the returned depth (default (H, W)).
        resize: ``"bilinear"`` (default) or ``"lanczos"``.

    Returns:
        The scale-0 head output at the network's resolution, plus ``"depth_full"`` (B, 1, H_out,
        W_out): depth resized by bilinear interpolation of inverse depth.
    """
    K = K.unsqueeze(0).expand(image.shape[0], 3, 3) if K.ndim == 2 else K
    height, width = image.shape[-2:]
    net_h, net_w = int(model.height), int(model.width)
    if resize not in RESIZE_METHODS:
        raise ValueError(f"resize must be one of {RESIZE_METHODS}, got {resize!r}")
    if (height, width) != (net_h, net_w) and resize == "lanczos":
        net_image = resize_lanczos(image, (net_h, net_w))
    elif (height, width) != (net_h, net_w):
        net_image = F.interpolate(image, size=(net_h, net_w), mode="bilinear", align_corners=False, antialias=True)
    else:
        net_image = image
    net_K = scale_intrinsics(K.to(image.dtype), net_w / width, net_h / height)
    output = dict(model(net_image, net_K)[0])
    out_h, out_w = size or (height, width)
    output["depth_full"] = resize_depth(output["depth"], out_h, out_w)
    return output
