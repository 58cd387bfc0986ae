"""How far can the photometric loss pull a camera pose? The diagnosis behind ``--pose gt``.

For synthetic training samples (96x128, frames t and t +- k) this measures, per frame step k:

* the mean optical flow of the true motion, in pixels;
* the photometric loss (PLNet's rho, mean per source frame) of four warps: no motion
  (identity), the true depth and motion (``gt``), a constant depth with the true motion
  (``const``: what depth adds once the motion is right) and the true depth with the rotation only;
* ``free pose``: the loss after optimising a free 6-DoF motion per sample (Adam, lr 1e-3, the
  true depth) from the identity, and the share of the identity-to-gt gap it closes. When this is
  far below 1 the loss has a local minimum near "no motion", which a pose network trained from
  scratch sits in;
* the same with both frames blurred (Gaussian, sigma in pixels): a wider basin with the same
  geometry, which separates "the image content is too high-frequency" from "the warp is wrong";
* all of it for rooms rendered with one ray per pixel and with 3 x 3 (``--supersample``, the
  writer's default): what the aliasing of one ray per pixel does to the basin.

Prints a table and writes ``benchmarks/results/bench_photometric_basin.json``.

    OMP_NUM_THREADS=2 python benchmarks/bench_photometric_basin.py
    python benchmarks/bench_photometric_basin.py --steps 60 --samples 2 --frame-steps 3 10   # quick
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import torch
import torchvision.transforms.functional as TF

from plnet_plugin.baseline.photometric import photometric_loss
from plnet_plugin.baseline.view_synthesis import relative_motion, transformation_from_parameters, warp_source
from plnet_plugin.data.sequence import SyntheticIndoor
from plnet_plugin.data.synthetic.writer import write_synthetic_dataset


def load_batch(root: Path, frame_step: int, samples: int) -> dict:
    """``samples`` evenly spaced 3-frame samples (0, -k, +k), no augmentation, holes filled."""
    dataset = SyntheticIndoor(root, "train", height=96, width=128, frames=3, frame_step=frame_step, augment=False)
    picks = torch.linspace(0, len(dataset) - 1, samples).round().long().tolist()
    batch = torch.utils.data.default_collate(
        [{k: dataset[i][k] for k in ("color", "K", "pose_gt", "depth_gt")} for i in picks])
    depth = batch["depth_gt"]
    batch["depth_gt"] = torch.where(depth > 0, depth, depth[depth > 0].median())
    return batch


def per_source_loss(target, source, depth, motion, K) -> float:
    return float(photometric_loss(target, warp_source(source, depth, motion, K)[0][:, None], mode="sum"))


def free_pose(target, source, depth, K, steps: int) -> float:
    """Loss after fitting a free axis-angle + translation per sample from the identity."""
    B = target.shape[0]
    axisangle = torch.zeros(B, 3, requires_grad=True)
    translation = torch.zeros(B, 3, requires_grad=True)
    optimiser = torch.optim.Adam([axisangle, translation], lr=1e-3)
    for _ in range(steps):
        motion = transformation_from_parameters(axisangle, translation)
        loss = photometric_loss(target, warp_source(source, depth, motion, K)[0][:, None], mode="sum")
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    with torch.no_grad():
        return per_source_loss(target, source, depth, transformation_from_parameters(axisangle, translation), K)


def measure(batch: dict, steps: int, blur: float) -> dict:
    color, K, depth = batch["color"], batch["K"], batch["depth_gt"]
    if blur > 0:
        size = 2 * int(round(3 * blur)) + 1
        color = torch.stack([TF.gaussian_blur(color[:, i], [size, size], [blur, blur]) for i in range(color.shape[1])], 1)
    motions = relative_motion(batch["pose_gt"])
    target = color[:, 0]
    rows = []
    for f in range(motions.shape[1]):
        source, motion = color[:, f + 1], motions[:, f]
        identity = torch.eye(4).expand_as(motion)
        rotation = motion.clone()
        rotation[:, :3, 3] = 0
        _, moved = warp_source(source, depth, motion, K)
        _, still = warp_source(source, depth, identity, K)
        constant = torch.full_like(depth, float(depth.median()))
        row = {"flow_px": float((moved - still).norm(dim=1).mean()),
               "identity": per_source_loss(target, source, depth, identity, K),
               "gt": per_source_loss(target, source, depth, motion, K),
               "const": per_source_loss(target, source, constant, motion, K),
               "rotation_only": per_source_loss(target, source, depth, rotation, K),
               "free_pose": free_pose(target, source, depth, K, steps)}
        rows.append(row)
    out = {key: sum(r[key] for r in rows) / len(rows) for key in rows[0]}
    gap = out["identity"] - out["gt"]
    out["gap_closed"] = (out["identity"] - out["free_pose"]) / gap if gap > 0 else float("nan")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frame-steps", type=int, nargs="+", default=[2, 3, 5, 10])
    parser.add_argument("--blur", type=float, default=2.0, help="sigma (px) of the blurred variant; 0 = skip")
    parser.add_argument("--samples", type=int, default=4, help="samples per frame step")
    parser.add_argument("--steps", type=int, default=250, help="Adam steps of the free-pose fit")
    parser.add_argument("--supersample", type=int, nargs="+", default=[1, 3],
                        help="rays per pixel along each axis of the rendered rooms, one set per value")
    parser.add_argument("--data", type=Path, default=None,
                        help="a synthetic root (default: render 2 rooms per --supersample value)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_photometric_basin.json"))
    args = parser.parse_args()
    torch.manual_seed(0)
    tic = time.perf_counter()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        sets = [(None, args.data)] if args.data is not None else [(s, Path(tmp) / f"s{s}") for s in args.supersample]
        for supersample, root in sets:
            if supersample is not None:
                write_synthetic_dataset(root, "train", scenes=2, frames=60, height=96, width=128, progress=False,
                                        supersample=supersample)
            for k in args.frame_steps:
                batch = load_batch(root, k, args.samples)
                for blur in ([0.0, args.blur] if args.blur > 0 else [0.0]):
                    results.append({"supersample": supersample, "frame_step": k, "blur_sigma": blur,
                                    **measure(batch, args.steps, blur)})
    header = ("rays/px", "k", "blur", "flow px", "identity", "gt", "const", "rot only", "free pose", "gap closed")
    print(" | ".join(f"{h:>9}" for h in header))
    for r in results:
        rays = "-" if r["supersample"] is None else r["supersample"] ** 2
        cells = [rays, r["frame_step"], r["blur_sigma"], r["flow_px"], r["identity"], r["gt"], r["const"],
                 r["rotation_only"], r["free_pose"], r["gap_closed"]]
        print(" | ".join(f"{c:>9.4g}" if isinstance(c, float) else f"{c:>9}" for c in cells))
    report = {"results": results, "samples": args.samples, "free_pose_steps": args.steps,
              "resolution": [96, 128], "seconds": time.perf_counter() - tic, "torch_threads": torch.get_num_threads(),
              "machine": platform.processor() or platform.machine()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out} ({report['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
