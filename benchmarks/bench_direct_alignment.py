"""How well direct photometric alignment recovers the camera motion of the embedded data, by depth.

The trainer's ``pose_refine`` aligns each target with its sources on the depth network's current
(normalised) depth, starting from the pose network's motion. This measures what that alignment
returns on rendered pairs of the walking camera at the training resolution, started from no
motion (the identity, what an untrained pose network gives), for depths of decreasing quality:

- ``true``: the rendered depth;
- ``noisy``: the rendered depth times a smooth random field of ±20 % (a depth network that has
  the layout but not the detail);
- ``constant``: one value per image, the rendered depth's mean (an untrained depth network);

each divided by its mean as ``normalise_depth`` does, and, for the rendered depth, without the
blur and without the pyramid. It reports the mean rotation error and translation-direction
error (``plnet_plugin.metrics.pose_errors``) against the rendered motion, the median ratio of
the translation length to the true one over the mean depth (1 = right scale), and the seconds per
pair. ``identity`` is the starting guess: its rotation error is the rotation itself, and a zero
translation has no direction.

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_direct_alignment.py --out benchmarks/results/direct_alignment.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from plnet_plugin.baseline.direct_alignment import refine_motion
from plnet_plugin.baseline.view_synthesis import relative_motion
from plnet_plugin.data.synthetic import SyntheticScene, scene_config
from plnet_plugin.metrics.pose import pose_errors


def rendered_pairs(scenes: int, frames: int, pairs: int, step: int, height: int, width: int) -> dict:
    """Targets, sources (N, 3, H, W) in [0, 1], target depths (N, 1, H, W), K (N, 3, 3) and the
    rendered target-to-source motions (N, 4, 4) of ``pairs`` pairs (t, t + step) per room."""
    out: dict[str, list] = {"target": [], "source": [], "depth": [], "K": [], "motion": []}
    for seed in range(scenes):
        scene = SyntheticScene(seed, height, width, num_frames=frames, config=scene_config("walk"))
        for t in np.linspace(0, frames - 1 - step, pairs).astype(int):
            first, second = scene.render(int(t)), scene.render(int(t) + step)
            out["target"].append(first["rgb"].permute(2, 0, 1).float() / 255)
            out["source"].append(second["rgb"].permute(2, 0, 1).float() / 255)
            out["depth"].append(first["depth"].float()[None])
            out["K"].append(scene.K.float())
            out["motion"].append(relative_motion(scene.poses[[int(t), int(t) + step]][None].float())[0, 0])
    return {k: torch.stack(v) for k, v in out.items()}


def smooth_noise(shape: tuple[int, ...], amplitude: float, seed: int) -> torch.Tensor:
    """A random field in [1 - amplitude, 1 + amplitude], smooth over about a quarter of the image."""
    coarse = torch.rand(shape[0], 1, 4, 4, generator=torch.Generator().manual_seed(seed)) * 2 - 1
    return 1 + amplitude * F.interpolate(coarse, shape[-2:], mode="bicubic", align_corners=False).clamp(-1, 1)


def score(motion: torch.Tensor, estimate: torch.Tensor, mean_depth: torch.Tensor) -> dict:
    errors = pose_errors(motion, estimate)
    true_length = motion[:, :3, 3].norm(dim=1) / mean_depth
    scale = estimate[:, :3, 3].norm(dim=1) / true_length.clamp_min(1e-9)
    return {"rot_err_deg": round(errors["mean_rot_deg"], 3), "t_err_deg": round(errors["mean_t_deg"], 2),
            "t_scale": round(float(scale.median()), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=8, help="rooms (train seeds 0..N-1)")
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--pairs", type=int, default=4, help="frame pairs per room")
    parser.add_argument("--step", type=int, default=5, help="frame step k (the synthetic preset's)")
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--iterations", type=int, default=5, help="per level (the synthetic preset's pose_refine)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/direct_alignment.json"))
    args = parser.parse_args()
    tic = time.perf_counter()
    data = rendered_pairs(args.scenes, args.frames, args.pairs, args.step, args.height, args.width)
    N = data["target"].shape[0]
    mean = data["depth"].mean(dim=(1, 2, 3), keepdim=True)
    depths = {"true": data["depth"], "noisy": data["depth"] * smooth_noise(data["depth"].shape, 0.2, 0),
              "constant": mean.expand_as(data["depth"])}
    identity = torch.eye(4).expand(N, 4, 4)
    settings = [(name, name, {}) for name in depths]
    settings += [("true, no blur", "true", {"blur_sigma": 0.0}), ("true, full resolution only", "true", {"levels": (1,)})]
    no_motion = {"rot_err_deg": round(pose_errors(data["motion"], identity)["mean_rot_deg"], 3)}
    rows = [{"setting": "identity (no alignment)", **no_motion, "t_err_deg": None, "t_scale": 0.0, "s_per_pair": 0.0}]
    for label, depth_name, options in settings:
        depth = depths[depth_name]
        start = time.perf_counter()
        refined = refine_motion(data["target"], data["source"][:, None], depth / depth.mean(dim=(1, 2, 3), keepdim=True),
                                identity[:, None], data["K"], iterations=args.iterations, **options).motion[:, 0]
        seconds = (time.perf_counter() - start) / N
        rows.append({"setting": label, **score(data["motion"], refined, mean.flatten()), "s_per_pair": round(seconds, 4)})
    header = ("setting", "rot_err_deg", "t_err_deg", "t_scale", "s_per_pair")
    print(f"{N} pairs, k = {args.step}, {args.height}x{args.width}, walking camera")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(str(row[h]) for h in header) + " |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"rows": rows, "pairs": N, "settings": vars(args) | {"out": str(args.out)},
                                    "torch_threads": torch.get_num_threads(), "load_average": os.getloadavg(),
                                    "seconds": round(time.perf_counter() - tic, 1)}, indent=1) + "\n")
    print(f"wrote {args.out} ({time.perf_counter() - tic:.0f} s)")


if __name__ == "__main__":
    main()
