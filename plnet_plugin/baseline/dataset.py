"""The training dataset of a :class:`~plnet_plugin.baseline.config.TrainConfig`.

``config.dataset`` names a reader of :mod:`plnet_plugin.data`; for ``synthetic`` without
``config.data`` the embedded synthetic set is generated on first use into
:func:`default_data_root` (by rank 0 under DDP, the other ranks waiting).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from torch.utils.data import Dataset

from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.runtime import on_main_first


def default_data_root(config: TrainConfig) -> Path:
    """Where ``plnet train`` keeps the generated synthetic set: ``$PLNET_CACHE`` or ``~/.cache/plnet_plugin``."""
    cache = Path(os.environ.get("PLNET_CACHE", Path.home() / ".cache" / "plnet_plugin"))
    return cache / "synthetic" / "default"


def build_dataset(config: TrainConfig, prepare: Callable[[dict], None] | None) -> Dataset:
    """The training dataset of ``config.dataset`` (readers of :mod:`plnet_plugin.data`).

    For ``synthetic`` without ``config.data`` the embedded synthetic set is generated on first use
    into :func:`default_data_root`.
    """
    from plnet_plugin import data

    kwargs = {
        "height": config.height, "width": config.width, "frames": config.frames, "augment": config.augment,
        "prepare": prepare, "seed": config.seed,
    }
    if config.frame_step is not None:
        kwargs["frame_step"] = config.frame_step
    if config.dataset == "synthetic":
        root = Path(config.data) if config.data else default_data_root(config)
        if config.data is None:
            on_main_first(lambda: data.write_synthetic_dataset(root, "train"))  # cheap when the scenes exist
        return data.SyntheticIndoor(root, "train", **kwargs)
    if config.data is None:
        raise ValueError(f"--data is required for dataset {config.dataset!r}")
    reader = {"nyu": data.NYUDepthV2Train, "folder": data.FolderVideo}[config.dataset]
    return reader(config.data, **kwargs)
