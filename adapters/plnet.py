"""PLNet for the bundled baseline, as hook implementations (``plnet_plugin.adapters.plnet``).

Registered through the entry-point group ``plnet_plugin`` (``pyproject.toml``), so ``plnet train``
loads it without the trainer importing it. It acts only where the config asks for it, so the same
installation trains the plain baseline:

=============================  ==============================================================
hook                           what PLNet does there
=============================  ==============================================================
``plnet_prepare_sample``       prior labels (superpixels -> ``plane_labels``, LSD lines ->
                               ``line_labels``) from the on-disk cache of ``plnet priors``
                               (cropped/resized like the image; beside the images, or
                               under ``--prior-cache-dir`` for ``plnet priors --out``) or
                               computed on the fly on the sample, when ``w_pc > 0`` or
                               ``w_lc > 0``; before augmentation, so
                               flips move them with the image. Labels computed here are not
                               written to the cache: they belong to the cropped, resized sample,
                               the cache to the stored file.
``plnet_on_batch``             keysets (N_p 4-point, N_l 3-point sets) sampled on the device
                               with the trainer's generator -> ``batch["plnet_keysets"]``
                               (``PLNetPriors.keysets``)
``plnet_make_depth_head``      ``PlanarHead`` (3-channel coefficients, Eq. 6/8) when
                               ``head == "planar"``
``plnet_smoothness_loss``      ``L_cos`` on the modulated coefficients, ``w_smooth / 2^s``
                               (0.2 for ``--method plnet``), when ``smoothness == "planar"``
                               (``PLNetPriors.smoothness``)
``plnet_extra_losses``         ``L_pc`` (``w_pc``, 2.0) and ``L_lc`` (``w_lc``, 0.5) on the
                               camera points depth * rays of every trained scale, times
                               ``consistency_warmup(step, prior_warmup)`` (1 by default)
                               (``PLNetPriors.consistency``)
=============================  ==============================================================

The terms are those of :class:`~plnet_plugin.objective.PLNetPriors`, built from the config by
:func:`objective`: the weights, the per-scale weighting, the warm-up and the set sizes live there
only. The trainer calls the loss hooks scale by scale and averages the terms over its scales.

Any head works with ``L_pc`` / ``L_lc`` (Tab. 3 rows c, d use the disparity head); ``L_cos`` needs
the planar head.
"""

from __future__ import annotations

from plnet_plugin.baseline.hookspec import hookimpl

#: key of the sampled keysets in the batch dict
KEYSETS = "plnet_keysets"

_samplers: dict[tuple, object] = {}
_objectives: dict[tuple, object] = {}


def uses_priors(config) -> bool:
    """Whether a run needs prior label maps (L_pc or L_lc switched on)."""
    return bool(config.w_pc) or bool(config.w_lc)


def prior_sampler(config):
    """The (per-process, memoised) read-only ``PriorMaskSampler`` of a config."""
    from plnet_plugin.priors.sampler import PriorMaskSampler

    key = (config.prior_cache, config.prior_cache_dir)
    if key not in _samplers:
        _samplers[key] = PriorMaskSampler(cache=config.prior_cache, write_cache=False, cache_dir=config.prior_cache_dir)
    return _samplers[key]


def objective(config):
    """The (per-process, memoised) :class:`~plnet_plugin.objective.PLNetPriors` of a config.

    Its weights are ``w_smooth`` for L_cos when ``smoothness == "planar"`` (else 0), ``w_pc`` and
    ``w_lc``; its scales are ``config.scales``, its warm-up ``config.prior_warmup`` and
    ``config.hold_depth_contrast`` and ``config.line_sides`` its ``hold_depth_contrast`` and
    ``line_sides``.
    """
    from plnet_plugin.objective import PLNetPriors, PriorWeights

    cos = config.w_smooth if config.smoothness == "planar" else 0.0
    key = (cos, config.w_pc, config.w_lc, config.num_plane_sets, config.num_line_sets, tuple(config.scales),
           config.prior_warmup, config.hold_depth_contrast, config.line_sides)
    if key not in _objectives:
        _objectives[key] = PLNetPriors(
            PriorWeights(cos=cos, pc=config.w_pc, lc=config.w_lc),
            num_plane_sets=config.num_plane_sets,
            num_line_sets=config.num_line_sets,
            scales=tuple(config.scales),
            warmup_steps=config.prior_warmup,
            hold_depth_contrast=config.hold_depth_contrast,
            line_sides=config.line_sides,
        )
    return _objectives[key]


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
    batch[KEYSETS] = objective(config).keysets(batch["plane_labels"], batch["line_labels"], generator=generator)


@hookimpl
def plnet_make_depth_head(in_channels, scale, config):
    if config.head != "planar":
        return None
    from plnet_plugin.head import PlanarHead

    if config.planar_param == "disparity":
        return PlanarHead(in_channels=in_channels, min_depth=config.min_depth, max_depth=config.max_depth,
                          parameterisation="disparity")
    low, high = (config.min_depth, config.max_depth) if config.planar_bounds else (None, None)
    return PlanarHead(in_channels=in_channels, modulation=config.modulation, min_depth=low, max_depth=high,
                      init_depth=config.planar_init_depth)


@hookimpl
def plnet_smoothness_loss(head, image, scale, config):
    if config.smoothness != "planar":
        return None
    if not config.w_smooth:
        return {}
    if "coeff" not in head:
        raise ValueError("--smoothness planar (L_cos) needs the planar head (--head planar)")
    return {"L_cos": objective(config).smoothness(head["coeff"], image, scale)}


@hookimpl
def plnet_extra_losses(outputs, batch, scale, config, step):
    if not uses_priors(config):
        return {}
    terms = objective(config).consistency(outputs["points"], batch[KEYSETS], step)
    return {f"L_{name}": value for name, value in terms.items()}
