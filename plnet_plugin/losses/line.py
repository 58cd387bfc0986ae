"""PLNet's line consistency loss L_lc (Sec. 3.4, Eq. 10)."""

from __future__ import annotations

import torch

from plnet_plugin.losses.point_sets import Keysets, PointSetLoss, point_set_loss
from plnet_plugin.sampling import LINE_SET_SIZE


def triangle_area2(sets: torch.Tensor) -> torch.Tensor:
    """|(A - C) x (B - C)| of 3-point sets (..., 3, 3): twice the triangle area."""
    a, b, c = sets.unbind(-2)
    return torch.linalg.vector_norm(torch.linalg.cross(a - c, b - c, dim=-1), dim=-1)


def line_consistency(
    points: torch.Tensor,
    labels: torch.Tensor | None = None,
    num_sets: int = 128,
    normalize: bool = True,
    generator: torch.Generator | None = None,
    keysets: Keysets | None = None,
    hold_contrast: bool = False,
) -> torch.Tensor:
    """Line consistency L_lc: mean |EF x EG| of 3-point sets on line-segment supports (Eq. 10).

    Per image, ``num_sets`` sets of 3 pixels are drawn on the line instances, the number per line
    proportional to its pixel count; each set contributes twice the area of its triangle, 0 exactly
    when the three points are collinear.

    Args:
        points: float (B, 3, H, W) camera points, finite.
        labels: integer (B, H, W) line instance ids, 0 = none; not needed with ``keysets``.
        num_sets: sets per image, N_l (default 128, the paper's).
        normalize: divide points by each image's mean depth first (default True, as the reference).
        generator: ``torch.Generator`` on the points' device for reproducible sets.
        keysets: precomputed ``(idx (B, S, 3), valid (B,))`` from ``sample_point_sets``.
        hold_contrast: pass the points through
            :func:`~plnet_plugin.losses.point_sets.hold_depth_contrast` first (default False, the
            paper's): the term can then reshape the depth map but not squeeze its contrast.

    Returns:
        Scalar tensor, float32 at least (float16 / bfloat16 points are upcast before the products);
        0 that keeps the graph when no image has a line.

    Example:
        >>> import plnet_plugin as pp
        >>> rays = pp.pixel_rays(torch.tensor([[10.0, 0, 4], [0, 10.0, 4], [0, 0, 1]]), 8, 8)
        >>> depth = 1.0 / (0.5 + 0.2 * rays[:, :1])   # a slanted plane: inverse depth linear in the ray
        >>> labels = torch.zeros(1, 8, 8, dtype=torch.long); labels[0, 5] = 1   # one image row
        >>> float(line_consistency(pp.backproject(depth, rays), labels)) < 1e-6   # its 3-D points are collinear
        True
    """
    return point_set_loss(points, labels, triangle_area2, LINE_SET_SIZE, num_sets, normalize, generator, keysets,
                          hold_contrast)


class LineConsistency(PointSetLoss):
    """Module form of :func:`line_consistency` (L_lc, Eq. 10).

    Args:
        num_sets: sets per image, N_l (default 128).
        normalize: divide points by the per-image mean depth (default True).
        hold_contrast: hold the depth contrast (default False; see the function).

    Example:
        >>> loss = LineConsistency(num_sets=32, normalize=False)
        >>> pts = torch.randn(1, 3, 6, 6)
        >>> bool(loss(pts, torch.ones(1, 6, 6, dtype=torch.long)) > 0)
        True
    """

    function = staticmethod(line_consistency)
    default_num_sets = 128
