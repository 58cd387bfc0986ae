"""Hook specifications of the bundled baseline trainer (project name ``"plnet_plugin"``).

The trainer calls these hooks at the points of its training step where a prior plugin must act;
it never imports a plugin. A plugin is a module (or object) with functions of the same names,
decorated with :data:`hookimpl`; it is registered through the setuptools entry-point group
``plnet_plugin`` or with ``plnet train --plugin MODULE``. The baseline's own behaviour (sigmoid
disparity head, photometric loss, disparity smoothness) is itself a plugin,
:mod:`plnet_plugin.baseline.defaults`, registered first and marked ``trylast``, so any other
plugin's implementation of a ``firstresult`` hook takes precedence when it returns non-``None``.

Call order of one training step (``s`` runs over ``config.scales``)::

    plnet_prepare_sample        per sample, in the dataset (DataLoader workers)
    plnet_on_batch              once, after the batch reached the device
    plnet_make_depth_head       once per scale, when the model is built (not per step)
    for s in scales:
        plnet_after_geometry
        plnet_photometric_loss  (firstresult)
        plnet_smoothness_loss   (firstresult)
        plnet_extra_losses
    plnet_log                   after the optimiser step, every ``log_every`` steps

Loss hooks return ``{name: tensor}`` dicts of *weighted* scalar terms; the trainer sums all terms
of a scale, averages over scales, and logs each term under its name (``loss/<name>``, averaged
over scales). A name used twice within one scale is an error.

Example (a plugin adding a weak depth prior, registered with ``--plugin mypkg.depth_prior``):

>>> from plnet_plugin.baseline.hookspec import hookimpl
>>> @hookimpl
... def plnet_extra_losses(outputs, batch, scale, config):
...     return {"L_far": 1e-3 * (1.0 / outputs["depth"]).mean()}
"""

from __future__ import annotations

from typing import Any

import pluggy

PROJECT_NAME = "plnet_plugin"

hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


@hookspec
def plnet_prepare_sample(sample: dict[str, Any], config: Any) -> None:
    """Per-sample data preparation, inside the dataset (possibly in a DataLoader worker).

    Called on every sample after loading and resizing, *before* augmentation, so whatever
    (H, W) integer maps a plugin adds (e.g. ``plane_labels``, ``line_labels``) are flipped together
    with the images and ``K`` by the dataset (nearest-neighbour for label maps).

    Args:
        sample: the sample dict of ``docs/architecture.md`` (``color`` (F,3,H,W) float in [0,1],
            ``K`` (3,3), ``image_path``, ...). Modify it in place; the return value is ignored.
        config: the resolved :class:`~plnet_plugin.baseline.config.TrainConfig`.
    """


@hookspec
def plnet_on_batch(batch: dict[str, Any], config: Any, generator: Any) -> None:
    """After the collated batch reached the training device, before the forward pass.

    The place for per-step random draws that belong on the device, e.g. sampling keysets.

    Args:
        batch: the collated sample dict: tensors have a leading batch dimension B and live on the
            training device. Modify it in place (add keys); the return value is ignored.
        config: the resolved ``TrainConfig``.
        generator: a ``torch.Generator`` on the training device, seeded from ``config.seed`` and
            saved in the checkpoint; use it (and only it) for random draws, so a resumed run
            repeats them exactly.
    """


@hookspec(firstresult=True)
def plnet_make_depth_head(in_channels: int, scale: int, config: Any) -> Any:
    """Build the depth head of one decoder scale (called when the model is built).

    Args:
        in_channels: channels of the decoder feature map at this scale (16 at scale 0).
        scale: decoder scale s; the features have resolution (H / 2^s, W / 2^s).
        config: the resolved ``TrainConfig`` (``config.head`` names the head type).

    Returns:
        An ``nn.Module`` with ``forward(features, rays) -> dict`` where ``features`` is
        (B, in_channels, h, w) and ``rays`` (B, 3, h, w) from ``plnet_plugin.pixel_rays``; the
        dict holds at least ``"disp"`` and ``"depth"`` (B, 1, h, w). Return ``None`` to leave the
        choice to the next implementation (the baseline's sigmoid disparity head handles
        ``config.head == "disparity"``).
    """


@hookspec
def plnet_after_geometry(outputs: dict[str, Any], batch: dict[str, Any], scale: int, config: Any) -> None:
    """After view synthesis at one scale, before the loss terms.

    Args:
        outputs: dict of this scale: ``"head"`` (the head's output dict at the head's resolution),
            ``"depth"`` (B,1,H,W) at the full input resolution (bilinearly upsampled for s > 0),
            ``"rays"`` (B,3,H,W) and ``"points"`` (B,3,H,W) = depth * rays at full resolution,
            ``"warped"`` (B,S,3,H,W) the S source frames warped into the target view,
            ``"poses"`` (B,S,4,4) target-to-source transforms, ``"K"`` (B,3,3); with
            ``pose_refine``, ``"poses"`` are the refined motions, ``"network_poses"`` the pose
            network's and ``"alignment"`` the
            :class:`~plnet_plugin.baseline.direct_alignment.Alignment` (per-pair accepted steps
            and failures); with ``motion_from``, ``"poses"`` are the frozen reference's motions and
            ``"reference_depth"`` (B,1,H,W) the reference's depth they were aligned on. Plugins
            may add keys; the return value is ignored.
        batch: the batch on the device.
        scale: the decoder scale s.
        config: the resolved ``TrainConfig``.
    """


@hookspec(firstresult=True)
def plnet_photometric_loss(
    target: Any, warped: Any, sources: Any, scale: int, config: Any
) -> dict[str, Any] | None:
    """The photometric (reconstruction) term of one scale.

    Args:
        target: (B,3,H,W) un-augmented target frame.
        warped: (B,S,3,H,W) the S source frames warped into the target view.
        sources: (B,S,3,H,W) the un-warped, un-augmented source frames (for auto-masking).
        scale: the decoder scale s.
        config: the resolved ``TrainConfig`` (``config.photometric`` is ``"sum"`` or ``"min"``).

    Returns:
        ``{name: weighted scalar}`` or ``None`` to defer to the next implementation.
    """


@hookspec(firstresult=True)
def plnet_smoothness_loss(head: dict[str, Any], image: Any, scale: int, config: Any) -> dict[str, Any] | None:
    """The smoothness term of one scale.

    Args:
        head: the head's output dict at this scale (``"disp"``, and ``"coeff"`` for planar heads).
        image: (B,3,h,w) the target frame at the head's resolution (for edge-aware weights).
        scale: the decoder scale s.
        config: the resolved ``TrainConfig`` (``config.smoothness`` names the term,
            ``config.w_smooth`` its weight at scale 0).

    Returns:
        ``{name: weighted scalar}`` (``{}`` for none) or ``None`` to defer to the next
        implementation.
    """


@hookspec
def plnet_extra_losses(
    outputs: dict[str, Any], batch: dict[str, Any], scale: int, config: Any, step: int
) -> dict[str, Any]:
    """Additional loss terms of one scale (all implementations are called).

    Args:
        outputs: the dict described in :func:`plnet_after_geometry`.
        batch: the batch on the device.
        scale: the decoder scale s.
        config: the resolved ``TrainConfig``.
        step: optimiser steps completed before this one (0 on the first), for weight schedules
            such as ``config.prior_warmup``. An implementation may leave it out of its signature.

    Returns:
        ``{name: weighted scalar}``; names must be unique across plugins.
    """


@hookspec
def plnet_log(step: int, scalars: dict[str, float], images: dict[str, Any], config: Any) -> None:
    """Logging, on rank 0 only, every ``config.log_every`` steps and after the last step.

    Args:
        step: the global step just completed.
        scalars: the scalars the trainer logged (``loss``, ``loss/<term>``, ``lr``, ``images_per_s``,
            ``nonfinite_skipped``).
        images: ``{"color": (B,3,H,W), "depth": (B,1,H,W)}`` detached CPU tensors of this step.
        config: the resolved ``TrainConfig``.
    """
