"""Any folder of video frames (or folder of such folders) as self-supervised training clips.

Frames are the ``.png``/``.jpg``/``.jpeg`` files of a folder sorted by name; frame offsets
count positions in that order. A folder holding frames is one sequence; a folder holding only
sub-folders is a set of sequences (one level deep). The intrinsics come from a text file
``fx fy cx cy width height`` (or ``fx fy cx cy`` / a 3x3 matrix, both at the frames' own size):
the ``intrinsics`` argument, else ``intrinsics.txt`` in the sequence folder, else in ``root``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from plnet_plugin.data.options import ClipOptions
from plnet_plugin.data.scene_frames import RGB_EXTENSIONS, SceneFrames, read_intrinsics, select_scenes
from plnet_plugin.data.sequence import FrameSequenceDataset

__all__ = ["FolderVideo"]


def _frames(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in RGB_EXTENSIONS)


class FolderVideo(FrameSequenceDataset):
    """Clips from a folder of video frames sorted by name, with an intrinsics file.

    Args:
        root: folder of frames, or folder of sequence folders.
        split: sub-folder of ``root`` to read; ``None``: ``root`` itself.
        scenes: names of the sequence sub-folders to use (all when ``None``); the sequence of a
            flat folder is named ``"."``.
        intrinsics: intrinsics file for all sequences (default: ``intrinsics.txt`` found next
            to the frames or in ``root``).
        options, fields: the :class:`~plnet_plugin.data.options.ClipOptions`; frame numbers are
            positions in the sorted folder (``frame_step`` 1 by default).

    Example:
        >>> ds = FolderVideo("my_video/", height=192, width=256, frame_step=5)   # doctest: +SKIP
    """

    def __init__(
        self,
        root: str | Path,
        split: str | None = None,
        scenes: Sequence[str] | None = None,
        intrinsics: str | Path | None = None,
        options: ClipOptions | None = None,
        **fields,
    ) -> None:
        self.root = Path(root)
        base = self.root if split is None else self.root / split
        if not base.is_dir():
            raise ValueError(f"root must be a folder of frames or of frame folders, {base} does not exist")
        if _frames(base):
            folders = {".": base}
        else:
            folders = {p.name: p for p in sorted(base.iterdir()) if p.is_dir() and _frames(p)}
        if not folders:
            raise ValueError(f"no {'/'.join(RGB_EXTENSIONS)} frames in {base} or its sub-folders")
        names = select_scenes(list(folders), scenes, base)
        super().__init__([self._scene(folders[n], n, base, intrinsics) for n in names], options, **fields)

    @staticmethod
    def _scene(folder: Path, name: str, base: Path, intrinsics: str | Path | None) -> SceneFrames:
        if intrinsics is None:
            candidates = [folder / "intrinsics.txt", base / "intrinsics.txt"]
            found = [c for c in candidates if c.is_file()]
            if not found:
                raise ValueError(
                    f"no intrinsics for {folder}: pass intrinsics=FILE or put intrinsics.txt "
                    f"('fx fy cx cy width height') in {folder} or {base}"
                )
            intrinsics = found[0]
        K, size = read_intrinsics(intrinsics)
        rgb = _frames(folder)
        return SceneFrames(
            name=name,
            keys=np.arange(len(rgb), dtype=np.int64),
            rgb=tuple(rgb),
            intrinsics=K,
            intrinsics_size=size,
        )
