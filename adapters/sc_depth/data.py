"""This package's readers as sc_depth_pl batches, in a LightningDataModule."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import pytorch_lightning as pl
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler

from plnet_plugin.data.augment import AugmentConfig
from plnet_plugin.data.options import ClipOptions
from plnet_plugin.data.registry import training_reader

#: sc_depth_pl's ``val_mode`` values
VAL_MODES = ("depth", "photo")


class SCDepthItems(Dataset):
    """This package's sample dicts as sc_depth_pl's dataset items.

    Args:
        dataset: returns the sample dict of ``docs/architecture.md`` (``color_aug`` (F, 3, H, W) in
            [0, 1], ``K`` (3, 3); ``depth_gt`` (1, H, W) for depth validation; ``plane_labels`` /
            ``line_labels`` (H, W) and ``pseudo_depth`` (1, H, W) when asked for).
        mode: ``"train"`` (``(tgt, refs, K)``, or ``(tgt, pseudo_depth, refs, K)`` with
            ``pseudo_depth``), ``"depth"`` (``(tgt, depth)``, depth (H, W) in metres) or ``"photo"``
            (``(tgt, refs, K)``), as sc_depth_pl's ``TrainFolder`` and ``ValidationSet`` return.
        mean, std: images are ``(color_aug - mean) / std``, sc_depth_pl's ``Normalize``.
        extras: append a dict: the label maps (``"train"``) or ``"K"`` (``"depth"``), which
            :func:`~plnet_plugin.adapters.sc_depth.with_priors` reads and strips off; False gives
            exactly sc_depth_pl's tuples, for its unmodified classes.
        pseudo_depth: ``"train"`` items carry the sample's ``pseudo_depth`` (SC-DepthV3).
    """

    def __init__(
        self, dataset: Dataset, mode: str, mean: float, std: float, extras: bool = True, pseudo_depth: bool = False
    ) -> None:
        if mode not in ("train", *VAL_MODES):
            raise ValueError(f"mode must be 'train', 'depth' or 'photo', got {mode!r}")
        self.dataset, self.mode, self.mean, self.std = dataset, mode, float(mean), float(std)
        self.extras, self.pseudo_depth = extras, pseudo_depth

    def __len__(self) -> int:
        return len(self.dataset)

    def set_epoch(self, epoch: int) -> None:
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)

    def __getitem__(self, index: int) -> tuple:
        sample = self.dataset[index]
        frames = (sample["color_aug"] - self.mean) / self.std
        tgt, refs, K = frames[0], list(frames[1:]), sample["K"].float()
        extra: dict = {}
        if self.mode == "depth":
            if "depth_gt" not in sample:
                raise ValueError("val_mode='depth' needs a dataset with depth ground truth; use val_mode='photo'")
            items = (tgt, sample["depth_gt"][0])
            extra["K"] = K
        elif self.mode == "photo":
            items = (tgt, refs, K)
        else:
            items = (tgt, sample["pseudo_depth"], refs, K) if self.pseudo_depth else (tgt, refs, K)
            extra.update({key: sample[key] for key in ("plane_labels", "line_labels") if key in sample})
        return (*items, extra) if self.extras else items


class EpochSampler(DistributedSampler):
    """A shuffling ``DistributedSampler`` (one replica by default) that also sets the dataset's epoch.

    Lightning calls ``set_epoch`` on the training sampler before each epoch and leaves a
    ``DistributedSampler`` in place under DDP, so the readers' augmentation draws new flips and
    jitter every epoch, on every process, from ``(seed, epoch, index)``. The shuffle uses the
    sampler's own generator, never the global one.
    """

    def set_epoch(self, epoch: int) -> None:
        super().set_epoch(epoch)
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)


class _Prepare:
    """Run several ``prepare`` callables in order (picklable for DataLoader workers)."""

    def __init__(self, steps: Sequence[Callable[[dict], None]]) -> None:
        self.steps = list(steps)

    def __call__(self, sample: dict) -> None:
        for step in self.steps:
            step(sample)


class _PseudoDepth:
    def __init__(self, fn: Callable[[dict], torch.Tensor]) -> None:
        self.fn = fn

    def __call__(self, sample: dict) -> None:
        depth = torch.as_tensor(self.fn(sample)).float()
        sample["pseudo_depth"] = depth if depth.ndim == 3 else depth[None]


class DataModule(pl.LightningDataModule):
    """This package's datasets as sc_depth_pl batches, with PLNet's label maps.

    Args:
        dataset: ``"synthetic"``, ``"nyu"`` or ``"folder"`` (this package's readers of ``data``,
            :data:`~plnet_plugin.data.registry.TRAINING_READERS`), or a ``(train, val)`` pair of
            datasets returning this package's sample dicts. To keep sc_depth_pl's own loader, use
            its ``VideosDataModule``: :func:`~plnet_plugin.adapters.sc_depth.with_priors` then
            extracts the label maps every step.
        data: the dataset folder of a named ``dataset``.
        height, width: training size (sc_depth_pl's NYU size is 256x320).
        frames: clip length, 3 (sc_depth_pl's ``sequence_length``) or 5.
        batch_size, num_workers: of both loaders.
        frame_step: clip spacing (None: the reader's default).
        splits: ``(train split, val split)`` of a named dataset (None: its defaults).
        val_mode: sc_depth_pl's ``--val_mode``: ``"depth"`` (needs depth ground truth) or ``"photo"``.
        extras: append the dict of extras that :func:`~plnet_plugin.adapters.sc_depth.with_priors`
            reads to every batch: in training PLNet's label maps (``plane_labels``,
            ``line_labels``; from the cache of ``plnet priors DATA`` or computed on the sample,
            before augmentation, so flips move them with the images), in depth validation K.
            False: exactly sc_depth_pl's batches, for its unmodified classes (no label maps).
        pseudo_depth: for SC-DepthV3, ``pseudo_depth(sample) -> (1, H, W) or (H, W)`` depth of the
            target, called before augmentation; training batches are then
            ``(tgt, pseudo_depth, refs, K)``.
        augment: the training reader's augmentation (True: PLNet's flip + colour jitter).
        mean, std: normalisation of the images, sc_depth_pl's (0.45, 0.225).
        num_plane_sets, num_line_sets: passed to the ``PriorMaskSampler``.
        seed: augmentation and shuffling seed.

    Batches: training ``(tgt, refs, K, extras)`` (v3: ``(tgt, pseudo_depth, refs, K, extras)``),
    images normalised (B, 3, H, W), ``refs`` a list of F - 1 such tensors in the order of the
    reader's offsets (-k, +k), K (B, 3, 3) at (H, W), extras ``{"plane_labels", "line_labels"}``
    int64 (B, H, W); validation ``(tgt, depth (B, H, W), {"K": K})`` or ``(tgt, refs, K, {})``.

    Example::

        dm = DataModule("synthetic", data="data/synthetic", height=96, width=128, batch_size=4)
    """

    def __init__(
        self,
        dataset: str | tuple[Dataset, Dataset] = "synthetic",
        data=None,
        height: int = 256,
        width: int = 320,
        frames: int = 3,
        batch_size: int = 4,
        num_workers: int = 4,
        *,
        frame_step: int | None = None,
        splits: tuple[str | None, str | None] | None = None,
        val_mode: str = "depth",
        extras: bool = True,
        pseudo_depth: Callable[[dict], torch.Tensor] | None = None,
        augment: bool | AugmentConfig = True,
        mean: float = 0.45,
        std: float = 0.225,
        num_plane_sets: int = 512,
        num_line_sets: int = 128,
        seed: int = 0,
    ) -> None:
        super().__init__()
        if dataset is None:
            raise ValueError(
                "dataset=None: keep sc_depth_pl's own VideosDataModule(hparams) instead of this DataModule; "
                "with_priors extracts the label maps from its batches every step"
            )
        if not isinstance(dataset, str) and not (isinstance(dataset, Sequence) and len(dataset) == 2):
            raise ValueError(f"dataset must be a name or a (train, val) pair of datasets, got {type(dataset).__name__}")
        if val_mode not in VAL_MODES:
            raise ValueError(f"val_mode must be one of {VAL_MODES}, got {val_mode!r}")
        if int(batch_size) < 1 or int(num_workers) < 0:
            raise ValueError(f"need batch_size >= 1 and num_workers >= 0, got {batch_size}, {num_workers}")
        self.dataset, self.data = dataset, data
        self.height, self.width, self.frames = int(height), int(width), int(frames)
        self.batch_size, self.num_workers = int(batch_size), int(num_workers)
        self.frame_step, self.splits, self.val_mode = frame_step, splits, val_mode
        self.extras, self.pseudo_depth, self.augment = extras, pseudo_depth, augment
        self.mean, self.std = float(mean), float(std)
        self.num_plane_sets, self.num_line_sets, self.seed = num_plane_sets, num_line_sets, int(seed)
        self.train_dataset: SCDepthItems | None = None
        self.val_dataset: SCDepthItems | None = None

    def _prepare(self) -> Callable[[dict], None] | None:
        steps = []
        if self.extras:
            from plnet_plugin.priors.sampler import PriorMaskSampler

            steps.append(PriorMaskSampler(num_plane_sets=self.num_plane_sets, num_line_sets=self.num_line_sets))
        if self.pseudo_depth is not None:
            steps.append(_PseudoDepth(self.pseudo_depth))
        return _Prepare(steps) if steps else None

    def _named_datasets(self) -> tuple[Dataset, Dataset]:
        """The augmented train reader of a named dataset, with the label maps (and pseudo depth), and
        its plain val reader, without them."""
        entry = training_reader(self.dataset)
        if self.data is None:
            raise ValueError(f"dataset={self.dataset!r} needs data=, the dataset folder")
        train_split, val_split = self.splits if self.splits is not None else entry.splits
        options = ClipOptions(
            height=self.height, width=self.width, frames=self.frames, frame_step=self.frame_step,
            prepare=self._prepare(), seed=self.seed,
        )
        cls = entry.reader()
        validation = dataclasses.replace(options, prepare=None)   # validation uses neither labels nor pseudo depth
        return (cls(self.data, train_split, options=options, augment=self.augment),
                cls(self.data, val_split, options=validation))

    def setup(self, stage: str | None = None) -> None:
        if self.train_dataset is not None:
            return
        if isinstance(self.dataset, str):
            train, val = self._named_datasets()
        else:
            train, val = self.dataset
        pseudo = self.pseudo_depth is not None
        self.train_dataset = SCDepthItems(train, "train", self.mean, self.std, self.extras, pseudo)
        self.val_dataset = SCDepthItems(val, self.val_mode, self.mean, self.std, self.extras)

    def _loader(self, dataset: Dataset, sampler=None) -> DataLoader:
        trainer = self.trainer
        return DataLoader(
            dataset,
            batch_size=self.batch_size,
            sampler=sampler,
            shuffle=False if sampler is None else None,
            num_workers=self.num_workers,
            pin_memory=trainer is not None and trainer.strategy.root_device.type == "cuda",
        )

    def train_dataloader(self) -> DataLoader:
        self.setup("fit")
        trainer = self.trainer
        replicas, rank = (trainer.world_size, trainer.global_rank) if trainer is not None else (1, 0)
        sampler = EpochSampler(self.train_dataset, num_replicas=replicas, rank=rank, shuffle=True, seed=self.seed)
        return self._loader(self.train_dataset, sampler)

    def val_dataloader(self) -> DataLoader:
        self.setup("validate")
        return self._loader(self.val_dataset)
