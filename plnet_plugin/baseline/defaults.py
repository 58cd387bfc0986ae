"""The baseline's own hook implementations: sigmoid disparity head, photometric loss, L_ds.

Registered first by :func:`plnet_plugin.baseline.plugins.make_plugin_manager` under the name
``"baseline"`` and marked ``trylast``, so a plugin's ``firstresult`` implementation that returns
a value replaces them.
"""

from __future__ import annotations

from plnet_plugin.baseline.decoder import DisparityHead
from plnet_plugin.baseline.hookspec import hookimpl
from plnet_plugin.baseline.photometric import photometric_loss
from plnet_plugin.objective import scale_weight


@hookimpl(trylast=True)
def plnet_make_depth_head(in_channels, scale, config):
    if config.head != "disparity":
        return None
    return DisparityHead(in_channels, config.min_depth, config.max_depth)


@hookimpl(trylast=True)
def plnet_photometric_loss(target, warped, sources, scale, config):
    return {"L_pe": photometric_loss(target, warped, sources, mode=config.photometric, alpha=config.alpha)}


@hookimpl(trylast=True)
def plnet_smoothness_loss(head, image, scale, config):
    if config.smoothness == "none" or config.w_smooth == 0:
        return {}
    if config.smoothness != "disparity":
        return None
    from plnet_plugin.losses.smoothness import disparity_smoothness

    return {"L_ds": scale_weight(config.w_smooth, scale) * disparity_smoothness(head["disp"], image)}
