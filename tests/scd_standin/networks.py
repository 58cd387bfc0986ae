"""DepthNet, PoseNet and RectifyNet with sc_depth_pl's module layout.

``DepthNet`` = ResNet encoder + a decoder whose ``upconvs0`` / ``upconvs1`` ``ModuleList``\\ s run
coarse to fine and whose ``dispconvs`` predict four scales (index 0 = finest); ``forward`` returns
only the finest depth, ``1 / (10 sigmoid(x) + 0.01)``. Both encoders default to ImageNet weights.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
import torchvision.models as models
from torch import nn

CHANNELS_ENC = (64, 64, 128, 256, 512)
CHANNELS_DEC = (16, 32, 64, 128, 256)


def multi_image_resnet(num_input_images: int, pretrained: bool) -> models.ResNet:
    """ResNet-18 taking ``num_input_images`` stacked RGB images; pretrained through ``model_urls``."""
    net = models.resnet18()
    net.conv1 = nn.Conv2d(3 * num_input_images, 64, kernel_size=7, stride=2, padding=3, bias=False)
    if pretrained:
        state = torch.hub.load_state_dict_from_url(models.resnet.model_urls["resnet18"])
        state["conv1.weight"] = torch.cat([state["conv1.weight"]] * num_input_images, 1) / num_input_images
        net.load_state_dict(state)
    return net


class ResnetEncoder(nn.Module):
    def __init__(self, num_layers: int = 18, pretrained: bool = True, num_input_images: int = 1):
        super().__init__()
        if num_layers != 18:
            raise ValueError("the stand-in has ResNet-18 only")
        if num_input_images > 1:
            self.encoder = multi_image_resnet(num_input_images, pretrained)
        else:
            self.encoder = models.resnet18(weights="IMAGENET1K_V1" if pretrained else None)
        self.num_ch_enc = CHANNELS_ENC

    def forward(self, x):
        e = self.encoder
        features = [e.relu(e.bn1(e.conv1(x)))]
        features.append(e.layer1(e.maxpool(features[-1])))
        for layer in (e.layer2, e.layer3, e.layer4):
            features.append(layer(features[-1]))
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
    def __init__(self, num_layers: int = 18, pretrained: bool = True):
        super().__init__()
        self.encoder = ResnetEncoder(num_layers, pretrained, 1)
        self.decoder = DepthDecoder(self.encoder.num_ch_enc)

    def forward(self, x):
        return self.decoder(self.encoder(x))[0]


class _PairDecoder(nn.Module):
    """Two images' features -> ``dof`` small motion parameters (pose: 6, rotation: 3)."""

    def __init__(self, dof: int):
        super().__init__()
        self.squeeze = nn.Conv2d(CHANNELS_ENC[-1], 256, 1)
        self.convs = nn.Sequential(
            nn.ReLU(), nn.Conv2d(256, 256, 3, 1, 1), nn.ReLU(), nn.Conv2d(256, 256, 3, 1, 1), nn.ReLU(),
            nn.Conv2d(256, dof, 1),
        )
        self.dof = dof

    def forward(self, features):
        return 0.01 * self.convs(self.squeeze(features[-1])).mean((2, 3)).view(-1, self.dof)


class PoseNet(nn.Module):
    def __init__(self, num_layers: int = 18, pretrained: bool = True):
        super().__init__()
        self.encoder = ResnetEncoder(num_layers, pretrained, 2)
        self.decoder = _PairDecoder(6)

    def forward(self, img1, img2):
        return self.decoder(self.encoder(torch.cat([img1, img2], 1)))


class RectifyNet(PoseNet):
    """SC-DepthV2's auto-rectify network: a rotation (3 parameters) between two images."""

    def __init__(self, num_layers: int = 18, pretrained: bool = True):
        super().__init__(num_layers, pretrained)
        self.decoder = _PairDecoder(3)
