"""PlanarHead in a Monodepth2 ``DepthDecoder``: the heads, and their depth as Monodepth2's ``disp``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn

from plnet_plugin.head import wrap_depth_net


def depth_to_disp(depth: torch.Tensor, min_depth: float, max_depth: float) -> torch.Tensor:
    """The ``disp`` that Monodepth2's ``disp_to_depth(disp, min_depth, max_depth)`` maps onto ``depth``.

    Monodepth2 reads its sigmoid output as scaled inverse depth 1/max + (1/min - 1/max) * disp;
    this is the inverse of that affine map, ``(1/depth - 1/max) / (1/min - 1/max)``. It is outside
    [0, 1] where ``depth`` is outside [min_depth, max_depth], and stays exact under the trainer's
    bilinear upsampling of ``disp`` (an affine map commutes with it).

    Args:
        depth: float (B, 1, H, W), positive.
        min_depth, max_depth: the trainer's ``opt.min_depth`` and ``opt.max_depth``.

    Returns:
        (B, 1, H, W).

    Example:
        >>> d = torch.tensor([0.5, 2.0, 50.0]).view(1, 1, 1, 3)
        >>> disp = depth_to_disp(d, 0.1, 100.0)
        >>> scaled = 1 / 100.0 + (1 / 0.1 - 1 / 100.0) * disp      # Monodepth2's disp_to_depth
        >>> torch.allclose(1 / scaled, d)
        True
    """
    if not 0 < min_depth < max_depth:
        raise ValueError(f"need 0 < min_depth < max_depth, got {min_depth}, {max_depth}")
    low, high = 1.0 / max_depth, 1.0 / min_depth
    return (1.0 / depth - low) / (high - low)


def _first_conv(module: nn.Module, name: str) -> nn.Conv2d:
    conv = next((m for m in module.modules() if isinstance(m, nn.Conv2d)), None)
    if conv is None:
        raise ValueError(f"decoder {name} holds no nn.Conv2d to read its input channels from")
    return conv


class PlanarDisparityDecoder(nn.Module):
    """A Monodepth2 ``DepthDecoder`` whose ``dispconv`` + sigmoid heads are replaced by PlanarHead.

    The features of scale s are the output of ``decoder.convs[("upconv", s, 1)]``, the input of
    ``decoder.convs[("dispconv", s)]``; PlanarHead gets the channels of that ``dispconv``. Pass
    ``feature_modules`` and ``in_channels`` for a fork whose decoder is laid out differently.

    Args:
        decoder: the trainer's ``models["depth"]``.
        scales: the trainer's ``opt.scales``.
        min_depth, max_depth: the trainer's ``opt.min_depth`` and ``opt.max_depth``, used by
            :func:`depth_to_disp`.
        modulation: PlanarHead's angle-halving modulation (True, the paper's).
        bounded: also bound PlanarHead's depth to [min_depth, max_depth] (False: unbounded, as
            PLNet's code).
        feature_modules, in_channels: {scale: dotted module name} and {scale: channels}, or None
            for Monodepth2's layout.

    ``forward(input_features, rays=None)``: the encoder's feature list, and rays
    {scale: (B, 3, H_s, W_s)}; with ``rays=None`` the ``rays`` attribute (set by :func:`attach`'s
    ``process_batch``) is used. Returns Monodepth2's output dict: ``("disp", s)`` (B, 1, H_s, W_s)
    from :func:`depth_to_disp`, ``("coeff", s)`` and ``("normal", s)`` (B, 3, H_s, W_s) and
    ``("planar_depth", s)`` (B, 1, H_s, W_s).
    """

    def __init__(
        self,
        decoder: nn.Module,
        scales: Sequence[int],
        min_depth: float,
        max_depth: float,
        modulation: bool = True,
        bounded: bool = False,
        feature_modules: Mapping[int, str] | None = None,
        in_channels: Mapping[int, int] | None = None,
    ) -> None:
        super().__init__()
        if (feature_modules is None) != (in_channels is None):
            raise ValueError("give both feature_modules and in_channels, or neither (Monodepth2's layout)")
        if feature_modules is None:
            convs = getattr(decoder, "convs", None)
            if not isinstance(convs, Mapping):
                raise ValueError(
                    f"decoder {type(decoder).__name__} has no Monodepth2 'convs' dict; pass feature_modules and in_channels"
                )
            names = {id(m): n for n, m in decoder.named_modules()}
            feature_modules, in_channels = {}, {}
            for s in scales:
                for key in (("upconv", s, 1), ("dispconv", s)):
                    if key not in convs or id(convs[key]) not in names:
                        raise ValueError(f"decoder.convs has no registered module {key}")
                feature_modules[s] = names[id(convs[("upconv", s, 1)])]
                in_channels[s] = _first_conv(convs[("dispconv", s)], f"convs[('dispconv', {s})]").in_channels
        depth_range = (min_depth, max_depth) if bounded else (None, None)
        self.planar = wrap_depth_net(decoder, feature_modules, in_channels, modulation, *depth_range)
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)
        self.rays: dict[int, torch.Tensor] | None = None

    def forward(self, input_features, rays: Mapping[int, torch.Tensor] | None = None) -> dict:
        rays = self.rays if rays is None else rays
        if rays is None:
            raise RuntimeError("PlanarDisparityDecoder needs rays {scale: (B, 3, H_s, W_s)}: pass rays=")
        outputs = {}
        for s, head in self.planar(input_features, rays).items():
            outputs[("disp", s)] = depth_to_disp(head["depth"], self.min_depth, self.max_depth)
            outputs[("coeff", s)] = head["coeff"]
            outputs[("normal", s)] = head["normal"]
            outputs[("planar_depth", s)] = head["depth"]
        return outputs
