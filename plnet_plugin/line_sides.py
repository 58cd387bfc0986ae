"""One-sided line supports: each line's pixels split by the side of the line they lie on.

PLNet's line support (Sec. 3.3) is every pixel closer than one pixel to an LSD segment, so at an
image edge it holds a strip of each surface that meets there. Three points drawn across both
strips are collinear in 3-D only when the two surfaces touch along the edge: at an occlusion
boundary L_lc (Eq. 10) then pulls the near surface and the far one together. The pixels on *one*
side of an image line, instead, back-project onto one surface, and an image line on a plane is a
3-D line, so a set drawn from one side is collinear on the true depth of a crease and of an
occluding edge alike.

:func:`split_line_sides` does this on label maps alone (no segment list needed, so cached maps
work): per line id it fits the support's axis (the principal direction of its pixel
coordinates, through their mean), measures each pixel's signed distance to it and gives the
pixels farther than ``margin`` on either side an id of their own. The pixels within ``margin``
of the axis, whose centre may lie on either surface, keep an id of their own as well when the
support is one pixel wide (every pixel within ``margin``, a line along a pixel row or column),
and are dropped otherwise. Everything is a handful of scatter operations over the batch.
"""

from __future__ import annotations

import torch

from plnet_plugin.validation import check_labels

#: where L_lc's sets are drawn: anywhere in a line's support (the paper) or on one side at a time
LINE_SIDES = ("both", "split")

#: pixels closer than this to a support's axis belong to neither side (default of ``margin``)
SIDE_MARGIN = 0.25


def split_line_sides(labels: torch.Tensor, margin: float = SIDE_MARGIN) -> torch.Tensor:
    """Split every line support of integer label maps into its two sides.

    Args:
        labels: integer (H, W) or (B, H, W) line ids, 0 = no line (e.g. ``batch["line_labels"]``).
        margin: pixels whose centre is closer than this (in pixels) to the support's fitted axis
            are on neither side (0.25). A support whose pixels all lie within it stays whole.

    Returns:
        int64 labels of the same shape: line id ``i`` becomes ``2 * i - 1`` (the pixels on the
        axis's negative side, or the whole support when it is one pixel wide) and ``2 * i``
        (the positive side); pixels within ``margin`` of the axis of a wider support become 0.

    Example:
        >>> labels = torch.zeros(1, 6, 8, dtype=torch.long)
        >>> labels[0, 2:4, 1:7] = 1                  # an edge between rows 2 and 3 of a 2-row support
        >>> split_line_sides(labels)[0, 1:5].tolist()
        [[0, 0, 0, 0, 0, 0, 0, 0], [0, 1, 1, 1, 1, 1, 1, 0], [0, 2, 2, 2, 2, 2, 2, 0], [0, 0, 0, 0, 0, 0, 0, 0]]
    """
    if not isinstance(labels, torch.Tensor) or labels.ndim not in (2, 3):
        raise ValueError(f"labels must be a (H, W) or (B, H, W) tensor, got {getattr(labels, 'shape', type(labels))}")
    if not margin >= 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    batched = (labels if labels.ndim == 3 else labels.unsqueeze(0)).long()
    check_labels(batched)
    batch, height, width = batched.shape
    num_ids = int(batched.max()) + 1 if batched.numel() else 1
    ys, xs = torch.meshgrid(
        torch.arange(height, device=batched.device, dtype=torch.float64),
        torch.arange(width, device=batched.device, dtype=torch.float64),
        indexing="ij",
    )
    # one slot per (image, id); sums of 1, x, y, xx, xy, yy over each support
    slot = (batched + num_ids * torch.arange(batch, device=batched.device).view(-1, 1, 1)).flatten()
    x, y = xs.flatten().repeat(batch), ys.flatten().repeat(batch)
    moments = torch.zeros(batch * num_ids, 6, dtype=torch.float64, device=batched.device)
    moments.index_add_(0, slot, torch.stack([torch.ones_like(x), x, y, x * x, x * y, y * y], 1))
    count = moments[:, 0].clamp_min(1)
    mean_x, mean_y = moments[:, 1] / count, moments[:, 2] / count
    cov_xx = moments[:, 3] / count - mean_x**2
    cov_xy = moments[:, 4] / count - mean_x * mean_y
    cov_yy = moments[:, 5] / count - mean_y**2
    angle = 0.5 * torch.atan2(2 * cov_xy, cov_xx - cov_yy)
    normal_x, normal_y = -torch.sin(angle), torch.cos(angle)
    distance = (x - mean_x[slot]) * normal_x[slot] + (y - mean_y[slot]) * normal_y[slot]
    off_axis = distance.abs() >= margin
    wide = torch.zeros(batch * num_ids, dtype=torch.float64, device=batched.device).index_add_(0, slot, off_axis.double()) > 0
    ids = batched.flatten()
    side = torch.where(wide[slot], torch.where(off_axis, 1 + (distance > 0).long(), 0), 1)
    split = torch.where((ids > 0) & (side > 0), 2 * ids - 2 + side, 0)
    return split.view(labels.shape)
