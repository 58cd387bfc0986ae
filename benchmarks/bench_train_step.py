"""Cost of a PLNet training step against a baseline step: batch 4, 192x256, CPU, priors cached.

Both runs train the same ResNet-18 depth + pose networks on the same batches. The PLNet step adds
what the adapter adds through the hooks: the planar head, L_cos, keyset sampling on the device
(N_p 512, N_l 128) and L_pc + L_lc; the prior label maps come from the on-disk cache, filled once
before timing as ``plnet priors`` does, as in a normal PLNet run. Compared variants:

- ``baseline``: ``--method baseline`` (disparity head, L_ds, Monodepth2's per-pixel min with
  auto-masking, which costs two extra SSIM evaluations);
- ``baseline-sum``: Tab. 3 row (b), disparity head + L_ds with PLNet's summed photometric term,
  so the ratio against it isolates the price of the priors;
- ``plnet``: ``--method plnet`` (Tab. 3 row l).

Direct alignment (``pose_refine``, the synthetic preset's 5 iterations per level) is timed
inside every step, wall-clock and process CPU time, and reported as its share of the step
(``refine_share``: the median over the steps of refinement / step). With ``--refine-off`` each
variant also runs with ``pose_refine`` 0 (``<variant>/refine-0``, the same batches,
interleaved), a cross-check: 1 - (step without) / (step with) of the medians
(``refine_share_on_off``), noisier on a loaded machine.

The batches are loaded before timing (data loading is measured by ``bench_loader.py``); the
first ``--warmup`` steps are not timed; each variant's steps are interleaved with the others'
in rounds to spread machine load evenly. Prints a table and writes
``benchmarks/results/train_step.json``.

    OMP_NUM_THREADS=1 python benchmarks/bench_train_step.py [--steps 10] [--data DATA_ROOT]
    OMP_NUM_THREADS=1 python benchmarks/bench_train_step.py --height 96 --width 128 --refine-off \
        --out benchmarks/results/train_step_96x128_refine.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import torch

from plnet_plugin.baseline import batch_losses as batch_losses_module
from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.direct_alignment import refine_motion
from plnet_plugin.baseline.trainer import Trainer
from plnet_plugin.priors.cache import find_images, load_or_compute_priors

VARIANTS = {
    "baseline": {"method": "baseline"},
    "baseline-sum": {"method": "baseline", "photometric": "sum"},
    "plnet": {"method": "plnet"},
}


def make_trainer(data: Path, out: Path, batch_size: int, height: int, width: int, **flags) -> Trainer:
    cfg = TrainConfig(
        dataset="synthetic", data=str(data), height=height, width=width, batch_size=batch_size,
        max_steps=1, out=str(out), progress=False, device="cpu", seed=0, **flags,
    )
    return Trainer(cfg)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=None, help="synthetic dataset root (default: generate 1 scene)")
    parser.add_argument("--steps", type=int, default=10, help="timed steps per variant")
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--height", type=int, default=192)
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--refine-off", action="store_true", help="also time every variant with pose_refine 0")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "train_step.json")
    args = parser.parse_args()
    variants = dict(VARIANTS)
    if args.refine_off:
        variants |= {f"{name}/refine-0": flags | {"pose_refine": 0} for name, flags in VARIANTS.items()}
    tmp = Path(tempfile.mkdtemp(prefix="bench_train_step_"))
    data = args.data
    if data is None:
        from plnet_plugin.data import write_synthetic_dataset

        data = tmp / "data"
        write_synthetic_dataset(data, "train", scenes=1, frames=80, progress=False)

    trainers = {name: make_trainer(data, tmp / name, args.batch_size, args.height, args.width, **flags)
                for name, flags in variants.items()}
    # fill the prior cache as `plnet priors` does; PLNet's prepare hook then reads it, and the other
    # variants get the same samples without the label maps.
    tic = time.perf_counter()
    for image in find_images(data / "train"):
        load_or_compute_priors(image, write=True)
    fill_seconds = time.perf_counter() - tic
    tic = time.perf_counter()
    cached = [b for _, b in zip(range(args.warmup + args.steps), trainers["plnet"].make_loader(0, 0))]
    cached_seconds = time.perf_counter() - tic
    times: dict[str, list[float]] = {name: [] for name in variants}
    cpu: dict[str, list[float]] = {name: [] for name in variants}
    share: dict[str, list[float]] = {name: [] for name in variants}
    share_cpu: dict[str, list[float]] = {name: [] for name in variants}
    in_step = [0.0, 0.0]  # refinement wall and CPU seconds of the current step

    def timed_refine(*a, **k):
        wall, proc = time.perf_counter(), time.process_time()
        out = refine_motion(*a, **k)
        in_step[0] += time.perf_counter() - wall
        in_step[1] += time.process_time() - proc
        return out

    batch_losses_module.refine_motion = timed_refine
    load_before = os.getloadavg()
    for i, batch in enumerate(cached):
        for name, trainer in trainers.items():
            clean = batch if name.startswith("plnet") else {k: v for k, v in batch.items() if not k.endswith("_labels")}
            in_step[:] = [0.0, 0.0]
            wall, proc = time.perf_counter(), time.process_time()
            trainer.train_step(clean)
            if i >= args.warmup:
                times[name].append(time.perf_counter() - wall)
                cpu[name].append(time.process_time() - proc)
                share[name].append(in_step[0] / times[name][-1])
                share_cpu[name].append(in_step[1] / cpu[name][-1])
    rows = []
    base = statistics.median(times["baseline"])
    base_sum = statistics.median(times["baseline-sum"])
    base_cpu, base_sum_cpu = statistics.median(cpu["baseline"]), statistics.median(cpu["baseline-sum"])
    if min(len(t) for t in times.values()) < args.steps:
        raise SystemExit(f"the dataset gave only {len(cached)} batches; pass a larger --data")
    for name in variants:
        median = statistics.median(times[name])
        median_cpu = statistics.median(cpu[name])
        off = f"{name}/refine-0"
        rows.append({
            "variant": name,
            "pose_refine": trainers[name].cfg.pose_refine,
            "median_step_s": median,
            "min_step_s": min(times[name]),
            "median_cpu_s": median_cpu,
            "ratio_vs_baseline": median / base,
            "ratio_vs_baseline_sum": median / base_sum,
            "cpu_ratio_vs_baseline": median_cpu / base_cpu,
            "cpu_ratio_vs_baseline_sum": median_cpu / base_sum_cpu,
            "images_per_s": args.batch_size / median,
            "refine_share": statistics.median(share[name]),
            "refine_share_cpu": statistics.median(share_cpu[name]),
            **({"refine_share_on_off": 1 - statistics.median(times[off]) / median,
                "refine_share_on_off_cpu": 1 - statistics.median(cpu[off]) / median_cpu} if off in times else {}),
        })
    print(f"batch {args.batch_size}, {args.height}x{args.width}, CPU, {args.steps} timed steps per variant "
          f"(torch threads {torch.get_num_threads()})")
    print("wall = median wall-clock s/step, cpu = median process CPU s/step; ratios of medians")
    print(f"{'variant':<22}{'wall':>8}{'min':>8}{'cpu':>8}{'wall/base':>11}{'wall/b-sum':>12}"
          f"{'cpu/base':>10}{'cpu/b-sum':>11}{'img/s':>8}")
    for r in rows:
        print(f"{r['variant']:<22}{r['median_step_s']:>8.3f}{r['min_step_s']:>8.3f}{r['median_cpu_s']:>8.3f}"
              f"{r['ratio_vs_baseline']:>11.3f}{r['ratio_vs_baseline_sum']:>12.3f}"
              f"{r['cpu_ratio_vs_baseline']:>10.3f}{r['cpu_ratio_vs_baseline_sum']:>11.3f}{r['images_per_s']:>8.2f}"
              + (f"  refinement {100 * r['refine_share']:.1f} % of the wall, {100 * r['refine_share_cpu']:.1f} % of the "
                 "CPU time" if r["pose_refine"] else "")
              + (f" (on - off: {100 * r['refine_share_on_off']:.1f} %, {100 * r['refine_share_on_off_cpu']:.1f} %)"
                 if "refine_share_on_off" in r else ""))
    print(f"prior cache of {len(find_images(data / 'train'))} images filled in {fill_seconds:.1f} s; "
          f"{len(cached)} PLNet batches loaded with cached priors in {cached_seconds:.1f} s")
    result = {
        "batch_size": args.batch_size, "resolution": [args.height, args.width], "steps": args.steps,
        "warmup": args.warmup, "torch_threads": torch.get_num_threads(),
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"), "cpu_count": os.cpu_count(),
        "cpu": platform.machine(), "torch": torch.__version__,
        "note": "measured on a shared machine; other processes compete for the CPU cores",
        "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "prior_cache_fill_s": fill_seconds,
        "plnet_batches_from_cache_s": cached_seconds,
        "batches": len(cached),
        "results": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
