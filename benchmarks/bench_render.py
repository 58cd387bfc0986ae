"""Synthetic renderer speed and scene statistics.

Renders frames of several scenes at 240x320 (ray casting, shading, plane ids and visible lines;
no disk) with 1 and 2 torch threads, and with 2 single-threaded processes at once (how
``plnet synth --workers 2`` uses two cores), and reports frames/s from wall-clock time and the
CPU time per frame (1000 / cpu ms is the rate one idle core gives when other jobs share the
machine).  Also reports the camera baseline between t and t+k, the low-texture pixel share, and
what anti-aliasing buys: at the ablation's 96x128, the training loss's per-pixel photometric error
(SSIM + L1) of frame t+5 warped into frame t with the true depth, pose and K, and the CPU time per
frame, for 1 and 3 x 3 rays per pixel.  Prints a table and writes
``benchmarks/results/bench_render.json``.

    OMP_NUM_THREADS=2 python benchmarks/bench_render.py
    python benchmarks/bench_render.py --scenes 2 --frames 10 --height 60 --width 80   # quick
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from plnet_plugin.data import SyntheticScene


def time_render(seeds: list[int], frames: int, height: int, width: int, threads: int) -> dict:
    torch.set_num_threads(threads)
    scenes = [SyntheticScene(seed=s, height=height, width=width, num_frames=max(frames, 2) * 10) for s in seeds]
    for s in scenes:
        s.render(0)
    wall = cpu = 0.0
    for s in scenes:
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(frames):
            s.render(i * 10)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
    n = frames * len(scenes)
    return {"threads": threads, "frames": n, "wall_fps": n / wall, "cpu_ms_per_frame": 1e3 * cpu / n}


def _render_worker(job: tuple[int, int, int, int]) -> tuple[int, float, float, float]:
    """Render ``frames`` frames of scene ``seed`` single-threaded; returns (frames, start, end, cpu s)."""
    seed, frames, height, width = job
    torch.set_num_threads(1)
    scene = SyntheticScene(seed=seed, height=height, width=width, num_frames=max(frames, 2) * 10)
    scene.render(0)
    start, c0 = time.time(), time.process_time()
    for i in range(frames):
        scene.render(i * 10)
    return frames, start, time.time(), time.process_time() - c0


def time_processes(seeds: list[int], frames: int, height: int, width: int, processes: int) -> dict:
    """Aggregate frames/s of ``processes`` single-threaded processes rendering different scenes at once."""
    jobs = [(seeds[i % len(seeds)], frames, height, width) for i in range(processes)]
    with multiprocessing.get_context("spawn").Pool(processes) as pool:
        out = pool.map(_render_worker, jobs)
    n = sum(o[0] for o in out)
    span = max(o[2] for o in out) - min(o[1] for o in out)
    return {"processes": processes, "frames": n, "wall_fps": n / span,
            "cpu_ms_per_frame": 1e3 * sum(o[3] for o in out) / n}


def scene_statistics(seeds: list[int], height: int, width: int) -> dict:
    moves = {k: [] for k in (1, 2, 3, 5, 10)}
    turns = {k: [] for k in moves}
    shares = []
    for seed in seeds:
        s = SyntheticScene(seed=seed, height=height, width=width, num_frames=300)
        pos = s.poses[:, :3, 3].numpy()
        rot = s.poses[:, :3, :3].numpy()
        for k, move in moves.items():
            move.extend(np.linalg.norm(pos[k:] - pos[:-k], axis=1))
            rel = np.einsum("fji,fjk->fik", rot[:-k], rot[k:])
            cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)
            turns[k].extend(np.degrees(np.arccos(cos)))
        for index in (0, 100, 200, 299):
            grey = cv2.cvtColor(s.render(index)["rgb"].numpy(), cv2.COLOR_RGB2GRAY).astype(np.float32) / 255
            grad = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0) / 8, cv2.Sobel(grey, cv2.CV_32F, 0, 1) / 8)
            shares.append(float((cv2.dilate(grad, np.ones((5, 5))) < 0.01).mean()))
    return {
        "baseline_cm": {str(k): {"median": 100 * float(np.median(v)), "p10": 100 * float(np.percentile(v, 10)),
                                 "p90": 100 * float(np.percentile(v, 90))} for k, v in moves.items()},
        "rotation_deg": {str(k): {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))}
                         for k, v in turns.items()},
        "low_texture_share": {"mean": float(np.mean(shares)), "min": float(np.min(shares)), "max": float(np.max(shares))},
    }


def photometric_error_at_truth(seeds: list[int], height: int, width: int, supersample: int, k: int = 5) -> dict:
    """Mean photometric error (SSIM + L1, the training loss's per-pixel term) of frame t + k warped
    into frame t with the true depth, motion and K, over 3 targets per scene; and CPU ms per frame."""
    from plnet_plugin.baseline.photometric import photometric_error
    from plnet_plugin.baseline.view_synthesis import relative_motion, warp_source

    torch.set_num_threads(1)
    errors, cpu, frames = [], 0.0, 0
    with torch.no_grad():
        for seed in seeds:
            scene = SyntheticScene(seed=seed, height=height, width=width, num_frames=120, supersample=supersample)
            for t in (20, 60, 100):
                c0 = time.process_time()
                a, b = scene.render(t), scene.render(t + k)
                cpu, frames = cpu + time.process_time() - c0, frames + 2
                image = [f["rgb"].permute(2, 0, 1)[None].float() / 255 for f in (a, b)]
                motion = relative_motion(torch.stack([a["pose"], b["pose"]])[None].float())[:, 0]
                warped, _ = warp_source(image[1], a["depth"][None, None], motion, a["K"].float()[None])
                errors.append(float(photometric_error(warped, image[0]).mean()))
    return {"supersample": supersample, "frame_step": k, "error_at_truth": float(np.mean(errors)),
            "error_per_scene": [float(np.mean(errors[3 * i:3 * i + 3])) for i in range(len(seeds))],
            "cpu_ms_per_frame": 1e3 * cpu / frames}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--frames", type=int, default=20, help="frames timed per scene")
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--processes", type=int, default=2, help="also time this many 1-thread processes at once")
    parser.add_argument("--alias-resolution", type=int, nargs=2, default=[96, 128], metavar=("H", "W"),
                        help="resolution of the anti-aliasing comparison (default: 96 128, the ablation's)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "bench_render.json")
    args = parser.parse_args()
    seeds = list(range(args.scenes))
    load_before = os.getloadavg()
    timings = [time_render(seeds, args.frames, args.height, args.width, t) for t in args.threads]
    parallel = time_processes(seeds, args.frames * len(seeds), args.height, args.width, args.processes)
    stats = scene_statistics(seeds, args.height, args.width)
    aliasing = [photometric_error_at_truth(seeds, *args.alias_resolution, supersample=s) for s in (1, 3)]
    result = {
        "resolution": [args.height, args.width], "scenes": args.scenes, "timings": timings, "processes": parallel,
        **stats, "aliasing": {"resolution": args.alias_resolution, "rows": aliasing},
        "load_average_before": load_before, "load_average_after": os.getloadavg(), "cpu_count": os.cpu_count(),
        "torch": torch.__version__, "machine": platform.processor() or platform.machine(),
    }
    print(f"render {args.height}x{args.width}, {args.scenes} scenes (load avg before {load_before[0]:.2f}, "
          f"after {result['load_average_after'][0]:.2f} on {os.cpu_count()} cores)")
    print(f"{'threads':>7} {'frames':>6} {'wall fps':>9} {'cpu ms/frame':>13}")
    for t in timings:
        print(f"{t['threads']:>7} {t['frames']:>6} {t['wall_fps']:>9.1f} {t['cpu_ms_per_frame']:>13.1f}")
    print(f"{parallel['processes']} single-threaded processes at once: {parallel['frames']} frames, "
          f"{parallel['wall_fps']:.1f} frames/s together, {parallel['cpu_ms_per_frame']:.1f} cpu ms/frame")
    print(f"{'offset k':>8} {'median cm':>10} {'p10':>6} {'p90':>6} {'median deg':>11} {'p90 deg':>8}")
    for k, v in stats["baseline_cm"].items():
        r = stats["rotation_deg"][k]
        print(f"{k:>8} {v['median']:>10.2f} {v['p10']:>6.2f} {v['p90']:>6.2f} {r['median']:>11.2f} {r['p90']:>8.2f}")
    lt = stats["low_texture_share"]
    print(f"low-texture share (5x5 max |grad| < 0.01): mean {lt['mean']:.2f} min {lt['min']:.2f} max {lt['max']:.2f}")
    print(f"anti-aliasing at {args.alias_resolution[0]}x{args.alias_resolution[1]}: photometric error of t+5 warped "
          "into t with the true depth and pose")
    print(f"{'rays/px':>7} {'error':>7} {'per scene':>30} {'cpu ms/frame':>13}")
    for row in aliasing:
        scenes = " ".join(f"{e:.4f}" for e in row["error_per_scene"])
        print(f"{row['supersample'] ** 2:>7} {row['error_at_truth']:>7.4f} {scenes:>30} {row['cpu_ms_per_frame']:>13.1f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
