"""The prior-mask sampler: images or cached label maps -> plane/line label masks and keysets."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch

from plnet_plugin.images import image_to_uint8
from plnet_plugin.priors.cache import PriorConfig, cache_or_compute, compute_priors
from plnet_plugin.priors.layout import MirroredCache, find_cache_paths
from plnet_plugin.priors.superpixels import as_rgb_uint8
from plnet_plugin.sampling import sample_keysets
from plnet_plugin.validation import check_tensor


def resize_labels(labels: np.ndarray, height: int, width: int, crop_box=None) -> np.ndarray:
    """Crop an (H, W) integer label map to ``crop_box`` and resize it to (height, width).

    ``crop_box`` is (top, left, crop_height, crop_width) in the map's pixels (the readers'
    ``sample["crop_box"]``, e.g. NYU's 16-px border), or None. Resizing is exact nearest neighbour,
    as the readers resize label maps.
    """
    if crop_box is not None:
        top, left, crop_height, crop_width = (int(v) for v in crop_box)
        labels = labels[top : top + crop_height, left : left + crop_width]
    if labels.shape == (height, width):
        return labels
    return cv2.resize(labels.astype(np.int32), (width, height), interpolation=cv2.INTER_NEAREST_EXACT).astype(np.int32)


def _fit(maps, height: int, width: int, crop_box) -> tuple[np.ndarray, np.ndarray]:
    """Both maps of a stored file cropped to ``crop_box`` and resized to (height, width)."""
    return resize_labels(maps.plane, height, width, crop_box), resize_labels(maps.line, height, width, crop_box)


class PriorMaskSampler:
    """Plane and line prior masks for an image and random keysets on them (Sec. 3.3 and 3.4).

    Labels come from the on-disk cache written by ``plnet priors`` (resized by nearest neighbour
    when the cached maps have another resolution) or, when there is no cache, are computed with
    :func:`~plnet_plugin.priors.superpixels.extract_superpixels` and
    :func:`~plnet_plugin.priors.lines.extract_lines` at the image's resolution.

    Three uses:

    - ``sampler.labels(image, image_path)`` for one image: (H, W, 3) uint8 numpy or torch, or float
      torch (3, H, W) in [0, 1] (numpy out);
    - ``sampler(sample)`` as a dataset's ``prepare`` callable: adds ``plane_labels`` and
      ``line_labels`` (int64 (H, W) tensors) to the sample dict, from ``sample["image_path"]``'s
      cache (cropped to ``sample["crop_box"]`` when present) or from ``sample["color"][0]``;
      picklable, so it runs in DataLoader workers;
    - ``sampler.keysets(plane_labels, line_labels, generator)`` on a batch, on the labels' device:
      ``{"plane": (idx, valid), "line": (idx, valid)}`` for the ``keysets=`` argument of
      :class:`~plnet_plugin.losses.plane.PlaneConsistency` and
      :class:`~plnet_plugin.losses.line.LineConsistency`.

    Args:
        num_plane_sets: 4-point sets per image, N_p (default 512).
        num_line_sets: 3-point sets per image, N_l (default 128).
        cache: read cached label maps when present (default True).
        write_cache: compute missing maps on the stored image file (at its resolution) and write
            them to the cache (default False: a dataset may be read-only).
        cache_dir: the ``DIR`` of ``plnet priors SRC --out DIR``: the maps of images under SRC are
            read from (and written to) there (default None: beside the images).
        **prior_params: fields of :class:`~plnet_plugin.priors.cache.PriorConfig` used when
            computing labels (e.g. ``k=125``, ``min_length_ratio=0.1``).

    Example:
        >>> import numpy as np, torch
        >>> sampler = PriorMaskSampler(num_plane_sets=64, num_line_sets=16)
        >>> img = np.zeros((96, 128, 3), np.uint8); img[:, 64:] = 200
        >>> plane, line = sampler.labels(img)
        >>> keys = sampler.keysets(torch.from_numpy(plane)[None], torch.from_numpy(line)[None])
        >>> keys["plane"][0].shape, keys["line"][0].shape
        (torch.Size([1, 64, 4]), torch.Size([1, 16, 3]))
    """

    def __init__(
        self,
        num_plane_sets: int = 512,
        num_line_sets: int = 128,
        cache: bool = True,
        write_cache: bool = False,
        cache_dir=None,
        **prior_params,
    ) -> None:
        if int(num_plane_sets) < 1 or int(num_line_sets) < 1:
            raise ValueError(f"num_plane_sets and num_line_sets must be positive, got {num_plane_sets}, {num_line_sets}")
        self.num_plane_sets = int(num_plane_sets)
        self.num_line_sets = int(num_line_sets)
        self.cache = cache
        self.write_cache = write_cache
        self.mirror = None if cache_dir is None else MirroredCache.open(cache_dir)
        try:
            PriorConfig(**prior_params)
        except TypeError as error:
            raise ValueError(f"prior_params: {error}") from None
        self.prior_params = dict(prior_params)

    def cached_labels(self, image_path, height: int, width: int, crop_box=None) -> tuple[np.ndarray, np.ndarray] | None:
        """The cached maps of a stored image file, cropped to ``crop_box`` and resized to (height, width),
        or None when caching is off or the file has no cache (beside it, or in ``cache_dir``)."""
        if image_path is None or not self.cache:
            return None
        maps = cache_or_compute(*find_cache_paths(image_path, self.mirror), None)
        return None if maps is None else _fit(maps, height, width, crop_box)

    def labels(self, rgb_uint8: np.ndarray, image_path=None, crop_box=None) -> tuple[np.ndarray, np.ndarray]:
        """Plane and line labels (H, W) int32 of one image, at its resolution.

        ``rgb_uint8`` is (H, W, 3) uint8 (numpy or torch) or a float torch (3, H, W) image in [0, 1].

        Cached maps belong to the stored image file; when ``rgb_uint8`` is a crop of it (e.g. NYU's
        16-px border), ``crop_box`` = (top, left, height, width) in the file's pixels crops them
        the same way before they are resized to the image (:meth:`cached_labels`). Without a
        cache they are computed on ``rgb_uint8``, or, with ``write_cache``, on the stored file and
        written.
        """
        rgb_uint8 = as_rgb_uint8(rgb_uint8)
        height, width = rgb_uint8.shape[:2]
        cached = self.cached_labels(image_path, height, width, crop_box)
        if cached is not None:
            return cached
        if image_path is not None and self.write_cache:
            # the cache describes the stored file: compute there, then crop and resize like the image
            maps = cache_or_compute(*find_cache_paths(image_path, self.mirror), image_path, write=True, overwrite=True,
                                    **self.prior_params)
            return _fit(maps, height, width, crop_box)
        return compute_priors(rgb_uint8, **self.prior_params)

    def __call__(self, sample: dict) -> dict:
        """Add ``plane_labels`` and ``line_labels`` to a sample dict (see docs/architecture.md)."""
        if "color" not in sample:
            raise ValueError("sample must hold 'color' (F, 3, H, W) or (3, H, W) to extract priors from")
        target = sample["color"][0] if sample["color"].ndim == 4 else sample["color"]
        plane, line = self.labels(image_to_uint8(target, "sample['color'][0]"), sample.get("image_path"), sample.get("crop_box"))
        sample["plane_labels"] = torch.from_numpy(plane.astype(np.int64))
        sample["line_labels"] = torch.from_numpy(line.astype(np.int64))
        return sample

    def batch_labels(
        self, images: torch.Tensor, image_paths: Sequence | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Labels of a batch of float images (B, 3, H, W) in [0, 1] -> two int64 (B, H, W) tensors.

        Extraction runs on the CPU image by image (OpenCV); the result is on ``images.device``.
        """
        check_tensor(images, "images", 4, channels=3)
        paths = list(image_paths) if image_paths is not None else [None] * images.shape[0]
        if len(paths) != images.shape[0]:
            raise ValueError(f"image_paths has {len(paths)} entries for {images.shape[0]} images")
        pairs = [self.labels(image_to_uint8(image, "images"), path) for image, path in zip(images, paths)]
        plane = torch.from_numpy(np.stack([p for p, _ in pairs]).astype(np.int64)).to(images.device)
        line = torch.from_numpy(np.stack([q for _, q in pairs]).astype(np.int64)).to(images.device)
        return plane, line

    def keysets(
        self,
        plane_labels: torch.Tensor | None,
        line_labels: torch.Tensor | None,
        generator: torch.Generator | None = None,
        plane_index: tuple[torch.Tensor, torch.Tensor] | None = None,
        line_index: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """The point sets of a batch: ``{"plane": (idx, valid), "line": (idx, valid)}``, as
        :meth:`~plnet_plugin.objective.PLNetPriors.keysets`.

        N_p tetrahedra on ``plane_labels`` and N_l triangles on ``line_labels`` (integer (B, H, W),
        a map given as None is skipped), drawn with :func:`~plnet_plugin.sampling.sample_keysets`
        on the labels' device from ``generator`` (None: torch's global generator; this sampler
        has no generator of its own). ``plane_index`` / ``line_index`` are optional
        :func:`~plnet_plugin.sampling.instance_index` results computed ahead (e.g. in DataLoader
        workers, after augmentation).
        """
        return sample_keysets(
            plane_labels, line_labels, self.num_plane_sets, self.num_line_sets, generator, plane_index, line_index
        )
