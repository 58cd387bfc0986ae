"""Can the pose network represent the camera motion of the synthetic set? Supervised regression.

Trains :class:`~plnet_plugin.baseline.pose.PoseNet` from scratch to regress the rendered relative
motion T_{0->f} of each (target, source) pair (L1 on the axis-angle rotation and the translation,
both in the network's own output units), with the trainer's optimiser (Adam, the given lr) and
data (colour-jittered, flipped clips), and logs the rotation and translation-direction errors
(:func:`plnet_plugin.metrics.pose_errors`) and the translation scale on training batches and on
held-out rooms. If supervision reaches the motion and the photometric loss does not, the network
can represent the motion and the self-supervised problem is in finding it.

Run::

    OMP_NUM_THREADS=1 python benchmarks/diagnose_pose.py --data DATA --steps 600 \
        --out benchmarks/results/pose_supervised.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from kornia.geometry.conversions import rotation_matrix_to_axis_angle
from torch.utils.data import DataLoader

from plnet_plugin.baseline.pose import PoseNet
from plnet_plugin.baseline.view_synthesis import relative_motion
from plnet_plugin.data.sequence import SyntheticIndoor
from plnet_plugin.metrics.pose import pose_errors


def pairs(batch: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(earlier, later) image pairs in temporal order and the true motion earlier -> later."""
    frames, offsets = batch["color_aug"], batch["offsets"][0].tolist()
    T = relative_motion(batch["pose_gt"])  # target -> source f
    earlier, later, motion = [], [], []
    for i, o in enumerate(offsets):
        if o > 0:
            earlier.append(frames[:, 0]), later.append(frames[:, i + 1]), motion.append(T[:, i])
        else:
            earlier.append(frames[:, i + 1]), later.append(frames[:, 0]), motion.append(torch.linalg.inv(T[:, i]))
    return torch.cat(earlier), torch.cat(later), torch.cat(motion)


def errors(net: PoseNet, batch: dict) -> dict[str, float]:
    earlier, later, T = pairs(batch)
    with torch.no_grad():
        pred = net(earlier, later)
    e = pose_errors(T, pred)
    scale = (pred[:, :3, 3].norm(dim=1) / T[:, :3, 3].norm(dim=1).clamp_min(1e-9)).median()
    true_rot = torch.rad2deg(rotation_matrix_to_axis_angle(T[:, :3, :3]).norm(dim=1)).mean()
    return {"rot_err_deg": e["mean_rot_deg"], "t_err_deg": e["mean_t_deg"], "t_scale": float(scale),
            "true_rot_deg": float(true_rot)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="synthetic root with train/ and test/ splits")
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--frame-step", type=int, default=5)
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--log-every", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/pose_supervised.json"))
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    train = SyntheticIndoor(args.data, "train", height=args.height, width=args.width, frame_step=args.frame_step,
                            augment=True, seed=args.seed)
    # the test rooms have 10 frames: offsets of at most 4 leave targets with both sources
    test = SyntheticIndoor(args.data, "test", height=args.height, width=args.width, frame_step=min(args.frame_step, 4),
                           augment=False)
    held_out = next(iter(DataLoader(test, batch_size=min(64, len(test)), shuffle=False)))
    net = PoseNet(18)
    optimiser = torch.optim.Adam(net.parameters(), lr=args.lr)
    loader = DataLoader(train, batch_size=args.batch_size, shuffle=True, drop_last=True,
                        generator=torch.Generator().manual_seed(args.seed))
    log, step, tic = [], 0, time.perf_counter()
    while step < args.steps:
        for batch in loader:
            net.train()
            earlier, later, T = pairs(batch)
            axisangle, translation = net.decoder(net.encoder(torch.cat([earlier, later], 1))[-1])
            target_aa = rotation_matrix_to_axis_angle(T[:, :3, :3].contiguous())
            loss = (axisangle - target_aa).abs().mean() + (translation - T[:, :3, 3]).abs().mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            step += 1
            if step % args.log_every == 0 or step == args.steps:
                net.eval()
                row = {"step": step, "loss": float(loss), "train": errors(net, batch), "held_out": errors(net, held_out)}
                log.append(row)
                print(json.dumps(row), flush=True)
            if step >= args.steps:
                break
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"log": log, "settings": {k: str(v) for k, v in vars(args).items()},
                                    "seconds": round(time.perf_counter() - tic, 1)}, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
