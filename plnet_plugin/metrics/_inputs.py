"""Input normalisation shared by the metric functions: tensors or arrays, single images or batches."""

from __future__ import annotations

import numpy as np
import torch


def as_tensor(x, name: str) -> torch.Tensor:
    """Return ``x`` (tensor, numpy array or nested sequence) as a tensor, keeping its device."""
    if isinstance(x, torch.Tensor):
        return x
    if isinstance(x, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(x))
    try:
        return torch.as_tensor(x)
    except (TypeError, ValueError, RuntimeError) as error:
        raise ValueError(f"{name} must be a torch.Tensor or numpy array, got {type(x).__name__}") from error


def as_image_batch(x, name: str) -> torch.Tensor:
    """Return a map given as (H, W), (B, H, W) or (B, 1, H, W) as a (B, H, W) tensor."""
    x = as_tensor(x, name)
    if x.ndim == 2:
        return x.unsqueeze(0)
    if x.ndim == 4 and x.shape[1] == 1:
        return x[:, 0]
    if x.ndim != 3:
        raise ValueError(f"{name} must have shape (H, W), (B, H, W) or (B, 1, H, W), got shape {tuple(x.shape)}")
    return x


def as_float_batch(x, name: str, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """Like :func:`as_image_batch` for real-valued maps, converted to ``dtype``."""
    x = as_image_batch(x, name)
    if x.dtype == torch.bool or x.is_complex():
        raise ValueError(f"{name} must hold real numbers, got dtype {x.dtype}")
    return x.to(dtype)


def as_mask_batch(mask, name: str, like: torch.Tensor) -> torch.Tensor:
    """Return an optional validity mask as a (B, H, W) bool tensor broadcast to ``like``."""
    if mask is None:
        return torch.ones_like(like, dtype=torch.bool)
    mask = as_image_batch(mask, name).to(device=like.device)
    if mask.shape[-2:] != like.shape[-2:] or mask.shape[0] not in (1, like.shape[0]):
        raise ValueError(f"{name} must cover shape {tuple(like.shape)}, got shape {tuple(mask.shape)}")
    return mask.bool().expand_as(like)


def check_same_shape(a: torch.Tensor, name_a: str, b: torch.Tensor, name_b: str) -> None:
    """Raise unless two (B, H, W) batches have identical shapes."""
    if a.shape != b.shape:
        raise ValueError(f"{name_a} {tuple(a.shape)} and {name_b} {tuple(b.shape)} must have the same shape")


def masked_median(values: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Median of each row's valid entries, the mean of the two middle values for even counts.

    Args:
        values: float (B, N).
        valid: bool (B, N).

    Returns:
        float (B,); NaN for rows without a valid entry. Selection, not sorting, per row
        (``torch.kthvalue``, linear time), which keeps the 654-image protocols fast.
    """
    medians = torch.full((values.shape[0],), float("nan"), dtype=values.dtype, device=values.device)
    for row in range(values.shape[0]):
        selected = values[row].masked_select(valid[row])
        count = selected.numel()
        if count == 0:
            continue
        low = torch.kthvalue(selected, (count + 1) // 2).values
        if count % 2 or int((selected <= low).sum()) > count // 2:
            high = low  # odd count, or the next order statistic ties with the lower middle value
        else:
            high = selected[selected > low].min()
        medians[row] = 0.5 * (low.to(medians.dtype) + high.to(medians.dtype))
    return medians


def valid_depth(gt: torch.Tensor, mask, min_depth: float, max_depth: float) -> torch.Tensor:
    """Pixels of valid ground truth, ``min_depth < gt < max_depth`` and inside ``mask`` (None: all).

    The one valid range of the evaluation: the depth errors are computed on these pixels and the
    median scaling of both the depth and the structure metrics uses them.
    """
    if not 0 < min_depth < max_depth:
        raise ValueError(f"min_depth and max_depth must satisfy 0 < min_depth < max_depth, got {min_depth}, {max_depth}")
    return as_mask_batch(mask, "mask", gt) & (gt > min_depth) & (gt < max_depth)


def median_ratio(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Per-image median scaling factor median(gt) / median(pred) over ``valid``, float64 (B,).

    ``pred``, ``gt`` and ``valid`` are (B, ...) of one shape; NaN for an image without a valid pixel.
    """
    batch = gt.shape[0]
    flat = valid.reshape(batch, -1)
    gt_median = masked_median(gt.reshape(batch, -1), flat).to(torch.float64)
    return gt_median / masked_median(pred.reshape(batch, -1), flat).to(torch.float64)
