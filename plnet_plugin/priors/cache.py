"""On-disk cache of the prior label maps (filled by ``plnet priors``, :mod:`plnet_plugin.priors.priors_cli`).

Layout (:mod:`plnet_plugin.priors.layout`, that of :class:`~plnet_plugin.data.sequence.SequenceDataset`):
an image ``<scene>/rgb/000123.png`` caches to ``<scene>/priors/000123_seg.png`` (superpixels,
plane prior) and ``<scene>/priors/000123_line.png`` (line supports); an image that is not inside
an ``rgb/`` folder caches to a ``priors/`` folder beside it. Both maps are 16-bit PNGs (labels up to 65535, no 255 cap), written atomically (temp
file in the same folder, then ``os.replace``): a killed run never leaves a half-written PNG.

``plnet priors SRC --out DIR`` writes the same layout under DIR, mirrored from SRC, and records
SRC in ``DIR/priors.json``; a :class:`~plnet_plugin.priors.layout.MirroredCache` (``PriorMaskSampler(cache_dir=DIR)``,
``plnet train --prior-cache-dir DIR``, ``plnet eval --prior-cache-dir DIR``) finds the maps of an
image under SRC there.

:func:`cache_or_compute` is the one place that reads a cache, or computes the maps (and writes
them). ``plnet priors`` caches the maps of the default :class:`PriorConfig` (the paper's
parameters). The cache is keyed by the image path only and does not record parameters: maps
written with other parameters (``cache_or_compute(..., write=True, **params)``) are
indistinguishable.

Example (command line)::

    plnet priors data/train --workers 4          # writes data/train/<scene>/priors/*.png
    plnet priors data/train --out cache/ --skip-bad
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from plnet_plugin.images import IMAGE_SUFFIXES, read_rgb

from .layout import PRIORS_DIR, RGB_DIR, prior_cache_paths
from .lines import extract_lines
from .superpixels import DEFAULT_K, REFERENCE_AREA, as_rgb_uint8, extract_superpixels


@dataclass(frozen=True)
class PriorConfig:
    """Parameters of both priors; defaults are the paper's (``k`` calibrated, see superpixels).

    Attributes:
        k, sigma, min_size, min_area, reference_area: :func:`extract_superpixels`.
        min_length_ratio, distance: :func:`extract_lines`.
        lsd_scale, lsd_refine: LSD's ``scale`` and ``refine`` in :func:`extract_lines`.
    """

    k: float = DEFAULT_K
    sigma: float = 0.5
    min_size: int = 50
    min_area: float = 1000.0
    reference_area: float = REFERENCE_AREA
    min_length_ratio: float = 0.1
    distance: float = 1.0
    lsd_scale: float = 0.8
    lsd_refine: str = "none"


def _config(params: dict) -> PriorConfig:
    names = {field.name for field in dataclasses.fields(PriorConfig)}
    unknown = sorted(set(params) - names)
    if unknown:
        raise ValueError(f"unknown prior parameter(s) {unknown}; expected some of {sorted(names)}")
    return PriorConfig(**params)


def read_label_png(path) -> np.ndarray:
    """Read a label PNG (8- or 16-bit, one channel) -> (H, W) int32.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is not a one-channel 8/16-bit image (the message names it).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"label map {str(path)!r} does not exist")
    labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if labels is None or labels.ndim != 2 or labels.dtype not in (np.uint8, np.uint16):
        got = "undecodable" if labels is None else f"shape {labels.shape}, dtype {labels.dtype}"
        raise ValueError(f"label map {str(path)!r} must be a one-channel 8/16-bit PNG, got {got}")
    return labels.astype(np.int32)


def write_label_png(path, labels: np.ndarray) -> None:
    """Write (H, W) integer labels in [0, 65535] as a 16-bit PNG, atomically.

    The PNG is encoded in memory, written to a temporary file in the destination folder and
    moved over ``path`` with ``os.replace``; parent folders are created.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2 or labels.dtype.kind not in "iu":
        raise ValueError(f"labels must be an (H, W) integer array, got shape {labels.shape}, dtype {labels.dtype}")
    if labels.size and (labels.min() < 0 or labels.max() > np.iinfo(np.uint16).max):
        raise ValueError(f"labels must lie in [0, 65535] for a 16-bit PNG, got [{labels.min()}, {labels.max()}]")
    ok, encoded = cv2.imencode(".png", labels.astype(np.uint16))
    if not ok:
        raise ValueError(f"could not encode labels of shape {labels.shape} as PNG")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(encoded.tobytes())
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise


def compute_priors(rgb_uint8: np.ndarray, **params) -> tuple[np.ndarray, np.ndarray]:
    """Both prior label maps of an image.

    Args:
        rgb_uint8: (H, W, 3) uint8 RGB image, numpy or torch, or a float torch (3, H, W) image in
            [0, 1] (:func:`~plnet_plugin.priors.superpixels.as_rgb_uint8`).
        **params: fields of :class:`PriorConfig` overriding its defaults.

    Returns:
        ``(plane_labels, line_labels)``, each (H, W) int32 with 0 = none.

    Example:
        >>> import numpy as np
        >>> img = np.zeros((288, 384, 3), np.uint8); img[:, 192:] = 200
        >>> plane, line = compute_priors(img)
        >>> int(plane.max()), int(line.max())
        (2, 1)
    """
    config = _config(params)
    rgb_uint8 = as_rgb_uint8(rgb_uint8)
    plane = extract_superpixels(rgb_uint8, config.k, config.sigma, config.min_size, config.min_area, config.reference_area)
    line, _ = extract_lines(rgb_uint8, config.min_length_ratio, config.distance, config.lsd_scale, config.lsd_refine)
    return plane, line


def read_cached_priors(seg_path, line_path, shape=None) -> tuple[np.ndarray, np.ndarray] | None:
    """Both cached maps when present, readable, of one shape (and of ``shape`` when given); else None."""
    try:
        plane, line = read_label_png(seg_path), read_label_png(line_path)
    except (OSError, ValueError):
        return None
    if plane.shape != line.shape or (shape is not None and plane.shape != tuple(shape)):
        return None
    return plane, line


class PriorMaps(NamedTuple):
    """Both prior label maps of an image, (H, W) int32, and whether they came from the cache."""

    plane: np.ndarray
    line: np.ndarray
    from_cache: bool


def cache_or_compute(
    seg_path, line_path, image, shape=None, write: bool = False, overwrite: bool = False, **params
) -> PriorMaps | None:
    """The prior label maps cached at ``seg_path`` / ``line_path``, else computed (and written).

    Args:
        seg_path, line_path: the cache files (:func:`~plnet_plugin.priors.layout.prior_cache_paths`,
            :func:`~plnet_plugin.priors.layout.find_cache_paths`).
        image: (H, W, 3) uint8 RGB pixels, or the path of the image file, read only when the maps
            are computed (:class:`~plnet_plugin.images.ImageReadError` when unreadable);
            None: only read the cache, and return None when it holds no valid maps.
        shape: (H, W) the cached maps must have; maps of another shape are stale and recomputed
            (None: any shape).
        write: write computed maps to the cache (atomically, :func:`write_label_png`).
        overwrite: ignore the cache and compute.
        **params: :class:`PriorConfig` fields, used when computing.

    Returns:
        :class:`PriorMaps` ``(plane, line, from_cache)`` (None: nothing cached and no ``image``).

    Example:
        >>> import tempfile
        >>> folder = Path(tempfile.mkdtemp())
        >>> img = np.zeros((288, 384, 3), np.uint8); img[:, 192:] = 200
        >>> first = cache_or_compute(folder / "a_seg.png", folder / "a_line.png", img, write=True)
        >>> again = cache_or_compute(folder / "a_seg.png", folder / "a_line.png", img)
        >>> first.from_cache, again.from_cache, bool((first.plane == again.plane).all())
        (False, True, True)
    """
    _config(params)
    if not overwrite:
        cached = read_cached_priors(seg_path, line_path, shape)
        if cached is not None:
            return PriorMaps(*cached, True)
    if image is None:
        return None
    rgb = image if isinstance(image, np.ndarray) else read_rgb(image)
    plane, line = compute_priors(rgb, **params)
    if write:
        write_label_png(seg_path, plane)
        write_label_png(line_path, line)
    return PriorMaps(plane, line, False)


def load_or_compute_priors(
    image_path, rgb_uint8: np.ndarray | None = None, write: bool = False, src_root=None, out_root=None, **params
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cache_or_compute` keyed by an image file: its cache (:func:`prior_cache_paths`) or its maps.

    Args:
        image_path: the image file.
        rgb_uint8: (H, W, 3) uint8 pixels of the image if already loaded (else it is read when
            needed). A cache whose maps are not (H, W) is treated as stale and recomputed.
        write: write computed maps to the cache.
        src_root, out_root: a mirrored cache location, see :func:`prior_cache_paths`.
        **params: :class:`PriorConfig` fields, used when computing.

    Returns:
        ``(plane_labels, line_labels)``, each (H, W) int32.
    """
    shape = None if rgb_uint8 is None else np.shape(rgb_uint8)[:2]
    maps = cache_or_compute(*prior_cache_paths(image_path, src_root, out_root),
                            image_path if rgb_uint8 is None else rgb_uint8, shape, write, **params)
    return maps.plane, maps.line


def find_images(src_dir) -> list[Path]:
    """Images (png/jpg/jpeg) under ``src_dir``, sorted, outside ``priors/`` folders.

    When the tree follows the dataset layout (some images lie in ``rgb/`` folders), only the
    images in ``rgb/`` folders are returned, so depth maps and ground-truth label PNGs beside
    them are not mistaken for pictures.
    """
    src_dir = Path(src_dir)
    if not src_dir.is_dir():
        raise ValueError(f"src_dir {str(src_dir)!r} is not a directory")
    images = sorted(
        path
        for path in src_dir.rglob("*")
        if path.suffix.lower() in IMAGE_SUFFIXES
        and PRIORS_DIR not in path.relative_to(src_dir).parts[:-1]
        and path.is_file()
    )
    in_rgb = [path for path in images if path.parent.name == RGB_DIR]
    return in_rgb or images
