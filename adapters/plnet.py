"""PLNet for the bundled baseline, as hook implementations (``plnet_plugin.adapters.plnet``).

Registered through the entry-point group ``plnet_plugin`` (``pyproject.toml``), so ``plnet train``
loads it without the trainer importing it. It acts only where the config asks for it, so the same
installation trains the plain baseline:

=============================  ==============================================================
hook                           what PLNet does there
=============================  ==============================================================
``plnet_prepare_sample``       prior labels (superpixels -> ``plane_labels``, LSD lines ->
                               ``line_labels``) from the on-disk cache of ``plnet priors``
                               (cropped/resized like the image) or computed on the fly on the
                               sample, when ``w_pc > 0`` or ``w_lc > 0``; before augmentation, so
                               flips move them with the image. Labels computed here are not
                               written to the cache: they belong to the cropped, resized sample,
                               the cache to the stored file.
``plnet_on_batch``             keysets (N_p 4-point, N_l 3-point sets) sampled on the device
                               with the trainer's generator -> ``batch["plnet_keysets"]``
``plnet_make_depth_head``      ``PlanarHead`` (3-channel coefficients, Eq. 6/8) when
                               ``head == "planar"``
``plnet_smoothness_loss``      ``L_cos`` on the modulated coefficients, ``w_smooth / 2^s``
                               (0.2 for ``--method plnet``), when ``smoothness == "planar"``
``plnet_extra_losses``         ``L_pc`` (``w_pc``, 2.0) and ``L_lc`` (``w_lc``, 0.5) on the
                               camera points depth * rays of every trained scale, times
                               ``consistency_warmup(step, prior_warmup)`` (1 by default)
=============================  ==============================================================

Any head works with ``L_pc`` / ``L_lc`` (Tab. 3 rows c, d use the disparity head); ``L_cos`` needs
the planar head.
"""

from __future__ import annotations

from plnet_plugin.baseline.hookspec import hookimpl

#: key of the sampled keysets in the batch dict
KEYSETS = "plnet_keysets"

_samplers: dict[tuple, object] = {}


def uses_priors(config) -> bool:
    """Whether a run needs prior label maps (L_pc or L_lc switched on)."""
    return bool(config.w_pc) or bool(config.w_lc)


def prior_sampler(config):
    """The (per-process, memoised) read-only ``PriorMaskSampler`` of a config."""
    from plnet_plugin.priors.sampler import PriorMaskSampler

    key = (config.num_plane_sets, config.num_line_sets, config.prior_cache)
    if key not in _samplers:
        _samplers[key] = PriorMaskSampler(
            num_plane_sets=config.num_plane_sets,
            num_line_sets=config.num_line_sets,
            cache=config.prior_cache,
            write_cache=False,
        )
    return _samplers[key]


@hookimpl
def plnet_prepare_sample(sample, config):
    if not uses_priors(config) or ("plane_labels" in sample and "line_labels" in sample):
        return
    prior_sampler(config)(sample)


@hookimpl
def plnet_on_batch(batch, config, generator):
    if not uses_priors(config):
        return
    missing = [k for k in ("plane_labels", "line_labels") if k not in batch]
    if missing:
        raise ValueError(f"the PLNet adapter needs batch {missing}; the dataset must call the prepare hook")
    batch[KEYSETS] = prior_sampler(config).keysets(
        batch["plane_labels"], batch["line_labels"], generator=generator
    )


@hookimpl
def plnet_make_depth_head(in_channels, scale, config):
    if config.head != "planar":
        return None
    from plnet_plugin.head import PlanarHead

    return PlanarHead(in_channels=in_channels, modulation=config.modulation)


@hookimpl
def plnet_smoothness_loss(head, image, scale, config):
    if config.smoothness != "planar":
        return None
    if not config.w_smooth:
        return {}
    if "coeff" not in head:
        raise ValueError("--smoothness planar (L_cos) needs the planar head (--head planar)")
    from plnet_plugin.losses.smoothness import planar_smoothness

    return {"L_cos": config.w_smooth / 2**scale * planar_smoothness(head["coeff"], image)}


@hookimpl
def plnet_extra_losses(outputs, batch, scale, config, step):
    if not uses_priors(config):
        return {}
    from plnet_plugin.losses.line import line_consistency
    from plnet_plugin.losses.plane import plane_consistency
    from plnet_plugin.objective import consistency_warmup

    keysets = batch[KEYSETS]
    ramp = consistency_warmup(step, config.prior_warmup)
    terms = {}
    if config.w_pc:
        terms["L_pc"] = ramp * config.w_pc * plane_consistency(
            outputs["points"], num_sets=config.num_plane_sets, keysets=keysets["plane"]
        )
    if config.w_lc:
        terms["L_lc"] = ramp * config.w_lc * line_consistency(
            outputs["points"], num_sets=config.num_line_sets, keysets=keysets["line"]
        )
    return terms
