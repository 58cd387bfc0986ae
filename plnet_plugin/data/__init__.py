"""Datasets: the embedded synthetic indoor video generator and readers for real layouts.

Public names are imported lazily, so ``from plnet_plugin.data import SyntheticScene`` does not
import the readers and vice versa.
"""

from __future__ import annotations

from plnet_plugin.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "SyntheticScene": "plnet_plugin.data.synthetic",
    "write_synthetic_dataset": "plnet_plugin.data.synthetic",
    "SequenceDataset": "plnet_plugin.data.sequence",
    "collate_samples": "plnet_plugin.data.sequence",
    "AugmentConfig": "plnet_plugin.data.augment",
    "ClipOptions": "plnet_plugin.data.options",
    "SyntheticIndoor": "plnet_plugin.data.sequence",
    "NYUDepthV2Train": "plnet_plugin.data.nyu_train",
    "FolderVideo": "plnet_plugin.data.folder",
    "NYUDepthV2Test": "plnet_plugin.data.nyu_test",
    "NYUDepthV2Mat": "plnet_plugin.data.nyu_test",
    "ScanNetDepthTest": "plnet_plugin.data.scannet",
    "ScanNetPoseTest": "plnet_plugin.data.scannet",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
