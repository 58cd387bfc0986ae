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


#: the synthetic train split ``plnet train`` renders when no ``--data`` is given, at the training
#: resolution (the same rooms, frames and camera as ``plnet ablate``'s train split)
DEFAULT_SYNTHETIC = {"scenes": 8, "frames": 120, "camera": "walk"}


def default_data_root(config: TrainConfig) -> Path:
    """Where ``plnet train`` keeps the generated synthetic set: ``$PLNET_CACHE`` or
    ``~/.cache/plnet_plugin``, then ``synthetic/<camera>-<height>x<width>``."""
    cache = Path(os.environ.get("PLNET_CACHE", Path.home() / ".cache" / "plnet_plugin"))
    return cache / "synthetic" / f"{DEFAULT_SYNTHETIC['camera']}-{config.height}x{config.width}"


def build_dataset(config: TrainConfig, prepare: Callable[[dict], None] | None) -> Dataset:
    """The training dataset of ``config.dataset``: its reader of
    :data:`~plnet_plugin.data.registry.TRAINING_READERS` on its train split.

    For ``synthetic`` without ``config.data`` the embedded synthetic set is generated on first use
    into :func:`default_data_root`. ``frame_step`` left ``None`` is the reader's default.
    """
    from plnet_plugin.data.options import ClipOptions
    from plnet_plugin.data.registry import training_reader

    entry = training_reader(config.dataset)
    options = ClipOptions(height=config.height, width=config.width, frames=config.frames, frame_step=config.frame_step,
                          augment=config.augment, prepare=prepare, seed=config.seed)
    root = config.data
    if root is None:
        if config.dataset != "synthetic":
            raise ValueError(f"--data is required for dataset {config.dataset!r}")
        from plnet_plugin.data import write_synthetic_dataset

        root = default_data_root(config)
        on_main_first(lambda: write_synthetic_dataset(  # cheap when the scenes exist
            root, "train", height=config.height, width=config.width, **DEFAULT_SYNTHETIC))
    return entry.reader()(root, entry.splits[0], options=options)
