"""Dataset names -> readers: the one table behind ``--dataset``, ``md2.attach(dataset=...)`` and ``plnet eval``.

:data:`TRAINING_READERS` names the training readers (``plnet train --dataset``, the Monodepth2
adapter's ``dataset=``) with their default train and validation splits; :data:`EVAL_READERS`
names the test-set readers of ``plnet eval --dataset``. A reader's module is imported only when
its class is asked for, so importing this table (e.g. for the CLI choices) is cheap.

Example:
    >>> sorted(TRAINING_READERS)
    ['folder', 'nyu', 'synthetic']
    >>> training_reader("synthetic").reader().__name__, TRAINING_READERS["synthetic"].splits
    ('SyntheticIndoor', ('train', 'test'))
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

__all__ = ["EVAL_READERS", "TRAINING_READERS", "Reader", "eval_reader", "training_reader"]


@dataclass(frozen=True)
class Reader:
    """A reader class of :mod:`plnet_plugin.data` and the splits it reads by default.

    Attributes:
        module, name: where the class lives (imported by :meth:`reader`).
        splits: (train split, validation split) sub-folders; ``None``: the root itself / none.
    """

    module: str
    name: str
    splits: tuple[str | None, str | None] = (None, None)

    def reader(self) -> type:
        """The reader class."""
        return getattr(importlib.import_module(self.module), self.name)


#: training readers (clips of frames with source frames)
TRAINING_READERS: dict[str, Reader] = {
    "synthetic": Reader("plnet_plugin.data.sequence", "SyntheticIndoor", ("train", "test")),
    "nyu": Reader("plnet_plugin.data.nyu_train", "NYUDepthV2Train"),
    "folder": Reader("plnet_plugin.data.folder", "FolderVideo"),
}

#: test-set readers of ``plnet eval --dataset`` (the synthetic test split is read frame by frame)
EVAL_READERS: dict[str, Reader] = {
    "nyu": Reader("plnet_plugin.data.nyu_test", "NYUDepthV2Test"),
    "nyu-mat": Reader("plnet_plugin.data.nyu_test", "NYUDepthV2Mat"),
    "scannet": Reader("plnet_plugin.data.scannet", "ScanNetDepthTest"),
    "scannet-pose": Reader("plnet_plugin.data.scannet", "ScanNetPoseTest"),
    "synthetic": Reader("plnet_plugin.data.sequence", "SequenceDataset", ("test", None)),
}


def _lookup(table: dict[str, Reader], name: str, what: str) -> Reader:
    if name not in table:
        raise ValueError(f"{what} must be one of {sorted(table)}, got {name!r}")
    return table[name]


def training_reader(name: str) -> Reader:
    """The :data:`TRAINING_READERS` entry of ``name`` (ValueError naming the choices otherwise)."""
    return _lookup(TRAINING_READERS, name, "dataset")


def eval_reader(name: str) -> Reader:
    """The :data:`EVAL_READERS` entry of ``name`` (ValueError naming the choices otherwise)."""
    return _lookup(EVAL_READERS, name, "evaluation dataset")
