"""Tiny networks of the stand-in with Monodepth2's interfaces (encoder features, decoder dict keys)."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import torch
from torch import nn

from .layers import ConvBlock, Conv3x3, upsample


class ResnetEncoder(nn.Module):
    """Five feature maps at strides 2, 4, 8, 16, 32 with ``num_ch_enc`` channels (not a ResNet)."""

    def __init__(self, num_layers, pretrained, num_input_images=1):
        super().__init__()
        self.num_ch_enc = np.array([4, 4, 8, 8, 8])
        chans = [3 * num_input_images, *self.num_ch_enc]
        self.stages = nn.ModuleList(
            nn.Sequential(nn.Conv2d(int(a), int(b), 3, stride=2, padding=1), nn.ELU())
            for a, b in zip(chans[:-1], chans[1:])
        )

    def forward(self, input_image):
        x = (input_image - 0.45) / 0.225
        self.features = []
        for stage in self.stages:
            x = stage(x)
            self.features.append(x)
        return self.features


class DepthDecoder(nn.Module):
    """Monodepth2's decoder layout: ``convs`` OrderedDict registered through the ``decoder`` ModuleList.

    Output: {("disp", s): sigmoid(dispconv_s(x_s))} for s in ``scales``, x_s the output of
    ``convs[("upconv", s, 1)]``.
    """

    def __init__(self, num_ch_enc, scales=range(4), num_output_channels=1, use_skips=True):
        super().__init__()
        self.scales = scales
        self.num_ch_dec = np.array([4, 4, 8, 8, 8])
        self.convs = OrderedDict()
        for i in range(4, -1, -1):
            cin = num_ch_enc[-1] if i == 4 else self.num_ch_dec[i + 1]
            self.convs[("upconv", i, 0)] = ConvBlock(cin, self.num_ch_dec[i])
            cin = self.num_ch_dec[i] + (num_ch_enc[i - 1] if use_skips and i > 0 else 0)
            self.convs[("upconv", i, 1)] = ConvBlock(cin, self.num_ch_dec[i])
        for s in self.scales:
            self.convs[("dispconv", s)] = Conv3x3(self.num_ch_dec[s], num_output_channels)
        self.use_skips = use_skips
        self.decoder = nn.ModuleList(list(self.convs.values()))
        self.sigmoid = nn.Sigmoid()

    def forward(self, input_features):
        self.outputs = {}
        x = input_features[-1]
        for i in range(4, -1, -1):
            x = upsample(self.convs[("upconv", i, 0)](x))
            if self.use_skips and i > 0:
                x = torch.cat([x, input_features[i - 1]], 1)
            x = self.convs[("upconv", i, 1)](x)
            if i in self.scales:
                self.outputs[("disp", i)] = self.sigmoid(self.convs[("dispconv", i)](x))
        return self.outputs


class PoseDecoder(nn.Module):
    """Pooled encoder features -> axis-angle and translation, each (B, frames, 1, 3), scaled by 0.01."""

    def __init__(self, num_ch_enc, num_input_features, num_frames_to_predict_for=1):
        super().__init__()
        self.frames = num_frames_to_predict_for
        self.head = nn.Conv2d(int(num_ch_enc[-1]) * num_input_features, 6 * self.frames, 1)

    def forward(self, input_features):
        last = torch.cat([f[-1] for f in input_features], 1)
        out = 0.01 * self.head(last).mean((2, 3)).view(-1, self.frames, 1, 6)
        return out[..., :3], out[..., 3:]
