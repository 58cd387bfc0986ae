"""Depth accuracy metrics of the NYU / ScanNet protocols (PLNet, Sec. 5.2, Tab. 1 and 4).

Per image: pixels are valid where ``min_depth < gt < max_depth`` and the optional mask holds; the
prediction is multiplied by median(gt) / median(pred) over the valid pixels (per-image median
scaling, SfMLearner's alignment), then clamped to ``[min_depth, max_depth]``; the eight standard
errors are computed over the valid pixels. Dataset numbers are the mean of the per-image values.
All arithmetic is in float64.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from plnet_plugin.metrics._inputs import as_float_batch, check_same_shape, median_ratio, valid_depth

#: The per-image error names, in the column order of the paper's Tab. 1 and of Monodepth2.
DEPTH_METRIC_NAMES: tuple[str, ...] = ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "a1", "a2", "a3")


def depth_errors_per_image(
    pred,
    gt,
    mask=None,
    median_scaling: bool = True,
    min_depth: float = 0.01,
    max_depth: float = 10.0,
) -> dict[str, torch.Tensor]:
    """Per-image depth errors.

    Args:
        pred: predicted depth, (H, W), (B, H, W) or (B, 1, H, W), tensor or numpy array, any
            positive scale when ``median_scaling`` is True, metres otherwise.
        gt: ground-truth depth in metres, same shape; values outside (min_depth, max_depth) are invalid.
        mask: optional bool map of the same (H, W) (batch or single) restricting the valid pixels,
            e.g. the Eigen crop.
        median_scaling: multiply each prediction by median(gt) / median(pred) over its valid pixels.
        min_depth: lower bound of valid ground truth and of the clamped prediction (PLNet: 0.01 m).
        max_depth: upper bound (10 m).

    Returns:
        Dict of float64 tensors (B,) on the input's device: the names of :data:`DEPTH_METRIC_NAMES`,
        ``"scale_ratio"`` (the median ratio applied, 1 without scaling) and ``"num_valid"`` (valid
        pixel count). Images without a valid pixel get NaN errors.

    Example:
        >>> gt = torch.full((2, 4, 4), 2.0)
        >>> out = depth_errors_per_image(gt * 3.0, gt)
        >>> out["abs_rel"], out["scale_ratio"]
        (tensor([0., 0.], dtype=torch.float64), tensor([0.3333, 0.3333], dtype=torch.float64))
    """
    pred = as_float_batch(pred, "pred")
    gt = as_float_batch(gt, "gt").to(pred.device)
    check_same_shape(pred, "pred", gt, "gt")
    valid = valid_depth(gt, mask, min_depth, max_depth)
    batch = gt.shape[0]
    pred, gt, valid = pred.reshape(batch, -1), gt.reshape(batch, -1), valid.reshape(batch, -1)
    if median_scaling:
        ratio = median_ratio(pred, gt, valid)
    else:
        ratio = torch.ones(batch, dtype=pred.dtype, device=pred.device)
    scaled = (pred * ratio[:, None].nan_to_num(1.0)).clamp(min_depth, max_depth)
    # invalid pixels get gt = pred = 1, so they contribute exactly zero and nothing non-finite
    gt = torch.where(valid, gt, 1.0)
    scaled = torch.where(valid, scaled, 1.0)
    count = valid.sum(1)
    n = count.to(pred.dtype)
    diff = gt - scaled
    log_diff = torch.log(gt) - torch.log(scaled)
    threshold = torch.maximum(gt / scaled, scaled / gt)
    errors = {
        "abs_rel": (diff.abs() / gt).sum(1) / n,
        "sq_rel": (diff**2 / gt).sum(1) / n,
        "rmse": ((diff**2).sum(1) / n).sqrt(),
        "rmse_log": ((log_diff**2).sum(1) / n).sqrt(),
        "log10": (log_diff.abs() / math.log(10.0)).sum(1) / n,
    }
    for power, name in enumerate(("a1", "a2", "a3"), start=1):
        errors[name] = ((threshold < 1.25**power) & valid).sum(1) / n
    errors["scale_ratio"] = ratio
    errors["num_valid"] = count
    return errors


class DepthMetricAccumulator:
    """Collects per-image depth errors over a dataset and averages them (mean over images).

    Args:
        median_scaling, min_depth, max_depth: as in :func:`depth_errors_per_image`.

    Example:
        >>> acc = DepthMetricAccumulator()
        >>> gt = torch.full((4, 4), 2.0)
        >>> rows = acc.update(gt, gt)
        >>> rows = acc.update(gt * 1.1, gt, median_scaling=False)
        >>> round(acc.compute()["abs_rel"], 4), acc.compute()["num_images"]
        (0.05, 2)
    """

    def __init__(self, median_scaling: bool = True, min_depth: float = 0.01, max_depth: float = 10.0) -> None:
        self.median_scaling = median_scaling
        self.min_depth = min_depth
        self.max_depth = max_depth
        self.rows: list[dict[str, float]] = []

    def update(self, pred, gt, mask=None, median_scaling: bool | None = None) -> list[dict[str, float]]:
        """Add a batch (see :func:`depth_errors_per_image`); return its per-image rows."""
        errors = depth_errors_per_image(
            pred,
            gt,
            mask,
            self.median_scaling if median_scaling is None else median_scaling,
            self.min_depth,
            self.max_depth,
        )
        columns = {name: value.cpu().tolist() for name, value in errors.items()}
        rows = [dict(zip(columns, values)) for values in zip(*columns.values())]
        self.rows.extend(rows)
        return rows

    def compute(self) -> dict[str, float]:
        """Mean of each error over the images with valid pixels, plus scale-ratio statistics.

        Returns:
            The names of :data:`DEPTH_METRIC_NAMES`, ``scale_ratio_median``, ``scale_ratio_std``
            (spread of the per-image ratios, Monodepth2's report), ``num_images`` (images scored)
            and ``num_skipped`` (images without a valid pixel); NaN values when nothing was scored.
        """
        scored = [row for row in self.rows if row["num_valid"] > 0]
        table = torch.tensor([[row[name] for name in DEPTH_METRIC_NAMES] for row in scored], dtype=torch.float64)
        ratios = torch.tensor([row["scale_ratio"] for row in scored], dtype=torch.float64)
        means = table.mean(0).tolist() if scored else [float("nan")] * len(DEPTH_METRIC_NAMES)
        result = dict(zip(DEPTH_METRIC_NAMES, means))
        result["scale_ratio_median"] = ratios.median().item() if scored else float("nan")
        result["scale_ratio_std"] = ratios.std(unbiased=False).item() if scored else float("nan")
        result["num_images"] = len(scored)
        result["num_skipped"] = len(self.rows) - len(scored)
        return result


def depth_metrics(
    pred,
    gt,
    mask=None,
    median_scaling: bool = True,
    min_depth: float = 0.01,
    max_depth: float = 10.0,
) -> dict[str, float]:
    """Standard depth metrics of a batch: errors per image, then averaged over images.

    abs_rel = mean |d - d*| / d*, sq_rel = mean (d - d*)^2 / d*, rmse = sqrt(mean (d - d*)^2),
    rmse_log = sqrt(mean (log d - log d*)^2), log10 = mean |log10 d - log10 d*|,
    a_k = fraction with max(d / d*, d* / d) < 1.25^k, over each image's valid pixels, d* the ground
    truth and d the median-scaled, clamped prediction (the metrics of PLNet's Tab. 1).

    Args:
        pred: predicted depth (H, W), (B, H, W) or (B, 1, H, W), tensor or numpy array.
        gt: ground-truth depth in metres, same shape.
        mask: optional bool validity map (e.g. the Eigen crop), ANDed with min_depth < gt < max_depth.
        median_scaling: per-image median scaling (default True, the paper's protocol).
        min_depth: valid-gt lower bound and clamp of the scaled prediction (default 0.01 m, PLNet).
        max_depth: upper bound (default 10 m).

    Returns:
        Dict of floats, see :meth:`DepthMetricAccumulator.compute`.

    Example:
        >>> gt = torch.rand(2, 8, 8, dtype=torch.float64) * 3 + 1
        >>> m = depth_metrics(gt * 2.5, gt)
        >>> m["abs_rel"] < 1e-12, m["a1"], round(m["scale_ratio_median"], 9)
        (True, 1.0, 0.4)
    """
    accumulator = DepthMetricAccumulator(median_scaling, min_depth, max_depth)
    accumulator.update(pred, gt, mask)
    return accumulator.compute()


def resize_depth(depth: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Resize a predicted depth map to the ground truth's resolution by bilinear interpolation of
    inverse depth (as HalleyJiang/PLNet's ``evaluate_nyu_depth.py`` at fa00755 does).

    Args:
        depth: float (B, 1, h, w), positive.
        height: target H.
        width: target W.

    Returns:
        float (B, 1, H, W) depth.

    Example:
        >>> resize_depth(torch.tensor([[[[1.0, 2.0]]]]), 1, 3)
        tensor([[[[1.0000, 1.3333, 2.0000]]]])
    """
    if not isinstance(depth, torch.Tensor) or depth.ndim != 4 or depth.shape[1] != 1:
        raise ValueError(f"depth must be a tensor of shape (B, 1, h, w), got {getattr(depth, 'shape', type(depth))}")
    if depth.shape[-2:] == (height, width):
        return depth
    inverse = 1.0 / depth.clamp_min(1e-12)
    inverse = F.interpolate(inverse, size=(height, width), mode="bilinear", align_corners=False)
    return 1.0 / inverse.clamp_min(1e-12)
