"""Keyset sampling speed: vectorised sampler vs a per-instance loop like the reference's.

A batch of 12 label maps at 288x384 with ~40 instances (superpixel-like Voronoi cells) and ~40
line supports; 512 sets of 4 on the planes and 128 sets of 3 on the lines per image. Three ways:

- ``reference_loop``: per image, per instance ``np.where`` + ``np.random.choice`` with
  ceil(N * n_j / n) sets per instance, then resampling to exactly N (the reference's scheme);
- ``vectorised``: :func:`plnet_plugin.sample_point_sets` from raw labels (one sort per batch);
- ``vectorised_index``: the same with :func:`plnet_plugin.instance_index` computed ahead (in
  DataLoader workers), i.e. what stays on the training step's critical path;
- ``sort_and_count``: :func:`plnet_plugin.instance_index` of both batches, the stable sort of the
  pixels by id and the per-image histogram that ``vectorised`` adds to ``vectorised_index``.

The methods run interleaved, one call each per round, and each reports its median over the
rounds; the JSON records the load average.

Run: ``python benchmarks/bench_sampling.py [--threads 1] [--repeats 20]``; writes
``benchmarks/results/sampling.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

import plnet_plugin as pp

RESULTS = Path(__file__).resolve().parent / "results" / "sampling.json"


def make_labels(batch: int, height: int, width: int, instances: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Plane labels (Voronoi cells, all pixels labelled) and line labels (random 2-px-wide segments)."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[:height, :width]
    planes, lines = [], []
    for _ in range(batch):
        centres = rng.uniform((0, 0), (height, width), size=(instances, 2))
        dist = (v[..., None] - centres[:, 0]) ** 2 + (u[..., None] - centres[:, 1]) ** 2
        planes.append(dist.argmin(-1) + 1)
        line = np.zeros((height, width), np.int64)
        for j in range(instances):
            a, b = rng.uniform((0, 0), (height, width), size=(2, 2))
            t = np.linspace(0, 1, 400)
            pts = np.minimum(np.round(a + t[:, None] * (b - a)).astype(int), (height - 1, width - 1))
            line[pts[:, 0], pts[:, 1]] = j + 1
            line[np.minimum(pts[:, 0] + 1, height - 1), pts[:, 1]] = j + 1
        lines.append(line)
    return torch.from_numpy(np.stack(planes)), torch.from_numpy(np.stack(lines))


def reference_loop(labels: np.ndarray, num_sets: int, set_size: int, rng: np.random.Generator) -> np.ndarray:
    """Per-image, per-instance sampling like the reference code (ceil quotas, then resample)."""
    out = np.zeros((labels.shape[0], num_sets, set_size), np.int64)
    for b, image in enumerate(labels.reshape(labels.shape[0], -1)):
        ids = np.unique(image)
        ids = ids[ids > 0]
        total = int((image > 0).sum())
        sets = []
        for j in ids:
            pixels = np.where(image == j)[0]
            count = math.ceil(num_sets * len(pixels) / total)
            sets.append(rng.choice(pixels, size=(count, set_size), replace=True))
        sets = np.concatenate(sets)
        out[b] = sets[rng.choice(len(sets), size=num_sets, replace=True)]
    return out


def timed(fns: dict, repeats: int) -> dict[str, float]:
    """Median seconds of each function over ``repeats`` rounds, the functions interleaved."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for round_ in range(repeats + 1):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            if round_:  # the first round warms up
                times[name].append(time.perf_counter() - start)
    return {name: float(np.median(t)) for name, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    planes, lines = make_labels(12, 288, 384, 40, seed=0)
    planes_np, lines_np = planes.numpy(), lines.numpy()
    rng = np.random.default_rng(0)
    gen = torch.Generator().manual_seed(0)
    plane_index = pp.instance_index(planes)
    line_index = pp.instance_index(lines)

    def loop():
        reference_loop(planes_np, 512, 4, rng)
        reference_loop(lines_np, 128, 3, rng)

    def vectorised():
        pp.sample_point_sets(planes, 512, 4, gen)
        pp.sample_point_sets(lines, 128, 3, gen)

    def vectorised_index():
        pp.sample_point_sets(planes, 512, 4, gen, index=plane_index)
        pp.sample_point_sets(lines, 128, 3, gen, index=line_index)

    def worker_index():
        pp.instance_index(planes[0])
        pp.instance_index(lines[0])

    def sort_and_count():
        pp.instance_index(planes, max_ids=64)
        pp.instance_index(lines, max_ids=64)

    load_before = os.getloadavg()
    rows = timed({"reference_loop": loop, "vectorised": vectorised, "vectorised_index": vectorised_index,
                  "sort_and_count": sort_and_count, "worker_index_per_image": worker_index}, args.repeats)
    print(f"keyset sampling, batch 12 x 288x384, 40 plane + 40 line instances, {args.threads} thread(s)")
    print(f"{'method':<26} {'ms / batch':>11} {'speed-up':>9}")
    for name, seconds in rows.items():
        speed = rows["reference_loop"] / seconds if name not in ("worker_index_per_image", "sort_and_count") else float("nan")
        unit = "ms / image" if name == "worker_index_per_image" else ""
        print(f"{name:<26} {seconds * 1e3:11.2f} {speed:9.1f} {unit}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "benchmark": "keyset sampling",
                "batch": 12,
                "height": 288,
                "width": 384,
                "plane_sets": [512, 4],
                "line_sets": [128, 3],
                "threads": args.threads,
                "load_average_before": load_before,
                "load_average_after": os.getloadavg(),
                "torch": torch.__version__,
                "machine": platform.processor() or platform.machine(),
                "median_seconds": rows,
                "speedup_vectorised": rows["reference_loop"] / rows["vectorised"],
                "speedup_vectorised_index": rows["reference_loop"] / rows["vectorised_index"],
                "command": "python benchmarks/bench_sampling.py --threads %d --repeats %d" % (args.threads, args.repeats),
            },
            indent=2,
        )
    )
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
