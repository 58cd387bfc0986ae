"""The depth network (encoder, decoder, depth head) as ONNX or TorchScript.

The exported graph is ``(image, K) -> depth``: image float32 (B, 3, H, W) in [0, 1] at the
network's training resolution, K float32 (B, 3, 3) in pixels at that resolution, depth float32
(B, 1, H, W) at scale 0. The rays a planar head needs are computed inside the graph from K, so
the same file serves any camera. The command is :mod:`plnet_plugin.evaluation.export_cli`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import torch
from torch import nn

__all__ = ["DepthExport", "export_depth_model"]


class DepthExport(nn.Module):
    """``DepthModel`` reduced to one output: ``forward(image, K) -> depth`` (B, 1, H, W) at scale 0."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model
        self.height, self.width = int(model.height), int(model.width)

    def forward(self, image: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
        return self.model(image, K)[0]["depth"]


def export_depth_model(model: nn.Module, path: str | Path, fmt: str = "onnx", batch: int = 1) -> Path:
    """Export a ``DepthModel`` to ``path``.

    Args:
        model: a ``DepthModel`` (``model.height``, ``model.width`` give the input size).
        path: output file.
        fmt: ``"onnx"`` (opset 17, dynamic batch) or ``"torchscript"`` (traced).
        batch: batch size of the example input used for tracing.

    Returns:
        ``path``.
    """
    if fmt not in ("onnx", "torchscript"):
        raise ValueError(f"fmt must be 'onnx' or 'torchscript', got {fmt!r}")
    wrapper = DepthExport(model).eval()
    device = next(model.parameters()).device
    image = torch.rand(batch, 3, wrapper.height, wrapper.width, device=device)
    focal = 0.8 * wrapper.width
    K = torch.tensor([[focal, 0.0, (wrapper.width - 1) / 2], [0.0, focal, (wrapper.height - 1) / 2], [0.0, 0.0, 1.0]],
                     device=device).expand(batch, 3, 3).contiguous()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with torch.no_grad(), warnings.catch_warnings():
        # tracing turns the model's Python-side input checks into constants, which is what we want.
        # The TorchScript-based exporters are deprecated upstream, but torch.export (dynamo=True)
        # rejects the data-dependent input checks of the model (e.g. `if (fx == 0).any()` in
        # geometry.pixel_rays, `if not isfinite(x).all()` in validation), so
        # their deprecation notices are not actionable for users of this command.
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        if fmt == "torchscript":
            traced = torch.jit.trace(wrapper, (image, K), check_trace=False)
            traced.save(str(path))
        else:
            torch.onnx.export(
                wrapper, (image, K), str(path), input_names=["image", "K"], output_names=["depth"],
                dynamic_axes={"image": {0: "batch"}, "K": {0: "batch"}, "depth": {0: "batch"}},
                opset_version=17, dynamo=False,
            )
    return path
