"""Image files: the suffixes read as images, and readers whose errors name the file.

Every reader of the package reads colour frames with :func:`read_rgb` and 16-bit maps (depth in
millimetres, label ids) with :func:`read_png16`; both raise :class:`ImageReadError`, which
``--skip-bad`` (``plnet priors``, ``plnet predict``, ``plnet eval``) catches to skip the file.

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

__all__ = ["IMAGE_SUFFIXES", "ImageReadError", "read_png16", "read_rgb"]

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
