"""Image files and pixels: the suffixes read as images, readers whose errors name the file, and
the conversions between the package's float images and 8-bit pixels.

Every reader of the package reads colour frames with :func:`read_rgb` and 16-bit maps (depth in
millimetres, label ids) with :func:`read_png16`; both raise :class:`ImageReadError`, which
``--skip-bad`` (``plnet priors``, ``plnet predict``, ``plnet eval``) catches to skip the file.
:func:`uint8_to_image` turns 8-bit RGB into the float (3, H, W) images in [0, 1] of the samples,
:func:`image_to_uint8` turns them back into the 8-bit RGB the prior extractors and figures take; :func:`resize_lanczos` resizes like PIL's LANCZOS filter.

Example:
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "x.png")
    >>> _ = open(path, "w").write("not an image")
    >>> try:
    ...     read_rgb(path)
    ... except ImageReadError as exc:
    ...     print(str(exc).endswith("x.png': not a decodable PNG/JPEG file"))
    True
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from plnet_plugin.validation import check_unit_range

__all__ = ["IMAGE_SUFFIXES", "ImageReadError", "image_to_uint8", "read_png16", "read_rgb", "resize_lanczos", "uint8_to_image"]

#: file suffixes treated as images (case-insensitive)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


class ImageReadError(OSError):
    """An image file that is missing or cannot be decoded (the message names the file)."""


def _check_exists(path: Path) -> None:
    if not path.exists():
        raise ImageReadError(f"image {str(path)!r} does not exist")
    if not path.is_file():
        raise ImageReadError(f"image {str(path)!r} is a folder")


def read_rgb(path: str | Path) -> np.ndarray:
    """Read an 8-bit colour image as (H, W, 3) uint8 RGB."""
    path = Path(path)
    _check_exists(path)
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ImageReadError(f"cannot read image {str(path)!r}: not a decodable PNG/JPEG file")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_png16(path: str | Path) -> np.ndarray:
    """Read a single-channel 8- or 16-bit PNG (depth in mm, label ids) as (H, W) uint16."""
    path = Path(path)
    _check_exists(path)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2 or image.dtype not in (np.uint8, np.uint16):
        raise ImageReadError(f"cannot read {str(path)!r}: not a single-channel 8- or 16-bit PNG")
    return image.astype(np.uint16, copy=False)


def uint8_to_image(rgb: np.ndarray) -> torch.Tensor:
    """(..., H, W, 3) uint8 RGB -> float32 (..., 3, H, W) in [0, 1] (value / 255).

    Example:
        >>> uint8_to_image(np.full((2, 4, 3), 255, np.uint8)).shape
        torch.Size([3, 2, 4])
    """
    return torch.from_numpy(np.ascontiguousarray(rgb)).movedim(-1, -3).float().div_(255.0)


def image_to_uint8(image: torch.Tensor, name: str = "image") -> np.ndarray:
    """A float (3, H, W) image in [0, 1] -> (H, W, 3) uint8 RGB, rounded (exact for images read as 8 bit).

    Raises ``ValueError`` for values outside [0, 1] (by more than half a grey level): a normalised
    image, e.g. (x - 0.45) / 0.225, would give other priors without any error. ``name`` names
    the argument in the message.

    Example:
        >>> image_to_uint8(torch.full((3, 1, 2), 0.5))[0, 0].tolist()
        [128, 128, 128]
    """
    if not isinstance(image, torch.Tensor) or image.ndim != 3 or image.shape[0] != 3 or not image.is_floating_point():
        shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise ValueError(f"{name} must be a float tensor of shape (3, H, W), got {shape}")
    check_unit_range(image, name)
    return (image.detach().clamp(0, 1) * 255).round().to(torch.uint8).permute(1, 2, 0).cpu().numpy()


def resize_lanczos(images: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize float (B, 3, H, W) images in [0, 1] to ``size`` (H', W') as PIL's LANCZOS filter does.

    Each image goes to 8 bit (:func:`image_to_uint8`), through ``PIL.Image.resize(...,
    Image.LANCZOS)`` and back to [0, 1]: the input the official PLNet and P2Net evaluations give
    their networks (their test loaders resize PIL images with ``Image.ANTIALIAS``, i.e. LANCZOS).
    The result is on ``images``' device and dtype.

    Example:
        >>> resize_lanczos(torch.full((1, 3, 8, 8), 0.5), (4, 6)).shape
        torch.Size([1, 3, 4, 6])
    """
    from PIL import Image

    height, width = (int(v) for v in size)
    resized = [np.asarray(Image.fromarray(image_to_uint8(image)).resize((width, height), Image.LANCZOS))
               for image in images]
    return uint8_to_image(np.stack(resized)).to(device=images.device, dtype=images.dtype)
