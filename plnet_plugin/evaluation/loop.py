"""The evaluation loop: depth, flatness and straightness of a depth network on a test set.

:func:`evaluate_model` is the library entry point (the demo, the ablation and ``plnet eval`` call
it). Per test sample (``color`` (1, 3, H, W) or (3, H, W), ``K`` (3, 3) at the colour resolution,
``depth_gt`` (1, H_g, W_g) metres, optional ``eval_mask``, ``plane_gt``, ``line_gt``):

1. :func:`~plnet_plugin.evaluation.inference.predict_depth` predicts depth at the network's
   resolution;
2. the prediction is resized to the ground truth's resolution by bilinear interpolation of
   inverse depth, then scored with :func:`plnet_plugin.metrics.depth_metrics` (per-image median
   scaling, clamp to the protocol's range, inside ``eval_mask``);
3. flatness and straightness (:func:`plnet_plugin.metrics.structure_statistics`) on the
   ground-truth resolution, rays from K, on the protocol's instance sources
   (:mod:`plnet_plugin.evaluation.labels`): the prediction is scaled by the median ratio of the
   depth metrics' pixels (valid range, ``eval_mask``) and each instance is scored whole, or only
   inside ``eval_mask`` with ``EvalProtocol.clip_instances``.

The metrics are accumulated over the test set; the arrays of the first ``examples`` images are
kept for figures.
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Dataset, Subset

from plnet_plugin.evaluation.inference import predict_depth
from plnet_plugin.evaluation.labels import exact_line_support, pseudo_labels
from plnet_plugin.evaluation.protocol import STRUCTURE_KINDS, EvalProtocol, resolve_protocol
from plnet_plugin.geometry import pixel_rays, scale_intrinsics
from plnet_plugin.images import ImageReadError, image_to_uint8
from plnet_plugin.metrics import DepthMetricAccumulator, StructureMetricAccumulator, structure_statistics


class SkipUnreadable(Dataset):
    """``dataset`` whose samples that raise :class:`~plnet_plugin.images.ImageReadError` come
    back as ``{"unreadable": message, "index": i}`` instead (``--skip-bad``)."""

    def __init__(self, dataset):
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> dict:
        try:
            return self.dataset[index]
        except ImageReadError as exc:
            return {"unreadable": str(exc), "index": index}


def _sample_name(sample: dict, position: int) -> str:
    if "name" in sample:
        return str(sample["name"])
    path = sample.get("image_path")
    if path:
        path = Path(path)
        return f"{path.parent.parent.name}_{path.stem}" if path.parent.name == "rgb" else path.stem
    return f"{position:05d}"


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
    prior_cache_dir: str | Path | None = None,
    skip_bad: bool = False,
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
        prior_cache_dir: the ``DIR`` of ``plnet priors DATA --out DIR`` for the test images; the
            cache of ``plnet priors`` beside the images is read without it.
        examples: keep arrays of the first N images for figures (``results["examples"]``).
        skip_bad: skip samples whose files cannot be read (listed in ``results["skipped"]``, with a
            warning) instead of raising :class:`~plnet_plugin.images.ImageReadError`.

    Returns:
        ``{"protocol", "min_depth", "max_depth", "median_scaling", "max_gt_deviation",
        "clip_instances", "input_resize", "num_images", "depth": {...}, "flatness": {source: {...}},
        "straightness": {source: {...}}, "per_image": [row, ...], "skipped": [message, ...],
        "seconds": {...}, "examples": [...]}``; ``depth`` as
        :func:`plnet_plugin.metrics.depth_metrics`, the structure dicts as
        :func:`plnet_plugin.metrics.summarize_structure` pooled over the dataset.
    """
    protocol = resolve_protocol(protocol)
    device = torch.device(device)
    if max_images is not None:
        if max_images < 1:
            raise ValueError(f"max_images must be >= 1 or None, got {max_images}")
        dataset = Subset(dataset, range(min(int(max_images), len(dataset))))
    from plnet_plugin.priors.sampler import PriorMaskSampler

    file_cache = PriorMaskSampler(cache_dir=prior_cache_dir)
    cache = Path(prior_cache) if prior_cache is not None else None
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    was_training = model.training
    model = model.to(device).eval()
    depth_acc = DepthMetricAccumulator(protocol.median_scaling, protocol.min_depth, protocol.max_depth)
    structure_acc = {
        (kind, labels): StructureMetricAccumulator(kind, protocol.max_gt_deviation, protocol.median_scaling,
                                                      protocol.min_depth, protocol.max_depth)
        for kind, _ in STRUCTURE_KINDS
        for labels in protocol.structure_labels
    }
    seconds = {"network": 0.0, "priors": 0.0, "metrics": 0.0}
    rows, kept, skipped = [], [], []
    loader = DataLoader(SkipUnreadable(dataset) if skip_bad else dataset, batch_size=None, shuffle=False,
                        num_workers=num_workers)
    if progress:
        from tqdm import tqdm

        loader = tqdm(loader, total=len(dataset), desc=f"eval ({protocol.name})", unit="img")
    for position, sample in enumerate(loader):
        if "unreadable" in sample:
            warnings.warn(f"skipping: {sample['unreadable']}", RuntimeWarning, stacklevel=2)
            skipped.append(sample["unreadable"])
            continue
        name = _sample_name(sample, position)
        color = sample["color"][0] if sample["color"].ndim == 4 else sample["color"]
        gt = sample["depth_gt"].to(device).reshape(1, *sample["depth_gt"].shape[-2:])
        gt_h, gt_w = gt.shape[-2:]
        mask = sample.get("eval_mask")
        mask = None if mask is None else mask.to(device).reshape(1, gt_h, gt_w)
        start = time.perf_counter()
        output = predict_depth(model, color[None].to(device), sample["K"].to(device), (gt_h, gt_w),
                               protocol.input_resize)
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
            rgb_uint8 = image_to_uint8(rgb_gt)
            sources = {}
            if "pseudo" in protocol.structure_labels:
                start = time.perf_counter()
                plane, line = pseudo_labels(rgb_uint8, name, cache, sample.get("image_path"), sample.get("crop_box"),
                                            file_cache)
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
                                                 return_maps=len(kept) < examples,
                                                 instance_mask=mask if protocol.clip_instances else None,
                                                 min_depth=protocol.min_depth, max_depth=protocol.max_depth)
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
                "rgb": rgb_uint8 if protocol.structure_labels else image_to_uint8(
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
    if not rows and skipped:
        raise ImageReadError(f"none of the {len(skipped)} test samples could be read; the first: {skipped[0]}")
    results = {
        "protocol": protocol.name,
        "min_depth": protocol.min_depth,
        "max_depth": protocol.max_depth,
        "median_scaling": protocol.median_scaling,
        "max_gt_deviation": protocol.max_gt_deviation,
        "clip_instances": protocol.clip_instances,
        "input_resize": protocol.input_resize,
        "num_images": len(rows),
        "depth": depth_acc.compute(),
        "flatness": {},
        "straightness": {},
        "per_image": rows,
        "skipped": skipped,
        "seconds": seconds,
        "examples": kept,
    }
    for (kind, labels), accumulator in structure_acc.items():
        results[dict(STRUCTURE_KINDS)[kind]][labels] = accumulator.compute()
    return results
