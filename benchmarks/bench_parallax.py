"""How much of the flow between a target and its source frame depends on depth, per camera motion.

Self-supervised depth learns only from the part of the optical flow that depends on depth: the
flow of the camera's translation. The flow of its rotation is the same for every depth, so a pose
network can explain it without any depth at all. For each camera-motion preset of the synthetic
renderer and each frame step k, this renders rooms at the training resolution and measures, over
all pixels of pairs (t, t + k):

- ``t_cm`` / ``rot_deg``: the median camera translation and rotation between the two frames;
- ``flow_px``: the median length of the true flow (true depth, true motion);
- ``trans_flow_px``: the median length of the flow that the translation adds to the rotation's;
- ``depth10_px``: the median shift of the warp when the depth is 10 % off, i.e. how far the
  photometric loss must see to tell a 10 % depth error (it scales with the translation only).

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_parallax.py --out benchmarks/results/parallax.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from plnet_plugin.baseline.view_synthesis import project, relative_motion
from plnet_plugin.data.synthetic import CAMERA_MOTIONS, SyntheticScene, scene_config
from plnet_plugin.geometry import backproject, pixel_rays


def pair_flows(depth: torch.Tensor, T: torch.Tensor, K: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-pixel flow lengths (H*W,) of the motion T (4, 4) for the target depth (H, W)."""
    H, W = depth.shape
    rays = pixel_rays(K[None], H, W)
    points = backproject(depth[None, None], rays)
    u = project(rays, K[None])
    R, t = T[:3, :3], T[:3, 3:]
    flat = points.reshape(3, -1)

    def warp(p):
        return project(p.reshape(1, 3, H, W), K[None])

    full = warp(R @ flat + t)
    rot = warp(R @ flat)
    off = warp(R @ (1.1 * flat) + t)
    return {
        "flow_px": (full - u).norm(dim=1).flatten(),
        "trans_flow_px": (full - rot).norm(dim=1).flatten(),
        "depth10_px": (off - full).norm(dim=1).flatten(),
    }


def measure(motion: str, step: int, scenes: int, frames: int, height: int, width: int, pairs: int) -> dict:
    stats: dict[str, list] = {"t_cm": [], "rot_deg": [], "flow_px": [], "trans_flow_px": [], "depth10_px": []}
    for seed in range(scenes):
        scene = SyntheticScene(seed, height, width, num_frames=frames, config=scene_config(motion))
        K = torch.as_tensor(scene.K, dtype=torch.float32)
        for t in np.linspace(0, frames - 1 - step, pairs).astype(int):
            depth = scene.render(int(t))["depth"].float()
            P = scene.poses[[int(t), int(t) + step]][None].float()
            T = relative_motion(P)[0, 0]
            angle = torch.rad2deg(torch.arccos(((torch.trace(T[:3, :3]) - 1) / 2).clamp(-1, 1)))
            stats["t_cm"].append(float(T[:3, 3].norm() * 100))
            stats["rot_deg"].append(float(angle))
            for name, value in pair_flows(depth, T, K).items():
                stats[name].append(value)
    row = {"motion": motion, "k": step}
    for name, values in stats.items():
        joined = torch.cat(values) if isinstance(values[0], torch.Tensor) else torch.tensor(values)
        row[name] = round(float(joined.median()), 3)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--motions", nargs="+", default=list(CAMERA_MOTIONS), choices=CAMERA_MOTIONS)
    parser.add_argument("--steps", nargs="+", type=int, default=[1, 2, 3, 5, 10])
    parser.add_argument("--scenes", type=int, default=8, help="rooms (train seeds 0..N-1)")
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--pairs", type=int, default=12, help="frame pairs per room and step")
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/parallax.json"))
    args = parser.parse_args()
    tic = time.perf_counter()
    rows = [measure(m, k, args.scenes, args.frames, args.height, args.width, args.pairs)
            for m in args.motions for k in args.steps]
    header = ("motion", "k", "t_cm", "rot_deg", "flow_px", "trans_flow_px", "depth10_px")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(str(row[h]) for h in header) + " |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"rows": rows, "settings": vars(args) | {"out": str(args.out)},
                                    "seconds": round(time.perf_counter() - tic, 1)}, indent=1) + "\n")
    print(f"wrote {args.out} ({time.perf_counter() - tic:.0f} s)")


if __name__ == "__main__":
    main()
