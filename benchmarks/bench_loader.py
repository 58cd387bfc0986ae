"""Images/s of the training data loader alone: SyntheticIndoor, 192x256, batch 4, 3 frames.

Compares, at ``num_workers`` 0 and 2, samples without prior labels (the baseline), with prior
labels read from the on-disk cache (``plnet priors``, PLNet's normal setting), and, for scale,
with prior labels computed on the fly (superpixels + LSD in the workers). Augmentation is on
(flip + colour jitter), as in training. Timing starts after the first batch (worker start-up
excluded). One image = one training sample (target + 2 source frames). With 0 workers the CPU
time per image is also reported, which is less sensitive to other load on the machine.

    OMP_NUM_THREADS=1 python benchmarks/bench_loader.py --data DATA_ROOT

Without ``--data`` a small synthetic set is generated into a temporary folder first.
Prints a table and writes ``benchmarks/results/loader.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader, RandomSampler

from plnet_plugin.data.sequence import SyntheticIndoor
from plnet_plugin.priors.cache import find_images, load_or_compute_priors, prior_cache_paths
from plnet_plugin.priors.sampler import PriorMaskSampler


def fill_prior_cache(train_dir: Path) -> tuple[int, float]:
    """Write the prior cache of every training image that lacks one; (images written, seconds)."""
    start, written = time.perf_counter(), 0
    for image in find_images(train_dir):
        if not all(p.is_file() for p in prior_cache_paths(image)):
            load_or_compute_priors(image, write=True)
            written += 1
    return written, time.perf_counter() - start


def measure(dataset, batch_size: int, workers: int, batches: int, seed: int) -> dict:
    """Loader throughput over ``batches`` batches after a first (untimed) one."""
    sampler = RandomSampler(
        dataset, replacement=True, num_samples=(batches + 1) * batch_size, generator=torch.Generator().manual_seed(seed)
    )
    loader = DataLoader(dataset, batch_size=batch_size, sampler=sampler, num_workers=workers)
    iterator = iter(loader)
    first = time.perf_counter()
    next(iterator)
    start, cpu_start = time.perf_counter(), time.process_time()
    count = 0
    for batch in iterator:
        count += batch["color"].shape[0]
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return {
        "workers": workers,
        "samples": count,
        "seconds": elapsed,
        # with workers 0 all loading runs in this process: CPU time per sample, robust to contention
        "cpu_ms_per_sample": 1000 * cpu / count if workers == 0 else None,
        "first_batch_seconds": start - first,
        "images_per_s": count / elapsed,
        "frames_per_s": count * batch["color"].shape[1] / elapsed,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="dataset root with a train/ split")
    parser.add_argument("--height", type=int, default=192)
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--batches", type=int, default=25, help="timed batches per run")
    parser.add_argument("--computed-batches", type=int, default=5, help="timed batches with priors computed on the fly")
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "loader.json")
    args = parser.parse_args()

    temporary = None
    root = args.data
    if root is None:
        from plnet_plugin.data import write_synthetic_dataset

        temporary = tempfile.TemporaryDirectory(prefix="plnet_bench_loader_")
        root = Path(temporary.name)
        write_synthetic_dataset(root, "train", scenes=2, frames=60, height=240, width=320, progress=False)
    written, cache_seconds = fill_prior_cache(root / "train")

    variants = {
        "no priors": (None, args.batches),
        "priors from cache": (PriorMaskSampler(cache=True, write_cache=False), args.batches),
        "priors computed": (PriorMaskSampler(cache=False, write_cache=False), args.computed_batches),
    }
    rows = []
    for name, (prepare, batches) in variants.items():
        dataset = SyntheticIndoor(root, "train", height=args.height, width=args.width, frames=3,
                                  augment=True, prepare=prepare, seed=0)
        for workers in args.workers:
            rows.append({"variant": name, **measure(dataset, args.batch_size, workers, batches, seed=0)})

    report = {
        "data": str(args.data) if args.data else "temporary synthetic set (2 scenes x 60 frames, 240x320)",
        "samples_in_dataset": len(dataset),
        "resolution": [args.height, args.width],
        "batch_size": args.batch_size,
        "frames_per_sample": 3,
        "augment": True,
        "prior_cache": {"images_written": written, "seconds": cache_seconds},
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "cpu": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        "note": "measured on a shared machine; other processes compete for the CPU cores",
        "results": rows,
    }
    print(f"loader alone, {args.height}x{args.width}, batch {args.batch_size}, 3 frames, augment on, "
          f"{os.cpu_count()} CPU cores")
    print("| variant | workers | images/s | frames/s | CPU ms / image | timed samples | first batch s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        cpu = "-" if r["cpu_ms_per_sample"] is None else f"{r['cpu_ms_per_sample']:.1f}"
        print(f"| {r['variant']} | {r['workers']} | {r['images_per_s']:.1f} | {r['frames_per_s']:.1f} | {cpu} | "
              f"{r['samples']} | {r['first_batch_seconds']:.2f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    if temporary is not None:
        temporary.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
