"""PLNet's losses (L_cos, L_pc, L_lc), Monodepth2's L_ds and P²Net's L_ssp, as functions and modules."""

from plnet_plugin.losses.line import LineConsistency, line_consistency
from plnet_plugin.losses.plane import PlaneConsistency, plane_consistency
from plnet_plugin.losses.smoothness import (
    DisparitySmoothness,
    PlanarSmoothness,
    disparity_smoothness,
    edge_aware_smoothness,
    planar_smoothness,
)
from plnet_plugin.losses.superpixel_plane import SuperpixelPlaneLoss, superpixel_plane_loss

__all__ = [
    "DisparitySmoothness",
    "LineConsistency",
    "PlanarSmoothness",
    "PlaneConsistency",
    "SuperpixelPlaneLoss",
    "disparity_smoothness",
    "edge_aware_smoothness",
    "line_consistency",
    "planar_smoothness",
    "plane_consistency",
    "superpixel_plane_loss",
]
