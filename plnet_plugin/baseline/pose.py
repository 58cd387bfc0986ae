"""Monodepth2-style pose network on frame pairs: axis-angle rotation + translation.

A separate ResNet encoder sees the two frames concatenated along channels (6 channels) in
temporal order (earlier, later); a small decoder (1x1 squeeze, two 3x3 convs + ReLU, 1x1 to 6
channels, spatial mean) predicts the motion from the earlier to the later frame. The rotation is
0.01 x the raw output (radians), as in Monodepth2; the translation is ``translation_scale`` x the
raw output, in the length unit of the depth it is warped with.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from plnet_plugin.baseline.encoder import ResnetEncoder
from plnet_plugin.baseline.view_synthesis import (
    invert_transform,
    relative_motion,
    transformation_from_parameters,
)


class PoseDecoder(nn.Module):
    """(B, C, h, w) encoder bottleneck -> axis-angle (B, 3) and translation (B, 3).

    Args:
        in_channels: channels of the bottleneck.
        translation_scale: translation per unit of raw output (Monodepth2: 0.01).
    """

    def __init__(self, in_channels: int, translation_scale: float = 0.01):
        super().__init__()
        if not translation_scale > 0:
            raise ValueError(f"translation_scale must be > 0, got {translation_scale!r}")
        self.translation_scale = float(translation_scale)
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, 256, 1),
            nn.ReLU(inplace=True),
            nn.Conv2d(256, 256, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(256, 256, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(256, 6, 1),
        )

    def forward(self, bottleneck: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.net(bottleneck).mean(dim=(2, 3))
        return 0.01 * out[:, :3], self.translation_scale * out[:, 3:]


class PoseNet(nn.Module):
    """Relative camera motion between two frames.

    Args:
        num_layers: ResNet depth of the pose encoder (18 default).
        pretrained: local ImageNet state dict path or None (never downloaded).
        translation_scale: translation per unit of the decoder's raw output (0.01, Monodepth2's).

    Shapes:
        ``forward(earlier, later)`` with two (B,3,H,W) float images in [0,1] returns the 4x4
        transform (B,4,4) mapping points of the earlier camera into the later one
        (X_later = T X_earlier).

    Example:
        >>> net = PoseNet(18)
        >>> tuple(net(torch.rand(2, 3, 64, 64), torch.rand(2, 3, 64, 64)).shape)
        (2, 4, 4)
    """

    def __init__(self, num_layers: int = 18, pretrained: str | Path | None = None, translation_scale: float = 0.01):
        super().__init__()
        self.encoder = ResnetEncoder(num_layers, pretrained, num_input_images=2)
        self.decoder = PoseDecoder(self.encoder.num_ch_enc[-1], translation_scale)

    def forward(self, earlier: torch.Tensor, later: torch.Tensor) -> torch.Tensor:
        axisangle, translation = self.decoder(self.encoder(torch.cat([earlier, later], dim=1))[-1])
        return transformation_from_parameters(axisangle, translation)

    def relative(self, image_a: torch.Tensor, image_b: torch.Tensor, a_before_b: bool) -> torch.Tensor:
        """Transform T_{a->b} (B,4,4) with X_b = T X_a, feeding the pair in temporal order."""
        if a_before_b:
            return self(image_a, image_b)
        return invert_transform(self(image_b, image_a))


def pose_scalars(cam_to_world: torch.Tensor, predicted: torch.Tensor, prefix: str = "pose") -> dict[str, float]:
    """Errors of predicted target-to-source motions (B, S, 4, 4) against the data's camera poses
    (B, F, 4, 4): mean rotation error and translation-direction error in degrees
    (:func:`plnet_plugin.metrics.pose_errors`) and the median ratio of predicted to true
    translation length (the scale the pose network has settled on), named
    ``PREFIX/rot_err_deg``, ``PREFIX/t_err_deg`` and ``PREFIX/t_scale``."""
    from plnet_plugin.metrics.pose import pose_errors

    true = relative_motion(cam_to_world.float()).flatten(0, 1).detach().cpu()
    pred = predicted.detach().float().flatten(0, 1).cpu()
    errors = pose_errors(true, pred)
    scale = pred[:, :3, 3].norm(dim=1) / true[:, :3, 3].norm(dim=1).clamp_min(1e-9)
    return {f"{prefix}/rot_err_deg": errors["mean_rot_deg"], f"{prefix}/t_err_deg": errors["mean_t_deg"],
            f"{prefix}/t_scale": float(scale.median())}
