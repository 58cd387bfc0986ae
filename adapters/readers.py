"""This package's training readers by name, for the adapters that feed external frameworks."""

from __future__ import annotations

from collections.abc import Callable

from torch.utils.data import Dataset

from plnet_plugin.data.augment import AugmentConfig

#: ``dataset=`` names -> (class in :mod:`plnet_plugin.data`, default train split, default val split)
DATASETS: dict[str, tuple[str, str | None, str | None]] = {
    "synthetic": ("SyntheticIndoor", "train", "test"),
    "nyu": ("NYUDepthV2Train", None, None),
    "folder": ("FolderVideo", None, None),
}


def build_datasets(
    name: str,
    data,
    height: int,
    width: int,
    frames: int,
    prepare: Callable[[dict], None] | None = None,
    frame_step: int | None = None,
    splits: tuple[str | None, str | None] | None = None,
    seed: int = 0,
    augment: bool | AugmentConfig = True,
) -> tuple[Dataset, Dataset]:
    """The (augmented train, un-augmented val) readers of a named dataset folder.

    Args:
        name: a key of :data:`DATASETS`: ``"synthetic"`` (``SyntheticIndoor``, splits train/test),
            ``"nyu"`` (``NYUDepthV2Train``) or ``"folder"`` (``FolderVideo``); the last two read the
            same folder for both unless ``splits`` says otherwise.
        data: the dataset folder.
        height, width: output size; frames: clip length (3 or 5).
        prepare: the readers' ``prepare`` callable (e.g. a ``PriorMaskSampler``), or None.
        frame_step: clip spacing (None: the reader's default).
        splits: ``(train split, val split)`` sub-folders (None: the defaults above).
        seed: augmentation seed; augment: the training reader's augmentation.
    """
    from plnet_plugin import data as pp_data

    if name not in DATASETS:
        raise ValueError(f"dataset must be one of {sorted(DATASETS)} or a (train, val) pair of datasets, got {name!r}")
    if data is None:
        raise ValueError(f"dataset={name!r} needs data=, the dataset folder")
    class_name, train_split, val_split = DATASETS[name]
    train_split, val_split = splits if splits is not None else (train_split, val_split)
    common = dict(height=height, width=width, frames=frames, prepare=prepare, seed=seed)
    if frame_step is not None:
        common["frame_step"] = frame_step
    cls = getattr(pp_data, class_name)
    return cls(data, train_split, augment=augment, **common), cls(data, val_split, augment=False, **common)
