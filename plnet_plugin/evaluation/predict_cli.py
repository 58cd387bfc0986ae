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
from pathlib import Path

import cv2
import numpy as np
import torch

from plnet_plugin.arguments import device, existing, existing_file, output_dir, positive_float
from plnet_plugin.evaluation.predict import (
    colour_depth,
    find_inputs,
    intrinsics_argument,
    intrinsics_at,
    readable_inputs,
    write_depth_png,
    write_ply,
)
from plnet_plugin.geometry import pixel_rays
from plnet_plugin.images import read_rgb, uint8_to_image


def add_arguments(parser: argparse.ArgumentParser) -> None:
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
        K = intrinsics_at(intrinsics, height, width).to(args.device)
        image = uint8_to_image(rgb)[None].to(args.device)
        output = predict_depth(model, image, K)
        depth = (output["depth_full"][0, 0] * args.scale).cpu()
        write_depth_png(out / f"{path.stem}_depth.png", depth.numpy())
        cv2.imwrite(str(out / f"{path.stem}_depth_color.png"), colour_depth(depth.numpy()))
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
