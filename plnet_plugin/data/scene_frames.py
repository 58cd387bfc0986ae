"""The scenes of a sequence layout as found on disk: frame files, intrinsics, poses.

:class:`SceneFrames` is what every training reader hands to
:class:`~plnet_plugin.data.sequence.FrameSequenceDataset`: one scene's frame numbers and the
paths of its RGB frames and optional ground truth, with its intrinsics and poses.
:func:`find_layout_scene` builds one from a scene folder of the sequence layout
(docs/datasets.md); :func:`read_intrinsics`, :func:`read_poses` and :func:`frame_number` read
the files that every layout shares.

Example:
    >>> import tempfile
    >>> from plnet_plugin.data import write_synthetic_dataset
    >>> with tempfile.TemporaryDirectory() as root:
    ...     _ = write_synthetic_dataset(root, "train", scenes=1, frames=4, height=24, width=32, progress=False)
    ...     scene = find_layout_scene(Path(root) / "train" / "scene_0000", "scene_0000")
    >>> scene.keys.tolist(), scene.intrinsics.shape, scene.poses.shape
    ([0, 1, 2, 3], (3, 3), (4, 4, 4))
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plnet_plugin.validation import read_numbers

__all__ = [
    "RGB_EXTENSIONS",
    "SceneFrames",
    "find_layout_scene",
    "frame_number",
    "read_intrinsics",
    "read_poses",
    "select_scenes",
]

#: file extensions of RGB frames, in order of preference
RGB_EXTENSIONS = (".png", ".jpg", ".jpeg")

_TRAILING_INT = re.compile(r"(\d+)$")


@dataclass(frozen=True)
class SceneFrames:
    """The frames of one scene (video sequence) as found on disk.

    Attributes:
        name: scene name (relative folder).
        keys: (N,) int64, strictly increasing frame numbers; offsets are added to these.
        rgb: N paths of the RGB frames, in the order of ``keys``.
        intrinsics: (3, 3) float64 K in pixels at ``intrinsics_size``.
        intrinsics_size: (height, width) that K refers to; ``None``: the frames' own size.
        depth: N paths (or ``None`` where missing) of 16-bit depth PNGs in mm; ``None``: no depth.
        planes: N paths (or ``None``) of 16-bit plane-id PNGs; ``None``: no plane ground truth.
        lines: N paths (or ``None``) of line JSON files; ``None``: no line ground truth.
        poses: (N, 4, 4) float64 camera-to-world poses; ``None``: no poses.
        targets: frame numbers allowed as targets (a split file's); ``None``: all.
    """

    name: str
    keys: np.ndarray
    rgb: tuple[Path, ...]
    intrinsics: np.ndarray
    intrinsics_size: tuple[int, int] | None = None
    depth: tuple[Path | None, ...] | None = None
    planes: tuple[Path | None, ...] | None = None
    lines: tuple[Path | None, ...] | None = None
    poses: np.ndarray | None = None
    targets: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.rgb)
        if self.keys.shape != (n,) or (n > 1 and not np.all(np.diff(self.keys) > 0)):
            raise ValueError(f"scene {self.name!r}: keys must be ({n},) strictly increasing, got {self.keys.shape}")
        for field in ("depth", "planes", "lines"):
            paths = getattr(self, field)
            if paths is not None and len(paths) != n:
                raise ValueError(f"scene {self.name!r}: {field} must list {n} entries, got {len(paths)}")
        if self.poses is not None and self.poses.shape != (n, 4, 4):
            raise ValueError(f"scene {self.name!r}: poses must be ({n}, 4, 4), got {self.poses.shape}")
        if self.intrinsics.shape != (3, 3):
            raise ValueError(f"scene {self.name!r}: intrinsics must be (3, 3), got {self.intrinsics.shape}")


def read_intrinsics(path: str | Path) -> tuple[np.ndarray, tuple[int, int] | None]:
    """Read an intrinsics file: ``fx fy cx cy width height``, ``fx fy cx cy``, or a 3x3 matrix.

    Args:
        path: text file with 6, 4 or 9 whitespace-separated numbers (pixels).

    Returns:
        ``(K, size)``: K (3, 3) float64 and the (height, width) it refers to, or ``None`` when
        the file gives no size (then K is taken at the frames' own size).
    """
    values = read_numbers(path, "intrinsics file")
    if values.size == 9:
        K = values.reshape(3, 3)
        if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0.0:
            raise ValueError(f"intrinsics file {path}: a 3x3 matrix must have rows (fx s cx) (0 fy cy) (0 0 1)")
        return K, None
    if values.size not in (4, 6):
        raise ValueError(
            f"intrinsics file {path}: expected 'fx fy cx cy width height', 'fx fy cx cy' or 9 numbers, "
            f"got {values.size} numbers"
        )
    fx, fy, cx, cy = values[:4]
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    size = (int(values[5]), int(values[4])) if values.size == 6 else None
    return K, size


def read_poses(path: str | Path) -> np.ndarray:
    """Read ``poses.txt``: one camera-to-world pose a line, 12 (3x4) or 16 (4x4) numbers, row-major.

    Returns:
        (N, 4, 4) float64.
    """
    rows = [line.split() for line in Path(path).read_text().splitlines() if line.strip()]
    if not rows or any(len(r) not in (12, 16) for r in rows):
        lengths = sorted({len(r) for r in rows})
        raise ValueError(f"poses file {path}: every line must hold 12 or 16 numbers, got lengths {lengths}")
    values = read_numbers(path, "poses file")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    start = 0
    for pose, row in zip(poses, rows):
        pose[: len(row) // 4] = values[start : start + len(row)].reshape(-1, 4)
        start += len(row)
    return poses


def frame_number(path: Path) -> int:
    """The trailing integer of a file's stem (``000042.png`` -> 42, ``rgb_00042.jpg`` -> 42)."""
    match = _TRAILING_INT.search(path.stem)
    if match is None:
        raise ValueError(f"frame file {path} has no frame number at the end of its name")
    return int(match.group(1))




def _stem_index(folder: Path, suffix: str) -> dict[int, Path]:
    if not folder.is_dir():
        return {}
    return {frame_number(p): p for p in folder.iterdir() if p.suffix.lower() == suffix}


def _optional_paths(folder: Path, suffix: str, keys: np.ndarray) -> tuple[Path | None, ...] | None:
    found = _stem_index(folder, suffix)
    if not found:
        return None
    return tuple(found.get(int(k)) for k in keys)


def find_layout_scene(folder: Path, name: str) -> SceneFrames:
    """Read one scene folder of the design layout (``rgb/``, ``intrinsics.txt``, optional rest)."""
    rgb_dir = folder / "rgb"
    frames = {frame_number(p): p for p in rgb_dir.iterdir() if p.suffix.lower() in RGB_EXTENSIONS}
    if not frames:
        raise ValueError(f"scene {folder}: no {'/'.join(RGB_EXTENSIONS)} frames in {rgb_dir}")
    keys = np.array(sorted(frames), dtype=np.int64)
    if not (folder / "intrinsics.txt").is_file():
        raise ValueError(f"scene {folder}: intrinsics.txt is missing")
    K, size = read_intrinsics(folder / "intrinsics.txt")
    poses = None
    if (folder / "poses.txt").is_file():
        all_poses = read_poses(folder / "poses.txt")
        if keys[-1] >= len(all_poses):
            raise ValueError(f"scene {folder}: poses.txt has {len(all_poses)} lines, frame {keys[-1]} needs more")
        poses = all_poses[keys]
    return SceneFrames(
        name=name,
        keys=keys,
        rgb=tuple(frames[int(k)] for k in keys),
        intrinsics=K,
        intrinsics_size=size,
        depth=_optional_paths(folder / "depth", ".png", keys),
        planes=_optional_paths(folder / "planes", ".png", keys),
        lines=_optional_paths(folder / "lines", ".json", keys),
        poses=poses,
    )


def select_scenes(names: list[str], scenes: Sequence[str] | None, where: Path) -> list[str]:
    """Keep the scene names listed in ``scenes`` (all when ``None``); unknown names are an error."""
    if scenes is None:
        return names
    missing = sorted(set(scenes) - set(names))
    if missing:
        raise ValueError(f"scenes {missing} not found in {where}")
    return [n for n in names if n in set(scenes)]
