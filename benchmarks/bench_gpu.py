"""Training throughput and peak memory at the paper's setting: images/s of whole steps, loader included.

The paper trains at 288x384, batch 12, ResNet-18 encoders. Each variant runs ``Trainer.train_step``
on the batches of a ``DataLoader`` (``--num-workers`` processes, pinned memory on CUDA), so the
time per image includes loading, augmentation and the prior label maps, which come from the
on-disk cache filled before timing as ``plnet priors`` does. Variants:

- ``baseline``: ``--method baseline`` (Monodepth2's per-pixel minimum, auto-masking, L_ds);
- ``row-b``: Tab. 3 row (b), the baseline with PLNet's summed photometric term;
- ``plnet``: ``--method plnet`` (Tab. 3 row l: planar head, L_cos, L_pc, L_lc);

each with AMP off and, on CUDA, on (``--amp``; on the CPU AMP is reported as skipped). The
variants run one after the other (the loader is part of what is timed, so steps are not
interleaved); the first ``--warmup`` steps of each are not timed. On CUDA the clock is read
after ``torch.cuda.synchronize()`` and the peak memory is ``torch.cuda.max_memory_allocated``
of the timed steps; on the CPU it is the process's peak resident set so far (the largest of
all variants up to that one). Unlogged steps (``train_step(log=False)``), as in a run between
two logged steps.

    python benchmarks/bench_gpu.py [--steps 30] [--data DATA_ROOT]     # on a CUDA machine
    OMP_NUM_THREADS=1 python benchmarks/bench_gpu.py --device cpu --height 96 --width 128 --batch-size 4 \\
        --steps 3 --warmup 1 --num-workers 2 --out benchmarks/results/gpu_cpu_smoke.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import torch

from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.trainer import Trainer
from plnet_plugin.priors.cache import find_images, load_or_compute_priors

VARIANTS = {
    "baseline": {"method": "baseline"},
    "row-b": {"method": "baseline", "photometric": "sum"},
    "plnet": {"method": "plnet"},
}


def measure(trainer: Trainer, steps: int, warmup: int) -> dict:
    """Images/s and peak memory of ``steps`` timed steps after ``warmup``, loader included."""
    cuda = trainer.device.type == "cuda"
    batches = iter(trainer.make_loader(0, 0))
    for _ in range(warmup):
        trainer.train_step(next(batches), log=False)
    if cuda:
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()
    tic = time.perf_counter()
    for _ in range(steps):
        trainer.train_step(next(batches), log=False)
    if cuda:
        torch.cuda.synchronize()
    seconds = time.perf_counter() - tic
    peak = torch.cuda.max_memory_allocated() if cuda else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {"images_per_s": steps * trainer.cfg.batch_size / seconds, "step_s": seconds / steps,
            "peak_memory_mib": peak / 2**20, "peak_memory_kind": "cuda allocated" if cuda else "process max RSS"}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None,
                        help="synthetic dataset root (default: render one scene at the benchmark's size)")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--height", type=int, default=288)
    parser.add_argument("--width", type=int, default=384)
    parser.add_argument("--batch-size", type=int, default=12)
    parser.add_argument("--num-layers", type=int, default=18, help="ResNet depth of the encoders")
    parser.add_argument("--steps", type=int, default=30, help="timed steps per variant")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--num-workers", type=int, default=4, help="DataLoader worker processes")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "gpu.json")
    args = parser.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_gpu_"))
    data = args.data
    steps_needed = (args.warmup + args.steps) * args.batch_size
    if data is None:
        from plnet_plugin.data import write_synthetic_dataset

        data = tmp / "data"
        write_synthetic_dataset(data, "train", scenes=1, frames=steps_needed + 20, height=args.height,
                                width=args.width, progress=False)
    tic = time.perf_counter()
    for image in find_images(data / "train"):
        load_or_compute_priors(image, write=True)
    fill_seconds = time.perf_counter() - tic
    cuda = torch.device(args.device).type == "cuda"
    load_before = os.getloadavg()
    rows = []
    for name in args.variants:
        for amp in (False, True):
            row = {"variant": name, "amp": amp}
            if amp and not cuda:
                rows.append(row | {"skipped": "AMP needs CUDA"})
                continue
            cfg = TrainConfig(dataset="synthetic", data=str(data), height=args.height, width=args.width,
                              batch_size=args.batch_size, num_layers=args.num_layers, num_workers=args.num_workers,
                              max_steps=args.warmup + args.steps, out=str(tmp / f"{name}-{amp}"), progress=False,
                              device=args.device, amp=amp, seed=0, **VARIANTS[name])
            trainer = Trainer(cfg)
            if trainer.steps_per_epoch < args.warmup + args.steps:
                raise SystemExit(f"{data} gives {trainer.steps_per_epoch} batches of {args.batch_size}; "
                                 f"--warmup + --steps need {args.warmup + args.steps}: pass a larger --data")
            rows.append(row | measure(trainer, args.steps, args.warmup))
            del trainer
            if cuda:
                torch.cuda.empty_cache()
    device_name = torch.cuda.get_device_name(args.device) if cuda else platform.processor() or platform.machine()
    print(f"{args.device} ({device_name}), {args.height}x{args.width}, batch {args.batch_size}, "
          f"ResNet-{args.num_layers}, {args.num_workers} workers, {args.steps} timed steps")
    print(f"{'variant':<10}{'amp':>5}{'images/s':>10}{'s/step':>9}{'peak MiB':>10}")
    for r in rows:
        if "skipped" in r:
            print(f"{r['variant']:<10}{'on':>5}   skipped: {r['skipped']}")
        else:
            print(f"{r['variant']:<10}{'on' if r['amp'] else 'off':>5}{r['images_per_s']:>10.2f}{r['step_s']:>9.3f}"
                  f"{r['peak_memory_mib']:>10.0f}")
    result = {
        "device": args.device, "device_name": device_name, "torch": torch.__version__,
        "resolution": [args.height, args.width], "batch_size": args.batch_size, "num_layers": args.num_layers,
        "num_workers": args.num_workers, "steps": args.steps, "warmup": args.warmup,
        "torch_threads": torch.get_num_threads(), "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "cpu_count": os.cpu_count(), "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "prior_cache_fill_s": fill_seconds, "data": str(args.data) if args.data else "rendered: 1 scene",
        "results": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
