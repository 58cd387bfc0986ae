"""Keyset sampling: random point sets inside label instances, vectorised over a batch.

PLNet draws N_p = 512 four-point sets inside pseudo-planes and N_l = 128 three-point sets on line
supports per image, the number of sets of an instance proportional to its pixel count (Sec. 3.3,
3.4). Here the allocation is exact and deterministic (largest remainder, at least one set per
instance whenever ``num_sets`` >= the number of instances) and only the pixels are random, which
gives the proportionality the paper asks for with less variance than the reference's
"ceil per region, then resample" scheme. Everything runs as a handful of tensor operations on the
labels' device: no Python loop over images, instances or sets.
"""

from __future__ import annotations

import numpy as np
import torch

from plnet_plugin.validation import check_labels, skip_value_checks

#: pixels per point set: tetrahedra for L_pc (Eq. 9), triangles for L_lc (Eq. 10)
PLANE_SET_SIZE, LINE_SET_SIZE = 4, 3

#: a pair of precomputed ``(idx, valid)`` keysets, or ``(order, counts)`` instance indices
Pair = tuple[torch.Tensor, torch.Tensor]


def instance_index(labels: torch.Tensor, max_ids: int = 1024) -> tuple[torch.Tensor, torch.Tensor]:
    """Precompute what :func:`sample_point_sets` needs from a label map: sort order and counts.

    Sorting pixels by instance is the one costly step of sampling. Computing it per image in
    DataLoader workers (e.g. in the dataset's ``prepare``) and passing the collated result as
    ``index=`` leaves only small gathers on the training step's critical path. ``counts`` has a
    fixed length so that the default collate function can stack it.

    Args:
        labels: integer (H, W) or (B, H, W) instance ids, 0 = none.
        max_ids: length of ``counts``; labels must be below it.

    Returns:
        ``(order, counts)``: int64 (..., H*W) pixel indices sorted by instance id (stable), and
        int64 (..., max_ids) pixel count of each id (index 0 = unlabelled pixels).

    Example:
        >>> order, counts = instance_index(torch.tensor([[2, 0], [1, 2]]), max_ids=4)
        >>> order.tolist(), counts.tolist()
        ([1, 2, 0, 3], [1, 1, 2, 0])
    """
    if not isinstance(labels, torch.Tensor) or labels.ndim not in (2, 3):
        raise ValueError(f"labels must be a (H, W) or (B, H, W) tensor, got {getattr(labels, 'shape', type(labels))}")
    batched = labels if labels.ndim == 3 else labels.unsqueeze(0)
    check_labels(batched)
    order, counts = _sort_by_id(batched, max_ids)
    if labels.ndim == 2:
        return order[0], counts[0]
    return order, counts


def _sort_by_id(labels: torch.Tensor, max_ids: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Stable sort order (B, N) of pixels by id and counts (B, num_ids).

    On the CPU, ids below 2^16 are sorted by NumPy's stable sort, a radix sort in O(N) for 8- and
    16-bit keys (about 7x faster than ``torch.sort`` on a batch of 12 images at 288x384, and 8-bit
    keys, ids below 256, take one pass instead of two); elsewhere
    ``torch.argsort``. Counts are one ``bincount`` over the batch. ``num_ids`` is ``max_ids`` when
    given, else the largest id + 1. On an accelerator inside ``value_checks(False)``
    (:mod:`plnet_plugin.validation`) the ids are not read back: they are not checked, and without
    ``max_ids`` the counts have 2^16 entries (the ids of 16-bit label files), which gives the same
    sets.
    """
    flat = labels.flatten(1).long()
    on_host = flat.device.type == "cpu"
    high = None
    if on_host or not skip_value_checks():
        low, high = (int(v) for v in torch.aminmax(flat)) if flat.numel() else (0, 0)
        if low < 0:
            raise ValueError(f"labels must be non-negative instance ids (0 = none), got {low}")
        if max_ids is not None and high >= max_ids:
            raise ValueError(f"labels must lie below max_ids={max_ids}, got {high}")
    num_ids = max_ids if max_ids is not None else 2**16 if high is None else high + 1
    batch = flat.shape[0]
    if on_host and high < 2**16:
        ids = flat.numpy().astype(np.uint8 if high < 2**8 else np.uint16)  # radix sort: one byte a pass
        order = torch.from_numpy(np.argsort(ids, axis=1, kind="stable"))
        offsets = (np.arange(batch, dtype=np.int32) * num_ids)[:, None]  # 32-bit: half the memory traffic
        counts = torch.from_numpy(np.bincount((ids + offsets).ravel(), minlength=batch * num_ids))
    else:
        order = torch.argsort(flat, dim=1, stable=True)
        keys = (flat + torch.arange(batch, device=flat.device).unsqueeze(1) * num_ids).flatten()
        # a scatter, not bincount, whose CUDA kernel reads the largest key back to size its output
        counts = torch.zeros(batch * num_ids, dtype=torch.long, device=flat.device)
        counts.scatter_add_(0, keys, torch.ones_like(keys))
    return order, counts.view(batch, num_ids)


def allocate_sets(counts: torch.Tensor, num_sets: int) -> torch.Tensor:
    """Split ``num_sets`` among instances in proportion to their pixel counts.

    Each present instance first gets one set when there are at most ``num_sets`` instances; the
    rest is shared in proportion to the counts by largest remainder in exact integer arithmetic, so every row of a batch with
    any instance sums to exactly ``num_sets``.

    Args:
        counts: int64 (B, L) pixel count of instances 1..L per image.
        num_sets: sets per image.

    Returns:
        int64 (B, L) sets per instance; rows of images without instances are 0.

    Example:
        >>> allocate_sets(torch.tensor([[900, 100, 0], [1, 1, 1]]), 10)
        tensor([[8, 2, 0],
                [4, 3, 3]])
    """
    present = counts > 0
    num_present = present.sum(1, keepdim=True)
    floor_each = (present & (num_present <= num_sets)).long()
    remaining = num_sets - floor_each.sum(1, keepdim=True)
    total = counts.sum(1, keepdim=True).clamp_min(1)
    share = counts * remaining
    base, remainder = share // total, share % total
    leftover = remaining - base.sum(1, keepdim=True)
    rank_key = torch.where(present, remainder, torch.full_like(remainder, -1))
    order = torch.argsort(rank_key, dim=1, descending=True, stable=True)
    ranks = torch.empty_like(order).scatter_(1, order, torch.arange(order.shape[1], device=order.device).expand_as(order))
    bonus = (ranks < leftover) & present
    return (floor_each + base + bonus.long()) * present.long()


def sample_point_sets(
    labels: torch.Tensor,
    num_sets: int,
    set_size: int,
    generator: torch.Generator | None = None,
    index: Pair | None = None,
) -> Pair:
    """Draw ``num_sets`` sets of ``set_size`` pixels per image, each set inside one instance.

    Pixels are drawn uniformly with replacement inside the instance; the number of sets per
    instance follows :func:`allocate_sets`.

    Args:
        labels: integer (B, H, W) instance ids, 0 = none (non-negative).
        num_sets: sets per image (N_p = 512 for planes, N_l = 128 for lines in the paper).
        set_size: pixels per set (:data:`PLANE_SET_SIZE` = 4 for planes, :data:`LINE_SET_SIZE` = 3 for lines).
        generator: a ``torch.Generator`` on the labels' device, for reproducible draws.
        index: optional ``(order, counts)`` from :func:`instance_index` of these labels, as
            (B, H*W) and (B, max_ids) tensors; skips the sort and the histogram.

    Returns:
        ``(idx, valid)``: int64 (B, num_sets, set_size) flat pixel indices into H*W (row-major),
        and bool (B,) telling which images have any instance. Rows of invalid images hold
        arbitrary in-range indices and must be ignored.

    Example:
        >>> labels = torch.zeros(1, 4, 4, dtype=torch.long); labels[0, :2] = 1; labels[0, 3, 3] = 2
        >>> idx, valid = sample_point_sets(labels, 8, 4, generator=torch.Generator().manual_seed(0))
        >>> idx.shape, valid.tolist(), labels.flatten(1)[0, idx[0]].unique(dim=1).shape[1] <= 4
        (torch.Size([1, 8, 4]), [True], True)
    """
    check_labels(labels)
    num_sets, set_size = int(num_sets), int(set_size)
    if num_sets < 1 or set_size < 1:
        raise ValueError(f"num_sets and set_size must be positive, got {num_sets}, {set_size}")
    batch, height, width = labels.shape
    pixels = height * width
    device = labels.device
    if index is None:
        order, counts = _sort_by_id(labels)
    else:
        order, counts = index
        if order.shape != (batch, pixels) or counts.ndim != 2 or counts.shape[0] != batch:
            raise ValueError(
                f"index must be (order (B, H*W), counts (B, max_ids)) for labels {tuple(labels.shape)}, "
                f"got {tuple(order.shape)} and {tuple(counts.shape)}"
            )
    num_ids = counts.shape[1]
    quotas = torch.zeros_like(counts)
    quotas[:, 1:] = allocate_sets(counts[:, 1:], num_sets)
    valid = quotas[:, 1:].sum(1) > 0
    quotas[:, 0] = torch.where(valid, 0, num_sets)
    slot_ids = torch.repeat_interleave(torch.arange(batch * num_ids, device=device), quotas.flatten(),
                                       output_size=batch * num_sets)  # num_sets per image: no read-back
    starts = (torch.cumsum(counts, dim=1) - counts).flatten()[slot_ids]
    sizes = counts.flatten()[slot_ids]
    draws = torch.rand((slot_ids.numel(), set_size), generator=generator, device=device)
    ranks = (draws * sizes.unsqueeze(1)).long().minimum(sizes.unsqueeze(1) - 1)
    image = (slot_ids // num_ids).unsqueeze(1)
    idx = order.reshape(-1)[image * pixels + starts.unsqueeze(1) + ranks]
    return idx.view(batch, num_sets, set_size), valid


def sample_keysets(
    plane_labels: torch.Tensor | None,
    line_labels: torch.Tensor | None,
    num_plane_sets: int = 512,
    num_line_sets: int = 128,
    generator: torch.Generator | None = None,
    plane_index: Pair | None = None,
    line_index: Pair | None = None,
) -> dict[str, Pair]:
    """The keysets of one training step: N_p tetrahedra on the planes, then N_l triangles on the lines.

    Plane sets are drawn first, so a step's draws from ``generator`` do not depend on which
    caller asks. A label map given as None is skipped (its key is absent).

    Args:
        plane_labels, line_labels: integer (B, H, W) instance ids, 0 = none, or None.
        num_plane_sets, num_line_sets: sets per image, N_p = 512 and N_l = 128 (Sec. 4.1).
        generator: a ``torch.Generator`` on the labels' device.
        plane_index, line_index: optional :func:`instance_index` results of the label maps.

    Returns:
        ``{"plane": (idx (B, N_p, 4), valid (B,)), "line": (idx (B, N_l, 3), valid (B,))}`` for the
        ``keysets=`` argument of :func:`~plnet_plugin.losses.plane.plane_consistency` and
        :func:`~plnet_plugin.losses.line.line_consistency`.

    Example:
        >>> labels = torch.ones(1, 4, 4, dtype=torch.long)
        >>> keys = sample_keysets(labels, labels, 8, 2)
        >>> keys["plane"][0].shape, keys["line"][0].shape
        (torch.Size([1, 8, 4]), torch.Size([1, 2, 3]))
    """
    keysets = {}
    if plane_labels is not None:
        check_labels(plane_labels, "plane_labels")
        keysets["plane"] = sample_point_sets(plane_labels, num_plane_sets, PLANE_SET_SIZE, generator, plane_index)
    if line_labels is not None:
        check_labels(line_labels, "line_labels")
        keysets["line"] = sample_point_sets(line_labels, num_line_sets, LINE_SET_SIZE, generator, line_index)
    return keysets
