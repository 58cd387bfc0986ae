"""plnet-plugin: the plane and line priors of PLNet (Jiang et al., 3DV 2021) for PyTorch.

The public names below are imported lazily: ``import plnet_plugin as pp`` is cheap, and
``pp.PlaneConsistency`` imports only the module that defines it.

>>> import torch, plnet_plugin as pp
>>> K = torch.tensor([[[100.0, 0, 16], [0, 100.0, 12], [0, 0, 1]]])
>>> pp.pixel_rays(K, 24, 32).shape
torch.Size([1, 3, 24, 32])
"""

from __future__ import annotations

from plnet_plugin.lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    # geometry
    "pixel_rays": "plnet_plugin.geometry",
    "backproject": "plnet_plugin.geometry",
    "coefficients_to_disparity": "plnet_plugin.geometry",
    "coefficients_to_normals": "plnet_plugin.geometry",
    "scale_intrinsics": "plnet_plugin.geometry",
    # head
    "PlanarHead": "plnet_plugin.head",
    "wrap_depth_net": "plnet_plugin.head",
    "IntrinsicsBoundNet": "plnet_plugin.head",
    # keyset sampling
    "sample_point_sets": "plnet_plugin.sampling",
    "instance_index": "plnet_plugin.sampling",
    "allocate_sets": "plnet_plugin.sampling",
    "split_line_sides": "plnet_plugin.line_sides",
    # losses
    "planar_smoothness": "plnet_plugin.losses.smoothness",
    "PlanarSmoothness": "plnet_plugin.losses.smoothness",
    "disparity_smoothness": "plnet_plugin.losses.smoothness",
    "DisparitySmoothness": "plnet_plugin.losses.smoothness",
    "plane_consistency": "plnet_plugin.losses.plane",
    "PlaneConsistency": "plnet_plugin.losses.plane",
    "line_consistency": "plnet_plugin.losses.line",
    "LineConsistency": "plnet_plugin.losses.line",
    "superpixel_plane_loss": "plnet_plugin.losses.superpixel_plane",
    "SuperpixelPlaneLoss": "plnet_plugin.losses.superpixel_plane",
    # priors
    "extract_superpixels": "plnet_plugin.priors.superpixels",
    "extract_lines": "plnet_plugin.priors.lines",
    "rasterize_segments": "plnet_plugin.priors.lines",
    "PriorMaskSampler": "plnet_plugin.priors.sampler",
    # framework-free training-step API
    "PLNetPriors": "plnet_plugin.objective",
    "PriorWeights": "plnet_plugin.objective",
    "consistency_warmup": "plnet_plugin.objective",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
