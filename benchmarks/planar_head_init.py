"""The depth of the untrained PLNet network: ``plnet train``'s synthetic preset at 96x128, per seed.

Builds the depth network the trainer builds (``torch.manual_seed(seed)``, then the model of the
resolved ``TrainConfig(seed=seed)``: planar head, PyTorch's random init, unbounded) and predicts
the 80 held-out frames of 8 synthetic rooms (walking camera), in train mode in batches of 4 (what
the first steps see, BatchNorm on batch statistics) and in eval mode. Prints and writes the
median and the 1 % / 99 % quantiles of the predicted depth.

    python benchmarks/planar_head_init.py --out benchmarks/results/planar_head_init.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import torch

from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.model import build_sfm_model
from plnet_plugin.baseline.plugins import make_plugin_manager
from plnet_plugin.data.sequence import SyntheticIndoor
from plnet_plugin.data.synthetic import write_synthetic_dataset


def initial_depth(seed: int, images: torch.Tensor, K: torch.Tensor, train: bool) -> np.ndarray:
    """Every predicted depth of the untrained network of ``seed``, flattened."""
    config = TrainConfig(seed=seed).resolve()
    torch.manual_seed(config.seed)
    model = build_sfm_model(config, make_plugin_manager(list(config.plugins), config.entry_points)).depth
    model.train(train)
    with torch.no_grad():
        depth = [model(images[i : i + 4], K[i : i + 4])[0]["depth"].flatten() for i in range(0, len(images), 4)]
    return torch.cat(depth).numpy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/planar_head_init.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    root = Path(tempfile.mkdtemp())
    write_synthetic_dataset(root, "test", scenes=8, frames=10, height=96, width=128, seed=0, camera="walk",
                            progress=False)
    data = SyntheticIndoor(root, "test", height=96, width=128, frames=1)
    images = torch.stack([data[i]["color"][0] for i in range(len(data))])
    K = torch.stack([data[i]["K"] for i in range(len(data))])
    results = []
    for seed in args.seeds:
        for mode, train in (("train", True), ("eval", False)):
            low, median, high = np.percentile(initial_depth(seed, images, K, train), [1, 50, 99])
            results.append({"seed": seed, "mode": mode, "median_m": float(median), "p1_m": float(low), "p99_m": float(high)})
            print(f"seed {seed}, {mode} mode: median {median:.2f} m, 1-99 % {low:.2f}-{high:.2f} m")
    args.out.write_text(json.dumps({"command": "python benchmarks/planar_head_init.py", "images": len(images),
                                    "results": results}, indent=1) + "\n")


if __name__ == "__main__":
    main()
