"""Effect of the evaluation input resize on the metrics: antialiased bilinear vs PIL's LANCZOS.

The official NYU and ScanNet protocols of ``plnet eval`` resize the test image to the network's
input with PIL's LANCZOS filter on the 8-bit image, as the reference's test loaders do; the
synthetic protocol keeps antialiased bilinear interpolation. This evaluates one checkpoint on a
test set twice, once per resize, with the same instances, and reports the depth, flatness and
straightness metrics of both and their differences, and the largest pixel difference of the two
network inputs.

Run: ``python benchmarks/eval_input_resize.py --checkpoint RUN/checkpoints/last.pt --data ROOT
[--max-images N] [--provenance TEXT]`` (``ROOT/test`` of ``plnet synth``); writes
``benchmarks/results/eval_input_resize.json``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import torch
import torch.nn.functional as F

from plnet_plugin.baseline.checkpoint import load_depth_model
from plnet_plugin.evaluation import PROTOCOLS, build_test_dataset, evaluate_model
from plnet_plugin.images import resize_lanczos

RESULTS = Path(__file__).resolve().parent / "results" / "eval_input_resize.json"
KEYS = ("abs_rel", "rmse", "a1")
STRUCTURE_KEYS = ("avg_dev", "max_dev", "ratio")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--max-images", type=int, default=None)
    parser.add_argument("--provenance", default=None, help="how the checkpoint and the data were made (recorded as given)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model, _ = load_depth_model(args.checkpoint)
    dataset, _ = build_test_dataset("synthetic", args.data)
    results = {}
    for resize in ("bilinear", "lanczos"):
        protocol = replace(PROTOCOLS["synthetic"], input_resize=resize)
        out = evaluate_model(model, dataset, protocol=protocol, max_images=args.max_images, progress=False)
        row = {k: out["depth"][k] for k in KEYS}
        for metric in ("flatness", "straightness"):
            for source, values in out[metric].items():
                row.update({f"{metric}_{source}_{k}": values[k] for k in STRUCTURE_KEYS})
        results[resize] = row
    image = dataset[0]["color"][0][None]
    size = (model.height, model.width)
    bilinear = F.interpolate(image, size=size, mode="bilinear", align_corners=False, antialias=True)
    report = {
        "benchmark": "evaluation input resize: bilinear (antialiased) vs PIL LANCZOS",
        "checkpoint": str(args.checkpoint),
        "provenance": args.provenance,
        "num_images": out["num_images"],
        "network_input": list(size),
        "test_image": list(image.shape[-2:]),
        "max_input_difference_first_image": float((resize_lanczos(image, size) - bilinear).abs().max()),
        "metrics": results,
        "relative_change_lanczos_vs_bilinear": {
            k: (results["lanczos"][k] - results["bilinear"][k]) / results["bilinear"][k] for k in results["bilinear"]
        },
        "command": "python benchmarks/eval_input_resize.py " + " ".join(
            f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items() if v is not None and k != "provenance"),
    }
    RESULTS.write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
