"""The depth network (encoder + decoder + per-scale heads) and the training pair (depth + pose).

``DepthModel.forward(image, K)`` computes the rays of every head's resolution from ``K`` (so
heads such as ``PlanarHead`` that need rays get them) and returns ``{scale: head output}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
from torch import nn

from plnet_plugin.baseline.decoder import DepthDecoder, HeadFactory
from plnet_plugin.baseline.encoder import ResnetEncoder
from plnet_plugin.baseline.pose import PoseNet
from plnet_plugin.baseline.view_synthesis import compose
from plnet_plugin.geometry import pixel_rays, scale_intrinsics


class DepthModel(nn.Module):
    """ResNet encoder + Monodepth2-style decoder + one head per scale.

    Args:
        height, width: training resolution (multiples of 32), kept as attributes for users
            (``load_depth_model`` callers resize inputs to it).
        num_layers: ResNet depth (18, 34, 50).
        pretrained: local ImageNet state dict for the encoder, or None.
        scales: decoder scales to output (default (0,)).
        head_factory: ``(in_channels, scale) -> head``; default the sigmoid disparity head.

    Shapes:
        ``forward(image (B,3,H,W) float in [0,1], K (B,3,3) pixels at (H,W))`` with H, W multiples
        of 32 returns ``{s: dict}``; each dict holds ``"disp"`` and ``"depth"`` (B,1,H/2^s,W/2^s)
        and whatever else the head returns (``"coeff"``, ``"raw"``, ``"normal"`` for planar heads).

    Example:
        >>> model = DepthModel(64, 96)
        >>> K = torch.tensor([[[50.0, 0, 47.5], [0, 50.0, 31.5], [0, 0, 1]]])
        >>> tuple(model(torch.rand(1, 3, 64, 96), K)[0]["depth"].shape)
        (1, 1, 64, 96)
    """

    def __init__(
        self,
        height: int,
        width: int,
        num_layers: int = 18,
        pretrained: str | Path | None = None,
        scales: Sequence[int] = (0,),
        head_factory: HeadFactory | None = None,
    ):
        super().__init__()
        if height <= 0 or width <= 0 or height % 32 or width % 32:
            raise ValueError(f"height and width must be positive multiples of 32, got {height} x {width}")
        self.height, self.width = int(height), int(width)
        self.encoder = ResnetEncoder(num_layers, pretrained)
        self.decoder = DepthDecoder(self.encoder.num_ch_enc, scales, head_factory)
        self.scales = self.decoder.scales

    def forward(self, image: torch.Tensor, K: torch.Tensor) -> dict[int, dict[str, torch.Tensor]]:
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"image must be (B, 3, H, W), got {tuple(image.shape)}")
        H, W = image.shape[-2:]
        if H % 32 or W % 32:
            raise ValueError(f"image height and width must be multiples of 32, got {H} x {W}")
        if K.ndim != 3 or K.shape[1:] != (3, 3) or K.shape[0] != image.shape[0]:
            raise ValueError(f"K must be (B, 3, 3) with B = {image.shape[0]}, got {tuple(K.shape)}")
        K = K.to(image.dtype)
        rays = {
            s: pixel_rays(scale_intrinsics(K, 1.0 / 2**s, 1.0 / 2**s), H // 2**s, W // 2**s) for s in self.scales
        }
        return self.decoder(self.encoder(image), rays)


class SfMModel(nn.Module):
    """Depth and pose networks trained together; ``forward`` runs both (one call, for DDP).

    With ``pose=None`` (``TrainConfig.pose == "gt"``: the data's ground-truth motion is used)
    only the depth network runs and ``forward`` returns ``(depth_outputs, None)``.

    Shapes:
        ``forward(color_aug (B,F,3,H,W), K (B,3,3), offsets (F-1,) ints)`` returns
        ``(depth_outputs, poses)``: ``depth_outputs`` as :class:`DepthModel`, on frame 0;
        ``poses`` (B, F-1, 4, 4) target-to-source transforms T_{0->f}. A source whose offset o has
        ``o/2`` among the offsets (the +-2k frames of the 5-frame setting) is reached by chaining
        through it, T_{0->o} = T_{o/2->o} T_{0->o/2} (see ``view_synthesis.compose``); the others
        come from one pose-net call on the pair (0, o) in temporal order.
    """

    def __init__(self, depth: DepthModel, pose: PoseNet | None):
        super().__init__()
        self.depth = depth
        self.pose = pose

    def forward(
        self, color_aug: torch.Tensor, K: torch.Tensor, offsets: Sequence[int]
    ) -> tuple[dict[int, dict[str, torch.Tensor]], torch.Tensor | None]:
        offsets = [int(o) for o in offsets]
        if color_aug.ndim != 5 or color_aug.shape[1] != len(offsets) + 1:
            raise ValueError(
                f"color_aug must be (B, F, 3, H, W) with F = {len(offsets) + 1} for offsets {offsets}, "
                f"got {tuple(color_aug.shape)}"
            )
        outputs = self.depth(color_aug[:, 0], K)
        if self.pose is None:
            return outputs, None
        frame = {0: color_aug[:, 0], **{o: color_aug[:, i + 1] for i, o in enumerate(offsets)}}
        poses: dict[int, torch.Tensor] = {}
        for o in sorted(offsets, key=abs):
            half = o // 2 if o % 2 == 0 else None
            if half and half in poses:
                poses[o] = compose(poses[half], self.pose.relative(frame[half], frame[o], a_before_b=half < o))
            else:
                poses[o] = self.pose.relative(frame[0], frame[o], a_before_b=0 < o)
        return outputs, torch.stack([poses[o] for o in offsets], dim=1)


def build_depth_model(config, pm, pretrained: bool = True) -> DepthModel:
    """A :class:`DepthModel` for a resolved ``TrainConfig``, heads from ``plnet_make_depth_head``.

    Args:
        config: resolved ``TrainConfig`` (height, width, num_layers, scales, head, ...).
        pm: plugin manager from ``make_plugin_manager``.
        pretrained: load ``config.pretrained`` into the encoder (False when the weights come from a
            checkpoint anyway).

    Raises:
        ValueError: no registered plugin builds a head of type ``config.head``.
    """

    def head_factory(in_channels: int, scale: int) -> nn.Module:
        head = pm.hook.plnet_make_depth_head(in_channels=in_channels, scale=scale, config=config)
        if head is None:
            raise ValueError(
                f"no plugin builds a depth head of type head={config.head!r}; registered plugins: "
                f"{[name for name, _ in pm.list_name_plugin()]} (is the PLNet adapter installed?)"
            )
        return head

    return DepthModel(
        config.height,
        config.width,
        config.num_layers,
        config.pretrained if pretrained else None,
        config.scales,
        head_factory,
    )


def build_sfm_model(config, pm) -> SfMModel:
    """Depth model (see :func:`build_depth_model`) and pose net for a resolved ``TrainConfig``
    (no pose net when ``config.pose == "gt"``)."""
    pose = PoseNet(config.num_layers, config.pretrained, config.pose_translation_scale) if config.pose == "net" else None
    return SfMModel(build_depth_model(config, pm), pose)
