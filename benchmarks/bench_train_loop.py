"""Where a training step's time goes with the data loader in the loop: compute against waiting for data.

Builds the baseline and PLNet (Tab. 3 row l, prior label maps from the on-disk cache, filled
first as ``plnet priors`` does) trainers at each ``--workers`` count and steps them in rounds,
one step of each per round (``Trainer.train_step(batch, log=False)`` on the next batch of its own
``DataLoader``, as ``plnet train`` does between logged steps), so machine load weighs on all
alike. Each step is split into the wait for its batch (``data_wait_s``) and the rest
(``compute_s``); medians over the steps after ``--warmup``. With workers, a loader prefetches
while the other trainers step, so its wait is a lower bound of a run's.

    OMP_NUM_THREADS=1 python benchmarks/bench_train_loop.py [--data DATA_ROOT] [--workers 0 2]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import torch

from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.trainer import Trainer
from plnet_plugin.priors.cache import find_images, load_or_compute_priors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="synthetic dataset root (default: render one scene)")
    parser.add_argument("--height", type=int, default=192)
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--steps", type=int, default=8, help="timed steps per run")
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "train_loop.json")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_train_loop_"))
    data = args.data
    if data is None:
        from plnet_plugin.data import write_synthetic_dataset

        data = tmp / "data"
        write_synthetic_dataset(data, "train", scenes=1, frames=80, progress=False)
    for image in find_images(data / "train"):
        load_or_compute_priors(image, write=True)
    runs = [(method, workers) for workers in args.workers for method in ("baseline", "plnet")]
    trainers, loaders = {}, {}
    for method, workers in runs:
        cfg = TrainConfig(dataset="synthetic", data=str(data), height=args.height, width=args.width,
                          batch_size=args.batch_size, max_steps=args.warmup + args.steps, num_workers=workers,
                          progress=False, device="cpu", seed=0, method=method, out=str(tmp / f"{method}-{workers}"))
        trainers[method, workers] = trainer = Trainer(cfg)
        if trainer.steps_per_epoch < args.warmup + args.steps:
            raise SystemExit(f"{data} gives {trainer.steps_per_epoch} batches; pass a larger --data")
        loaders[method, workers] = iter(trainer.make_loader(0, 0))
    waits: dict = {run: [] for run in runs}
    computes: dict = {run: [] for run in runs}
    load_before = os.getloadavg()
    for i in range(args.warmup + args.steps):
        for run in runs:
            tic = time.perf_counter()
            batch = next(loaders[run])
            fetched = time.perf_counter()
            trainers[run].train_step(batch, log=False)
            if i >= args.warmup:
                waits[run].append(fetched - tic)
                computes[run].append(time.perf_counter() - fetched)
    rows = []
    for method, workers in runs:
        wait, compute = statistics.median(waits[method, workers]), statistics.median(computes[method, workers])
        rows.append({"method": method, "num_workers": workers, "data_wait_s": wait, "compute_s": compute,
                     "step_s": statistics.median(w + c for w, c in zip(waits[method, workers],
                                                                       computes[method, workers]))})
    print(f"batch {args.batch_size}, {args.height}x{args.width}, CPU (torch threads {torch.get_num_threads()}), "
          f"median of {args.steps} steps after {args.warmup}")
    print(f"{'method':<10}{'workers':>8}{'step s':>9}{'wait s':>9}{'compute s':>11}{'step/base':>11}"
          f"{'compute/base':>14}")
    base = {r["num_workers"]: r for r in rows if r["method"] == "baseline"}
    for r in rows:
        r["ratio_vs_baseline"] = r["step_s"] / base[r["num_workers"]]["step_s"]
        r["compute_ratio_vs_baseline"] = r["compute_s"] / base[r["num_workers"]]["compute_s"]
        print(f"{r['method']:<10}{r['num_workers']:>8}{r['step_s']:>9.3f}{r['data_wait_s']:>9.3f}"
              f"{r['compute_s']:>11.3f}{r['ratio_vs_baseline']:>11.3f}{r['compute_ratio_vs_baseline']:>14.3f}")
    result = {"batch_size": args.batch_size, "resolution": [args.height, args.width], "steps": args.steps,
              "warmup": args.warmup, "torch_threads": torch.get_num_threads(),
              "omp_num_threads": os.environ.get("OMP_NUM_THREADS"), "cpu_count": os.cpu_count(),
              "load_average_before": load_before, "load_average_after": os.getloadavg(), "results": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
