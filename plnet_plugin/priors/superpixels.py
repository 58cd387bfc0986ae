"""Plane prior: Felzenszwalb graph-segmentation superpixels, large regions only.

PLNet (Sec. 3.3) treats every Felzenszwalb superpixel larger than 1000 pixels of a 384x288 image
as a piece of a plane. This module runs OpenCV's implementation of the same algorithm
(``cv2.ximgproc.segmentation``), keeps the regions above the area threshold (scaled with the
image area at other resolutions) and relabels them 1..N by decreasing area; everything else is 0.

Unlike the reference code, the region that contains pixel (0, 0) (the segmenter's label 0, often a
large wall or ceiling) is kept like any other region.

Calibration of ``k`` (OpenCV) against the paper's scikit-image ``felzenszwalb(scale=100,
sigma=0.5, min_size=50)``: scikit-image divides ``scale`` by 255, so on paper k=100 is the same
threshold, but the implementations differ in detail. Measured on synthetic indoor pictures
(``docs/priors.md``): on clean flat-shaded rooms any k in 75..150 gives the same regions; with
camera-like noise OpenCV's k=100 over-segments and k=125..150 match best; on noise-free textured
frames k=75..100 is slightly closer. ``DEFAULT_K = 125`` has the best mean overlap with
scikit-image's regions over these conditions (0.874; k=100: 0.836); ``benchmarks/bench_priors.py``
re-measures the table.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from plnet_plugin.images import image_to_uint8

#: Image area (pixels) at which ``min_area`` is given: the paper's 384x288 training resolution.
REFERENCE_AREA = 384 * 288

#: OpenCV graph-segmentation ``k`` equivalent to scikit-image ``scale=100`` (see module docstring).
DEFAULT_K = 125.0


def as_rgb_uint8(image, name: str = "rgb_uint8") -> np.ndarray:
    """The extractors' input as a C-contiguous (H, W, 3) uint8 RGB array.

    Accepts a numpy or torch (H, W, 3) uint8 image, or a float torch (3, H, W) image in [0, 1]
    (:func:`image_to_uint8`, which rejects normalised values).
    """
    if isinstance(image, torch.Tensor):
        if image.is_floating_point():
            return image_to_uint8(image, name)
        if image.dtype != torch.uint8:
            raise ValueError(f"{name} must be uint8 (H, W, 3) or float (3, H, W) in [0, 1], got dtype {image.dtype}")
        image = image.detach().cpu().numpy()
    if not isinstance(image, np.ndarray):
        raise ValueError(  # noqa: TRY004 (house rule: bad input is a ValueError)
            f"{name} must be a numpy array or torch tensor, (H, W, 3) uint8 or float (3, H, W) in [0, 1], "
            f"got {type(image).__name__}"
        )
    if image.dtype != np.uint8:
        raise ValueError(f"{name} must have dtype uint8 (or be a float torch (3, H, W) image in [0, 1]), got {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError(f"{name} must have shape (H, W, 3) with H, W >= 2, got {tuple(image.shape)}")
    return np.ascontiguousarray(image)


def relabel_by_area(segments: np.ndarray, min_pixels: float) -> np.ndarray:
    """Keep the regions of a label map with more than ``min_pixels`` pixels, renumbered by area.

    Args:
        segments: (H, W) non-negative integer region ids (every id is a region, 0 included).
        min_pixels: a region is kept when its pixel count is strictly greater than this.

    Returns:
        (H, W) int32: 0 for dropped pixels, kept regions 1..N with 1 the largest (ties: lower
        input id first).

    Example:
        >>> import numpy as np
        >>> relabel_by_area(np.array([[0, 0, 0], [1, 1, 2]]), min_pixels=1).tolist()
        [[1, 1, 1], [2, 2, 0]]
    """
    flat = segments.ravel()
    counts = np.bincount(flat)
    order = np.argsort(-counts, kind="stable")
    kept = order[counts[order] > min_pixels]
    lut = np.zeros(counts.shape[0], dtype=np.int32)
    lut[kept] = np.arange(1, kept.shape[0] + 1, dtype=np.int32)
    return lut[segments]


def extract_superpixels(
    rgb_uint8: np.ndarray,
    k: float = DEFAULT_K,
    sigma: float = 0.5,
    min_size: int = 50,
    min_area: float = 1000.0,
    reference_area: float = REFERENCE_AREA,
) -> np.ndarray:
    """Plane-prior label map: large Felzenszwalb superpixels of an RGB image.

    Args:
        rgb_uint8: (H, W, 3) uint8 RGB image, numpy or torch (channel order does not matter to
            the segmenter), or a float torch (3, H, W) image in [0, 1] (:func:`as_rgb_uint8`).
        k: OpenCV graph-segmentation threshold constant on 0..255 intensities. Default 125,
            calibrated to match the paper's scikit-image ``scale=100`` (module docstring).
        sigma: Gaussian pre-smoothing. Default 0.5 (paper).
        min_size: minimum component size enforced by the segmenter. Default 50 (paper).
        min_area: regions with more than ``min_area * H * W / reference_area`` pixels are kept.
            Default 1000 (paper, at 384x288).
        reference_area: image area at which ``min_area`` is given. Default 384*288.

    Returns:
        (H, W) int32 labels: 0 = no plane, regions 1..N sorted by decreasing area.

    Example:
        >>> import numpy as np
        >>> img = np.zeros((288, 384, 3), np.uint8); img[:, 192:] = 200
        >>> labels = extract_superpixels(img)   # two flat halves; the two blurred boundary
        >>> np.unique(labels).tolist()          # columns are small regions of their own -> 0
        [0, 1, 2]
    """
    rgb = as_rgb_uint8(rgb_uint8)
    if not k > 0:
        raise ValueError(f"k must be > 0, got {k}")
    if not sigma >= 0:
        raise ValueError(f"sigma must be >= 0, got {sigma}")
    if int(min_size) != min_size or min_size < 1:
        raise ValueError(f"min_size must be a positive integer, got {min_size}")
    if not min_area >= 0:
        raise ValueError(f"min_area must be >= 0, got {min_area}")
    if not reference_area > 0:
        raise ValueError(f"reference_area must be > 0, got {reference_area}")
    segmenter = cv2.ximgproc.segmentation.createGraphSegmentation(float(sigma), float(k), int(min_size))
    segments = segmenter.processImage(rgb)
    height, width = rgb.shape[:2]
    return relabel_by_area(segments, min_area * height * width / reference_area)
