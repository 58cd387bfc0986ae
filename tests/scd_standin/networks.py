"""DepthNet, PoseNet and RectifyNet with sc_depth_pl's module layout, on tiny encoders.

``DepthNet`` = encoder + a decoder whose ``upconvs0`` / ``upconvs1`` ``ModuleList``\\ s run coarse
to fine and whose ``dispconvs`` predict four scales (index 0 = finest, 16 channels in as in
sc_depth_pl); ``forward`` returns only the finest depth, ``1 / (10 sigmoid(x) + 0.01)``. The
encoders are five-level conv pyramids (strides 2 to 32) instead of ImageNet ResNets; the shims for
the ResNets' pretrained path are tested on torchvision directly.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

CHANNELS_ENC = (8, 8, 16, 32, 64)
CHANNELS_DEC = (16, 16, 16, 32, 32)


class ResnetEncoder(nn.Module):
    def __init__(self, num_input_images: int = 1):
        super().__init__()
        channels = (3 * num_input_images, *CHANNELS_ENC)
        self.levels = nn.ModuleList(
            nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride=2, padding=1), nn.BatchNorm2d(c_out), nn.ReLU())
            for c_in, c_out in zip(channels[:-1], channels[1:])
        )
        self.num_ch_enc = CHANNELS_ENC

    def forward(self, x):
        features = []
        for level in self.levels:
            x = level(x)
            features.append(x)
        return features


def conv_block(c_in: int, c_out: int) -> nn.Module:
    return nn.Sequential(nn.ReflectionPad2d(1), nn.Conv2d(c_in, c_out, 3), nn.ELU(inplace=True))


class DepthDecoder(nn.Module):
    def __init__(self, num_ch_enc=CHANNELS_ENC, scales=range(4)):
        super().__init__()
        self.scales = list(scales)
        self.upconvs0 = nn.ModuleList()
        self.upconvs1 = nn.ModuleList()
        for i in range(4, -1, -1):
            c_in = num_ch_enc[-1] if i == 4 else CHANNELS_DEC[i + 1]
            self.upconvs0.append(conv_block(c_in, CHANNELS_DEC[i]))
            skip = num_ch_enc[i - 1] if i > 0 else 0
            self.upconvs1.append(conv_block(CHANNELS_DEC[i] + skip, CHANNELS_DEC[i]))
        self.dispconvs = nn.ModuleList(
            nn.Sequential(nn.ReflectionPad2d(1), nn.Conv2d(CHANNELS_DEC[s], 1, 3)) for s in self.scales
        )

    def forward(self, features):
        outputs = []
        x = features[-1]
        for step, i in enumerate(range(4, -1, -1)):
            x = [F.interpolate(self.upconvs0[step](x), scale_factor=2, mode="bilinear", align_corners=False)]
            if i > 0:
                x.append(features[i - 1])
            x = self.upconvs1[step](torch.cat(x, 1))
            if i in self.scales:
                disp = 10 * torch.sigmoid(self.dispconvs[self.scales.index(i)](x)) + 0.01
                outputs.append(1.0 / disp)
        return outputs[::-1]


class DepthNet(nn.Module):
    def __init__(self, num_layers: int = 18):
        super().__init__()
        if num_layers != 18:
            raise ValueError("the stand-in has one encoder size, sc_depth_pl's default resnet_layers=18")
        self.encoder = ResnetEncoder(1)
        self.decoder = DepthDecoder(self.encoder.num_ch_enc)

    def forward(self, x):
        return self.decoder(self.encoder(x))[0]


class _PairDecoder(nn.Module):
    """Two images' features -> ``dof`` small motion parameters (pose: 6, rotation: 3)."""

    def __init__(self, dof: int):
        super().__init__()
        self.squeeze = nn.Conv2d(CHANNELS_ENC[-1], 32, 1)
        self.convs = nn.Sequential(nn.ReLU(), nn.Conv2d(32, 32, 3, 1, 1), nn.ReLU(), nn.Conv2d(32, dof, 1))
        self.dof = dof

    def forward(self, features):
        return 0.01 * self.convs(self.squeeze(features[-1])).mean((2, 3)).view(-1, self.dof)


class PoseNet(nn.Module):
    def __init__(self):
        super().__init__()
        self.encoder = ResnetEncoder(2)
        self.decoder = _PairDecoder(6)

    def forward(self, img1, img2):
        return self.decoder(self.encoder(torch.cat([img1, img2], 1)))


class RectifyNet(PoseNet):
    """SC-DepthV2's auto-rectify network: a rotation (3 parameters) between two images."""

    def __init__(self):
        super().__init__()
        self.decoder = _PairDecoder(3)
