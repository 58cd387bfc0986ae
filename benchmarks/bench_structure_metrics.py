"""Speed of the flatness / straightness evaluation on a synthetic NYU-sized test set.

654 images at 448 x 608 (the NYU ground-truth resolution after the 16-px crop), each with about
40 plane instances (Voronoi cells of random planes, Kinect-like noise, 5 % invalid pixels) and 50
line supports (2-px-wide rasterised segments). Only the metric calls are timed; generating the
scenes is not. Prints a table and writes ``benchmarks/results/structure_metrics.json``.

    OMP_NUM_THREADS=2 python benchmarks/bench_structure_metrics.py
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import torch

from plnet_plugin.metrics import DepthMetricAccumulator, StructureMetricAccumulator, structure_statistics

NYU_K_CROPPED = torch.tensor([[518.8579, 0.0, 325.5824 - 16], [0.0, 519.4696, 253.7362 - 16], [0.0, 0.0, 1.0]])


def make_rays(height: int, width: int) -> torch.Tensor:
    K = NYU_K_CROPPED.double()
    v, u = torch.meshgrid(torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64), indexing="ij")
    return torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)])


def make_scene(rays: torch.Tensor, planes: int, lines: int, generator: torch.Generator):
    """One synthetic image: gt depth, predicted depth, plane labels, line labels."""
    _, height, width = rays.shape
    seeds = torch.rand(planes, 2, generator=generator, dtype=torch.float64) * torch.tensor([height, width])
    v, u = torch.meshgrid(torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64), indexing="ij")
    dist = (v[None] - seeds[:, 0, None, None]) ** 2 + (u[None] - seeds[:, 1, None, None]) ** 2
    cell = dist.argmin(0)
    normals = torch.randn(planes, 3, generator=generator, dtype=torch.float64) * torch.tensor([0.4, 0.4, 1.0])
    normals[:, 2] = -normals[:, 2].abs() - 0.3
    normals = normals / normals.norm(dim=1, keepdim=True)
    offsets = torch.rand(planes, generator=generator, dtype=torch.float64) * 4 + 1
    n_dot_p = (normals[cell].permute(2, 0, 1) * rays).sum(0)
    gt = (offsets[cell] / -n_dot_p).clamp(0.5, 10.0)
    gt = gt + torch.randn(gt.shape, generator=generator, dtype=torch.float64) * 0.003 * gt**2
    pred = gt * (1 + 0.05 * torch.sin(u / 57.0) * torch.cos(v / 41.0)) * 0.37
    pred = pred * (1 + 0.01 * torch.randn(gt.shape, generator=generator, dtype=torch.float64))
    gt[torch.rand(gt.shape, generator=generator) < 0.05] = 0.0
    plane_labels = cell + 1
    plane_labels[torch.rand(gt.shape, generator=generator) < 0.1] = 0
    # line supports: points every 0.5 px along each segment, thickened by one pixel across it
    start = torch.rand(lines, 2, generator=generator, dtype=torch.float64) * torch.tensor([height, width])
    angle = torch.rand(lines, generator=generator, dtype=torch.float64) * torch.pi
    length = torch.rand(lines, generator=generator, dtype=torch.float64) * 240 + 60
    direction = torch.stack([torch.sin(angle), torch.cos(angle)], 1)
    steps = torch.arange(0, 300, 0.5, dtype=torch.float64)
    along = steps[None, :].expand(lines, -1)
    inside = along <= length[:, None]
    across = torch.stack([-direction[:, 1], direction[:, 0]], 1)
    line_labels = torch.zeros(height, width, dtype=torch.long)
    for shift in (0.0, 1.0):
        points = start[:, None] + along[..., None] * direction[:, None] + shift * across[:, None]
        rows, cols = points[..., 0].round().long(), points[..., 1].round().long()
        ok = inside & (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
        ids = torch.arange(1, lines + 1)[:, None].expand(lines, steps.numel())
        line_labels[rows[ok], cols[ok]] = ids[ok]
    return gt.float(), pred.float(), plane_labels, line_labels


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=654)
    parser.add_argument("--batch", type=int, default=6)
    parser.add_argument("--height", type=int, default=448)
    parser.add_argument("--width", type=int, default=608)
    parser.add_argument("--planes", type=int, default=40)
    parser.add_argument("--lines", type=int, default=50)
    parser.add_argument("--distinct", type=int, default=24, help="distinct scenes generated and cycled")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "structure_metrics.json"))
    args = parser.parse_args()

    generator = torch.Generator().manual_seed(0)
    rays = make_rays(args.height, args.width)
    scenes = [make_scene(rays, args.planes, args.lines, generator) for _ in range(args.distinct)]
    rays32 = rays.float()
    timers = {"plane": 0.0, "line": 0.0, "depth": 0.0}
    cpu = {"plane": 0.0, "line": 0.0, "depth": 0.0}
    accumulators = {"plane": StructureMetricAccumulator("plane"), "line": StructureMetricAccumulator("line")}
    depth_acc = DepthMetricAccumulator()
    for first in range(0, args.images, args.batch):
        index = [(first + i) % args.distinct for i in range(min(args.batch, args.images - first))]
        gt, pred, plane_labels, line_labels = (torch.stack([scenes[i][k] for i in index]) for k in range(4))
        for kind, labels in (("plane", plane_labels), ("line", line_labels)):
            start, start_cpu = time.perf_counter(), time.process_time()
            accumulators[kind].add(structure_statistics(pred, gt, rays32, labels, kind))
            timers[kind] += time.perf_counter() - start
            cpu[kind] += time.process_time() - start_cpu
        start, start_cpu = time.perf_counter(), time.process_time()
        depth_acc.update(pred, gt)
        timers["depth"] += time.perf_counter() - start
        cpu["depth"] += time.process_time() - start_cpu

    results = {kind: acc.compute() for kind, acc in accumulators.items()}
    report = {
        "images": args.images,
        "resolution": [args.height, args.width],
        "batch": args.batch,
        "torch_threads": torch.get_num_threads(),
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "cpu": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        "load_average_1min": os.getloadavg()[0],
        "wall_seconds": {**timers, "structure_total": timers["plane"] + timers["line"]},
        "cpu_seconds": {**cpu, "structure_total": cpu["plane"] + cpu["line"]},
        "instances_per_image": {k: results[k]["num_instances"] / args.images for k in results},
        "reliable_fraction": {k: results[k]["reliable_fraction"] for k in results},
        "metrics": results,
        "depth_abs_rel": depth_acc.compute()["abs_rel"],
    }
    print(f"structure metrics, {args.images} images at {args.height}x{args.width}, batch {args.batch}, "
          f"{torch.get_num_threads()} torch threads")
    print(f"load average (1 min) {os.getloadavg()[0]:.1f}: wall time includes waiting for other processes")
    print("| part | wall s | CPU s | wall ms / image | instances / image | reliable |")
    print("|---|---|---|---|---|---|")
    rows = [(kind, timers[kind], cpu[kind], f"{report['instances_per_image'][kind]:.1f}",
             f"{report['reliable_fraction'][kind]:.2f}") for kind in ("plane", "line")]
    rows.append(("plane + line", timers["plane"] + timers["line"], cpu["plane"] + cpu["line"], "", ""))
    rows.append(("depth metrics", timers["depth"], cpu["depth"], "", ""))
    for name, wall, cpu_s, instances, reliable in rows:
        print(f"| {name} | {wall:.2f} | {cpu_s:.2f} | {1000 * wall / args.images:.1f} | {instances} | {reliable} |")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
