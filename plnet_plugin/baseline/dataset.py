"""The training dataset of a :class:`~plnet_plugin.baseline.config.TrainConfig`.

``config.dataset`` names a reader of :mod:`plnet_plugin.data`; for ``synthetic`` without
``config.data`` the embedded synthetic set is generated on first use into
:func:`default_data_root` (by rank 0 under DDP, the other ranks waiting).
"""

from __future__ import annotations

import os
import sys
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
        root = default_data_root(config)
        on_main_first(lambda: render_default_set(root, config))  # cheap when the scenes exist
    return entry.reader()(root, entry.splits[0], options=options)


def render_default_set(root: Path, config: TrainConfig) -> None:
    """Render :data:`DEFAULT_SYNTHETIC` at the training resolution into ``root`` unless it is
    complete, saying first what it renders, where, and how many frames (the progress bar
    estimates the time left)."""
    from plnet_plugin.data.synthetic import DatasetMismatchError, plan_synthetic_dataset, write_synthetic_dataset
    from plnet_plugin.data.synthetic.writer import mismatch_message

    settings = {"height": config.height, "width": config.width, **DEFAULT_SYNTHETIC}
    plans = plan_synthetic_dataset(root, "train", **settings)
    mismatch = mismatch_message(plans)
    if mismatch is not None:
        raise DatasetMismatchError(f"{mismatch}; plnet train renders its synthetic set with fixed settings: delete "
                                   f"{root} or set PLNET_CACHE to another folder")
    todo = [plan for plan in plans if plan.action in ("render", "resume")]
    if todo:
        frames = sum(settings["frames"] - plan.done for plan in todo)
        print(f"rendering the synthetic training set once: {len(todo)} of {settings['scenes']} scenes x "
              f"{settings['frames']} frames at {settings['height']}x{settings['width']} ({frames} frames to render) "
              f"into {root} (set PLNET_CACHE to put it elsewhere; an interrupted render resumes); the bar "
              "estimates the time left", file=sys.stderr)
    write_synthetic_dataset(root, "train", **settings, progress=config.progress)
