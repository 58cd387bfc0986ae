"""The instance sources of flatness and straightness.

- ``"pseudo"``: superpixels and LSD lines of the test image (the paper's protocol,
  :func:`plnet_plugin.priors.cache.compute_priors` with its defaults), from the ``plnet priors``
  cache of the image file when there is one, else computed and optionally cached on disk
  (:func:`pseudo_labels`);
- ``"exact"``: the ground-truth plane ids and rasterised line segments of the synthetic data, the
  latter restricted to the pixels whose ground-truth point lies on the 3-D segment
  (:func:`exact_line_support`; a rasterised strip along an occluding edge also sees the
  background).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch


def pseudo_labels(
    rgb_uint8: np.ndarray, name: str, cache: Path | None, image_path=None, crop_box=None, file_cache=None
) -> tuple[np.ndarray, np.ndarray]:
    """The superpixel and line label maps of a test image (H, W, 3) uint8, each (H, W) int32.

    In this order: the ``plnet priors`` cache of the sample's stored image file (``image_path``;
    beside it, or in the ``cache_dir`` of ``file_cache``, a
    :class:`~plnet_plugin.priors.sampler.PriorMaskSampler`), cropped to ``crop_box`` and resized to
    the image, as the reference evaluation crops the label PNGs of its preprocessing; else the maps
    computed on the image itself, read from / written to ``cache`` when given
    (``<cache>/<name>_seg.png`` and ``<name>_line.png``).
    """
    from plnet_plugin.priors.cache import cache_or_compute, compute_priors

    if file_cache is not None:
        cached = file_cache.cached_labels(image_path, *rgb_uint8.shape[:2], crop_box)
        if cached is not None:
            return cached
    if cache is None:
        return compute_priors(rgb_uint8)
    maps = cache_or_compute(cache / f"{name}_seg.png", cache / f"{name}_line.png", rgb_uint8, rgb_uint8.shape[:2],
                            write=True)
    return maps.plane, maps.line


def exact_line_support(
    line_gt: torch.Tensor, depth_gt: torch.Tensor, rays: torch.Tensor, p3d: torch.Tensor, K: torch.Tensor,
    tolerance_px: float = 1.5,
) -> torch.Tensor:
    """Keep the pixels of rasterised ground-truth lines whose ground-truth 3-D point lies on the line.

    A rasterised segment is a 2-px-wide strip; where the line is an occluding edge, half the
    strip sees the surface behind. Those pixels are dropped: a pixel stays when its point
    X = Z p is closer to its 3-D segment than ``tolerance_px`` pixel footprints (Z / fx).

    Args:
        line_gt: int64 (H, W), label i + 1 = segment i.
        depth_gt: (H, W) metres, 0 = invalid.
        rays: (3, H, W) at the same resolution.
        p3d: (L, 2, 3) segment endpoints in camera coordinates (metres).
        K: (3, 3) intrinsics at (H, W).
        tolerance_px: allowed distance in pixel footprints (default 1.5).

    Returns:
        int64 (H, W) labels, 0 where dropped.
    """
    labels = line_gt.clone()
    on = labels > 0
    if not on.any() or p3d.numel() == 0:
        return labels
    index = (labels[on] - 1).clamp(max=p3d.shape[0] - 1)
    depth = depth_gt[on].to(p3d.dtype)
    points = depth[:, None] * rays[:, on].T.to(p3d.dtype)
    start, end = p3d[index, 0], p3d[index, 1]
    direction = end - start
    t = ((points - start) * direction).sum(1) / (direction * direction).sum(1).clamp_min(1e-12)
    closest = start + t.clamp(0, 1)[:, None] * direction
    distance = torch.linalg.vector_norm(points - closest, dim=1)
    keep = (distance < tolerance_px * depth / K[0, 0].to(p3d.dtype)) & (depth > 0)
    labels[on] = torch.where(keep, labels[on], 0)
    return labels
