"""One training batch of the bundled baseline: forward pass, view synthesis and the named loss terms.

:func:`batch_losses` is what :meth:`~plnet_plugin.baseline.trainer.Trainer.compute_losses`
runs on every step. The depth network sees the colour-jittered target frame and the pose network
the jittered frame pairs (``pose="gt"``: the sample's ground-truth motion instead). For every
trained scale the depth, upsampled to the input resolution, warps the un-jittered source frames
into the target view; with the pose network and ``normalise_depth`` the warp uses the depth
divided by its per-image mean, and with ``pose_refine`` the motion is first refined by direct
alignment (:mod:`~plnet_plugin.baseline.direct_alignment`), the network learning it through
``L_pose``; with ``motion_from`` the warp takes the motion of a frozen trained run instead
(:mod:`~plnet_plugin.baseline.motion_reference`), which the pose network learns the same way. The photometric, smoothness and extra-loss hooks
(:mod:`~plnet_plugin.baseline.hookspec`) return named weighted terms; each is averaged over the
scales, ``L_pose`` is computed once per batch, and the total is their sum.
"""

from __future__ import annotations

from typing import Any

import pluggy
import torch
import torch.nn.functional as F
from torch import nn

from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.baseline.direct_alignment import motion_distillation, refine_motion
from plnet_plugin.baseline.motion_reference import MotionReference
from plnet_plugin.baseline.plugins import plugin_names
from plnet_plugin.baseline.view_synthesis import relative_motion, warp_source
from plnet_plugin.geometry import pixel_rays


def _warp_depths(heads: dict[int, dict], batch: dict[str, Any], cfg: TrainConfig,
                 size: tuple[int, int]) -> tuple[dict[int, torch.Tensor], dict[int, torch.Tensor]]:
    """Per scale, the depth at the input resolution (the head's, or the batch's ``depth_gt`` with
    ``depth="gt"``) and the depth the warp uses (mean-normalised with the pose network and
    ``normalise_depth``)."""
    if cfg.depth == "gt" and "depth_gt" not in batch:
        raise ValueError("depth='gt' needs 'depth_gt' in the batch")
    depths, warp_depths = {}, {}
    for s in cfg.scales:
        depth = batch["depth_gt"].float() if cfg.depth == "gt" else heads[s]["depth"]
        if depth.shape[-2:] != size:
            depth = F.interpolate(depth, size, mode="bilinear", align_corners=False)
        depths[s] = warp_depths[s] = depth
        if cfg.normalise_depth and cfg.pose == "net":
            warp_depths[s] = depth / depth.mean(dim=(1, 2, 3), keepdim=True).clamp_min(1e-6)
    return depths, warp_depths


def batch_losses(model: nn.Module, batch: dict[str, Any], cfg: TrainConfig, pm: pluggy.PluginManager,
                 step: int, motion_reference: MotionReference | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor], dict[int, dict]]:
    """Forward pass and loss terms of one batch already on the model's device.

    Args:
        model: the depth and pose pair (:class:`~plnet_plugin.baseline.model.SfMModel`, or its DDP
            wrapper), called as ``model(color_aug, K, offsets) -> (heads, poses)``.
        batch: the collated samples (``docs/architecture.md``): ``color`` and ``color_aug``
            (B, F, 3, H, W) with the target frame first, ``K`` (B, 3, 3), ``offsets``, and
            ``pose_gt`` / ``depth_gt`` where the config needs them.
        cfg: the resolved run config.
        pm: the plugin manager whose hooks give the loss terms.
        step: optimiser steps done so far (passed to ``plnet_extra_losses``, e.g. for warm-ups).
        motion_reference: the frozen run whose motion the warp takes (``cfg.motion_from``); None:
            the run's own pose network, refined on its depth with ``cfg.pose_refine``.

    Returns:
        ``(total, terms, outputs)``: the scalar loss, ``{name: term averaged over scales}``,
        and ``{scale: outputs dict}`` (see ``plnet_after_geometry``).

    Raises:
        ValueError: the batch lacks what the config needs, no plugin gives the photometric or
            smoothness term, or two plugins return a term of the same name.
    """
    hook = pm.hook
    color, color_aug, K = batch["color"], batch["color_aug"], batch["K"].float()
    offsets = batch["offsets"][0].tolist()
    with torch.autocast(color.device.type, dtype=torch.float16, enabled=cfg.amp):
        heads, poses = model(color_aug, K, offsets)
    if cfg.amp:
        heads = {s: {k: v.float() for k, v in h.items()} for s, h in heads.items()}
    if poses is None:
        if "pose_gt" not in batch:
            raise ValueError("pose='gt' needs 'pose_gt' in the batch (camera-to-world, one per frame)")
        poses = relative_motion(batch["pose_gt"].float())
    poses = poses.float()
    B, S = color.shape[0], color.shape[1] - 1
    H, W = color.shape[-2:]
    target, sources = color[:, 0], color[:, 1:]
    rays = pixel_rays(K, H, W)
    depths, warp_depths = _warp_depths(heads, batch, cfg, (H, W))
    terms: dict[str, torch.Tensor] = {}
    alignment = None
    reference_depth = None
    if motion_reference is not None:
        reference, reference_depth = motion_reference.predict(color, K, offsets)
        terms["L_pose"] = motion_distillation(poses, reference, cfg.pose_translation_scale)
        network_poses, poses = poses, reference
    elif cfg.pose == "net" and cfg.pose_refine:
        alignment = refine_motion(target, sources, warp_depths[cfg.scales[0]], poses, K, iterations=cfg.pose_refine)
        terms["L_pose"] = motion_distillation(poses, alignment.motion, cfg.pose_translation_scale)
        network_poses, poses = poses, alignment.motion
    outputs: dict[int, dict] = {}
    for s in cfg.scales:
        head, depth, warp_depth = heads[s], depths[s], warp_depths[s]
        warped, _ = warp_source(
            sources.flatten(0, 1), warp_depth.repeat_interleave(S, 0), poses.flatten(0, 1), K.repeat_interleave(S, 0)
        )
        out = {"head": head, "depth": depth, "rays": rays, "points": depth * rays,
               "warped": warped.view(B, S, *warped.shape[1:]), "poses": poses, "K": K}
        if "L_pose" in terms:
            out["network_poses"] = network_poses
        if reference_depth is not None:
            out["reference_depth"] = reference_depth
        if alignment is not None:
            out["alignment"] = alignment
        hook.plnet_after_geometry(outputs=out, batch=batch, scale=s, config=cfg)
        size = head["disp"].shape[-2:]
        image_s = target if size == (H, W) else F.interpolate(target, size, mode="area")
        photometric = hook.plnet_photometric_loss(target=target, warped=out["warped"], sources=sources, scale=s, config=cfg)
        smooth = hook.plnet_smoothness_loss(head=head, image=image_s, scale=s, config=cfg)
        if photometric is None or smooth is None:
            what = "photometric" if photometric is None else f"smoothness {cfg.smoothness!r}"
            raise ValueError(f"no plugin implements the {what} term; plugins: {plugin_names(pm)}")
        extra = hook.plnet_extra_losses(outputs=out, batch=batch, scale=s, config=cfg, step=step)
        scale_terms: dict[str, torch.Tensor] = {}
        for group in [photometric, smooth, *extra]:
            for name, value in group.items():
                if name in scale_terms:
                    raise ValueError(f"loss term {name!r} is returned by two hook implementations")
                scale_terms[name] = value
        for name, value in scale_terms.items():
            terms[name] = terms.get(name, 0.0) + value / len(cfg.scales)
        outputs[s] = out
    return sum(terms.values()), terms, outputs
