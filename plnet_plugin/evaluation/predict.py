"""Depth maps and point clouds of images: the files ``plnet predict`` writes.

:func:`write_ply` and :func:`read_ply_header` (binary little-endian point clouds),
:func:`write_depth_png` (16-bit millimetres), :func:`intrinsics_argument` (``--intrinsics``:
``fx fy cx cy`` or an intrinsics file), :func:`find_inputs` and :func:`readable_inputs` (the input
images, all decoded before anything is written). The command is
:mod:`plnet_plugin.evaluation.predict_cli`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import torch

from plnet_plugin.geometry import scale_intrinsics
from plnet_plugin.images import IMAGE_SUFFIXES, ImageReadError, read_rgb

__all__ = ["colour_depth", "find_inputs", "intrinsics_argument", "intrinsics_at", "read_ply_header", "readable_inputs",
           "write_depth_png", "write_ply"]


def write_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None) -> Path:
    """Write a binary little-endian PLY point cloud.

    Args:
        path: output file.
        points: (N, 3) float, written as float32 x, y, z.
        colors: optional (N, 3) uint8 RGB, written as uchar red, green, blue.

    Returns:
        ``path``.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "p.ply")
        >>> _ = write_ply(f, np.zeros((5, 3)), np.zeros((5, 3), np.uint8))
        >>> read_ply_header(f)["vertex"]
        5
    """
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {points.shape}")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(points)}",
              "property float x", "property float y", "property float z"]
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape != points.shape or colors.dtype != np.uint8:
            raise ValueError(f"colors must be uint8 of shape {points.shape}, got {colors.dtype} {colors.shape}")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header.append("end_header")
    vertices = np.empty(len(points), dtype=fields)
    vertices["x"], vertices["y"], vertices["z"] = points.T
    if colors is not None:
        vertices["red"], vertices["green"], vertices["blue"] = colors.T
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as handle:
        handle.write(("\n".join(header) + "\n").encode("ascii"))
        handle.write(vertices.tobytes())
    return path


def read_ply_header(path: str | Path) -> dict:
    """Element counts and byte size of a PLY file's header: ``{"format", "vertex", ..., "header_bytes"}``."""
    info: dict = {}
    with Path(path).open("rb") as handle:
        while True:
            line = handle.readline()
            if not line:
                raise ValueError(f"{path}: no end_header line")
            words = line.decode("ascii").split()
            if words[:1] == ["format"]:
                info["format"] = words[1]
            elif words[:1] == ["element"]:
                info[words[1]] = int(words[2])
            elif words[:1] == ["end_header"]:
                info["header_bytes"] = handle.tell()
                return info


def write_depth_png(path: str | Path, depth: np.ndarray) -> Path:
    """Write depth in metres as a 16-bit PNG in millimetres (rounded, clipped to 0..65535)."""
    millimetres = np.clip(np.round(np.nan_to_num(depth) * 1000.0), 0, 65535).astype(np.uint16)
    path = Path(path)
    if not cv2.imwrite(str(path), millimetres):
        raise OSError(f"cannot write {path}")
    return path


def colour_depth(depth: np.ndarray) -> np.ndarray:
    """A depth map (H, W) colour-mapped for viewing (near = warm): BGR uint8 (H, W, 3)."""
    low, high = np.percentile(depth, [2, 98])
    scaled = 1.0 - np.clip((depth - low) / max(high - low, 1e-9), 0, 1)  # near = warm
    return cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)


def intrinsics_argument(values: list[str]) -> tuple[np.ndarray, tuple[int, int] | None]:
    """Read ``--intrinsics``: ``fx fy cx cy`` in pixels of the input image, or one intrinsics file.

    Returns:
        ``(K, size)`` as :func:`~plnet_plugin.data.scene_frames.read_intrinsics`: K (3, 3) and the
        (height, width) it refers to, or None when it is in pixels of each input image.

    Raises:
        ValueError: naming ``--intrinsics`` and what it got.
    """
    from plnet_plugin.data.scene_frames import read_intrinsics

    if len(values) == 1:
        if not Path(values[0]).is_file():
            raise ValueError(f"--intrinsics: {values[0]!r} is not a file (give 'fx fy cx cy' or an intrinsics.txt)")
        try:
            K, size = read_intrinsics(values[0])
        except ValueError as exc:
            raise ValueError(f"--intrinsics: {exc}") from None
    elif len(values) == 4:
        try:
            fx, fy, cx, cy = (float(v) for v in values)
        except ValueError:
            raise ValueError(f"--intrinsics: 'fx fy cx cy' must be numbers, got {values}") from None
        K, size = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]), None
    else:
        raise ValueError(f"--intrinsics takes 'fx fy cx cy' or one file, got {len(values)} values {values}")
    if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"--intrinsics: fx and fy must be positive and all values finite, got K = {K.tolist()}")
    return K, size


def intrinsics_at(value: tuple[np.ndarray, tuple[int, int] | None] | None, height: int, width: int) -> torch.Tensor:
    """K (3, 3) float32 at (height, width): ``value`` from :func:`intrinsics_argument`, or NYU's Kinect."""
    from plnet_plugin.data.nyu_train import NYU_INTRINSICS, NYU_SIZE

    K, size = (NYU_INTRINSICS, NYU_SIZE) if value is None else value
    K = torch.from_numpy(np.asarray(K)).float()
    return K if size is None else scale_intrinsics(K, width / size[1], height / size[0])


def find_inputs(path: str | Path) -> list[Path]:
    """The image files of ``path`` (a file or a folder, not recursive), sorted."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.exists():
        raise ValueError(f"input {str(path)!r} does not exist")
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise ValueError(f"input folder {str(path)!r} holds no {'/'.join(IMAGE_SUFFIXES)} images")
    return files


def readable_inputs(paths: list[Path], skip_bad: bool) -> list[Path]:
    """The input images that decode, checked before anything is written; a bad one is skipped with
    a warning (``skip_bad``) or raises :class:`~plnet_plugin.images.ImageReadError` naming it."""
    good = []
    for path in paths:
        try:
            read_rgb(path)
        except ImageReadError as exc:
            if not skip_bad:
                raise ImageReadError(f"{exc} (--skip-bad skips unreadable images); nothing written") from None
            print(f"plnet predict: skipping: {exc}", file=sys.stderr)
        else:
            good.append(path)
    if not good:
        raise ImageReadError(f"none of the {len(paths)} input image(s) could be read; nothing written")
    return good
