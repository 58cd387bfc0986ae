"""PLNet's plane consistency loss L_pc (Sec. 3.3, Eq. 9)."""

from __future__ import annotations

import torch

from plnet_plugin.losses.point_sets import Keysets, PointSetLoss, point_set_loss
from plnet_plugin.sampling import PLANE_SET_SIZE


def tetrahedron_volume6(sets: torch.Tensor) -> torch.Tensor:
    """|((A - D) x (B - D)) . (C - D)| of 4-point sets (..., 4, 3): six times the tetrahedron volume."""
    a, b, c, d = sets.unbind(-2)
    return torch.linalg.cross(a - d, b - d, dim=-1).mul(c - d).sum(-1).abs()


def plane_consistency(
    points: torch.Tensor,
    labels: torch.Tensor | None = None,
    num_sets: int = 512,
    normalize: bool = True,
    generator: torch.Generator | None = None,
    keysets: Keysets | None = None,
    hold_contrast: bool = False,
) -> torch.Tensor:
    """Plane consistency L_pc: mean |AB x AC . AD| of 4-point sets inside pseudo-planes (Eq. 9).

    Per image, ``num_sets`` sets of 4 pixels are drawn inside the label instances, the number per
    instance proportional to its area (see :func:`~plnet_plugin.sampling.sample_point_sets`); each
    set contributes six times the volume of its tetrahedron, which is 0 exactly when the 4 points
    are coplanar. The mean runs over all sets of images that have any instance.

    Args:
        points: float (B, 3, H, W) camera points (e.g. ``backproject(depth, rays)``), finite.
        labels: integer (B, H, W) plane instance ids, 0 = none; not needed with ``keysets``.
        num_sets: sets per image, N_p (default 512, the paper's).
        normalize: divide points by each image's mean depth first (default True, as the
            reference code does; makes the loss invariant to the global scale).
        generator: ``torch.Generator`` on the points' device for reproducible sets.
        keysets: precomputed ``(idx (B, S, 4), valid (B,))`` from ``sample_point_sets``.
        hold_contrast: pass the points through
            :func:`~plnet_plugin.losses.point_sets.hold_depth_contrast` first (default False, the
            paper's): the term can then reshape the depth map but not squeeze its contrast.

    Returns:
        Scalar tensor, float32 at least (float16 / bfloat16 points are upcast before the products);
        0 that keeps the graph when no image has an instance.

    Example:
        >>> import plnet_plugin as pp
        >>> rays = pp.pixel_rays(torch.tensor([[10.0, 0, 4], [0, 10.0, 4], [0, 0, 1]]), 8, 8)
        >>> flat = pp.backproject(torch.full((1, 1, 8, 8), 2.0), rays)   # a fronto-parallel plane
        >>> labels = torch.ones(1, 8, 8, dtype=torch.long)
        >>> float(plane_consistency(flat, labels)) < 1e-6
        True
    """
    return point_set_loss(points, labels, tetrahedron_volume6, PLANE_SET_SIZE, num_sets, normalize, generator, keysets,
                          hold_contrast)


class PlaneConsistency(PointSetLoss):
    """Module form of :func:`plane_consistency` (L_pc, Eq. 9).

    Args:
        num_sets: sets per image, N_p (default 512).
        normalize: divide points by the per-image mean depth (default True).
        hold_contrast: hold the depth contrast (default False; see the function).

    Example:
        >>> loss = PlaneConsistency(num_sets=64, normalize=False)
        >>> pts = torch.randn(2, 3, 8, 8, requires_grad=True)   # not a plane
        >>> value = loss(pts, torch.ones(2, 8, 8, dtype=torch.long), generator=torch.Generator().manual_seed(0))
        >>> value.backward(); bool(value > 0), pts.grad.shape
        (True, torch.Size([2, 3, 8, 8]))
    """

    function = staticmethod(plane_consistency)
    default_num_sets = 512
