"""Monodepth2-style pose network on frame pairs: axis-angle rotation + translation.

A separate ResNet encoder sees the two frames concatenated along channels (6 channels) in
temporal order (earlier, later); a small decoder (1x1 squeeze, two 3x3 convs + ReLU, 1x1 to 6
channels, spatial mean, x0.01) predicts the motion from the earlier to the later frame.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from plnet_plugin.baseline.encoder import ResnetEncoder
from plnet_plugin.baseline.view_synthesis import (
    invert_transform,
    transformation_from_parameters,
)


class PoseDecoder(nn.Module):
    """(B, C, h, w) encoder bottleneck -> axis-angle (B, 3) and translation (B, 3)."""

    def __init__(self, in_channels: int):
        super().__init__()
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
        out = 0.01 * self.net(bottleneck).mean(dim=(2, 3))
        return out[:, :3], out[:, 3:]


class PoseNet(nn.Module):
    """Relative camera motion between two frames.

    Args:
        num_layers: ResNet depth of the pose encoder (18 default).
        pretrained: local ImageNet state dict path or None (never downloaded).

    Shapes:
        ``forward(earlier, later)`` with two (B,3,H,W) float images in [0,1] returns the 4x4
        transform (B,4,4) mapping points of the earlier camera into the later one
        (X_later = T X_earlier).

    Example:
        >>> net = PoseNet(18)
        >>> tuple(net(torch.rand(2, 3, 64, 64), torch.rand(2, 3, 64, 64)).shape)
        (2, 4, 4)
    """

    def __init__(self, num_layers: int = 18, pretrained: str | Path | None = None):
        super().__init__()
        self.encoder = ResnetEncoder(num_layers, pretrained, num_input_images=2)
        self.decoder = PoseDecoder(self.encoder.num_ch_enc[-1])

    def forward(self, earlier: torch.Tensor, later: torch.Tensor) -> torch.Tensor:
        axisangle, translation = self.decoder(self.encoder(torch.cat([earlier, later], dim=1))[-1])
        return transformation_from_parameters(axisangle, translation)

    def relative(self, image_a: torch.Tensor, image_b: torch.Tensor, a_before_b: bool) -> torch.Tensor:
        """Transform T_{a->b} (B,4,4) with X_b = T X_a, feeding the pair in temporal order."""
        if a_before_b:
            return self(image_a, image_b)
        return invert_transform(self(image_b, image_a))
