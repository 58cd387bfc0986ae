"""ScanNet test sets of the transfer experiment (PLNet Tab. 4, P²Net's protocol).

:class:`ScanNetDepthTest` reads the 533-image depth test set as flat files::

    <root>/<scene>_color_<idx>.jpg     8-bit RGB (any size; K is scaled to it)
    <root>/<scene>_depth_<idx>.png     16-bit depth in millimetres, 0 = invalid

with one pinhole camera for all images, fx 1161.75, fy 1169.11, cx 658.042, cy 486.467 at
1296x968 (:data:`SCANNET_INTRINSICS`). Ground truth stays at its stored resolution; evaluate with
``min_depth=0.1, max_depth=10`` and median scaling (:data:`SCANNET_DEPTH_RANGE`).

:class:`ScanNetPoseTest` reads frame pairs for relative-pose evaluation, in the folder layout of
ScanNet's own frame export::

    <root>/pairs.txt                     one pair a line: "<scene> <frame_1> <frame_2>"
    <root>/<scene>/color/<frame>.jpg     (or .png)
    <root>/<scene>/pose/<frame>.txt      4x4 camera-to-world matrix
    <root>/<scene>/intrinsic/intrinsic_color.txt   optional 4x4 or 3x3 K at the colour size

Each sample holds both frames and the ground-truth relative pose inv(P_2) P_1, which maps points
of camera 1 into camera 2 (score it with :func:`plnet_plugin.metrics.pose_errors`).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from plnet_plugin.geometry import scale_intrinsics
from plnet_plugin.images import read_png16, read_rgb, uint8_to_image
from plnet_plugin.validation import read_numbers

__all__ = ["SCANNET_DEPTH_RANGE", "SCANNET_INTRINSICS", "SCANNET_SIZE", "ScanNetDepthTest", "ScanNetPoseTest"]

#: colour camera shared by the depth test images, pixels at SCANNET_SIZE
SCANNET_INTRINSICS = np.array([[1161.75, 0.0, 658.042], [0.0, 1169.11, 486.467], [0.0, 0.0, 1.0]])
#: (height, width) the intrinsics refer to
SCANNET_SIZE = (968, 1296)
#: valid ground truth and clamp of the scaled prediction, metres
SCANNET_DEPTH_RANGE = (0.1, 10.0)

_COLOR = re.compile(r"^(?P<scene>.+)_color_(?P<idx>\d+)\.(?:jpg|jpeg|png)$", re.IGNORECASE)


def _image_tensor(rgb: np.ndarray) -> torch.Tensor:
    return uint8_to_image(rgb)


def _scaled_K(K: np.ndarray, size: tuple[int, int], height: int, width: int) -> torch.Tensor:
    return scale_intrinsics(torch.from_numpy(K).float(), width / size[1], height / size[0])


class ScanNetDepthTest(Dataset):
    """ScanNet depth test images (flat ``<scene>_color_<idx>.jpg`` / ``<scene>_depth_<idx>.png``).

    Args:
        root: the folder holding the files.
        depth_scale: stored depth units per metre (1000: millimetres).
        prepare: optional callable on each finished sample.

    Returns samples with ``color`` (1, 3, H, W), ``K`` (3, 3) at the colour resolution,
    ``depth_gt`` (1, H_d, W_d) metres, ``eval_mask`` (all True; validity comes from the depth
    range), ``image_path``, ``index`` and ``name`` (``"<scene>_<idx>"``).

    Example:
        >>> ds = ScanNetDepthTest("data/scannet_test")   # doctest: +SKIP
        >>> len(ds)                                      # doctest: +SKIP
        533
    """

    def __init__(self, root: str | Path, depth_scale: float = 1000.0, prepare=None) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise ValueError(f"root {self.root} is not a folder")
        if not depth_scale > 0:
            raise ValueError(f"depth_scale must be positive, got {depth_scale}")
        if prepare is not None and not callable(prepare):
            raise ValueError(f"prepare must be callable or None, got {type(prepare).__name__}")
        entries = []
        for path in sorted(self.root.iterdir()):
            match = _COLOR.match(path.name)
            if match is None:
                continue
            depth = path.with_name(f"{match['scene']}_depth_{match['idx']}.png")
            if not depth.is_file():
                raise ValueError(f"root {self.root}: {path.name} has no {depth.name}")
            entries.append((path, depth, f"{match['scene']}_{match['idx']}"))
        if not entries:
            raise ValueError(f"root {self.root}: no <scene>_color_<idx>.jpg files found")
        self.entries = entries
        self.depth_scale = float(depth_scale)
        self.prepare = prepare

    def __len__(self) -> int:
        return len(self.entries)

    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} test images")
        index = int(index) % len(self)
        color_path, depth_path, name = self.entries[index]
        rgb = read_rgb(color_path)
        depth = read_png16(depth_path).astype(np.float32) / self.depth_scale
        height, width = rgb.shape[:2]
        sample = {
            "color": _image_tensor(rgb)[None],
            "K": _scaled_K(SCANNET_INTRINSICS, SCANNET_SIZE, height, width),
            "depth_gt": torch.from_numpy(depth)[None],
            "eval_mask": torch.ones(1, *depth.shape, dtype=torch.bool),
            "image_path": str(color_path),
            "index": index,
            "name": name,
        }
        if self.prepare is not None:
            self.prepare(sample)
        return sample


def _read_matrix(path: Path) -> np.ndarray:
    values = read_numbers(path, "matrix file")
    if values.size == 16:
        return values.reshape(4, 4)
    if values.size == 9:
        return values.reshape(3, 3)
    raise ValueError(f"{path}: expected a 4x4 or 3x3 matrix, got {values.size} numbers")


class ScanNetPoseTest(Dataset):
    """ScanNet frame pairs with ground-truth relative poses (layout in the module docstring).

    Args:
        root: the folder holding ``pairs.txt`` and the scene folders.
        pairs_file: name of the pair list inside ``root``.

    Samples: ``color`` (2, 3, H, W) (frame 1, frame 2), ``K`` (3, 3) at (H, W) (the scene's
    ``intrinsic_color.txt`` scaled to the image, else :data:`SCANNET_INTRINSICS` scaled),
    ``pose_gt`` float64 (4, 4) = inv(P_2) P_1, ``index``, ``name`` (``"<scene> <f1> <f2>"``).

    Example:
        >>> ds = ScanNetPoseTest("data/scannet_pose")   # doctest: +SKIP
        >>> ds[0]["pose_gt"].shape                      # doctest: +SKIP
        torch.Size([4, 4])
    """

    def __init__(self, root: str | Path, pairs_file: str = "pairs.txt") -> None:
        self.root = Path(root)
        pairs_path = self.root / pairs_file
        if not pairs_path.is_file():
            raise ValueError(f"root {self.root}: {pairs_file} is missing")
        pairs = []
        for number, line in enumerate(pairs_path.read_text().splitlines(), start=1):
            fields = line.split()
            if not fields:
                continue
            if len(fields) != 3:
                raise ValueError(f"{pairs_path}, line {number}: expected '<scene> <frame_1> <frame_2>', got {line!r}")
            pairs.append((fields[0], fields[1], fields[2]))
        if not pairs:
            raise ValueError(f"{pairs_path} lists no pairs")
        self.pairs = pairs

    def __len__(self) -> int:
        return len(self.pairs)

    def _color_path(self, scene: str, frame: str) -> Path:
        for suffix in (".jpg", ".png", ".jpeg"):
            path = self.root / scene / "color" / f"{frame}{suffix}"
            if path.is_file():
                return path
        raise ValueError(f"{self.root / scene / 'color'}: no image for frame {frame}")

    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} pairs")
        index = int(index) % len(self)
        scene, first, second = self.pairs[index]
        rgb = [read_rgb(self._color_path(scene, frame)) for frame in (first, second)]
        if rgb[0].shape != rgb[1].shape:
            raise ValueError(f"pair {scene} {first} {second}: frames differ in size")
        poses = [_read_matrix(self.root / scene / "pose" / f"{frame}.txt") for frame in (first, second)]
        if any(p.shape != (4, 4) or not np.isfinite(p).all() for p in poses):
            raise ValueError(f"pair {scene} {first} {second}: poses must be finite 4x4 matrices")
        height, width = rgb[0].shape[:2]
        intrinsic = self.root / scene / "intrinsic" / "intrinsic_color.txt"
        if intrinsic.is_file():
            # ScanNet's intrinsic_color.txt refers to the exported colour frames, i.e. these images
            K = torch.from_numpy(_read_matrix(intrinsic)[:3, :3].copy()).float()
        else:
            K = _scaled_K(SCANNET_INTRINSICS, SCANNET_SIZE, height, width)
        return {
            "color": torch.stack([_image_tensor(image) for image in rgb]),
            "K": K,
            "pose_gt": torch.from_numpy(np.linalg.solve(poses[1], poses[0])),
            "index": index,
            "name": f"{scene} {first} {second}",
        }
