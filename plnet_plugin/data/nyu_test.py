"""The 654-image NYU Depth V2 test set, in the preprocessed layout and from the official labeled ``.mat``.

Two readers return the same evaluation samples:

* :class:`NYUDepthV2Test` reads the preprocessed layout ``nyu2_test/%05d_colors.png`` (8-bit RGB,
  640x480) + ``%05d_depth.png`` (16-bit, millimetres by default, 0 = invalid);
* :class:`NYUDepthV2Mat` reads ``nyu_depth_v2_labeled.mat`` (MATLAB v7.3 = HDF5, via h5py) with the
  test indices (``testNdxs``, 1-based) of the official ``splits.mat``. HDF5 stores the MATLAB arrays
  transposed: ``images`` is (N, 3, W, H) uint8 and ``depths`` (N, W, H) float32 metres.

Protocols (PLNet's and P²Net's NYU evaluation: HalleyJiang/PLNet ``evaluate_nyu_depth.py`` at
fa00755, svip-lab/Indoor-SfMLearner ``evaluation/nyuv2_eval_depth.py`` at efc8cdc), chosen with ``protocol``:

* ``"plnet"`` (default): the 16-px border is cropped from image and depth (608x448, K's principal
  point shifted by -16); ``eval_mask`` is the Eigen crop, rows 44:471 and cols 40:601 of 640x480,
  inside the border crop: rows 28:448, cols 24:585 of the 608x448 sample (the Eigen box reaches 7
  rows below the 16-px border crop); depth range 0.01-10 m.
* ``"p2net"``: image and depth are cropped to the Eigen box itself (561x427, K shifted by
  (-40, -44)), every pixel of the box is evaluated, depth range 0.1-10 m. P²Net's ``gt > 0``
  equals ``gt > 0.1`` here: the Kinect measures nothing closer than about 0.5 m.

Sample dict: ``color`` float32 (1, 3, H, W) in [0, 1], ``K`` float32 (3, 3) at (H, W),
``depth_gt`` float32 (1, H, W) metres, ``eval_mask`` bool (1, H, W), ``image_path`` (str; for the
``.mat`` reader ``"<mat>#<index>"``), ``index`` (position in the dataset) and ``name`` (the file
number, ``"00042"``, or for the ``.mat`` reader the 0-based labeled-image index, ``"01234"``).
``prepare(sample)`` (e.g. a :class:`~plnet_plugin.priors.sampler.PriorMaskSampler`) is called last.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from plnet_plugin.data.nyu_train import NYU_BORDER, NYU_INTRINSICS, NYU_SIZE
from plnet_plugin.images import read_png16, read_rgb, uint8_to_image

__all__ = ["EIGEN_CROP", "NYU_TEST_PROTOCOLS", "NYUDepthV2Mat", "NYUDepthV2Test", "NYUTestProtocol", "read_test_indices"]

#: Eigen crop of the 640x480 frame: (top, bottom, left, right), Python slice bounds
EIGEN_CROP = (44, 471, 40, 601)


@dataclass(frozen=True)
class NYUTestProtocol:
    """Geometry and depth range of an NYU evaluation protocol.

    Attributes:
        name: ``"plnet"`` or ``"p2net"``.
        crop: (top, bottom, left, right) of the 640x480 frame that the network sees and the
            ground truth is kept at.
        eval_box: (top, bottom, left, right) of the 640x480 frame where pixels are scored.
        min_depth, max_depth: valid ground-truth range and clamp of the scaled prediction (m).
    """

    name: str
    crop: tuple[int, int, int, int]
    eval_box: tuple[int, int, int, int]
    min_depth: float
    max_depth: float


NYU_TEST_PROTOCOLS: dict[str, NYUTestProtocol] = {
    "plnet": NYUTestProtocol(
        "plnet", (NYU_BORDER, NYU_SIZE[0] - NYU_BORDER, NYU_BORDER, NYU_SIZE[1] - NYU_BORDER), EIGEN_CROP, 0.01, 10.0
    ),
    "p2net": NYUTestProtocol("p2net", EIGEN_CROP, EIGEN_CROP, 0.1, 10.0),
}


def _protocol(protocol: str | NYUTestProtocol) -> NYUTestProtocol:
    if isinstance(protocol, NYUTestProtocol):
        return protocol
    if protocol not in NYU_TEST_PROTOCOLS:
        raise ValueError(f"protocol must be one of {sorted(NYU_TEST_PROTOCOLS)}, got {protocol!r}")
    return NYU_TEST_PROTOCOLS[protocol]


def _make_sample(rgb: np.ndarray, depth_m: np.ndarray, protocol: NYUTestProtocol) -> dict:
    """Crop a 640x480 RGB (H, W, 3) uint8 and depth (H, W) metres to the protocol's sample."""
    if rgb.shape != (*NYU_SIZE, 3) or depth_m.shape != NYU_SIZE:
        raise ValueError(f"NYU test frames must be 640x480, got RGB {rgb.shape} and depth {depth_m.shape}")
    top, bottom, left, right = protocol.crop
    mask = np.zeros(NYU_SIZE, dtype=bool)
    e_top, e_bottom, e_left, e_right = protocol.eval_box
    mask[e_top:e_bottom, e_left:e_right] = True
    K = NYU_INTRINSICS.copy()
    K[0, 2] -= left
    K[1, 2] -= top
    color = uint8_to_image(rgb[top:bottom, left:right])
    return {
        "color": color[None],
        "K": torch.from_numpy(K).float(),
        "depth_gt": torch.from_numpy(np.ascontiguousarray(depth_m[top:bottom, left:right], dtype=np.float32))[None],
        "eval_mask": torch.from_numpy(np.ascontiguousarray(mask[top:bottom, left:right]))[None],
        "crop_box": torch.tensor((top, left, bottom - top, right - left), dtype=torch.int64),
    }


class _NYUTestBase(Dataset):
    def __init__(self, protocol: str | NYUTestProtocol, prepare: Callable[[dict], None] | None) -> None:
        if prepare is not None and not callable(prepare):
            raise ValueError(f"prepare must be callable or None, got {type(prepare).__name__}")
        self.protocol = _protocol(protocol)
        self.prepare = prepare

    def _finish(self, sample: dict, index: int, name: str, image_path: str) -> dict:
        sample.update(index=index, name=name, image_path=image_path)
        if self.prepare is not None:
            self.prepare(sample)
        return sample

    def _check_index(self, index: int) -> int:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} test images")
        return int(index) % len(self)


class NYUDepthV2Test(_NYUTestBase):
    """NYU Depth V2 test images in the preprocessed ``nyu2_test`` layout.

    Args:
        root: the ``nyu2_test`` folder, or a folder containing it.
        protocol: ``"plnet"`` (default) or ``"p2net"``, see the module docstring.
        depth_scale: stored depth units per metre (1000: millimetres).
        prepare: optional callable on each finished sample.

    Example:
        >>> ds = NYUDepthV2Test("data/nyu")                # doctest: +SKIP
        >>> len(ds), ds[0]["depth_gt"].shape               # doctest: +SKIP
        (654, torch.Size([1, 448, 608]))
    """

    def __init__(
        self,
        root: str | Path,
        protocol: str | NYUTestProtocol = "plnet",
        depth_scale: float = 1000.0,
        prepare: Callable[[dict], None] | None = None,
    ) -> None:
        super().__init__(protocol, prepare)
        root = Path(root)
        folder = root / "nyu2_test" if (root / "nyu2_test").is_dir() else root
        colors = sorted(folder.glob("*_colors.png")) if folder.is_dir() else []
        if not colors:
            raise ValueError(f"root {root}: no nyu2_test/%05d_colors.png files found")
        depths = [p.with_name(p.name.replace("_colors.png", "_depth.png")) for p in colors]
        missing = [str(d) for d in depths if not d.is_file()]
        if missing:
            raise ValueError(f"root {root}: {len(missing)} colour images lack their depth, e.g. {missing[0]}")
        if not depth_scale > 0:
            raise ValueError(f"depth_scale must be positive, got {depth_scale}")
        self.colors, self.depths, self.depth_scale = colors, depths, float(depth_scale)

    def __len__(self) -> int:
        return len(self.colors)

    def __getitem__(self, index: int) -> dict:
        index = self._check_index(index)
        depth = read_png16(self.depths[index]).astype(np.float32) / self.depth_scale
        sample = _make_sample(read_rgb(self.colors[index]), depth, self.protocol)
        name = self.colors[index].name[: -len("_colors.png")]
        return self._finish(sample, index, name, str(self.colors[index]))


def read_test_indices(splits_path: str | Path, key: str = "testNdxs") -> np.ndarray:
    """0-based image indices of the official ``splits.mat`` (MATLAB v5 via SciPy, or v7.3 via h5py).

    Returns:
        (N,) int64, sorted as stored (654 test images in the official file).
    """
    path = Path(splits_path)
    try:
        from scipy.io import loadmat

        values = loadmat(str(path))[key]
    except (NotImplementedError, ValueError):  # v7.3 files are HDF5
        import h5py

        with h5py.File(path, "r") as handle:
            values = handle[key][()]
    except KeyError as error:
        raise ValueError(f"splits file {path} has no {key!r} array") from error
    return np.asarray(values, dtype=np.int64).reshape(-1) - 1


class NYUDepthV2Mat(_NYUTestBase):
    """NYU Depth V2 test images read from the official ``nyu_depth_v2_labeled.mat``.

    Args:
        mat_path: the labeled ``.mat`` file (HDF5); arrays ``images`` (N, 3, W, H) uint8 and
            ``depths`` (N, W, H) float32 metres, as MATLAB v7.3 stores them.
        splits_path: the official ``splits.mat``; its ``testNdxs`` (1-based) pick the images.
        protocol: ``"plnet"`` (default) or ``"p2net"``.
        indices: 0-based image indices to use instead of ``splits_path``.
        prepare: optional callable on each finished sample.

    The HDF5 file is opened on first access in each process (h5py handles do not survive
    pickling into DataLoader workers).

    Example:
        >>> ds = NYUDepthV2Mat("nyu_depth_v2_labeled.mat", "splits.mat")   # doctest: +SKIP
        >>> len(ds)                                                        # doctest: +SKIP
        654
    """

    def __init__(
        self,
        mat_path: str | Path,
        splits_path: str | Path | None = None,
        protocol: str | NYUTestProtocol = "plnet",
        indices: Sequence[int] | None = None,
        prepare: Callable[[dict], None] | None = None,
    ) -> None:
        super().__init__(protocol, prepare)
        import h5py

        self.mat_path = Path(mat_path)
        if not self.mat_path.is_file():
            raise ValueError(f"mat_path {self.mat_path} does not exist")
        with h5py.File(self.mat_path, "r") as handle:
            for key in ("images", "depths"):
                if key not in handle:
                    raise ValueError(f"mat_path {self.mat_path} has no {key!r} array")
            count = handle["images"].shape[0]
            if handle["images"].shape[1:] != (3, NYU_SIZE[1], NYU_SIZE[0]):
                raise ValueError(
                    f"mat_path {self.mat_path}: images must be stored (N, 3, 640, 480), got {handle['images'].shape}"
                )
        if indices is None and splits_path is None:
            raise ValueError("give splits_path (the official splits.mat) or indices")
        chosen = np.asarray(indices if indices is not None else read_test_indices(splits_path), dtype=np.int64)
        if chosen.size == 0 or chosen.min() < 0 or chosen.max() >= count:
            raise ValueError(f"test indices must lie in [0, {count}), got range [{chosen.min()}, {chosen.max()}]")
        self.indices = chosen
        self._handle = None

    def __len__(self) -> int:
        return len(self.indices)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_handle"] = None
        return state

    def __getitem__(self, index: int) -> dict:
        import h5py

        index = self._check_index(index)
        if self._handle is None:
            self._handle = h5py.File(self.mat_path, "r")
        image_index = int(self.indices[index])
        rgb = np.asarray(self._handle["images"][image_index]).transpose(2, 1, 0)  # (3, W, H) -> (H, W, 3)
        depth = np.asarray(self._handle["depths"][image_index], dtype=np.float32).T  # (W, H) -> (H, W)
        sample = _make_sample(np.ascontiguousarray(rgb), depth, self.protocol)
        return self._finish(sample, index, f"{image_index:05d}", f"{self.mat_path}#{image_index}")
