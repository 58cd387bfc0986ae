"""The relative-pose evaluation of a pose network (the ScanNet pose protocol, ``plnet eval --dataset scannet-pose``)."""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Subset


@torch.no_grad()
def evaluate_pose(pose_net, dataset, height: int, width: int, device: str | torch.device = "cpu",
                  max_pairs: int | None = None, progress: bool = True) -> dict:
    """Relative-pose errors of a pose network on frame pairs (the ScanNet pose protocol).

    Args:
        pose_net: ``pose_net(earlier, later) -> (B, 4, 4)`` mapping points of the first frame's
            camera into the second's (the bundled ``PoseNet``).
        dataset: yields ``color`` (2, 3, H, W) and ``pose_gt`` (4, 4) = inv(P_2) P_1
            (:class:`~plnet_plugin.data.scannet.ScanNetPoseTest`).
        height, width: the network's input size; frames are resized to it.
        device: where the network runs.
        max_pairs: score only the first N pairs.
        progress: tqdm progress bar.

    Returns:
        :func:`plnet_plugin.metrics.pose_errors` of all pairs (per-pair tensors and means) plus
        ``num_pairs`` and ``per_pair`` rows.
    """
    from plnet_plugin.metrics import pose_errors

    if max_pairs is not None:
        dataset = Subset(dataset, range(min(int(max_pairs), len(dataset))))
    was_training = pose_net.training
    pose_net = pose_net.to(device).eval()
    names, predicted, truth = [], [], []
    iterator = DataLoader(dataset, batch_size=None, shuffle=False)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, total=len(dataset), desc="pose", unit="pair")
    for position, sample in enumerate(iterator):
        frames = F.interpolate(sample["color"].to(device), size=(height, width), mode="bilinear",
                               align_corners=False, antialias=True)
        predicted.append(pose_net(frames[:1], frames[1:])[0].double().cpu())
        truth.append(sample["pose_gt"].double())
        names.append(str(sample.get("name", position)))
    pose_net.train(was_training)
    errors = pose_errors(torch.stack(truth), torch.stack(predicted))
    rows = [{"name": name, **{k: float(errors[k][i]) for k in ("rot_deg", "t_deg", "t_cm")}} for i, name in enumerate(names)]
    return {**errors, "num_pairs": len(rows), "per_pair": rows}


def load_pose_net(path: str | Path, map_location: str | torch.device = "cpu"):
    """The pose network of a ``plnet train`` checkpoint and the training resolution ``(net, (H, W))``."""
    from plnet_plugin.baseline.checkpoint import load_checkpoint, load_state
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.pose import PoseNet

    ckpt = load_checkpoint(path, map_location, required=("config", "model"))
    config = TrainConfig.from_dict(ckpt["config"]).resolve()
    net = PoseNet(config.num_layers, None, config.pose_translation_scale)
    prefix = "pose."
    load_state(net, {k[len(prefix):]: v for k, v in ckpt["model"].items() if k.startswith(prefix)}, "pose network", path)
    return net.to(map_location).eval(), (config.height, config.width)
