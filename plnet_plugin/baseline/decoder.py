"""Monodepth2-style depth decoder with pluggable per-scale heads.

Five up-sampling stages with 256/128/64/32/16 channels; each stage is a 3x3 reflection-padded
convolution + ELU, nearest x2 up-sampling, concatenation of the encoder skip feature, and a second
3x3 convolution + ELU. The decoder feature map of every requested scale s (resolution H/2^s) goes
to a head built by a factory (the trainer's factory asks the ``plnet_make_depth_head`` hook); the
default head is :class:`DisparityHead`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F
from torch import nn

#: decoder channels per stage, from full resolution (stage 0) to 1/32 (stage 4)
DECODER_CHANNELS = (16, 32, 64, 128, 256)


class ConvELU(nn.Module):
    """3x3 reflection-padded convolution followed by ELU; (B, C_in, H, W) -> (B, C_out, H, W)."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(in_channels, out_channels, 3)
        self.act = nn.ELU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.conv(self.pad(x)))


class DisparityHead(nn.Module):
    """Monodepth2's sigmoid disparity head: 3x3 reflection-padded conv, sigmoid, affine map.

    The sigmoid output sigma in (0, 1) maps to inverse depth
    ``disp = 1/max_depth + (1/min_depth - 1/max_depth) * sigma`` and ``depth = 1 / disp``.

    Args:
        in_channels: decoder channels at this scale.
        min_depth: smallest representable depth (default 0.1 m, P2Net's NYU range).
        max_depth: largest representable depth (default 10 m).

    Shapes:
        ``forward(features (B, C, h, w), rays (B, 3, h, w) or None)`` returns ``{"sigmoid",
        "disp", "depth"}``, each (B, 1, h, w). ``rays`` is accepted for interface parity with
        ``PlanarHead`` and not used.

    Example:
        >>> head = DisparityHead(16)
        >>> out = head(torch.zeros(1, 16, 4, 4), None)
        >>> bool(((out["depth"] >= 0.1) & (out["depth"] <= 10)).all())
        True
    """

    def __init__(self, in_channels: int, min_depth: float = 0.1, max_depth: float = 10.0):
        super().__init__()
        if not 0 < min_depth < max_depth:
            raise ValueError(f"need 0 < min_depth < max_depth, got min_depth={min_depth}, max_depth={max_depth}")
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(in_channels, 1, 3)
        self.min_disp = 1.0 / max_depth
        self.max_disp = 1.0 / min_depth

    def forward(self, features: torch.Tensor, rays: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        sigmoid = torch.sigmoid(self.conv(self.pad(features)))
        disp = self.min_disp + (self.max_disp - self.min_disp) * sigmoid
        return {"sigmoid": sigmoid, "disp": disp, "depth": 1.0 / disp}


HeadFactory = Callable[[int, int], nn.Module]


def disparity_head_factory(min_depth: float = 0.1, max_depth: float = 10.0) -> HeadFactory:
    """A factory ``(in_channels, scale) -> DisparityHead`` with a fixed depth range."""

    def make(in_channels: int, scale: int) -> nn.Module:
        return DisparityHead(in_channels, min_depth, max_depth)

    return make


class DepthDecoder(nn.Module):
    """Monodepth2-style decoder producing one head output per requested scale.

    Args:
        num_ch_enc: encoder channels of the five skip features (``ResnetEncoder.num_ch_enc``).
        scales: decoder scales to output (0 = full resolution, s = 1/2^s); default (0,), PLNet's
            single-scale setting.
        head_factory: ``(in_channels, scale) -> nn.Module`` with ``forward(features, rays) ->
            dict``; default :func:`disparity_head_factory`.

    Shapes:
        ``forward(features, rays)`` with ``features`` the five encoder maps of a (B,3,H,W) image
        and ``rays`` ``{scale: (B,3,H/2^s,W/2^s)}`` returns ``{scale: head output dict}``.

    Example:
        >>> from plnet_plugin.baseline.encoder import ResnetEncoder
        >>> enc = ResnetEncoder(18)
        >>> dec = DepthDecoder(enc.num_ch_enc, scales=(0, 1))
        >>> out = dec(enc(torch.rand(1, 3, 64, 96)), {0: None, 1: None})
        >>> tuple(out[1]["depth"].shape)
        (1, 1, 32, 48)
    """

    def __init__(
        self,
        num_ch_enc: Sequence[int],
        scales: Sequence[int] = (0,),
        head_factory: HeadFactory | None = None,
    ):
        super().__init__()
        if len(num_ch_enc) != 5:
            raise ValueError(f"num_ch_enc must list 5 encoder channel counts, got {tuple(num_ch_enc)}")
        scales = tuple(sorted({int(s) for s in scales}))
        if not scales or scales[0] < 0 or scales[-1] > 3:
            raise ValueError(f"scales must be a non-empty subset of 0..3, got {scales}")
        self.scales = scales
        factory = head_factory or disparity_head_factory()
        self.upconv_a = nn.ModuleList()
        self.upconv_b = nn.ModuleList()
        for stage in range(4, -1, -1):
            c_in = num_ch_enc[-1] if stage == 4 else DECODER_CHANNELS[stage + 1]
            self.upconv_a.append(ConvELU(c_in, DECODER_CHANNELS[stage]))
            skip = num_ch_enc[stage - 1] if stage > 0 else 0
            self.upconv_b.append(ConvELU(DECODER_CHANNELS[stage] + skip, DECODER_CHANNELS[stage]))
        self.heads = nn.ModuleDict({str(s): factory(DECODER_CHANNELS[s], s) for s in scales})

    def forward(self, features: Sequence[torch.Tensor], rays: dict[int, torch.Tensor | None]) -> dict[int, dict]:
        x = features[-1]
        outputs: dict[int, dict] = {}
        for i, stage in enumerate(range(4, -1, -1)):
            x = F.interpolate(self.upconv_a[i](x), scale_factor=2.0, mode="nearest")
            if stage > 0:
                x = torch.cat([x, features[stage - 1]], dim=1)
            x = self.upconv_b[i](x)
            if stage in self.scales:
                outputs[stage] = self.heads[str(stage)](x, rays[stage])
        return outputs
