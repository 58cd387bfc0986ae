"""``plnet export``: the depth network of a checkpoint as ONNX or TorchScript
(:func:`plnet_plugin.evaluation.export.export_depth_model`).

    plnet export --checkpoint run/checkpoints/last.pt --format onnx --out depth.onnx
"""

from __future__ import annotations

import argparse

from plnet_plugin.arguments import device, existing_file, output_file
from plnet_plugin.evaluation.export import export_depth_model


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", type=existing_file, required=True, help="checkpoint written by plnet train")
    parser.add_argument("--format", required=True, choices=["onnx", "torchscript"],
                        help="onnx (opset 17, dynamic batch; needs the 'export' extra) or torchscript (traced)")
    parser.add_argument("--out", type=output_file, required=True, help="output file (.onnx or .pt)")
    parser.add_argument("--device", type=device, default="cpu", help="where the network is traced")


def main(args: argparse.Namespace) -> int:
    from plnet_plugin.baseline.checkpoint import load_depth_model
    from plnet_plugin.baseline.runtime import resolve_device

    model, _ = load_depth_model(args.checkpoint, map_location=resolve_device(args.device))
    path = export_depth_model(model, args.out, args.format)
    print(f"wrote {path} ({args.format}): (image (B,3,{model.height},{model.width}), K (B,3,3)) -> depth (B,1,H,W)")
    return 0
