"""Flatness and straightness of a predicted point cloud (PLNet, Sec. 4, Eq. 12-13).

Each instance of a label map (a pseudo plane, a line support, or an exact ground-truth plane or
line) is back-projected with the ground-truth depth and with the median-scaled prediction,
X = Z * p. A total-least-squares form is fitted to each point set through the eigen-decomposition
of its covariance (batched 3x3 ``torch.linalg.eigh``) with eigenvalues l1 >= l2 >= l3:

* plane: deviation |(X - mean) . e3|, residual ratio R_plane = l3 / (l1 + l2 + l3);
* line: deviation = distance to the principal axis |(X - mean) x e1|,
  R_line = (l2 + l3) / (l1 + l2 + l3).

An instance is *reliable* iff its ground-truth maximum deviation is below ``max_gt_deviation``
(0.3 m); the same instances are scored on the prediction. Avg Dev pools the deviations of all
pixels of all reliable instances; Max Dev and the ratio are means over reliable instances.

Two masks, as in the official evaluation (``evaluate_nyu_depth.py`` of HalleyJiang/PLNet at
9775481): the median ratio is taken over ``mask`` (e.g. the Eigen crop) and the valid depth range
``min_depth < gt < max_depth`` (the depth metrics' pixels, so both metrics scale a prediction by
the same factor), while an instance keeps all its pixels with a positive ground-truth depth: the
whole 608x448 instance, not only its part inside the crop. ``instance_mask`` restricts the
instance pixels too (clipping instances to the crop is ``instance_mask=mask``). An instance needs
at least 3 such pixels for a plane and 2 for a line, fewer are ignored (a TLS plane through 3
points and a line through 2 are exact, so they score zero deviation as they should).
Everything is vectorised over instances with segment sums (``bincount``, ``scatter_reduce_``) and
runs in float64 on the input's device.
"""

from __future__ import annotations

import torch

from plnet_plugin.metrics._inputs import (
    as_image_batch,
    as_mask_batch,
    as_tensor,
    check_same_shape,
    median_ratio,
    valid_depth,
)

#: Minimum number of valid pixels of a scored instance, per kind.
MIN_POINTS: dict[str, int] = {"plane": 3, "line": 2}

#: Neighbouring pixels mostly share an instance, so a plain segment sum on CPU serialises on one
#: accumulator; spreading consecutive points over this many partial sums roughly halves its time.
SUM_LANES = 8

#: Per-image sums returned by :func:`structure_statistics`; dataset metrics are ratios of their totals.
STRUCTURE_SUMS: tuple[str, ...] = (
    "num_instances",
    "num_reliable",
    "num_points",
    "dev_sum",
    "max_dev_sum",
    "ratio_sum",
    "gt_dev_sum",
    "gt_max_dev_sum",
    "gt_ratio_sum",
    "gt_num_points_all",
    "gt_dev_sum_all",
)


def _segment_summer(segment: torch.Tensor, num: int):
    """``values (M,) -> (num,)`` sums over the instances of ``segment``, for repeated use."""
    lanes = SUM_LANES if segment.device.type == "cpu" else 1
    if lanes > 1:
        lane = torch.arange(segment.numel(), device=segment.device).bitwise_and_(lanes - 1)
        segment = segment * lanes + lane

    def segment_sum(values: torch.Tensor) -> torch.Tensor:
        out = torch.zeros(num * lanes, dtype=values.dtype, device=values.device).index_add_(0, segment, values)
        return out.view(num, lanes).sum(1)

    return segment_sum


def _fit_instances(points: tuple[torch.Tensor, torch.Tensor, torch.Tensor], segment: torch.Tensor,
                   counts: torch.Tensor, kind: str, segment_sum):
    """TLS fit of every instance from per-point coordinates (x, y, z), each (M,).

    Returns per-point deviations (M,) and per-instance max deviation, deviation sum and residual
    ratio (num,). The covariance comes from one pass of segment sums (``segment_sum``, from
    :func:`_segment_summer`), E[X X^T] - mean mean^T, which float64 keeps accurate far below a
    micrometre for indoor scenes.
    """
    num = counts.numel()
    x, y, z = points
    mean = torch.stack([segment_sum(c) for c in points], 1) / counts[:, None]
    second = torch.stack(
        [segment_sum(a * b) for a, b in ((x, x), (x, y), (x, z), (y, y), (y, z), (z, z))], 1
    ) / counts[:, None]
    xx, xy, xz, yy, yz, zz = second.unbind(1)
    cov = torch.stack([xx, xy, xz, xy, yy, yz, xz, yz, zz], 1).view(num, 3, 3)
    cov = cov - mean[:, :, None] * mean[:, None, :]
    eigenvalues, eigenvectors = torch.linalg.eigh(cov)  # ascending
    eigenvalues = eigenvalues.clamp_min(0.0)
    if kind == "plane":
        normal = eigenvectors[:, :, 0]
        plane = torch.cat([normal, -(normal * mean).sum(1, keepdim=True)], 1).T.contiguous()  # (4, num)
        a, b, c, d = (row.index_select(0, segment) for row in plane)
        deviation = (x * a + y * b + z * c + d).abs()
        residual = eigenvalues[:, 0]
    else:
        direction = eigenvectors[:, :, 2]
        per_point = torch.cat([mean, direction], 1).index_select(0, segment)
        centred = torch.stack(points, 1) - per_point[:, :3]
        deviation = torch.linalg.vector_norm(torch.linalg.cross(centred, per_point[:, 3:], dim=1), dim=1)
        residual = eigenvalues[:, 0] + eigenvalues[:, 1]
    total = eigenvalues.sum(1)
    ratio = torch.where(total > 0, residual / total.clamp_min(torch.finfo(total.dtype).tiny), 0.0)
    max_dev = torch.zeros_like(total).scatter_reduce_(0, segment, deviation, reduce="amax", include_self=True)
    return deviation, max_dev, segment_sum(deviation), ratio


def structure_statistics(
    pred_depth,
    gt_depth,
    rays,
    labels,
    kind: str = "plane",
    max_gt_deviation: float = 0.3,
    median_scaling: bool = True,
    mask=None,
    return_maps: bool = False,
    instance_mask=None,
    min_depth: float = 0.01,
    max_depth: float = 10.0,
) -> dict[str, torch.Tensor]:
    """Per-image sums behind the flatness / straightness metrics (see the module docstring).

    Args:
        pred_depth: predicted depth (H, W), (B, H, W) or (B, 1, H, W), tensor or numpy array.
        gt_depth: ground-truth depth in metres, same shape, 0 = invalid.
        rays: float (3, H, W) or (B, 3, H, W), p = ((u - cx) / fx, (v - cy) / fy, 1) at the
            depth maps' resolution (:func:`plnet_plugin.geometry.pixel_rays`).
        labels: integer instance ids (H, W), (B, H, W) or (B, 1, H, W); 0 = none.
        kind: ``"plane"`` or ``"line"``.
        max_gt_deviation: reliability threshold on the ground-truth max deviation, metres (0.3).
        median_scaling: scale each prediction by median(gt) / median(pred) over the pixels with
            ``min_depth < gt < max_depth`` inside ``mask`` before back-projection (default True, the
            paper's protocol).
        mask: optional bool (H, W) / (B, H, W) map of the pixels of the median ratio (the Eigen
            crop on NYU); it does not clip the instances.
        return_maps: also return per-pixel maps for figures.
        instance_mask: optional bool map of the pixels an instance may cover (default: every pixel
            with gt > 0, whole instances as in the official evaluation).
        min_depth, max_depth: valid ground truth of the median ratio, metres (0.01, 10: PLNet's,
            the depth metrics' range).

    Returns:
        Dict of float64 tensors (B,): the names of :data:`STRUCTURE_SUMS` (``num_points`` counts the
        pixels of reliable instances, ``*_sum`` add per-pixel deviations / per-instance max deviations /
        per-instance ratios over reliable instances, ``gt_*_all`` cover all instances before
        selection) and ``scale_ratio``. With ``return_maps``: ``"deviation"`` and ``"gt_deviation"``
        (B, H, W) per-pixel deviations on reliable instances (NaN elsewhere) and ``"reliable"``
        (B, H, W) bool.

    Example:
        >>> rays = torch.stack(torch.meshgrid(torch.linspace(-1, 1, 8), torch.linspace(-1, 1, 8), indexing="xy")
        ...                    + (torch.ones(8, 8),))
        >>> gt = torch.full((8, 8), 2.0)
        >>> stats = structure_statistics(gt, gt, rays, torch.ones(8, 8, dtype=torch.long))
        >>> stats["num_reliable"].item(), stats["dev_sum"].item() < 1e-12
        (1.0, True)
    """
    if kind not in MIN_POINTS:
        raise ValueError(f"kind must be 'plane' or 'line', got {kind!r}")
    if not max_gt_deviation > 0:
        raise ValueError(f"max_gt_deviation must be positive, got {max_gt_deviation}")
    # maps keep their dtype until the instance pixels are gathered, then everything is float64
    pred = as_image_batch(pred_depth, "pred_depth")
    if not pred.is_floating_point():
        raise ValueError(f"pred_depth must be a floating-point map, got dtype {pred.dtype}")
    device, dtype = pred.device, torch.float64
    gt = as_image_batch(gt_depth, "gt_depth").to(device=device, dtype=pred.dtype)
    check_same_shape(pred, "pred_depth", gt, "gt_depth")
    labels = as_image_batch(labels, "labels").to(device)
    if labels.is_floating_point() or labels.is_complex() or labels.dtype == torch.bool:
        raise ValueError(f"labels must be an integer tensor of instance ids, got dtype {labels.dtype}")
    labels = labels.long()
    check_same_shape(labels, "labels", gt, "gt_depth")
    rays = as_tensor(rays, "rays").to(device=device)
    rays = rays.unsqueeze(0) if rays.ndim == 3 else rays
    batch, height, width = gt.shape
    if not rays.is_floating_point():
        raise ValueError(f"rays must be a floating-point tensor, got dtype {rays.dtype}")
    if rays.ndim != 4 or rays.shape[1] != 3 or rays.shape[-2:] != (height, width) or rays.shape[0] not in (1, batch):
        raise ValueError(f"rays must have shape (3, {height}, {width}) or ({batch}, 3, {height}, {width}), got {tuple(rays.shape)}")
    usable = as_mask_batch(instance_mask, "instance_mask", gt) & (gt > 0)
    if median_scaling:
        scale = median_ratio(pred, gt, valid_depth(gt, mask, min_depth, max_depth)).nan_to_num(1.0)
    else:
        scale = torch.ones(batch, dtype=dtype, device=device)

    # instance id = image * (max_label + 1) + label over the usable labelled pixels; all gathers
    # use index_select / masked_select, several times faster than advanced indexing on CPU
    stride = int(labels.max().clamp_min(0)) + 1 if labels.numel() else 1
    image_of_pixel, in_image = ((labels > 0) & usable).reshape(batch, -1).nonzero(as_tuple=True)
    pixel = image_of_pixel * (height * width) + in_image
    raw_id = image_of_pixel * stride + labels.reshape(-1).index_select(0, pixel)
    kept = torch.bincount(raw_id, minlength=batch * stride) >= MIN_POINTS[kind]
    keep_pixel = kept.index_select(0, raw_id)
    pixel, image_of_pixel, in_image, raw_id = (
        t.masked_select(keep_pixel) for t in (pixel, image_of_pixel, in_image, raw_id)
    )
    present = kept.nonzero().squeeze(1)
    num = present.numel()
    lookup = torch.full((batch * stride,), -1, dtype=torch.long, device=device)
    lookup[present] = torch.arange(num, device=device)
    segment = lookup.index_select(0, raw_id)
    image_of_instance = present // stride

    if rays.shape[0] == batch and batch > 1:
        ray = [rays[:, c].reshape(-1).index_select(0, pixel).to(dtype) for c in range(3)]
    else:
        ray = [rays[0, c].reshape(-1).index_select(0, in_image).to(dtype) for c in range(3)]
    gt_z = gt.reshape(-1).index_select(0, pixel).to(dtype)
    pred_z = pred.reshape(-1).index_select(0, pixel).to(dtype) * scale.index_select(0, image_of_pixel)
    counts = torch.bincount(segment, minlength=num).to(dtype)
    segment_sum = _segment_summer(segment, num)
    gt_dev, gt_max, gt_sum, gt_ratio = _fit_instances(tuple(gt_z * r for r in ray), segment, counts, kind, segment_sum)
    dev, pred_max, pred_sum, pred_ratio = _fit_instances(
        tuple(pred_z * r for r in ray), segment, counts, kind, segment_sum
    )
    reliable = gt_max < max_gt_deviation
    weight = reliable.to(dtype)

    def per_image(values: torch.Tensor) -> torch.Tensor:
        return torch.bincount(image_of_instance, weights=values, minlength=batch).to(dtype)

    stats = {
        "num_instances": per_image(torch.ones(num, dtype=dtype, device=device)),
        "num_reliable": per_image(weight),
        "num_points": per_image(counts * weight),
        "dev_sum": per_image(pred_sum * weight),
        "max_dev_sum": per_image(pred_max * weight),
        "ratio_sum": per_image(pred_ratio * weight),
        "gt_dev_sum": per_image(gt_sum * weight),
        "gt_max_dev_sum": per_image(gt_max * weight),
        "gt_ratio_sum": per_image(gt_ratio * weight),
        "gt_num_points_all": per_image(counts),
        "gt_dev_sum_all": per_image(gt_sum),
        "scale_ratio": scale,
    }
    if return_maps:
        reliable_pixel = reliable[segment]
        maps = {}
        for name, values in (("deviation", dev), ("gt_deviation", gt_dev)):
            flat = torch.full((batch * height * width,), float("nan"), dtype=dtype, device=device)
            flat[pixel[reliable_pixel]] = values[reliable_pixel]
            maps[name] = flat.view(batch, height, width)
        flat_reliable = torch.zeros(batch * height * width, dtype=torch.bool, device=device)
        flat_reliable[pixel[reliable_pixel]] = True
        maps["reliable"] = flat_reliable.view(batch, height, width)
        stats.update(maps)
    return stats


def summarize_structure(sums: dict) -> dict[str, float]:
    """Dataset-level metrics from (per-image or already totalled) :data:`STRUCTURE_SUMS`.

    Returns:
        ``avg_dev`` (pooled over the pixels of reliable instances), ``max_dev`` and ``ratio``
        (means over reliable instances), the same three on the ground truth (``gt_avg_dev``,
        ``gt_max_dev``, ``gt_ratio``), ``gt_avg_dev_all`` (ground truth, all instances before
        selection), ``num_instances``, ``num_reliable``, ``reliable_fraction``. NaN where nothing
        is reliable.
    """
    total = {name: float(torch.as_tensor(sums[name], dtype=torch.float64).sum()) for name in STRUCTURE_SUMS}

    def ratio(numerator: str, denominator: str) -> float:
        return total[numerator] / total[denominator] if total[denominator] > 0 else float("nan")

    return {
        "avg_dev": ratio("dev_sum", "num_points"),
        "max_dev": ratio("max_dev_sum", "num_reliable"),
        "ratio": ratio("ratio_sum", "num_reliable"),
        "gt_avg_dev": ratio("gt_dev_sum", "num_points"),
        "gt_max_dev": ratio("gt_max_dev_sum", "num_reliable"),
        "gt_ratio": ratio("gt_ratio_sum", "num_reliable"),
        "gt_avg_dev_all": ratio("gt_dev_sum_all", "gt_num_points_all"),
        "num_instances": int(round(total["num_instances"])),
        "num_reliable": int(round(total["num_reliable"])),
        "reliable_fraction": ratio("num_reliable", "num_instances"),
    }


def structure_metrics(
    pred_depth,
    gt_depth,
    rays,
    labels,
    kind: str = "plane",
    max_gt_deviation: float = 0.3,
    median_scaling: bool = True,
    mask=None,
    instance_mask=None,
    min_depth: float = 0.01,
    max_depth: float = 10.0,
) -> dict[str, float]:
    """Flatness (``kind="plane"``) or straightness (``kind="line"``) of a batch, PLNet Tab. 2.

    Arguments as in :func:`structure_statistics`. For a dataset, use
    :class:`StructureMetricAccumulator`, which pools pixels and instances over all images.

    Returns:
        See :func:`summarize_structure`; ``ratio`` is R_plane or R_line.

    Example:
        >>> rays = torch.stack(torch.meshgrid(torch.linspace(-1, 1, 8), torch.linspace(-1, 1, 8), indexing="xy")
        ...                    + (torch.ones(8, 8),))
        >>> gt = torch.full((8, 8), 2.0)
        >>> bumpy = gt.clone(); bumpy[4, 4] = 2.5
        >>> m = structure_metrics(bumpy, gt, rays, torch.ones(8, 8, dtype=torch.long), kind="plane")
        >>> m["num_reliable"], m["gt_avg_dev"] < 1e-12, m["avg_dev"] > 0
        (1, True, True)
    """
    return summarize_structure(
        structure_statistics(pred_depth, gt_depth, rays, labels, kind, max_gt_deviation, median_scaling, mask,
                             instance_mask=instance_mask, min_depth=min_depth, max_depth=max_depth)
    )


class StructureMetricAccumulator:
    """Pools flatness or straightness over a dataset: pixel deviations summed over all reliable
    instances of all images, instance counts added, so the dataset Avg Dev is pooled over pixels.

    Args:
        kind: ``"plane"`` or ``"line"``.
        max_gt_deviation: reliability threshold in metres (0.3).
        median_scaling: per-image median scaling (True).
        min_depth, max_depth: valid ground truth of the median ratio (0.01, 10).

    Example:
        >>> rays = torch.stack(torch.meshgrid(torch.linspace(-1, 1, 8), torch.linspace(-1, 1, 8), indexing="xy")
        ...                    + (torch.ones(8, 8),))
        >>> acc = StructureMetricAccumulator("plane")
        >>> gt = torch.full((8, 8), 2.0)
        >>> rows = acc.update(gt, gt, rays, torch.ones(8, 8, dtype=torch.long))
        >>> acc.compute()["num_reliable"], rows[0]["avg_dev"] < 1e-12
        (1, True)
    """

    def __init__(self, kind: str = "plane", max_gt_deviation: float = 0.3, median_scaling: bool = True,
                 min_depth: float = 0.01, max_depth: float = 10.0) -> None:
        if kind not in MIN_POINTS:
            raise ValueError(f"kind must be 'plane' or 'line', got {kind!r}")
        self.kind = kind
        self.max_gt_deviation = max_gt_deviation
        self.median_scaling = median_scaling
        self.min_depth, self.max_depth = min_depth, max_depth
        self.totals = {name: 0.0 for name in STRUCTURE_SUMS}
        self.num_images = 0

    def update(self, pred_depth, gt_depth, rays, labels, mask=None, instance_mask=None) -> list[dict[str, float]]:
        """Add a batch (masks as in :func:`structure_statistics`); return one row per image with its own metrics."""
        stats = structure_statistics(
            pred_depth, gt_depth, rays, labels, self.kind, self.max_gt_deviation, self.median_scaling, mask,
            instance_mask=instance_mask, min_depth=self.min_depth, max_depth=self.max_depth,
        )
        return self.add(stats)

    def add(self, stats: dict) -> list[dict[str, float]]:
        """Add precomputed :func:`structure_statistics` output; return its per-image rows."""
        for name in STRUCTURE_SUMS:
            self.totals[name] += float(stats[name].sum())
        batch = stats["num_instances"].shape[0]
        self.num_images += batch
        return [summarize_structure({name: stats[name][i] for name in STRUCTURE_SUMS}) for i in range(batch)]

    def compute(self) -> dict[str, float]:
        """Dataset metrics, see :func:`summarize_structure`, plus ``num_images``."""
        result = summarize_structure(self.totals)
        result["num_images"] = self.num_images
        return result
