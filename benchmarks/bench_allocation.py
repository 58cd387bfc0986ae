"""How far the sets per instance drift from the instances' pixel shares: this sampler vs the reference's.

PLNet draws the sets of an image in proportion to the instances' pixel counts (Sec. 3.3, 3.4).
For each instance j with n_j of the image's n labelled pixels, this measures |s_j - n_j / n|,
where s_j is the share of the N sets the instance gets:

- ``vectorised``: :func:`plnet_plugin.allocate_sets` (largest remainder, at least one set per
  instance), exact and deterministic;
- ``reference``: the expected share of the reference's scheme, ceil(N n_j / n) sets per instance
  pooled and resampled uniformly to N: E[s_j] = ceil(N n_j / n) / sum_k ceil(N n_k / n).

The label maps are those of ``bench_sampling.py`` (12 images at 288x384, ~40 Voronoi cells with
512 sets of 4, ~40 line supports with 128 sets of 3). Reported: the largest and the mean drift
over all instances, in percentage points of N.

Run: ``python benchmarks/bench_allocation.py``; writes ``benchmarks/results/allocation.json``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import torch
from bench_sampling import make_labels

import plnet_plugin as pp

RESULTS = Path(__file__).resolve().parent / "results" / "allocation.json"


def drifts(labels: torch.Tensor, num_sets: int) -> dict[str, list[float]]:
    """Per-instance |share - pixel share| of both schemes over a batch of label maps (B, H, W)."""
    out: dict[str, list[float]] = {"vectorised": [], "reference": []}
    for image in labels:
        counts = torch.bincount(image.flatten())[1:]
        counts = counts[counts > 0]
        pixel_share = counts.double() / counts.sum()
        ours = pp.allocate_sets(counts[None], num_sets)[0].double() / num_sets
        ceil = torch.tensor([math.ceil(num_sets * int(c) / int(counts.sum())) for c in counts], dtype=torch.float64)
        out["vectorised"] += (ours - pixel_share).abs().tolist()
        out["reference"] += (ceil / ceil.sum() - pixel_share).abs().tolist()
    return out


def main() -> None:
    planes, lines = make_labels(12, 288, 384, 40, seed=0)
    result = {"benchmark": "keyset allocation drift from the pixel shares", "batch": 12, "height": 288, "width": 384}
    for kind, labels, num_sets in (("planes", planes, 512), ("lines", lines, 128)):
        values = drifts(labels, num_sets)
        result[kind] = {
            "num_sets": num_sets,
            "num_instances": len(values["vectorised"]),
            **{f"max_pp_{name}": 100 * max(v) for name, v in values.items()},
            **{f"mean_pp_{name}": 100 * sum(v) / len(v) for name, v in values.items()},
        }
    result["command"] = "python benchmarks/bench_allocation.py"
    RESULTS.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
