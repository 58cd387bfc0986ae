"""``plnet eval``: depth, flatness and straightness of a depth network on a test set.

:func:`evaluate_model` is the library entry point (the trainer's validation, the demo and the
ablation call it); ``plnet eval`` wraps it: it loads a checkpoint, builds the test set, evaluates
and writes ``metrics.json``, ``per_image.csv``, ``report.md`` and figures (:func:`write_evaluation`).

Per test sample (``color`` (1, 3, H, W) or (3, H, W), ``K`` (3, 3) at the colour resolution,
``depth_gt`` (1, H_g, W_g) metres, optional ``eval_mask``, ``plane_gt``, ``line_gt``):

1. the image is resized to the network's resolution (bilinear, antialiased) with K scaled alike,
   the network predicts depth at scale 0;
2. the prediction is resized to the ground truth's resolution by bilinear interpolation of
   inverse depth, then scored with :func:`plnet_plugin.metrics.depth_metrics` (per-image median
   scaling, clamp to the protocol's range, inside ``eval_mask``);
3. flatness and straightness (:func:`plnet_plugin.metrics.structure_statistics`) on the
   ground-truth resolution, rays from K, inside ``eval_mask``, on one or two instance sources:
   ``"pseudo"`` — superpixels and LSD lines of the test image itself (the paper's protocol,
   :func:`plnet_plugin.priors.cache.compute_priors` with its defaults, optionally cached on disk) —
   and ``"exact"`` — the ground-truth plane ids and rasterised line segments of the synthetic data,
   the latter restricted to the pixels whose ground-truth point lies on the 3-D segment
   (:func:`exact_line_support`; a rasterised strip along an occluding edge also sees the
   background).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Subset

from plnet_plugin.geometry import pixel_rays, scale_intrinsics
from plnet_plugin.metrics import (
    DEPTH_METRIC_NAMES,
    DepthMetricAccumulator,
    StructureMetricAccumulator,
    resize_depth,
    structure_statistics,
)

__all__ = [
    "PROTOCOLS",
    "EvalProtocol",
    "add_arguments",
    "build_test_dataset",
    "evaluate_model",
    "evaluate_pose",
    "exact_line_support",
    "load_pose_net",
    "main",
    "predict_depth",
    "write_evaluation",
]

STRUCTURE_KINDS = (("plane", "flatness"), ("line", "straightness"))
LABEL_SOURCES = ("pseudo", "exact")


@dataclass(frozen=True)
class EvalProtocol:
    """How a test set is scored.

    Attributes:
        name: protocol name (a key of :data:`PROTOCOLS`).
        min_depth, max_depth: valid ground truth and clamp of the scaled prediction (metres).
        median_scaling: per-image median scaling (all self-supervised protocols).
        structure_labels: instance sources for flatness / straightness, ``"pseudo"`` and/or
            ``"exact"``; empty: depth only.
        max_gt_deviation: reliability threshold on the ground-truth max deviation (0.3 m).
    """

    name: str
    min_depth: float = 0.01
    max_depth: float = 10.0
    median_scaling: bool = True
    structure_labels: tuple[str, ...] = ("pseudo",)
    max_gt_deviation: float = 0.3


#: The protocols of reference-notes section 4 and the synthetic benchmark.
PROTOCOLS: dict[str, EvalProtocol] = {
    "nyu": EvalProtocol("nyu"),
    "nyu-p2net": EvalProtocol("nyu-p2net", min_depth=0.1),
    "scannet": EvalProtocol("scannet", min_depth=0.1, structure_labels=()),
    "synthetic": EvalProtocol("synthetic", structure_labels=("pseudo", "exact")),
}


def _protocol(protocol: str | EvalProtocol) -> EvalProtocol:
    if isinstance(protocol, EvalProtocol):
        unknown = set(protocol.structure_labels) - set(LABEL_SOURCES)
        if unknown:
            raise ValueError(f"protocol.structure_labels must be among {LABEL_SOURCES}, got {sorted(unknown)}")
        return protocol
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {sorted(PROTOCOLS)} or an EvalProtocol, got {protocol!r}")
    return PROTOCOLS[protocol]


@torch.no_grad()
def predict_depth(model, image: torch.Tensor, K: torch.Tensor, size: tuple[int, int] | None = None) -> dict:
    """Run a ``DepthModel``-like network on images of any size.

    Args:
        model: ``model(image, K) -> {0: {"depth", ...}}`` with attributes ``height``, ``width``
            (its input resolution).
        image: float (B, 3, H, W) in [0, 1].
        K: float (B, 3, 3) or (3, 3), intrinsics at (H, W).
        size: (H_out, W_out) of the returned depth (default (H, W)).

    Returns:
        The scale-0 head output at the network's resolution, plus ``"depth_full"`` (B, 1, H_out,
        W_out): depth resized by bilinear interpolation of inverse depth.
    """
    K = K.unsqueeze(0).expand(image.shape[0], 3, 3) if K.ndim == 2 else K
    height, width = image.shape[-2:]
    net_h, net_w = int(model.height), int(model.width)
    if (height, width) != (net_h, net_w):
        net_image = F.interpolate(image, size=(net_h, net_w), mode="bilinear", align_corners=False, antialias=True)
    else:
        net_image = image
    net_K = scale_intrinsics(K.to(image.dtype), net_w / width, net_h / height)
    output = dict(model(net_image, net_K)[0])
    out_h, out_w = size or (height, width)
    output["depth_full"] = resize_depth(output["depth"], out_h, out_w)
    return output


def _sample_name(sample: dict, position: int) -> str:
    if "name" in sample:
        return str(sample["name"])
    path = sample.get("image_path")
    if path:
        path = Path(path)
        return f"{path.parent.parent.name}_{path.stem}" if path.parent.name == "rgb" else path.stem
    return f"{position:05d}"


def _pseudo_labels(rgb_uint8: np.ndarray, name: str, cache: Path | None) -> tuple[np.ndarray, np.ndarray]:
    from plnet_plugin.priors.cache import compute_priors, read_cached_priors, write_label_png

    if cache is not None:
        seg_path, line_path = cache / f"{name}_seg.png", cache / f"{name}_line.png"
        cached = read_cached_priors(seg_path, line_path, rgb_uint8.shape[:2])
        if cached is not None:
            return cached
    plane, line = compute_priors(rgb_uint8)
    if cache is not None:
        write_label_png(seg_path, plane)
        write_label_png(line_path, line)
    return plane, line


def exact_line_support(
    line_gt: torch.Tensor, depth_gt: torch.Tensor, rays: torch.Tensor, p3d: torch.Tensor, K: torch.Tensor,
    tolerance_px: float = 1.5,
) -> torch.Tensor:
    """Keep the pixels of rasterised ground-truth lines whose ground-truth 3-D point lies on the line.

    A rasterised segment is a 2-px-wide strip; where the line is an occluding edge, half the
    strip sees the surface behind. Those pixels are dropped: a pixel stays when its point
    X = Z p is closer to its 3-D segment than ``tolerance_px`` pixel footprints (Z / fx).

    Args:
        line_gt: int64 (H, W), label i + 1 = segment i.
        depth_gt: (H, W) metres, 0 = invalid.
        rays: (3, H, W) at the same resolution.
        p3d: (L, 2, 3) segment endpoints in camera coordinates (metres).
        K: (3, 3) intrinsics at (H, W).
        tolerance_px: allowed distance in pixel footprints (default 1.5).

    Returns:
        int64 (H, W) labels, 0 where dropped.
    """
    labels = line_gt.clone()
    on = labels > 0
    if not on.any() or p3d.numel() == 0:
        return labels
    index = (labels[on] - 1).clamp(max=p3d.shape[0] - 1)
    depth = depth_gt[on].to(p3d.dtype)
    points = depth[:, None] * rays[:, on].T.to(p3d.dtype)
    start, end = p3d[index, 0], p3d[index, 1]
    direction = end - start
    t = ((points - start) * direction).sum(1) / (direction * direction).sum(1).clamp_min(1e-12)
    closest = start + t.clamp(0, 1)[:, None] * direction
    distance = torch.linalg.vector_norm(points - closest, dim=1)
    keep = (distance < tolerance_px * depth / K[0, 0].to(p3d.dtype)) & (depth > 0)
    labels[on] = torch.where(keep, labels[on], 0)
    return labels


def _to_uint8(image: torch.Tensor) -> np.ndarray:
    return (image.clamp(0, 1) * 255).round().to(torch.uint8).permute(1, 2, 0).cpu().numpy()


def evaluate_model(
    model,
    dataset,
    device: str | torch.device = "cpu",
    protocol: str | EvalProtocol = "nyu",
    max_images: int | None = None,
    progress: bool = True,
    num_workers: int = 0,
    prior_cache: str | Path | None = None,
    examples: int = 0,
) -> dict:
    """Evaluate a depth network on a test set (see the module docstring for the steps).

    Args:
        model: ``DepthModel``-like: ``model(image, K) -> {0: {"depth"}}`` with ``height``/``width``.
        dataset: yields test sample dicts (any reader of ``plnet_plugin.data``, frames=1).
        device: where the network and the metrics run.
        protocol: a key of :data:`PROTOCOLS` (``"nyu"``, ``"nyu-p2net"``, ``"scannet"``,
            ``"synthetic"``) or an :class:`EvalProtocol`.
        max_images: evaluate only the first N samples.
        progress: tqdm progress bar.
        num_workers: DataLoader workers reading the samples.
        prior_cache: folder caching the pseudo prior label maps per image (computed once).
        examples: keep arrays of the first N images for figures (``results["examples"]``).

    Returns:
        ``{"protocol", "min_depth", "max_depth", "median_scaling", "max_gt_deviation",
        "num_images", "depth": {...}, "flatness": {source: {...}}, "straightness": {source:
        {...}}, "per_image": [row, ...], "seconds": {...}, "examples": [...]}``; ``depth`` as
        :func:`plnet_plugin.metrics.depth_metrics`, the structure dicts as
        :func:`plnet_plugin.metrics.summarize_structure` pooled over the dataset.
    """
    protocol = _protocol(protocol)
    device = torch.device(device)
    if max_images is not None:
        if max_images < 1:
            raise ValueError(f"max_images must be >= 1 or None, got {max_images}")
        dataset = Subset(dataset, range(min(int(max_images), len(dataset))))
    cache = Path(prior_cache) if prior_cache is not None else None
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    was_training = model.training
    model = model.to(device).eval()
    depth_acc = DepthMetricAccumulator(protocol.median_scaling, protocol.min_depth, protocol.max_depth)
    structure_acc = {
        (kind, labels): StructureMetricAccumulator(kind, protocol.max_gt_deviation, protocol.median_scaling)
        for kind, _ in STRUCTURE_KINDS
        for labels in protocol.structure_labels
    }
    seconds = {"network": 0.0, "priors": 0.0, "metrics": 0.0}
    rows, kept = [], []
    loader = DataLoader(dataset, batch_size=None, shuffle=False, num_workers=num_workers)
    if progress:
        from tqdm import tqdm

        loader = tqdm(loader, total=len(dataset), desc=f"eval ({protocol.name})", unit="img")
    for position, sample in enumerate(loader):
        name = _sample_name(sample, position)
        color = sample["color"][0] if sample["color"].ndim == 4 else sample["color"]
        gt = sample["depth_gt"].to(device).reshape(1, *sample["depth_gt"].shape[-2:])
        gt_h, gt_w = gt.shape[-2:]
        mask = sample.get("eval_mask")
        mask = None if mask is None else mask.to(device).reshape(1, gt_h, gt_w)
        start = time.perf_counter()
        output = predict_depth(model, color[None].to(device), sample["K"].to(device), (gt_h, gt_w))
        pred = output["depth_full"][:, 0]
        seconds["network"] += time.perf_counter() - start

        start = time.perf_counter()
        row = {"name": name, "index": int(sample.get("index", position))}
        (row_depth,) = depth_acc.update(pred, gt, mask)
        row.update(row_depth)
        seconds["metrics"] += time.perf_counter() - start
        maps = {}
        if protocol.structure_labels:
            K_gt = scale_intrinsics(sample["K"].to(device).float(), gt_w / color.shape[-1], gt_h / color.shape[-2])
            rays = pixel_rays(K_gt, gt_h, gt_w)
            rgb_gt = color if color.shape[-2:] == (gt_h, gt_w) else F.interpolate(
                color[None], size=(gt_h, gt_w), mode="bilinear", align_corners=False, antialias=True)[0]
            rgb_uint8 = _to_uint8(rgb_gt)
            sources = {}
            if "pseudo" in protocol.structure_labels:
                start = time.perf_counter()
                plane, line = _pseudo_labels(rgb_uint8, name, cache)
                sources["pseudo"] = (torch.from_numpy(plane.astype(np.int64)), torch.from_numpy(line.astype(np.int64)))
                seconds["priors"] += time.perf_counter() - start
            if "exact" in protocol.structure_labels:
                if "plane_gt" not in sample or "line_gt" not in sample:
                    raise ValueError(f"protocol {protocol.name!r} scores exact instances: samples need 'plane_gt' and 'line_gt'")
                line_gt = sample["line_gt"].to(device).reshape(gt_h, gt_w)
                if "lines" in sample:
                    line_gt = exact_line_support(line_gt, gt[0], rays[0], sample["lines"]["p3d"].to(device), K_gt)
                sources["exact"] = (sample["plane_gt"], line_gt)
            start = time.perf_counter()
            for labels, label_maps in sources.items():
                for (kind, _), label_map in zip(STRUCTURE_KINDS, label_maps):
                    stats = structure_statistics(pred, gt, rays, label_map.to(device).reshape(1, gt_h, gt_w), kind,
                                                 protocol.max_gt_deviation, protocol.median_scaling, mask,
                                                 return_maps=len(kept) < examples)
                    (image_row,) = structure_acc[(kind, labels)].add(stats)
                    for key in ("avg_dev", "max_dev", "ratio", "num_instances", "num_reliable"):
                        row[f"{kind}_{labels}_{key}"] = image_row[key]
                    if "deviation" in stats:
                        maps[(kind, labels)] = stats["deviation"][0].cpu().numpy()
            seconds["metrics"] += time.perf_counter() - start
        rows.append(row)
        if len(kept) < examples:
            scale = row["scale_ratio"] if protocol.median_scaling else 1.0
            scaled = (pred[0] * (scale if math.isfinite(scale) else 1.0)).clamp(protocol.min_depth, protocol.max_depth)
            valid = (gt[0] > protocol.min_depth) & (gt[0] < protocol.max_depth)
            if mask is not None:
                valid &= mask[0]
            example = {
                "name": name,
                "rgb": rgb_uint8 if protocol.structure_labels else _to_uint8(
                    F.interpolate(color[None], size=(gt_h, gt_w), mode="bilinear", align_corners=False)[0]),
                "pred": scaled.cpu().numpy(),
                "gt": gt[0].cpu().numpy(),
                "valid": valid.cpu().numpy(),
            }
            for labels in protocol.structure_labels:
                example[f"plane_dev_{labels}"] = maps[("plane", labels)]
                example[f"line_dev_{labels}"] = maps[("line", labels)]
            kept.append(example)
    model.train(was_training)
    results = {
        "protocol": protocol.name,
        "min_depth": protocol.min_depth,
        "max_depth": protocol.max_depth,
        "median_scaling": protocol.median_scaling,
        "max_gt_deviation": protocol.max_gt_deviation,
        "num_images": len(rows),
        "depth": depth_acc.compute(),
        "flatness": {},
        "straightness": {},
        "per_image": rows,
        "seconds": seconds,
        "examples": kept,
    }
    for (kind, labels), accumulator in structure_acc.items():
        results[dict(STRUCTURE_KINDS)[kind]][labels] = accumulator.compute()
    return results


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
    net = PoseNet(config.num_layers, None)
    prefix = "pose."
    load_state(net, {k[len(prefix):]: v for k, v in ckpt["model"].items() if k.startswith(prefix)}, "pose network", path)
    return net.to(map_location).eval(), (config.height, config.width)


def build_test_dataset(kind: str, data: str | Path, protocol: str | None = None, splits: str | Path | None = None):
    """The test set of a CLI ``--dataset`` choice and its default evaluation protocol.

    Args:
        kind: ``"nyu"`` (``nyu2_test`` folder), ``"nyu-mat"`` (labeled ``.mat``), ``"scannet"``
            (flat depth test files), ``"synthetic"`` (``<data>/test`` of ``plnet synth``) or
            ``"auto"`` (guessed from ``data``).
        data: dataset path.
        protocol: for NYU, ``"plnet"`` (default) or ``"p2net"``.
        splits: ``splits.mat`` for ``nyu-mat`` (default: ``splits.mat`` beside the ``.mat``).

    Returns:
        ``(dataset, protocol_name)``.
    """
    data = Path(data)
    if kind == "auto":
        if data.suffix == ".mat":
            kind = "nyu-mat"
        elif (data / "nyu2_test").is_dir() or any(data.glob("*_colors.png")):
            kind = "nyu"
        elif any(data.glob("*_color_*.jpg")) or any(data.glob("*_color_*.png")):
            kind = "scannet"
        elif (data / "test").is_dir():
            kind = "synthetic"
        else:
            raise ValueError(f"--data {data}: cannot tell the dataset layout; pass --dataset")
    reader_protocol = protocol or "plnet"
    eval_protocol = "nyu" if reader_protocol == "plnet" else "nyu-p2net"
    if kind == "nyu":
        from plnet_plugin.data.nyu_test import NYUDepthV2Test

        return NYUDepthV2Test(data, protocol=reader_protocol), eval_protocol
    if kind == "nyu-mat":
        from plnet_plugin.data.nyu_test import NYUDepthV2Mat

        return NYUDepthV2Mat(data, splits or data.with_name("splits.mat"), protocol=reader_protocol), eval_protocol
    if kind == "scannet":
        from plnet_plugin.data.scannet import ScanNetDepthTest

        return ScanNetDepthTest(data), "scannet"
    if kind == "synthetic":
        from plnet_plugin.data.sequence import SequenceDataset

        return SequenceDataset(data, "test", frames=1), "synthetic"
    raise ValueError(f"dataset must be auto, nyu, nyu-mat, scannet or synthetic, got {kind!r}")


def _json_ready(value):
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_evaluation(results: dict, out: str | Path, name: str = "ours", extra: dict | None = None) -> dict[str, Path]:
    """Write ``metrics.json``, ``per_image.csv``, figures and ``report.md`` to ``out``.

    Args:
        results: output of :func:`evaluate_model`.
        out: output folder (created).
        name: label of our rows in the report.
        extra: more entries for ``metrics.json`` (e.g. the checkpoint path).

    Returns:
        name -> path of every file written.
    """
    from plnet_plugin.evaluation.report import depth_figure, markdown_report, structure_figure, write_png

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    figures = []
    for example in results.get("examples", []):
        stem = example["name"].replace("/", "_")
        figure = depth_figure(example["rgb"], example["pred"], example["gt"], example["valid"])
        figures.append(write_png(out / "figures" / f"{stem}_depth.png", figure).relative_to(out).as_posix())
        for labels in LABEL_SOURCES:
            if f"plane_dev_{labels}" in example:
                figure = structure_figure(example["rgb"], example[f"plane_dev_{labels}"], example[f"line_dev_{labels}"])
                path = write_png(out / "figures" / f"{stem}_structure_{labels}.png", figure)
                figures.append(path.relative_to(out).as_posix())
    summary = {k: v for k, v in results.items() if k not in ("per_image", "examples")}
    summary["figures"] = figures
    summary.update(extra or {})
    written["metrics"] = out / "metrics.json"
    written["metrics"].write_text(json.dumps(_json_ready(summary), indent=2) + "\n")
    rows = results["per_image"]
    written["per_image"] = out / "per_image.csv"
    with written["per_image"].open("w", newline="") as handle:
        fields = list(dict.fromkeys(key for row in rows for key in row))
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    written["report"] = out / "report.md"
    written["report"].write_text(markdown_report({**results, "figures": figures}, name) + "\n")
    for figure in figures:
        written[figure] = out / figure
    return written


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, help="checkpoint written by plnet train (RUN/checkpoints/last.pt)")
    parser.add_argument("--data", required=True, help="test data: nyu2_test folder, labeled .mat, ScanNet folder, synthetic root")
    parser.add_argument("--dataset", default="auto", choices=["auto", "nyu", "nyu-mat", "scannet", "scannet-pose", "synthetic"],
                        help="test set layout (default: guessed from --data); scannet-pose scores the pose network")
    parser.add_argument("--protocol", default=None, choices=["plnet", "p2net"], help="NYU protocol (default plnet)")
    parser.add_argument("--splits", default=None, help="official splits.mat for --dataset nyu-mat")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--max-images", type=int, default=None, help="evaluate the first N images (pose: pairs) only")
    parser.add_argument("--figures", type=int, default=4, help="images with figures (default 4)")
    parser.add_argument("--prior-cache", default=None, help="folder caching pseudo prior labels (default OUT/priors)")
    parser.add_argument("--no-structure", action="store_true", help="depth metrics only")
    parser.add_argument("--num-workers", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true")


def _main_pose(args: argparse.Namespace) -> int:
    from plnet_plugin.data.scannet import ScanNetPoseTest

    net, (height, width) = load_pose_net(args.checkpoint, args.device)
    results = evaluate_pose(net, ScanNetPoseTest(args.data), height, width, args.device, args.max_images,
                            not args.no_progress)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {k: v for k, v in results.items() if not isinstance(v, (torch.Tensor, list))}
    summary.update(checkpoint=str(args.checkpoint), data=str(args.data), protocol="scannet-pose")
    (out / "metrics.json").write_text(json.dumps(_json_ready(summary), indent=2) + "\n")
    with (out / "per_pair.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["name", "rot_deg", "t_deg", "t_cm"])
        writer.writeheader()
        writer.writerows(results["per_pair"])
    table = ["# Pose evaluation", "", f"{results['num_pairs']} pairs; translation in cm after the least-squares "
             "scale on the prediction.", "", "| | rot (deg) | t dir (deg) | t (cm) |", "|---|---|---|---|"]
    for stat in ("mean", "median"):
        table.append(f"| {stat} | " + " | ".join(f"{results[f'{stat}_{k}']:.3f}" for k in ("rot_deg", "t_deg", "t_cm")) + " |")
    (out / "report.md").write_text("\n".join(table) + "\n")
    print(f"{results['num_pairs']} pairs: rot {results['mean_rot_deg']:.3f} deg, t dir {results['mean_t_deg']:.3f} deg, "
          f"t {results['mean_t_cm']:.3f} cm (means); wrote {out / 'metrics.json'}")
    return 0


def main(args: argparse.Namespace) -> int:
    from plnet_plugin.baseline.checkpoint import load_depth_model

    if args.dataset == "scannet-pose":
        return _main_pose(args)
    model, config = load_depth_model(args.checkpoint, map_location=args.device)
    dataset, protocol_name = build_test_dataset(args.dataset, args.data, args.protocol, args.splits)
    protocol = PROTOCOLS[protocol_name]
    if args.no_structure:
        protocol = replace(protocol, structure_labels=())
    out = Path(args.out)
    results = evaluate_model(
        model, dataset, args.device, protocol, args.max_images, not args.no_progress, args.num_workers,
        args.prior_cache or out / "priors", args.figures,
    )
    name = Path(args.checkpoint).resolve().parent.parent.name or "ours"
    extra = {"checkpoint": str(args.checkpoint), "data": str(args.data), "protocol_config": asdict(protocol),
             "method": getattr(config, "method", None)}
    written = write_evaluation(results, out, name, extra)
    depth = results["depth"]
    print(f"{results['num_images']} images, protocol {protocol.name}: "
          + ", ".join(f"{k} {depth[k]:.4f}" for k in DEPTH_METRIC_NAMES))
    for key in ("flatness", "straightness"):
        for labels, m in results[key].items():
            print(f"{key} ({labels}): avg_dev {m['avg_dev']:.4f} max_dev {m['max_dev']:.4f} ratio {m['ratio']:.4f} "
                  f"({m['num_reliable']}/{m['num_instances']} reliable)")
    print(f"wrote {written['metrics']}, {written['per_image']}, {written['report']}")
    return 0
