"""A frozen trained run whose camera motion another run warps with (``--motion-from``).

Self-supervised, the warp's motion comes from the run's own pose network refined by direct
alignment on the run's own depth (:mod:`~plnet_plugin.baseline.direct_alignment`), so a depth
that the priors reshape also changes the motion it is supervised through. A motion reference
cuts that loop: a trained run (depth and pose network, frozen, in eval mode) gives every batch
its motion, its pose network's guess refined on *its* depth with the training run's
``pose_refine`` iterations. The training run's depth is then judged through a motion the priors
cannot move, and its own pose network learns that motion through ``L_pose``
(:func:`~plnet_plugin.baseline.direct_alignment.motion_distillation`), so it is ready to go on
without the reference.

The reference is read from a training checkpoint of this trainer (``RUN/checkpoints/last.pt``)
or from a finished run's depth weights ``RUN/model.pt`` with the pose network's ``pose.pt``
beside them (``plnet ablate`` and ``benchmarks/finetune_priors.py`` keep both).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import torch
import torch.nn.functional as F

from plnet_plugin.baseline.checkpoint import CheckpointError, load_checkpoint, stored_config
from plnet_plugin.baseline.direct_alignment import refine_motion

#: the file beside a run's depth weights that holds its pose network
POSE_FILE = "pose.pt"


class MotionReference:
    """The motion of a frozen trained run, for the warp of another run.

    Args:
        model: the reference's :class:`~plnet_plugin.baseline.model.SfMModel` (depth and pose
            network); it is put in eval mode and its parameters are frozen.
        config: the reference's resolved ``TrainConfig`` (its scales and ``normalise_depth``).
        iterations: direct-alignment iterations per pyramid level (0: the pose network's motion).

    Shapes:
        ``motion(color, K, offsets)`` with ``color`` (B, F, 3, H, W) in [0, 1], target frame
        first, and ``K`` (B, 3, 3) returns the target-to-source motions (B, F-1, 4, 4), float32,
        without gradient, the translation in units of the reference's warp depth (its depth
        divided by the per-image mean where its ``normalise_depth`` is on). ``predict`` returns
        that motion and the warp depth it was aligned on, (B, 1, H, W).
    """

    def __init__(self, model: torch.nn.Module, config, iterations: int):
        if model.pose is None:
            raise ValueError("a motion reference needs a pose network (a run trained with pose='net')")
        self.model = model.eval().requires_grad_(False)
        self.config = config
        self.iterations = int(iterations)

    def to(self, device: torch.device | str) -> "MotionReference":
        self.model.to(device)
        return self

    def motion(self, color: torch.Tensor, K: torch.Tensor, offsets: Sequence[int]) -> torch.Tensor:
        return self.predict(color, K, offsets)[0]

    @torch.no_grad()
    def predict(self, color: torch.Tensor, K: torch.Tensor, offsets: Sequence[int]) -> tuple[torch.Tensor, torch.Tensor]:
        heads, guess = self.model(color, K, offsets)
        depth = heads[self.config.scales[0]]["depth"].float()
        if depth.shape[-2:] != color.shape[-2:]:
            depth = F.interpolate(depth, color.shape[-2:], mode="bilinear", align_corners=False)
        if self.config.normalise_depth:
            depth = depth / depth.mean(dim=(1, 2, 3), keepdim=True).clamp_min(1e-6)
        guess = guess.float()
        if not self.iterations:
            return guess, depth
        return refine_motion(color[:, 0], color[:, 1:], depth, guess, K, iterations=self.iterations).motion, depth


def load_motion_reference(config, pm) -> MotionReference:
    """The :class:`MotionReference` of a resolved ``TrainConfig`` with ``motion_from`` set, on the CPU.

    Raises:
        CheckpointError: the file is missing or unreadable, it is not a run of this trainer (no
            stored config), no pose network is found in it or in ``pose.pt`` beside it, or the
            reference normalises its warp depth differently from the run (its motion would then
            be in another length unit).
    """
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.initialisation import initialise
    from plnet_plugin.baseline.model import build_sfm_model

    path = Path(config.motion_from)
    origin = f"--motion-from {str(path)!r}"
    ckpt = load_checkpoint(path, required=("config", "model"))
    pose_file = path.parent / POSE_FILE
    has_pose = any(k.startswith("pose.") for k in ckpt["model"])
    if not has_pose and not pose_file.is_file():
        raise CheckpointError(f"{origin}: the file holds no pose network and there is no {POSE_FILE} beside it; give "
                              "a training checkpoint or a run folder's model.pt kept with its pose network")
    try:
        stored = TrainConfig.from_dict(stored_config(ckpt["config"])).resolve()
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{origin} has an invalid config: {exc}") from exc
    if stored.pose != "net":
        raise CheckpointError(f"{origin}: that run was trained with pose={stored.pose!r}; a motion reference is a run "
                              "of the pose network")
    if bool(stored.normalise_depth) != bool(config.normalise_depth):
        raise CheckpointError(f"{origin}: normalise_depth is {stored.normalise_depth} there and "
                              f"{config.normalise_depth} in this run; its motion would be in another length unit")
    reference_config = dataclasses.replace(stored, pretrained=None, init=str(path),
                                           init_pose=None if has_pose else str(pose_file))
    model = build_sfm_model(reference_config, pm)
    initialise(model, reference_config, loaded=ckpt)
    return MotionReference(model, stored, config.pose_refine or 0)
