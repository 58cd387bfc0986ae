"""Readers of video sequences for self-supervised training, and the common sample pipeline.

:class:`FrameSequenceDataset` holds what every training reader shares: an index of target
frames whose source frames ``t + o`` (``o`` in ``offsets``) all exist, and the pipeline of
``__getitem__``: read -> border crop -> resize (intrinsics, ground-truth maps and 2-D lines
follow) -> ``prepare(sample)`` -> augmentation (flip mirrors K and every (H, W) map; colour
jitter goes to ``color_aug``). The readers differ only in how they find frames and
intrinsics (each builds :class:`~plnet_plugin.data.scene_frames.SceneFrames`):

* :class:`SequenceDataset` reads this on-disk layout (also written by the
  synthetic generator)::

      <root>/<split>/<scene>/rgb/000000.png      (or .jpg)
                            depth/000000.png    16-bit millimetres, 0 = invalid   (optional)
                            planes/000000.png   16-bit plane ids, 0 = not planar  (optional)
                            lines/000000.json   visible 3-D / 2-D segments        (optional)
                            intrinsics.txt      fx fy cx cy width height
                            poses.txt           camera-to-world, 12 or 16 numbers a line (optional)

* :class:`SyntheticIndoor` is that layout with the synthetic generator's defaults;
* ``NYUDepthV2Train`` (``nyu_train.py``) and ``FolderVideo`` (``folder.py``) read other layouts.

The returned sample dict is the one of ``docs/architecture.md``.

Example:
    >>> import tempfile
    >>> from plnet_plugin.data import write_synthetic_dataset
    >>> with tempfile.TemporaryDirectory() as root:
    ...     _ = write_synthetic_dataset(root, "train", scenes=1, frames=12, height=48, width=64, progress=False)
    ...     ds = SyntheticIndoor(root, height=24, width=32, augment=True)
    ...     sample = ds[0]
    >>> len(ds), ds.offsets
    (2, (-5, 5))
    >>> sample["color"].shape, sample["K"].shape, sample["depth_gt"].shape
    (torch.Size([3, 3, 24, 32]), torch.Size([3, 3]), torch.Size([1, 24, 32]))
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset, default_collate

from plnet_plugin.data.augment import AugmentConfig, SampleAugmentation, augmentation_generator
from plnet_plugin.data.options import ClipOptions, frame_offsets
from plnet_plugin.data.scene_frames import SceneFrames, find_layout_scene, read_intrinsics, read_poses, select_scenes
from plnet_plugin.geometry import scale_intrinsics
from plnet_plugin.images import read_png16, read_rgb, uint8_to_image

__all__ = [
    "ClipOptions",
    "FrameSequenceDataset",
    "SceneFrames",
    "SequenceDataset",
    "SyntheticIndoor",
    "collate_samples",
    "frame_offsets",
    "read_intrinsics",
    "read_poses",
]

#: depth PNGs store millimetres
DEPTH_PNG_SCALE = 1000.0
#: default spacing of SyntheticIndoor clips, in rendered frames, the same as ``plnet train``'s
#: synthetic preset: with the ``walk`` camera (30 frames/s, 0.8-1.2 m/s) k = 5 gives a median
#: 17 cm / 0.8 deg between t and t+k and 4.7 px of depth-dependent flow at 96x128
#: (``benchmarks/bench_parallax.py``, docs/synthetic.md).
SYNTHETIC_FRAME_STEP = 5


def collate_samples(batch: list[dict]) -> dict:
    """``default_collate`` for sample dicts that keeps the variable-length ``lines`` as a list.

    Use it as ``DataLoader(..., collate_fn=collate_samples)`` with ``frames=1`` readers that
    return ground-truth ``lines``; for training samples it equals ``default_collate``.
    """
    lines = [sample.pop("lines") for sample in batch if "lines" in sample]
    out = default_collate(batch)
    if lines:
        out["lines"] = lines
    return out


class _CropResize:
    """Border crop then resize of one frame size; applies to images, maps, K and 2-D points."""

    def __init__(self, size: tuple[int, int], border: int, out_size: tuple[int, int] | None) -> None:
        height, width = size
        if height <= 2 * border or width <= 2 * border:
            raise ValueError(f"border {border} leaves nothing of a {width}x{height} image")
        self.border = border
        self.stored = (height, width)
        self.cropped = (height - 2 * border, width - 2 * border)
        self.out = out_size or self.cropped
        self.scale = (self.out[1] / self.cropped[1], self.out[0] / self.cropped[0])  # (sx, sy)

    def image(self, array: np.ndarray, nearest: bool) -> np.ndarray:
        b = self.border
        array = array[b : array.shape[0] - b, b : array.shape[1] - b] if b else array
        if self.out == self.cropped:
            return array
        if nearest:
            interpolation = cv2.INTER_NEAREST_EXACT
        else:
            interpolation = cv2.INTER_AREA if self.out[0] < self.cropped[0] else cv2.INTER_LINEAR
        return cv2.resize(array, (self.out[1], self.out[0]), interpolation=interpolation)

    def points(self, uv: np.ndarray) -> np.ndarray:
        """Pixel coordinates (..., 2) in the stored frame -> in the output frame."""
        return (uv - self.border) * np.array(self.scale)

    def intrinsics(self, K: torch.Tensor) -> torch.Tensor:
        """K (3, 3) of the stored frame -> K of the output frame (crop shifts cx, cy; then scale)."""
        K = K.clone()
        K[:2, 2] -= self.border
        return scale_intrinsics(K, *self.scale)


class FrameSequenceDataset(Dataset):
    """Target frames with their source frames, read from a list of :class:`SceneFrames`.

    A target with frame number ``t`` is indexed only when every source ``t + o``
    (``o`` in :attr:`offsets`) exists in its scene (and, when the scene lists ``targets``,
    ``t`` is one of them).

    Args:
        scenes: the scenes, as found by a reader.
        options: the :class:`~plnet_plugin.data.options.ClipOptions` (output size, clip,
            augmentation, ``prepare``, seed); keyword ``fields`` replace single ones of it.
        border: pixels cropped from each side of the stored frames before resizing.

    A reader sets its own defaults with the class attributes ``default_frame_step`` (the k of a
    ``frame_step`` left ``None``) and ``default_size`` (the output size of a ``height``/``width``
    left ``None``; ``None``: the stored size).

    The sample dict holds ``color``, ``color_aug``, ``K``, ``offsets``, ``image_path``,
    ``index``, ``flipped`` and ``crop_box`` (int64 (4,): top, left, height, width of the
    region of the stored target frame the sample shows, before resizing: a ``prepare`` that
    reads full-frame maps, e.g. cached priors, crops them with it); ``depth_gt``,
    ``plane_gt``, ``line_gt`` (rasterised segments) and ``pose_gt`` (F, 4, 4)
    camera-to-world when the data has them (a scene lacking a file gives an all-zero, i.e.
    invalid, map); with ``frames=1`` also ``lines``: ``{"p2d": (L, 2, 2), "p3d": (L, 2, 3)}``
    float32 at the output resolution (batch those with :func:`collate_samples`).
    """

    default_frame_step: int = 1
    default_size: tuple[int, int] | None = None

    def __init__(
        self, scenes: Sequence[SceneFrames], options: ClipOptions | None = None, border: int = 0, **fields
    ) -> None:
        options = ClipOptions.of(options, **fields)
        if border < 0:
            raise ValueError(f"border must be >= 0, got {border}")
        self.options = options
        self.scenes = list(scenes)
        size = self.default_size if options.height is None else (int(options.height), int(options.width))
        self.size = None if size is None else tuple(size)
        self.frames = options.num_frames
        self.frame_step = self.default_frame_step if options.frame_step is None else int(options.frame_step)
        self.offsets = options.source_offsets(self.default_frame_step)
        self.prepare = options.prepare
        self.seed = int(options.seed)
        self.border = int(border)
        self.epoch = 0
        augment = options.augment
        if isinstance(augment, AugmentConfig):
            self.augmentation: SampleAugmentation | None = SampleAugmentation(augment)
        else:
            self.augmentation = SampleAugmentation() if augment else None
        self.has_depth = any(s.depth is not None for s in self.scenes)
        self.has_planes = any(s.planes is not None for s in self.scenes)
        self.has_lines = any(s.lines is not None for s in self.scenes)
        self.has_poses = any(s.poses is not None for s in self.scenes)
        if self.has_poses and not all(s.poses is not None for s in self.scenes):
            raise ValueError("poses.txt must be present in all scenes or in none")
        self._scene_ids, self._positions = self._build_index()

    def _build_index(self) -> tuple[np.ndarray, np.ndarray]:
        offsets = np.array(self.offsets, dtype=np.int64)
        scene_ids, positions = [], []
        for scene_id, scene in enumerate(self.scenes):
            keys = scene.keys
            if keys.size == 0:
                continue
            wanted = keys[:, None] + offsets[None, :]
            found = np.minimum(np.searchsorted(keys, wanted), keys.size - 1)
            ok = np.all(keys[found] == wanted, axis=1)
            if scene.targets is not None:
                ok &= np.isin(keys, scene.targets)
            rows = np.concatenate([np.arange(keys.size)[:, None], found], axis=1)[ok]
            positions.append(rows)
            scene_ids.append(np.full(len(rows), scene_id, dtype=np.int64))
        if not positions:
            return np.zeros(0, np.int64), np.zeros((0, 1 + offsets.size), np.int64)
        return np.concatenate(scene_ids), np.concatenate(positions)

    def __len__(self) -> int:
        return len(self._scene_ids)

    def set_epoch(self, epoch: int) -> None:
        """Set the epoch mixed into the augmentation seed; call before each epoch's iteration.

        DataLoader workers get a copy of the dataset when an epoch's iteration starts
        (``persistent_workers=False``, the default), so they see the new epoch.
        """
        if epoch < 0:
            raise ValueError(f"epoch must be >= 0, got {epoch}")
        self.epoch = int(epoch)

    def target(self, index: int) -> tuple[str, int]:
        """``(scene name, frame number)`` of the target frame of sample ``index``."""
        scene = self.scenes[self._scene_ids[index]]
        return scene.name, int(scene.keys[self._positions[index, 0]])

    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for a dataset of {len(self)} samples")
        index = int(index) % len(self)
        scene = self.scenes[self._scene_ids[index]]
        positions = self._positions[index]
        target = int(positions[0])
        rgb = [read_rgb(scene.rgb[p]) for p in positions]
        stored = rgb[0].shape[:2]
        if any(image.shape[:2] != stored for image in rgb):
            raise ValueError(f"scene {scene.name!r}: frames of one clip differ in size")
        geometry = _CropResize(stored, self.border, self.size)
        K = torch.from_numpy(scene.intrinsics)
        if scene.intrinsics_size is not None and scene.intrinsics_size != stored:
            K = _CropResize(scene.intrinsics_size, 0, stored).intrinsics(K)
        color = np.stack([geometry.image(image, nearest=False) for image in rgb])
        sample: dict = {
            "color": uint8_to_image(color),
            "K": geometry.intrinsics(K).float(),
            "offsets": torch.tensor(self.offsets, dtype=torch.int64),
            "crop_box": torch.tensor((self.border, self.border, *geometry.cropped), dtype=torch.int64),
            "image_path": str(scene.rgb[target]),
            "index": index,
            "flipped": False,
        }
        out_h, out_w = geometry.out
        if self.has_depth:
            depth = self._read_map(scene.depth, target, geometry)
            sample["depth_gt"] = torch.from_numpy(depth.astype(np.float32) / DEPTH_PNG_SCALE)[None]
        if self.has_planes:
            sample["plane_gt"] = torch.from_numpy(self._read_map(scene.planes, target, geometry).astype(np.int64))
        if self.has_lines:
            lines = self._read_lines(scene.lines, target, geometry)
            sample["line_gt"] = self._rasterize(lines["p2d"], out_h, out_w)
            if self.frames == 1:
                sample["lines"] = lines
        if self.has_poses:
            sample["pose_gt"] = torch.from_numpy(scene.poses[positions]).float()
        if self.prepare is not None:
            self.prepare(sample)
        if self.augmentation is not None:
            self.augmentation(sample, augmentation_generator(self.seed, self.epoch, index))
        else:
            sample["color_aug"] = sample["color"]
        return sample

    def _read_map(self, paths: tuple[Path | None, ...] | None, position: int, geometry: _CropResize) -> np.ndarray:
        path = None if paths is None else paths[position]
        if path is None:
            return np.zeros(geometry.out, dtype=np.uint16)
        array = read_png16(path)
        if array.shape != geometry.stored:
            raise ValueError(f"{path} is {array.shape[1]}x{array.shape[0]}, its RGB frame is "
                             f"{geometry.stored[1]}x{geometry.stored[0]}")
        return geometry.image(array, nearest=True)

    @staticmethod
    def _read_lines(paths: tuple[Path | None, ...] | None, position: int, geometry: _CropResize) -> dict:
        path = None if paths is None else paths[position]
        try:
            segments = json.loads(path.read_text())["segments"] if path is not None else []
            p2d = np.array([s["p2d"] for s in segments], dtype=np.float64).reshape(-1, 2, 2)
            p3d = np.array([s["p3d"] for s in segments], dtype=np.float64).reshape(-1, 2, 3)
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"line file {path} must hold {{'segments': [{{'p2d', 'p3d'}}, ...]}} "
                             f"({type(exc).__name__}: {exc})") from None
        return {
            "p2d": torch.from_numpy(geometry.points(p2d)).float(),
            "p3d": torch.from_numpy(p3d).float(),
        }

    @staticmethod
    def _rasterize(p2d: torch.Tensor, height: int, width: int) -> torch.Tensor:
        from plnet_plugin.priors.lines import rasterize_segments

        labels = rasterize_segments(p2d.reshape(-1, 4).numpy(), height, width, distance=1.0)
        return torch.as_tensor(np.asarray(labels), dtype=torch.int64)

    def __repr__(self) -> str:
        size = "stored size" if self.size is None else f"{self.size[0]}x{self.size[1]}"
        return (
            f"{type(self).__name__}({len(self)} samples from {len(self.scenes)} scenes, {size}, "
            f"offsets={self.offsets}, augment={self.augmentation is not None})"
        )


class SequenceDataset(FrameSequenceDataset):
    """Reader of the sequence layout ``<root>/<split>/<scene>/{rgb,depth,planes,lines}/...``.

    Frame numbers are the file stems (``000123.png`` is frame 123, the 124th line of
    ``poses.txt``); offsets are in frame numbers.

    Args:
        root: dataset folder.
        split: sub-folder of ``root`` holding the scenes (``"train"``, ``"test"``).
        scenes: names of the scenes to use (all when ``None``).
        options, fields: the :class:`~plnet_plugin.data.options.ClipOptions` (``height``,
            ``width``, ``frames``, ``frame_step``, ``offsets``, ``augment``, ``prepare``,
            ``seed``); default: the stored size, 3 frames at ``±1``.

    Example:
        >>> ds = SequenceDataset("data/synthetic", "test", frames=1)   # doctest: +SKIP
        >>> ds[0]["depth_gt"].shape                                     # doctest: +SKIP
        torch.Size([1, 240, 320])
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        scenes: Sequence[str] | None = None,
        options: ClipOptions | None = None,
        **fields,
    ) -> None:
        self.root = Path(root)
        self.split = split
        split_dir = self.root / split
        if not split_dir.is_dir():
            raise ValueError(f"root/split must be a folder of scenes, {split_dir} does not exist")
        # hidden folders are scenes being rendered (``.scene_0000.partial``, see plnet synth)
        names = sorted(p.name for p in split_dir.iterdir() if not p.name.startswith(".") and (p / "rgb").is_dir())
        if not names:
            raise ValueError(f"no scene folders with an rgb/ sub-folder in {split_dir}")
        names = select_scenes(names, scenes, split_dir)
        super().__init__([find_layout_scene(split_dir / n, n) for n in names], options, **fields)


class SyntheticIndoor(SequenceDataset):
    """The embedded synthetic indoor video (``plnet synth``), read as a :class:`SequenceDataset`.

    Same arguments as :class:`SequenceDataset`; the default ``frame_step`` is
    :data:`SYNTHETIC_FRAME_STEP`, the frame step of ``plnet train``'s synthetic preset.
    """

    default_frame_step = SYNTHETIC_FRAME_STEP
