"""The test set of a ``plnet eval --dataset`` choice, with the layout guessed from the folder for ``auto``."""

from __future__ import annotations

from pathlib import Path

from plnet_plugin.data.registry import eval_reader


def build_test_dataset(kind: str, data: str | Path, protocol: str | None = None, splits: str | Path | None = None):
    """The test set of a CLI ``--dataset`` choice and its default evaluation protocol.

    Args:
        kind: ``"nyu"`` (``nyu2_test`` folder), ``"nyu-mat"`` (labeled ``.mat``), ``"scannet"``
            (flat depth test files), ``"synthetic"`` (``<data>/test`` of ``plnet synth``) or
            ``"auto"`` (guessed from ``data``).
        data: dataset path.
        protocol: for NYU, ``"plnet"`` (default) or ``"p2net"``.
        splits: ``splits.mat`` for ``nyu-mat`` (default: ``splits.mat`` beside the ``.mat``).

    Returns:
        ``(dataset, protocol_name)``.
    """
    data = Path(data)
    if not data.exists():
        raise ValueError(f"--data {str(data)!r} does not exist")
    if kind == "auto":
        if data.suffix == ".mat":
            kind = "nyu-mat"
        elif (data / "nyu2_test").is_dir() or any(data.glob("*_colors.png")):
            kind = "nyu"
        elif any(data.glob("*_color_*.jpg")) or any(data.glob("*_color_*.png")):
            kind = "scannet"
        elif (data / "test").is_dir():
            kind = "synthetic"
        else:
            raise ValueError(f"--data {str(data)!r}: cannot tell the dataset layout (no nyu2_test/, *_colors.png, "
                             "*_color_*.jpg or test/ inside); pass --dataset")
    reader_protocol = protocol or "plnet"
    eval_protocol = "nyu" if reader_protocol == "plnet" else "nyu-p2net"
    if kind == "scannet-pose":
        raise ValueError("scannet-pose scores the pose network: use plnet_plugin.evaluation.pose")
    entry = eval_reader(kind)
    reader = entry.reader()
    if kind == "nyu":
        return reader(data, protocol=reader_protocol), eval_protocol
    if kind == "nyu-mat":
        return reader(data, splits or data.with_name("splits.mat"), protocol=reader_protocol), eval_protocol
    if kind == "scannet":
        return reader(data), "scannet"
    return reader(data, entry.splits[0], frames=1), "synthetic"
