"""``plnet predict``: depth maps and coloured point clouds for images.

For every input image (a file, or all ``.png``/``.jpg`` files of a folder) it writes to ``--out``:

* ``<stem>_depth.png`` — 16-bit depth in millimetres (0 = none, saturating at 65.535 m);
* ``<stem>_depth_color.png`` — the depth colour-mapped (near = warm) for viewing;
* ``<stem>.ply`` — binary little-endian point cloud X = Z K^-1 (u, v, 1) with the image's colours;
* with ``--planar`` and a planar head: ``<stem>_normal.png`` (unit normals as RGB = (n + 1) / 2)
  and ``<stem>_coeff.npy`` (the plane coefficients c, float32 (3, h, w) at the network's
  resolution, 1 / Z = c . p).

Depth is predicted at the network's resolution and resized to the image's by bilinear
interpolation of inverse depth. A self-supervised network's depth has an unknown scale;
``--scale`` multiplies it (e.g. a median ratio measured on a test set). Intrinsics default to
the NYU Kinect camera scaled to the image size; give ``--intrinsics fx fy cx cy`` (pixels of the
input image) or a file in the ``intrinsics.txt`` format for another camera.

Every input image is decoded before anything is written: an unreadable one stops the command
with nothing written, or is skipped with a warning under ``--skip-bad``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

from plnet_plugin.data.images import IMAGE_SUFFIXES, ImageReadError, read_rgb, uint8_to_image
from plnet_plugin.geometry import pixel_rays, scale_intrinsics

__all__ = ["add_arguments", "find_inputs", "intrinsics_argument", "main", "read_ply_header", "readable_inputs",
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


def _colour_depth(depth: np.ndarray) -> np.ndarray:
    low, high = np.percentile(depth, [2, 98])
    scaled = 1.0 - np.clip((depth - low) / max(high - low, 1e-9), 0, 1)  # near = warm
    return cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)


def intrinsics_argument(values: list[str]) -> tuple[np.ndarray, tuple[int, int] | None]:
    """Read ``--intrinsics``: ``fx fy cx cy`` in pixels of the input image, or one intrinsics file.

    Returns:
        ``(K, size)`` as :func:`~plnet_plugin.data.sequence.read_intrinsics`: K (3, 3) and the
        (height, width) it refers to, or None when it is in pixels of each input image.

    Raises:
        ValueError: naming ``--intrinsics`` and what it got.
    """
    from plnet_plugin.data.sequence import read_intrinsics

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


def _intrinsics(value: tuple[np.ndarray, tuple[int, int] | None] | None, height: int, width: int) -> torch.Tensor:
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
    a warning (``skip_bad``) or raises :class:`~plnet_plugin.data.images.ImageReadError` naming it."""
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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from plnet_plugin.arguments import device, existing, existing_file, output_dir, positive_float

    parser.add_argument("input", type=existing(), help="an image file or a folder of images")
    parser.add_argument("--checkpoint", type=existing_file, required=True, help="checkpoint written by plnet train")
    parser.add_argument("--out", type=output_dir, required=True, help="output folder")
    parser.add_argument("--intrinsics", nargs="+", default=None, metavar="K",
                        help="'fx fy cx cy' in pixels of the input image, or an intrinsics.txt (default: NYU Kinect)")
    parser.add_argument("--scale", type=positive_float, default=1.0, help="multiply the predicted depth")
    parser.add_argument("--max-depth", type=positive_float, default=10.0,
                        help="drop points farther than this (metres, after --scale) from the PLY")
    parser.add_argument("--planar", action="store_true", help="also write normal maps and plane coefficients")
    parser.add_argument("--no-ply", action="store_true", help="skip the point clouds")
    parser.add_argument("--skip-bad", action="store_true", help="skip unreadable images with a warning instead of failing")
    parser.add_argument("--device", type=device, default="cuda" if torch.cuda.is_available() else "cpu",
                        help="where the network runs")


def main(args: argparse.Namespace) -> int:
    from plnet_plugin.baseline.checkpoint import load_depth_model
    from plnet_plugin.baseline.runtime import resolve_device
    from plnet_plugin.evaluation.inference import predict_depth

    intrinsics = None if args.intrinsics is None else intrinsics_argument(args.intrinsics)
    args.device = resolve_device(args.device)
    model, config = load_depth_model(args.checkpoint, map_location=args.device)
    if args.planar and config.head != "planar":
        raise ValueError(f"--planar needs a planar head; checkpoint {str(args.checkpoint)!r} has head {config.head!r}")
    paths = readable_inputs(find_inputs(args.input), args.skip_bad)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for path in paths:
        rgb = read_rgb(path)
        height, width = rgb.shape[:2]
        K = _intrinsics(intrinsics, height, width).to(args.device)
        image = uint8_to_image(rgb)[None].to(args.device)
        output = predict_depth(model, image, K)
        depth = (output["depth_full"][0, 0] * args.scale).cpu()
        write_depth_png(out / f"{path.stem}_depth.png", depth.numpy())
        cv2.imwrite(str(out / f"{path.stem}_depth_color.png"), _colour_depth(depth.numpy()))
        written = [f"{path.stem}_depth.png", f"{path.stem}_depth_color.png"]
        if not args.no_ply:
            points = (depth[None] * pixel_rays(K.cpu()[None], height, width)[0]).reshape(3, -1).T.numpy()
            keep = np.isfinite(points).all(1) & (points[:, 2] > 0) & (points[:, 2] <= args.max_depth)
            write_ply(out / f"{path.stem}.ply", points[keep], rgb.reshape(-1, 3)[keep])
            written.append(f"{path.stem}.ply ({int(keep.sum())} points)")
        if args.planar:
            normal = output["normal"][0].permute(1, 2, 0).cpu().numpy()
            cv2.imwrite(str(out / f"{path.stem}_normal.png"),
                        cv2.cvtColor(((normal + 1) * 127.5).round().astype(np.uint8), cv2.COLOR_RGB2BGR))
            np.save(out / f"{path.stem}_coeff.npy", output["coeff"][0].cpu().numpy().astype(np.float32))
            written += [f"{path.stem}_normal.png", f"{path.stem}_coeff.npy"]
        print(f"{path.name}: " + ", ".join(written))
    return 0
