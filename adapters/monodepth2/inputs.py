"""This package's datasets as Monodepth2's input dicts, and the readers behind ``attach(dataset=NAME)``."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from plnet_plugin.data.registry import TRAINING_READERS
from plnet_plugin.geometry import pixel_rays, scale_intrinsics

#: ``dataset=`` names -> readers and their default (train, val) splits
DATASETS = TRAINING_READERS

#: ``inputs`` keys of the label maps (B, H, W) int64 at scale 0
LABEL_KEYS = ("plane_labels", "line_labels")


class Monodepth2Inputs(Dataset):
    """This package's sample dicts as Monodepth2's input dicts.

    Args:
        dataset: a dataset returning the sample dict of ``docs/architecture.md`` (``color``,
            ``color_aug`` (F, 3, H, W), ``K`` (3, 3), ``offsets`` (F-1,), optional label maps).
        frame_ids: Monodepth2's ``opt.frame_ids``, 0 first; frame id f is the source at offset
            ``f * frame_step``.
        frame_step: the dataset's frame spacing.
        num_scales: scales 0..num_scales-1 of the pyramid (Monodepth2: 4).
        size: the trainer's ``(opt.height, opt.width)``; samples of another size raise ValueError.

    Each item holds, for f in ``frame_ids`` and s < ``num_scales``: ``("color", f, s)`` and
    ``("color_aug", f, s)`` float (3, H/2^s, W/2^s) (antialiased bilinear resize), ``("K", s)``
    and ``("inv_K", s)`` float (4, 4) at that resolution, ``("rays", s)`` (3, H/2^s, W/2^s), and
    ``"plane_labels"`` / ``"line_labels"`` int64 (H, W) when the sample has them. Only tensors,
    because the trainer moves every value to its device. Depth ground truth is left out on
    purpose: Monodepth2's ``compute_depth_losses`` assumes KITTI's image size and crop.
    """

    def __init__(
        self,
        dataset: Dataset,
        frame_ids: Sequence[int],
        frame_step: int,
        num_scales: int = 4,
        size: tuple[int, int] | None = None,
    ) -> None:
        frame_ids = list(frame_ids)
        if not frame_ids or frame_ids[0] != 0 or not all(isinstance(f, int) for f in frame_ids):
            raise ValueError(f"frame_ids must be integers starting with 0 (no stereo 's'), got {frame_ids}")
        if int(num_scales) < 1:
            raise ValueError(f"num_scales must be >= 1, got {num_scales}")
        self.dataset = dataset
        self.frame_ids = frame_ids
        self.frame_step = int(frame_step)
        self.num_scales = int(num_scales)
        self.size = None if size is None else tuple(size)

    def __len__(self) -> int:
        return len(self.dataset)

    def set_epoch(self, epoch: int) -> None:
        """Forward the augmentation epoch to the dataset when it has one."""
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)

    def _frame_positions(self, offsets: torch.Tensor) -> list[int]:
        available = [int(o) for o in offsets]
        positions = [0]
        for f in self.frame_ids[1:]:
            if f * self.frame_step not in available:
                raise ValueError(
                    f"frame id {f} needs a source at offset {f * self.frame_step} (frame_step {self.frame_step}); "
                    f"the dataset's offsets are {available}"
                )
            positions.append(1 + available.index(f * self.frame_step))
        return positions

    def __getitem__(self, index: int) -> dict:
        sample = self.dataset[index]
        positions = self._frame_positions(sample["offsets"])
        height, width = sample["color"].shape[-2:]
        if self.size is not None and (height, width) != self.size:
            raise ValueError(f"sample {index} is {height}x{width}, the trainer expects {self.size[0]}x{self.size[1]}")
        inputs: dict = {}
        for s in range(self.num_scales):
            size = (height // 2**s, width // 2**s)
            for key in ("color", "color_aug"):
                frames = sample[key][positions]
                if s > 0:
                    frames = F.interpolate(frames, size, mode="bilinear", align_corners=False, antialias=True)
                for f, frame in zip(self.frame_ids, frames):
                    inputs[(key, f, s)] = frame
            K = torch.eye(4, dtype=sample["K"].dtype)
            K[:3, :3] = scale_intrinsics(sample["K"], size[1] / width, size[0] / height)
            inputs[("K", s)] = K
            inputs[("inv_K", s)] = torch.linalg.inv(K)
            inputs[("rays", s)] = pixel_rays(K[:3, :3], *size)[0]
        for key in LABEL_KEYS:
            if key in sample:
                inputs[key] = sample[key]
        return inputs


def dataset_frame_step(dataset: Dataset, frame_step: int | None) -> int:
    """The given frame step, else the smallest |offset| of a dataset with ``offsets``, else 1."""
    if frame_step is not None:
        return int(frame_step)
    offsets = getattr(dataset, "offsets", None)
    return min(abs(int(o)) for o in offsets) if offsets else 1


def build_datasets(
    name: str, data, opt, prepare, frame_step: int | None, splits, seed: int
) -> tuple[Dataset, Dataset, int]:
    """The (train, val) readers of a ``dataset=`` name of :data:`DATASETS` for the trainer's ``opt``,
    and their frame step k.

    The readers are built with exactly the source offsets ``f * k`` of ``opt.frame_ids`` (k:
    ``frame_step``, else the reader's default), so any frame ids work, e.g. the paper's
    ``0 -2 2`` (sources at ±2k).
    """
    from plnet_plugin.data.options import ClipOptions

    if name not in DATASETS:
        raise ValueError(f"dataset must be one of {sorted(DATASETS)}, a (train, val) pair of datasets or None, got {name!r}")
    if data is None:
        raise ValueError(f"dataset={name!r} needs data=, the dataset folder")
    train_split, val_split = splits if splits is not None else DATASETS[name].splits
    if not all(isinstance(f, int) for f in opt.frame_ids):
        raise ValueError(f"frame_ids must be integers starting with 0 (no stereo 's'), got {list(opt.frame_ids)}")
    cls = DATASETS[name].reader()
    step = cls.default_frame_step if frame_step is None else int(frame_step)
    options = ClipOptions(height=opt.height, width=opt.width, offsets=tuple(f * step for f in opt.frame_ids[1:]),
                          prepare=prepare, seed=seed)
    return cls(data, train_split, options=options, augment=True), cls(data, val_split, options=options), step
