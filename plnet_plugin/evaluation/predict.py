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
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import torch

from plnet_plugin.geometry import pixel_rays, scale_intrinsics

__all__ = ["add_arguments", "find_inputs", "main", "read_ply_header", "write_depth_png", "write_ply"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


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


def _intrinsics(values: list[str] | None, height: int, width: int) -> torch.Tensor:
    from plnet_plugin.data.nyu_train import NYU_INTRINSICS, NYU_SIZE

    if not values:
        K = torch.from_numpy(NYU_INTRINSICS).float()
        return scale_intrinsics(K, width / NYU_SIZE[1], height / NYU_SIZE[0])
    if len(values) == 1:
        from plnet_plugin.data.sequence import read_intrinsics

        K, size = read_intrinsics(values[0])
        K = torch.from_numpy(K).float()
        return K if size is None else scale_intrinsics(K, width / size[1], height / size[0])
    if len(values) != 4:
        raise ValueError(f"--intrinsics takes 'fx fy cx cy' or a file, got {values}")
    fx, fy, cx, cy = (float(v) for v in values)
    return torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def find_inputs(path: str | Path) -> list[Path]:
    """The image files of ``path`` (a file or a folder, not recursive), sorted."""
    path = Path(path)
    if path.is_file():
        return [path]
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if files:
            return files
    raise ValueError(f"{path}: not an image file or a folder with {'/'.join(IMAGE_SUFFIXES)} images")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", help="an image file or a folder of images")
    parser.add_argument("--checkpoint", required=True, help="checkpoint written by plnet train")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--intrinsics", nargs="+", default=None, metavar="K",
                        help="'fx fy cx cy' in pixels of the input image, or an intrinsics.txt (default: NYU Kinect)")
    parser.add_argument("--scale", type=float, default=1.0, help="multiply the predicted depth (default 1)")
    parser.add_argument("--max-depth", type=float, default=10.0, help="drop points farther than this from the PLY")
    parser.add_argument("--planar", action="store_true", help="also write normal maps and plane coefficients")
    parser.add_argument("--no-ply", action="store_true", help="skip the point clouds")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")


def main(args: argparse.Namespace) -> int:
    from plnet_plugin.baseline.checkpoint import load_depth_model
    from plnet_plugin.data.sequence import read_rgb
    from plnet_plugin.evaluation.inference import predict_depth

    if not args.scale > 0:
        raise ValueError(f"--scale must be positive, got {args.scale}")
    model, _ = load_depth_model(args.checkpoint, map_location=args.device)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for path in find_inputs(args.input):
        rgb = read_rgb(path)
        height, width = rgb.shape[:2]
        K = _intrinsics(args.intrinsics, height, width).to(args.device)
        image = torch.from_numpy(rgb).permute(2, 0, 1).float().div(255.0)[None].to(args.device)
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
            if "coeff" not in output:
                raise ValueError(f"--planar needs a planar head; checkpoint {args.checkpoint} has {sorted(output)}")
            normal = output["normal"][0].permute(1, 2, 0).cpu().numpy()
            cv2.imwrite(str(out / f"{path.stem}_normal.png"),
                        cv2.cvtColor(((normal + 1) * 127.5).round().astype(np.uint8), cv2.COLOR_RGB2BGR))
            np.save(out / f"{path.stem}_coeff.npy", output["coeff"][0].cpu().numpy().astype(np.float32))
            written += [f"{path.stem}_normal.png", f"{path.stem}_coeff.npy"]
        print(f"{path.name}: " + ", ".join(written))
    return 0
