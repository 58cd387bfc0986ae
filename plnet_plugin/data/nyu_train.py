"""NYU Depth V2 training video in the preprocessed layout PLNet (and P²Net) trained on.

Layout: one folder per scene of numbered 640x480 frames, ``.jpg`` colour and, where the
preprocessing kept it, a 16-bit ``.png`` depth (mm) with the same stem::

    <root>[/<split>]/<scene>/00055.jpg
                             00055.png        (optional)

Every frame is cropped by 16 px on each side (608x448, the white border of the Kinect
registration), then resized to the training size (288x384 by default). The intrinsics are the
Kinect colour camera's (:data:`NYU_INTRINSICS`, 640x480) with the principal point shifted by the
crop, then scaled: at 384x288 fx 327.70, fy 333.94, cx 195.53, cy 152.83.

Source frames are at ±10 raw frames (3 frames) or ±10, ±20 (5 frames), counted in frame
numbers, so gaps in the numbering are honoured. With a split file (``scene frame`` a line) only
the listed targets are used; without one every frame whose sources exist is a target.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from plnet_plugin.data.options import ClipOptions
from plnet_plugin.data.scene_frames import SceneFrames, frame_number, select_scenes
from plnet_plugin.data.sequence import FrameSequenceDataset

__all__ = ["NYU_BORDER", "NYU_INTRINSICS", "NYU_SIZE", "NYUDepthV2Train", "read_split_file"]

#: Kinect colour camera of NYU Depth V2 at 640x480 (pixels)
NYU_INTRINSICS = np.array([[518.8579, 0.0, 325.5824], [0.0, 519.4696, 253.7362], [0.0, 0.0, 1.0]])
#: (height, width) of the raw frames
NYU_SIZE = (480, 640)
#: pixels cropped from each side before resizing
NYU_BORDER = 16


def read_split_file(path: str | Path) -> dict[str, np.ndarray]:
    """Read a split file of ``scene frame`` lines (extra columns are ignored).

    Returns:
        scene name -> (M,) int64 frame numbers.
    """
    targets: dict[str, list[int]] = {}
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < 2 or not fields[1].lstrip("-").isdigit():
            raise ValueError(f"split file {path}, line {number}: expected 'scene frame', got {line!r}")
        targets.setdefault(fields[0], []).append(int(fields[1]))
    if not targets:
        raise ValueError(f"split file {path} lists no targets ('scene frame' lines)")
    return {scene: np.array(sorted(set(f)), dtype=np.int64) for scene, f in targets.items()}


_JPEG = (".jpg", ".jpeg")


def _has_frames(folder: Path) -> bool:
    return folder.is_dir() and any(p.suffix.lower() in _JPEG for p in folder.iterdir())


def _scene_frames(folder: Path, name: str, targets: np.ndarray | None) -> SceneFrames:
    rgb = {frame_number(p): p for p in folder.iterdir() if p.suffix.lower() in _JPEG}
    depth = {frame_number(p): p for p in folder.iterdir() if p.suffix.lower() == ".png"}
    keys = np.array(sorted(rgb), dtype=np.int64)
    return SceneFrames(
        name=name,
        keys=keys,
        rgb=tuple(rgb[int(k)] for k in keys),
        intrinsics=NYU_INTRINSICS,
        intrinsics_size=NYU_SIZE,
        depth=tuple(depth.get(int(k)) for k in keys) if depth else None,
        targets=targets,
    )


class NYUDepthV2Train(FrameSequenceDataset):
    """NYU Depth V2 training clips (PLNet's preprocessed layout), 16-px crop, PLNet defaults.

    Args:
        root: folder of scene folders (or of ``split`` sub-folders of them).
        split: sub-folder of ``root`` holding the scenes; ``None``: ``root`` itself.
        scenes: scene names to use (all when ``None``).
        split_file: text file of ``scene frame`` target lines; listed targets whose frames or
            sources are missing are dropped with a warning.
        options, fields: the :class:`~plnet_plugin.data.options.ClipOptions`; NYU's defaults:
            288x384 (paper), 3 frames (0, ±10; 5 frames: 0, ±10, ±20), ``frame_step`` 10 raw frames.

    Example:
        >>> ds = NYUDepthV2Train("nyu_train", split_file="splits/train.txt")   # doctest: +SKIP
        >>> ds[0]["K"]                                                          # doctest: +SKIP
        tensor([[327.7003,   0.0000, 195.5257],
                [  0.0000, 333.9447, 152.8304],
                [  0.0000,   0.0000,   1.0000]])
    """

    default_frame_step = 10
    default_size = (288, 384)

    def __init__(
        self,
        root: str | Path,
        split: str | None = None,
        scenes: Sequence[str] | None = None,
        split_file: str | Path | None = None,
        options: ClipOptions | None = None,
        **fields,
    ) -> None:
        self.root = Path(root)
        base = self.root if split is None else self.root / split
        if not base.is_dir():
            where = "root/split" if split else "root"
            raise ValueError(f"{where} must be a folder of scene folders, {base} does not exist")
        targets = None if split_file is None else read_split_file(split_file)
        if targets is not None:
            unknown = sorted(s for s in targets if not (base / s).is_dir())
            if unknown:
                raise ValueError(f"split_file {split_file} names scenes missing from {base}: {unknown[:5]}")
            names = sorted(targets)
        else:
            names = sorted(p.name for p in base.iterdir() if _has_frames(p))
        if not names:
            raise ValueError(f"no scene folders with .jpg frames in {base}")
        names = select_scenes(names, scenes, base)
        super().__init__(
            [_scene_frames(base / n, n, None if targets is None else targets[n]) for n in names],
            options,
            border=NYU_BORDER,
            **fields,
        )
        if targets is not None:
            listed = sum(len(targets[n]) for n in names)
            if len(self) < listed:
                warnings.warn(
                    f"{listed - len(self)} of {listed} targets in {split_file} lack a frame or a source "
                    f"frame at offsets {self.offsets} and are skipped",
                    stacklevel=2,
                )
